// Analytic collider shapes: (a) closed-form values against hand-computed truth, (b) against a
// finely tessellated MeshGeometry of the same shape within an error bound computed from the
// tessellation, (c) collision correction and segmentation through PlacedCollider / Collider with
// analytic shapes.
#include "core/analytic_geometry.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "core/correction.h"
#include "core/geometry.h"
#include "core/segmentation.h"
#include "tests/core/test_skeletons.h"

namespace fingersynth {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::shared_ptr<const SphereGeometry> Sphere(double r) {
  auto g = SphereGeometry::Build(r);
  EXPECT_TRUE(g.ok()) << g.status();
  return *g;
}

std::shared_ptr<const CapsuleGeometry> CapsuleShape(double r, double length) {
  auto g = CapsuleGeometry::Build(r, length);
  EXPECT_TRUE(g.ok()) << g.status();
  return *g;
}

std::shared_ptr<const MeshGeometry> Mesh(TriangleMesh mesh) {
  EXPECT_TRUE(FinalizeMesh(&mesh, {}).ok());
  auto g = MeshGeometry::Build(std::move(mesh));
  EXPECT_TRUE(g.ok()) << g.status();
  return *g;
}

// Distance from p to segment [a, b], by projection (independent of the code under test).
double PointSegmentDistance(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0;
  return (p - (a + t * ab)).norm();
}

CapsuleQueryOptions NoCull() {
  CapsuleQueryOptions o;
  o.cull_with_bounds = false;
  return o;
}

// ---------------------------------------------------------------------------------------------
// (a) Hand-computed truth.

TEST(SphereGeometryTest, PointQueries) {
  const auto s = Sphere(0.625);  // exactly representable, as are the points below
  EXPECT_EQ(s->kind(), "sphere");
  EXPECT_TRUE(s->closed());
  EXPECT_EQ(s->bounds().min(), Vec3::Constant(-0.625));
  EXPECT_EQ(s->bounds().max(), Vec3::Constant(0.625));
  SurfacePoint q = s->Query(Vec3(1.0, 0, 0));
  EXPECT_DOUBLE_EQ(q.signed_distance, 0.375);
  EXPECT_TRUE(q.closest.isApprox(Vec3(0.625, 0, 0), 1e-15));
  EXPECT_TRUE(q.normal.isApprox(Vec3::UnitX(), 1e-15));
  EXPECT_EQ(q.face, -1);
  // On the surface (0.375² + 0.5² = 0.625²): distance 0, counts as inside.
  EXPECT_EQ(s->SignedDistance(Vec3(0, 0.375, 0.5)), 0.0);
  EXPECT_TRUE(s->Inside(Vec3(0, 0.375, 0.5)));
  EXPECT_FALSE(s->Inside(Vec3(0, 0.375, 0.5001)));
  q = s->Query(Vec3(0, -0.25, 0));
  EXPECT_DOUBLE_EQ(q.signed_distance, -0.375);
  EXPECT_TRUE(q.normal.isApprox(-Vec3::UnitY(), 1e-15));
  EXPECT_TRUE(q.closest.isApprox(Vec3(0, -0.625, 0), 1e-15));
  // The centre: distance −r, a defined normal.
  q = s->Query(Vec3::Zero());
  EXPECT_EQ(q.signed_distance, -0.625);
  EXPECT_EQ(q.normal, Vec3::UnitZ());
  EXPECT_TRUE(s->Inside(Vec3::Zero()));
  // Non-finite input.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(s->Query(Vec3(nan, 0, 0)).signed_distance));
  EXPECT_TRUE(std::isnan(s->SignedDistance(Vec3(kInf, 0, 0))));
  EXPECT_FALSE(s->Inside(Vec3(nan, 0, 0)));
  // Bad sizes are refused.
  EXPECT_FALSE(SphereGeometry::Build(0).ok());
  EXPECT_FALSE(SphereGeometry::Build(-1).ok());
  EXPECT_FALSE(SphereGeometry::Build(nan).ok());
}

TEST(SphereGeometryTest, CapsulePenetration) {
  const auto s = Sphere(0.05);
  // A bone across the sphere, its axis 6 cm from the centre, radius 2 cm: 1 cm deep at its middle.
  CapsulePenetration p = s->Capsule(Vec3(-0.1, 0.06, 0), Vec3(0.1, 0.06, 0), 0.02);
  EXPECT_NEAR(p.depth, 0.01, 1e-15);
  EXPECT_NEAR(p.clearance, -0.01, 1e-15);
  EXPECT_NEAR(p.s, 0.5, 1e-15);
  EXPECT_TRUE(p.axis_point.isApprox(Vec3(0, 0.06, 0), 1e-15));
  EXPECT_TRUE(p.surface.closest.isApprox(Vec3(0, 0.05, 0), 1e-15));
  EXPECT_TRUE(p.surface.normal.isApprox(Vec3::UnitY(), 1e-15));
  // The deepest point off the middle: axis from (−0.01, 0.06, 0) to (0.19, 0.06, 0) → s = 0.05.
  p = s->Capsule(Vec3(-0.01, 0.06, 0), Vec3(0.19, 0.06, 0), 0.02);
  EXPECT_NEAR(p.s, 0.05, 1e-15);
  EXPECT_NEAR(p.depth, 0.01, 1e-15);
  // The end nearest: axis pointing away, from (0, 0.055, 0) up: 5 mm of 2 cm radius → 1.5 cm deep.
  p = s->Capsule(Vec3(0, 0.055, 0), Vec3(0, 0.2, 0), 0.02);
  EXPECT_EQ(p.s, 0.0);
  EXPECT_NEAR(p.depth, 0.015, 1e-15);
  // Clear by 1 cm.
  p = s->Capsule(Vec3(-0.1, 0.08, 0), Vec3(0.1, 0.08, 0), 0.02);
  EXPECT_EQ(p.depth, 0.0);
  EXPECT_NEAR(p.clearance, 0.01, 1e-15);
  // A point-capsule (a == b) is a ball.
  p = s->Capsule(Vec3(0, 0, 0.06), Vec3(0, 0, 0.06), 0.02);
  EXPECT_NEAR(p.depth, 0.01, 1e-15);
  // Culling with the bounds (the box [−5 cm, 5 cm]³): far capsules get the box distance as a lower
  // bound, without culling the exact clearance.
  const Vec3 a(1, 1, -1), b(1, 1, 1);
  p = s->Capsule(a, b, 0.01);
  EXPECT_EQ(p.depth, 0.0);
  EXPECT_NEAR(p.clearance, std::sqrt(2.0) * 0.95 - 0.01, 1e-14);
  EXPECT_EQ(p.surface.face, -1);
  p = s->Capsule(a, b, 0.01, NoCull());
  EXPECT_NEAR(p.clearance, std::sqrt(2.0) - 0.05 - 0.01, 1e-14);
  EXPECT_NEAR(p.s, 0.5, 1e-15);
  // Bad input: NaN.
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (const CapsulePenetration& bad :
       {s->Capsule(Vec3(nan, 0, 0), b, 0.01), s->Capsule(a, Vec3(0, kInf, 0), 0.01),
        s->Capsule(a, b, -0.01), s->Capsule(a, b, nan)}) {
    EXPECT_TRUE(std::isnan(bad.depth));
    EXPECT_TRUE(std::isnan(bad.clearance));
    EXPECT_TRUE(std::isnan(bad.surface.signed_distance));
  }
}

TEST(CapsuleGeometryTest, PointQueries) {
  const auto c = CapsuleShape(0.02, 0.2);  // axis z ∈ [−0.1, 0.1]
  EXPECT_EQ(c->kind(), "capsule");
  EXPECT_DOUBLE_EQ(c->length(), 0.2);
  EXPECT_TRUE(c->bounds().min().isApprox(Vec3(-0.02, -0.02, -0.12), 1e-15));
  EXPECT_TRUE(c->bounds().max().isApprox(Vec3(0.02, 0.02, 0.12), 1e-15));
  // Beside the cylinder part.
  SurfacePoint q = c->Query(Vec3(0.05, 0, 0.03));
  EXPECT_NEAR(q.signed_distance, 0.03, 1e-15);
  EXPECT_TRUE(q.normal.isApprox(Vec3::UnitX(), 1e-15));
  EXPECT_TRUE(q.closest.isApprox(Vec3(0.02, 0, 0.03), 1e-15));
  // Beyond the top end: the end sphere.
  q = c->Query(Vec3(0, 0.03, 0.14));
  EXPECT_NEAR(q.signed_distance, 0.05 - 0.02, 1e-15);
  EXPECT_TRUE(q.normal.isApprox(Vec3(0, 0.6, 0.8), 1e-14));
  EXPECT_TRUE(q.closest.isApprox(Vec3(0, 0.012, 0.116), 1e-14));
  // On the axis: −r, a defined normal; inside.
  q = c->Query(Vec3(0, 0, -0.05));
  EXPECT_NEAR(q.signed_distance, -0.02, 1e-15);
  EXPECT_EQ(q.normal, Vec3::UnitX());
  EXPECT_TRUE(c->Inside(Vec3(0.019, 0, 0.1)));
  EXPECT_FALSE(c->Inside(Vec3(0.021, 0, 0.0)));
  EXPECT_FALSE(c->Inside(Vec3(0, 0, 0.121)));
  const Vec3 x(0.01, 0.02, 0.05);
  EXPECT_EQ(c->SignedDistance(x), c->Query(x).signed_distance);
  // Length 0 is a sphere.
  const auto ball = CapsuleShape(0.03, 0);
  EXPECT_NEAR(ball->SignedDistance(Vec3(0.03, 0.04, 0)), 0.02, 1e-15);
  EXPECT_FALSE(CapsuleGeometry::Build(0.01, -0.1).ok());
  EXPECT_FALSE(CapsuleGeometry::Build(0, 0.1).ok());
}

TEST(CapsuleGeometryTest, CapsulePenetration) {
  const auto c = CapsuleShape(0.02, 0.2);  // axis z ∈ [−0.1, 0.1]
  // Crossing bone (along x) 3 cm from the axis, radius 1.5 cm: sd 1 cm → 5 mm deep at s = 0.5.
  CapsulePenetration p = c->Capsule(Vec3(-0.1, 0.03, 0.05), Vec3(0.1, 0.03, 0.05), 0.015);
  EXPECT_NEAR(p.depth, 0.005, 1e-15);
  EXPECT_NEAR(p.s, 0.5, 1e-15);
  EXPECT_TRUE(p.surface.closest.isApprox(Vec3(0, 0.02, 0.05), 1e-15));
  EXPECT_TRUE(p.surface.normal.isApprox(Vec3::UnitY(), 1e-15));
  // Parallel to the axis, 3.5 cm from it, overlapping its range: depth 2 + 2 − 3.5 = 0.5 cm, the
  // deepest point anywhere on the overlap z ∈ [−0.05, 0.1].
  p = c->Capsule(Vec3(0.035, 0, -0.05), Vec3(0.035, 0, 0.3), 0.02);
  EXPECT_NEAR(p.depth, 0.005, 1e-15);
  EXPECT_GE(p.axis_point.z(), -0.05 - 1e-15);
  EXPECT_LE(p.axis_point.z(), 0.1 + 1e-15);
  // Parallel, beyond the end: end sphere against end sphere, 3 cm apart along z.
  p = c->Capsule(Vec3(0, 0, 0.13), Vec3(0, 0, 0.5), 0.015);
  EXPECT_EQ(p.s, 0.0);
  EXPECT_NEAR(p.depth, 0.005, 1e-15);
  EXPECT_TRUE(p.surface.normal.isApprox(Vec3::UnitZ(), 1e-15));
  // Skew, nearest points at both segments' ends: bone from (0.03, 0, 0.14) away in +x+z, 5 cm from
  // the top end. Not culled, the exact clearance; culled, the box's lower bound √(1² + 2²) cm − r.
  p = c->Capsule(Vec3(0.03, 0, 0.14), Vec3(0.1, 0, 0.2), 0.02, NoCull());
  EXPECT_EQ(p.s, 0.0);
  EXPECT_NEAR(p.clearance, 0.05 - 0.02 - 0.02, 1e-15);
  p = c->Capsule(Vec3(0.03, 0, 0.14), Vec3(0.1, 0, 0.2), 0.02);
  EXPECT_NEAR(p.clearance, std::sqrt(0.0005) - 0.02, 1e-15);
  EXPECT_EQ(p.depth, 0.0);
  // Clear.
  p = c->Capsule(Vec3(-0.1, 0.05, 0), Vec3(0.1, 0.05, 0), 0.02);
  EXPECT_EQ(p.depth, 0.0);
  EXPECT_NEAR(p.clearance, 0.01, 1e-15);
}

TEST(HalfSpaceGeometryTest, QueriesAndPenetration) {
  const auto h = HalfSpaceGeometry::Build();
  EXPECT_EQ(h->kind(), "half_space");
  EXPECT_EQ(h->bounds().max().z(), 0.0);
  EXPECT_EQ(h->bounds().min().z(), -kInf);
  EXPECT_EQ(h->bounds().max().x(), kInf);
  SurfacePoint q = h->Query(Vec3(1, 2, 0.3));
  EXPECT_EQ(q.signed_distance, 0.3);
  EXPECT_EQ(q.closest, Vec3(1, 2, 0));
  EXPECT_EQ(q.normal, Vec3::UnitZ());
  EXPECT_EQ(q.face, -1);
  EXPECT_TRUE(h->Inside(Vec3(5, -7, -0.1)));
  EXPECT_TRUE(h->Inside(Vec3(5, 5, 0)));  // on the surface
  EXPECT_FALSE(h->Inside(Vec3(0, 0, 1e-12)));
  // A tilted bone whose lower end is 1 cm under: 1 + 2 = 3 cm deep at s = 1.
  CapsulePenetration p = h->Capsule(Vec3(0, 0, 0.05), Vec3(0.1, 0, -0.01), 0.02);
  EXPECT_EQ(p.s, 1.0);
  EXPECT_NEAR(p.depth, 0.03, 1e-15);
  EXPECT_TRUE(p.surface.closest.isApprox(Vec3(0.1, 0, 0), 1e-15));
  // The lower end is a.
  p = h->Capsule(Vec3(0, 0, 0.01), Vec3(0.1, 0, 0.05), 0.02);
  EXPECT_EQ(p.s, 0.0);
  EXPECT_NEAR(p.depth, 0.01, 1e-15);
  // Level, 5 cm above: culled by the unbounded box, whose distance is exact here.
  p = h->Capsule(Vec3(-3, 1, 0.05), Vec3(3, 1, 0.05), 0.02);
  EXPECT_EQ(p.depth, 0.0);
  EXPECT_NEAR(p.clearance, 0.03, 1e-15);
  EXPECT_NEAR(h->Capsule(Vec3(-3, 1, 0.05), Vec3(3, 1, 0.05), 0.02, NoCull()).clearance, 0.03,
              1e-15);
}

TEST(AnalyticGeometryTest, ExactDeepestPointBeatsDenseSampling) {
  // The closed-form deepest point is no worse than 4001 samples along the axis, and at most one
  // sample spacing better (signed distance is 1-Lipschitz).
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  const auto sphere = Sphere(0.04);
  const auto capsule = CapsuleShape(0.015, 0.1);
  const auto half = HalfSpaceGeometry::Build();
  const std::vector<const ColliderGeometry*> shapes = {sphere.get(), capsule.get(), half.get()};
  for (const ColliderGeometry* g : shapes) {
    for (int trial = 0; trial < 300; ++trial) {
      const Vec3 a = 0.08 * Vec3(u(rng), u(rng), u(rng));
      Vec3 b = a + 0.05 * Vec3(u(rng), u(rng), u(rng));
      if (trial % 10 == 0) b = a + Vec3(0, 0, 0.05 * u(rng));  // parallel to the capsule's axis
      const double r = 0.01;
      const CapsulePenetration p = g->Capsule(a, b, r, NoCull());
      double best = kInf;
      const int n = 4000;
      for (int i = 0; i <= n; ++i) {
        best = std::min(best, g->SignedDistance(a + (b - a) * (1.0 * i / n)) - r);
      }
      EXPECT_LE(p.clearance, best + 1e-15) << g->kind() << " trial " << trial;
      EXPECT_GE(p.clearance, best - (b - a).norm() / n - 1e-15) << g->kind() << " trial " << trial;
      EXPECT_NEAR(p.clearance, g->SignedDistance(p.axis_point) - r, 1e-15);
      EXPECT_EQ(p.depth, std::max(0.0, -p.clearance));
      // Culling only replaces far results by a lower bound.
      const CapsulePenetration culled = g->Capsule(a, b, r);
      EXPECT_LE(culled.clearance, p.clearance + 1e-15);
      EXPECT_EQ(culled.depth, p.depth);
    }
  }
}

TEST(AnalyticGeometryTest, TessellationsAreClosedAndOnTheSurface) {
  const auto sphere = Sphere(0.04);
  const auto capsule = CapsuleShape(0.015, 0.1);
  const auto half = HalfSpaceGeometry::Build();
  for (const ColliderGeometry* g :
       std::vector<const ColliderGeometry*>{sphere.get(), capsule.get()}) {
    const TriangleMesh& m = g->mesh();
    EXPECT_TRUE(m.closed()) << g->kind();
    EXPECT_EQ(m.dropped_degenerate_faces, 0);
    EXPECT_GT(m.faces.size(), 500u);
    for (const Vec3& v : m.vertices) EXPECT_NEAR(g->SignedDistance(v), 0, 1e-15) << g->kind();
  }
  // The half-space's block: closed, its top face in the plane.
  EXPECT_TRUE(half->mesh().closed());
  for (const Vec3& v : half->mesh().vertices) EXPECT_LE(v.z(), 0.0);
  // The tessellation builds a valid MeshGeometry that agrees far from the surface.
  const auto mesh = Mesh(sphere->mesh());
  EXPECT_TRUE(mesh->closed());
  EXPECT_TRUE(mesh->Inside(Vec3(0.01, 0.01, 0)));
  EXPECT_FALSE(mesh->Inside(Vec3(0.05, 0, 0)));
}

// ---------------------------------------------------------------------------------------------
// (b) Against a finely tessellated MeshGeometry of the same shape.
//
// The tessellations are convex and inscribed (every vertex on the surface), so the mesh solid P
// lies inside the shape S and contains the shape S' of radius r − e, where r − e is the smallest
// distance of a face plane to the axis. Signed distance is monotone under inclusion, so
// sd_S ≤ sd_P ≤ sd_S' = sd_S + e everywhere: e is computed from the mesh itself.

// e for an inscribed convex tessellation of the capsule of radius r around [c0, c1]; checks
// convexity (every vertex behind every face plane) on the way.
double InscribedError(const TriangleMesh& m, const Vec3& c0, const Vec3& c1, double r) {
  double min_plane = kInf;
  int nonconvex = 0;
  for (const Eigen::Vector3i& f : m.faces) {
    const Vec3 &a = m.vertices[f[0]], &b = m.vertices[f[1]], &c = m.vertices[f[2]];
    const Vec3 n = (b - a).cross(c - a).normalized();
    min_plane = std::min({min_plane, n.dot(a - c0), n.dot(a - c1)});
    for (const Vec3& v : m.vertices) nonconvex += n.dot(v - a) > 1e-15;
  }
  EXPECT_EQ(nonconvex, 0) << "the tessellation must be convex for the bound";
  return r - min_plane;
}

struct Pair {
  const ColliderGeometry* analytic;
  std::shared_ptr<const MeshGeometry> mesh;
  double error;  // e
  Vec3 extent;   // half-size of the test region
};

void CompareWithMesh(const Pair& pair, unsigned seed) {
  const ColliderGeometry& g = *pair.analytic;
  const MeshGeometry& m = *pair.mesh;
  const double e = pair.error, eps = 1e-12;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  int inside = 0, outside = 0, penetrating = 0;
  for (int i = 0; i < 2000; ++i) {
    const Vec3 p = pair.extent.cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
    const SurfacePoint qa = g.Query(p), qm = m.Query(p);
    // sd_S ≤ sd_P ≤ sd_S + e.
    EXPECT_GE(qm.signed_distance, qa.signed_distance - eps) << g.kind() << " " << p.transpose();
    EXPECT_LE(qm.signed_distance, qa.signed_distance + e + eps) << g.kind() << " " << p.transpose();
    if (qa.signed_distance < -e) {
      ++inside;
      EXPECT_TRUE(m.Inside(p));
      EXPECT_TRUE(g.Inside(p));
    } else if (qa.signed_distance > 0) {
      ++outside;
      EXPECT_FALSE(m.Inside(p));
      EXPECT_FALSE(g.Inside(p));
      // Well outside, the normals agree to the facets' size (3.75° here).
      if (qa.signed_distance > 0.002) {
        EXPECT_GT(qm.normal.dot(qa.normal), std::cos(10 * kDegToRad)) << p.transpose();
      }
    }
  }
  EXPECT_GT(inside, 100);
  EXPECT_GT(outside, 100);
  // Finger capsules: the mesh samples 64 points and refines 40 steps (sd along a line is convex for
  // a convex solid, so the refinement converges to the mesh's own minimum).
  CapsuleQueryOptions fine;
  fine.samples = 64;
  fine.refine_steps = 40;
  fine.cull_with_bounds = false;
  for (int i = 0; i < 500; ++i) {
    const Vec3 a = pair.extent.cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
    const Vec3 b = a + (0.01 + 0.04 * std::abs(u(rng))) * Vec3(u(rng), u(rng), u(rng)).normalized();
    const double r = 0.005 + 0.007 * std::abs(u(rng));
    const CapsulePenetration pa = g.Capsule(a, b, r, fine), pm = m.Capsule(a, b, r, fine);
    EXPECT_GE(pm.clearance, pa.clearance - eps) << g.kind() << " capsule " << i;
    EXPECT_LE(pm.clearance, pa.clearance + e + 1e-9) << g.kind() << " capsule " << i;
    EXPECT_LE(pm.depth, pa.depth + eps);
    EXPECT_GE(pm.depth, pa.depth - e - 1e-9);
    penetrating += pa.depth > e;
    // With the default culling both agree on what is far.
    CapsuleQueryOptions culled = fine;
    culled.cull_with_bounds = true;
    EXPECT_NEAR(g.Capsule(a, b, r, culled).depth, m.Capsule(a, b, r, culled).depth, e + 1e-9);
  }
  EXPECT_GT(penetrating, 50);
}

TEST(AnalyticVersusMeshTest, SphereAgainstUvSphereMeshes) {
  const double r = 0.04;
  const auto sphere = Sphere(r);
  // The test suite's own UV sphere (48 stacks, 96 slices) and the library's tessellation.
  for (const TriangleMesh& tess : {testing::MakeSphereMesh(r), TessellateCapsule(r, 0, 48, 96)}) {
    Pair pair{sphere.get(), Mesh(tess), InscribedError(tess, Vec3::Zero(), Vec3::Zero(), r),
              Vec3::Constant(r + 0.02)};
    // The header's analytic bound r (1 − cos(π / 2·48) cos(π / 96)) ≈ 43 µm holds.
    const double bound = r * (1 - std::cos(kPi / 96) * std::cos(kPi / 96));
    EXPECT_LE(pair.error, bound + 1e-15);
    EXPECT_GT(pair.error, 0.5 * bound);
    EXPECT_LT(pair.error, 5e-5);
    CompareWithMesh(pair, 3);
  }
}

TEST(AnalyticVersusMeshTest, CapsuleAgainstTessellatedCapsule) {
  const double r = 0.015, length = 0.08;
  const auto capsule = CapsuleShape(r, length);
  const TriangleMesh tess = TessellateCapsule(r, length, 48, 96);
  Pair pair{capsule.get(), Mesh(tess),
            InscribedError(tess, Vec3(0, 0, -0.5 * length), Vec3(0, 0, 0.5 * length), r),
            Vec3(r + 0.02, r + 0.02, 0.5 * length + r + 0.02)};
  const double bound = r * (1 - std::cos(kPi / 96) * std::cos(kPi / 96));
  EXPECT_LE(pair.error, bound + 1e-15);
  EXPECT_GT(pair.error, 0.5 * bound);
  CompareWithMesh(pair, 5);
}

// ---------------------------------------------------------------------------------------------
// (c) End to end: collision correction through PlacedCollider, segmentation through Collider.

class AnalyticCorrectionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    skeleton_ = testing::MakeHandsSkeleton("", false, false, /*left=*/true, /*right=*/false);
    auto map = DetectHandMap(skeleton_, Side::kLeft);
    ASSERT_TRUE(map.ok()) << map.status();
    auto resolved = ResolveHandMap(*map, skeleton_);
    ASSERT_TRUE(resolved.ok()) << resolved.status();
    resolved_ = *resolved;
    map_ = *map;
    auto model = HandModel::Build(skeleton_, *resolved);
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = std::make_unique<HandModel>(*std::move(model));
    motion_ = testing::MakeRestMotion(skeleton_);
    motion_.GlobalTransforms(0, &globals_);
  }

  std::vector<Quat> IndexPose(double mcp, double pip, double dip) const {
    const FingerChainModel& c = model_->chain(1);
    return {ComposeFromLimit(c.limits[0], {mcp * kDegToRad, 0, 0}),
            ComposeFromLimit(c.limits[1], {pip * kDegToRad, 0, 0}),
            ComposeFromLimit(c.limits[2], {dip * kDegToRad, 0, 0})};
  }

  // Smallest clearance of a finger's capsules by an independent formula `clearance(point, radius)`
  // over 201 points per bone, the palm part of the first bone excluded as the correction does.
  template <class F>
  double MinClearance(int finger, const Iso3& base, const std::vector<Quat>& rotations,
                      const F& clearance, double palm_fraction = 0) const {
    const std::vector<Vec3> pts = ChainPositions(model_->chain(finger), base, rotations);
    std::vector<Capsule> caps;
    model_->FingerCapsules(finger, pts, &caps);
    double best = kInf;
    for (const Capsule& c : caps) {
      for (int i = 0; i <= 200; ++i) {
        const double s = i / 200.0;
        if (c.bone == 0 && s < palm_fraction) continue;
        best = std::min(best, clearance(c.a + (c.b - c.a) * s, c.radius));
      }
    }
    return best;
  }

  Skeleton skeleton_;
  HandMap map_;
  ResolvedHand resolved_;
  std::unique_ptr<HandModel> model_;
  Motion motion_;
  std::vector<Iso3> globals_;
};

TEST_F(AnalyticCorrectionTest, FingerPosedIntoAPlacedSphereIsPushedOutAndKeepsContact) {
  const Iso3 base = model_->ChainBase(globals_, 1);
  const std::vector<Quat> pose = IndexPose(35, 70, 40);
  const std::vector<Vec3> pts = ChainPositions(model_->chain(1), base, pose);
  // A 3 cm ball, placed by its pose (rotated too), that the middle phalanx sinks into by 8 mm.
  const double r = 0.03, radius = model_->radius(1, 1);
  const Vec3 centre = 0.5 * (pts[1] + pts[2]) + Vec3(0, -1, 0) * (r + radius - 0.008);
  const auto ball = Sphere(r);
  Iso3 pose_of_ball = Iso3::Identity();
  pose_of_ball.translate(centre);
  pose_of_ball.rotate(Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()));
  const std::vector<PlacedCollider> colliders = {PlacedCollider::At(ball.get(), pose_of_ball)};

  CorrectionOptions options;
  options.tolerance_m = 5e-5;
  const FingerCorrection fc = CorrectFinger(*model_, 1, base, pose, colliders, options);
  const double palm = options.palm_fraction_of_first_bone;
  auto ball_clearance = [&](const Vec3& p, double rad) { return (p - centre).norm() - r - rad; };
  EXPECT_GT(fc.depth_before, 0.0079);
  EXPECT_NEAR(fc.depth_before, -MinClearance(1, base, pose, ball_clearance, palm), 2e-6);
  EXPECT_LE(fc.depth_after, 5e-5) << "passes " << fc.passes;
  EXPECT_GT(fc.passes, 0);
  const double after = MinClearance(1, base, fc.rotations, ball_clearance, palm);
  EXPECT_GT(after, -5e-5 - 1e-9) << "the corrected finger must not penetrate";
  EXPECT_LT(after, 1.5e-3) << "the finger should still touch the ball";
  for (int j = 0; j < 3; ++j) {
    EXPECT_TRUE(WithinLimit(model_->chain(1).limits[j], fc.rotations[j], 1e-6));
  }
}

TEST_F(AnalyticCorrectionTest, FingerPosedIntoABarIsPushedOut) {
  const Iso3 base = model_->ChainBase(globals_, 1);
  const std::vector<Quat> pose = IndexPose(35, 70, 40);
  const std::vector<Vec3> pts = ChainPositions(model_->chain(1), base, pose);
  // A bar across the fingers (world z, the shape's own axis), 1 cm thick, 6 mm into the middle
  // phalanx from the palm side.
  const double r = 0.01, radius = model_->radius(1, 1);
  const Vec3 centre = 0.5 * (pts[1] + pts[2]) + Vec3(0, -1, 0) * (r + radius - 0.006);
  const auto bar = CapsuleShape(r, 0.3);
  const std::vector<PlacedCollider> colliders = {
      PlacedCollider::At(bar.get(), Iso3(Eigen::Translation3d(centre)))};
  CorrectionOptions options;
  options.tolerance_m = 5e-5;
  const FingerCorrection fc = CorrectFinger(*model_, 1, base, pose, colliders, options);
  const Vec3 c0 = centre - Vec3(0, 0, 0.15), c1 = centre + Vec3(0, 0, 0.15);
  auto bar_clearance = [&](const Vec3& p, double rad) {
    return PointSegmentDistance(p, c0, c1) - r - rad;
  };
  const double palm = options.palm_fraction_of_first_bone;
  EXPECT_GT(fc.depth_before, 0.0059);
  EXPECT_NEAR(fc.depth_before, -MinClearance(1, base, pose, bar_clearance, palm), 2e-6);
  EXPECT_LE(fc.depth_after, 5e-5);
  const double after = MinClearance(1, base, fc.rotations, bar_clearance, palm);
  EXPECT_GT(after, -5e-5 - 1e-9);
  EXPECT_LT(after, 1.5e-3);
}

TEST_F(AnalyticCorrectionTest, WholeHandAgainstAHalfSpaceTable) {
  // A table top (the half-space's plane, turned so that its normal is world +y) 4 mm below the
  // finger axes: the four fingers are lifted.
  const Vec3 wrist = globals_[model_->hand().wrist].translation();
  const double top = wrist.y() - 0.004;
  Iso3 table_pose = Iso3::Identity();
  table_pose.translate(Vec3(0, top, 0));
  table_pose.rotate(Eigen::AngleAxisd(-kPi / 2, Vec3::UnitX()));  // shape z → world y
  const auto table = HalfSpaceGeometry::Build();
  const PlacedCollider placed = PlacedCollider::At(table.get(), table_pose);
  EXPECT_NEAR(table->SignedDistance(placed.inverse * Vec3(0.3, top + 0.25, -2)), 0.25, 1e-15);
  const HandCorrection hc = CorrectHandPose(*model_, motion_, 0, globals_, {&placed, 1});
  const CorrectionOptions defaults;
  auto table_clearance = [&](const Vec3& p, double rad) { return p.y() - top - rad; };
  for (int f = 1; f < kNumFingers; ++f) {
    const Iso3 base = model_->ChainBase(globals_, f);
    std::vector<Quat> rest;
    for (int j : model_->joints(f)) rest.push_back(motion_.LocalRotation(0, j));
    EXPECT_GT(hc.fingers[f].depth_before, 0.003) << FingerName(f);
    EXPECT_NEAR(hc.fingers[f].depth_before,
                -MinClearance(f, base, rest, table_clearance, defaults.palm_fraction_of_first_bone),
                1e-9)
        << FingerName(f);
    EXPECT_LE(hc.fingers[f].depth_after, defaults.tolerance_m) << FingerName(f);
    EXPECT_GT(MinClearance(f, base, hc.fingers[f].rotations, table_clearance,
                           defaults.palm_fraction_of_first_bone),
              -defaults.tolerance_m - 1e-9)
        << FingerName(f);
  }
  EXPECT_TRUE(hc.changed);
}

TEST_F(AnalyticCorrectionTest, SegmentationProximityToASphereCollider) {
  // A take whose hand sweeps past a ball (a Collider with an analytic shape): the proximity signal
  // is the smallest clearance of the hand's samples (joints, bone midpoints, tips) to the ball.
  const int frames = 41;
  Motion::ChannelMatrix ch = Motion::ChannelMatrix::Zero(frames, skeleton_.num_channels());
  for (int t = 0; t < frames; ++t) {
    ch(t, 0) = -0.2 + 0.01 * t;
    ch(t, 1) = skeleton_.joint(0).offset.y();
  }
  Take take;
  take.name = take.source = "sweep";
  take.motions.push_back({"m", "", 1.0, std::make_shared<Motion>(skeleton_, 1.0 / 120, ch)});
  take.hands.push_back({Side::kLeft, 0, map_, resolved_});
  const double r = 0.03;
  const Vec3 centre(0.75, 1.4 - 0.035, 0.0);
  Collider ball;
  ball.name = ball.class_name = "ball";
  ball.geometry = Sphere(r);
  ball.pose.offset = Iso3(Eigen::Translation3d(centre));
  take.colliders.push_back(ball);
  ASSERT_TRUE(take.Validate().ok());

  const ProximitySignal sig = ComputeProximity(take, 0, *model_);
  std::vector<Iso3> globals;
  int exact = 0, touching = 0;
  for (int t = 0; t < frames; ++t) {
    take.motions[0].motion->GlobalTransforms(t, &globals);
    double brute = kInf;
    for (int f = 0; f < kNumFingers; ++f) {
      const std::vector<Vec3> pts = model_->FingerPoints(globals, f);
      for (size_t i = 0; i + 1 < pts.size(); ++i) {
        const double rad = model_->radius(f, static_cast<int>(i));
        brute = std::min(brute, (pts[i] - centre).norm() - r - rad);
        brute = std::min(brute, (0.5 * (pts[i] + pts[i + 1]) - centre).norm() - r - rad);
      }
      const double tip_radius = model_->radius(f, model_->num_bones(f) - 1);
      brute = std::min(brute, (pts.back() - centre).norm() - r - tip_radius);
    }
    if (brute < 0.07) {  // within the culling distance: exact
      EXPECT_NEAR(sig.distance[t], brute, 1e-12) << "frame " << t;
      ++exact;
    } else {
      EXPECT_LE(sig.distance[t], brute + 1e-12) << "frame " << t;
    }
    touching += brute < 0;
  }
  EXPECT_GT(exact, 10);
  EXPECT_GT(touching, 3);
  // ... and the segmentation finds the interaction with the ball.
  auto segments = SegmentHand(take, 0, *model_);
  ASSERT_TRUE(segments.ok()) << segments.status();
  bool interaction = false;
  for (const Segment& s : *segments) interaction = interaction || s.collider == 0;
  EXPECT_TRUE(interaction);
}

}  // namespace
}  // namespace fingersynth
