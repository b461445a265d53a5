#include "democap/shapes.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <numeric>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "core/geometry.h"
#include "core/mesh.h"
#include "core/obj_writer.h"

namespace fingersynth::democap {
namespace {

constexpr int kSegments = 64;

// Area of the regular n-gon inscribed in the unit circle: the cross-section factor of a lathe (the
// faceted analogue of π).
double PolygonFactor(int n) { return 0.5 * n * std::sin(2 * kPi / n); }

// Volume of a frustum of the faceted lathe: cross-sections are n-gons whose circumradius varies
// linearly from r1 to r2 over height h.
double FacetedFrustum(double r1, double r2, double h, int n) {
  return PolygonFactor(n) * h / 3 * (r1 * r1 + r1 * r2 + r2 * r2);
}

TriangleMesh Must(absl::StatusOr<TriangleMesh> mesh) {
  EXPECT_TRUE(mesh.ok()) << mesh.status();
  return mesh.ok() ? *std::move(mesh) : TriangleMesh{};
}

std::shared_ptr<const MeshGeometry> MustBuild(const TriangleMesh& mesh) {
  absl::StatusOr<std::shared_ptr<const MeshGeometry>> g = MeshGeometry::Build(mesh);
  EXPECT_TRUE(g.ok()) << g.status();
  return g.ok() ? *g : nullptr;
}

// Number of connected components (faces joined through shared vertices).
int Components(const TriangleMesh& mesh) {
  std::vector<int> parent(mesh.vertices.size());
  std::iota(parent.begin(), parent.end(), 0);
  std::function<int(int)> find = [&](int i) {
    return parent[i] == i ? i : parent[i] = find(parent[i]);
  };
  for (const Eigen::Vector3i& f : mesh.faces) {
    parent[find(f[1])] = find(f[0]);
    parent[find(f[2])] = find(f[0]);
  }
  std::set<int> roots;
  for (const Eigen::Vector3i& f : mesh.faces) roots.insert(find(f[0]));
  return static_cast<int>(roots.size());
}

// The contract of every shape, checked independently of the generator's own checks: FinalizeMesh
// finds it closed without degenerate faces, each component is a sphere (V − E + F = 2), no two
// vertices coincide (no duplicated seam), faces point outwards, and MeshGeometry builds.
void ExpectValidSolid(const TriangleMesh& generated, int components = 1) {
  TriangleMesh mesh = generated;
  mesh.dropped_degenerate_faces = mesh.boundary_edges = mesh.nonmanifold_edges = -1;
  ASSERT_TRUE(FinalizeMesh(&mesh, MeshLoadOptions{}).ok());
  EXPECT_EQ(mesh.faces.size(), generated.faces.size());
  EXPECT_EQ(mesh.dropped_degenerate_faces, 0);
  EXPECT_EQ(mesh.boundary_edges, 0);
  EXPECT_EQ(mesh.nonmanifold_edges, 0);
  EXPECT_TRUE(mesh.closed());
  // Consistent orientation: every directed edge occurs once (its reverse belongs to the neighbour).
  std::set<std::pair<int, int>> directed;
  for (const Eigen::Vector3i& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(directed.emplace(f[k], f[(k + 1) % 3]).second)
          << "edge used twice in one direction";
    }
  }
  const long long v = static_cast<long long>(mesh.vertices.size());
  const long long f = static_cast<long long>(mesh.faces.size());
  EXPECT_EQ(3 * f % 2, 0);
  EXPECT_EQ(v - 3 * f / 2 + f, 2LL * components) << "Euler characteristic";
  EXPECT_EQ(Components(mesh), components);
  std::set<std::tuple<double, double, double>> unique;
  for (const Vec3& p : mesh.vertices) unique.emplace(p.x(), p.y(), p.z());
  EXPECT_EQ(unique.size(), mesh.vertices.size()) << "duplicate vertices";
  EXPECT_GT(SignedVolume(mesh), 0);
  EXPECT_NE(MustBuild(mesh), nullptr);
}

void ExpectInvalid(const absl::StatusOr<TriangleMesh>& mesh, const std::string& mentions) {
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument) << mesh.status();
  EXPECT_NE(mesh.status().message().find(mentions), std::string::npos) << mesh.status();
}

TEST(SignedVolumeTest, UnitTetrahedronAndItsMirror) {
  TriangleMesh tet;
  tet.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)};
  tet.faces = {Eigen::Vector3i(0, 2, 1), Eigen::Vector3i(0, 1, 3), Eigen::Vector3i(1, 2, 3),
               Eigen::Vector3i(0, 3, 2)};
  EXPECT_DOUBLE_EQ(SignedVolume(tet), 1.0 / 6);
  for (Eigen::Vector3i& f : tet.faces) std::swap(f[1], f[2]);
  EXPECT_DOUBLE_EQ(SignedVolume(tet), -1.0 / 6);
}

TEST(BoxTest, ExactVolumeBoundsAndDistances) {
  const Vec3 size(0.3, 0.2, 0.05);
  const TriangleMesh box = Must(Box(size));
  ExpectValidSolid(box);
  EXPECT_EQ(box.vertices.size(), 8u);
  EXPECT_EQ(box.faces.size(), 12u);
  EXPECT_NEAR(SignedVolume(box), size.prod(), 1e-15);
  EXPECT_EQ(box.Bounds().min(), Vec3(-0.15, -0.1, 0));
  EXPECT_EQ(box.Bounds().max(), Vec3(0.15, 0.1, 0.05));
  const auto g = MustBuild(box);
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, 0.025)), -0.025, 1e-12);  // −half the smallest size
  EXPECT_NEAR(g->SignedDistance(Vec3(0.1, 0.05, 0.06)), 0.01, 1e-12);
  EXPECT_NEAR(g->SignedDistance(Vec3(0.2, 0, 0.025)), 0.05, 1e-12);
  EXPECT_TRUE(g->Inside(Vec3(0.149, 0.099, 0.001)));
  EXPECT_FALSE(g->Inside(Vec3(0, 0, -0.001)));
}

TEST(CylinderTest, VolumeIsPolygonAreaTimesHeight) {
  const double r = 0.033, h = 0.12;
  for (const int n : {3, 7, 64, 200}) {
    const TriangleMesh can = Must(Cylinder(r, h, n));
    ExpectValidSolid(can);
    EXPECT_EQ(can.vertices.size(), static_cast<size_t>(2 * n + 2));
    const double faceted = PolygonFactor(n) * r * r * h;
    EXPECT_NEAR(SignedVolume(can), faceted, 1e-12 * faceted) << n;
    if (n >= 64) {
      EXPECT_NEAR(SignedVolume(can), kPi * r * r * h, 0.01 * kPi * r * r * h);
    }
    EXPECT_EQ(can.Bounds().min().z(), 0);
    EXPECT_EQ(can.Bounds().max().z(), h);
  }
  const auto g = MustBuild(Must(Cylinder(r, h, kSegments)));
  // On the axis the nearest side facet is at the apothem r·cos(π/n), nearer than the caps.
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, h / 2)), -r * std::cos(kPi / kSegments), 1e-12);
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, h + 0.01)), 0.01, 1e-12);
  EXPECT_NEAR(g->SignedDistance(Vec3(r + 0.02, 0, h / 2)), 0.02, 1e-12);  // a vertex edge at +x
}

TEST(SphereTest, VolumeApproachesTheBallFromBelow) {
  const double r = 0.09, ball = 4.0 / 3 * kPi * r * r * r;
  double previous = 0;
  for (int s = 0; s <= 5; ++s) {
    const TriangleMesh sphere = Must(Sphere(r, s));
    ExpectValidSolid(sphere);
    EXPECT_EQ(sphere.faces.size(), static_cast<size_t>(20 << (2 * s)));
    for (const Vec3& v : sphere.vertices) EXPECT_NEAR(v.norm(), r, 1e-15);
    const double volume = SignedVolume(sphere);
    EXPECT_GT(volume, previous);
    EXPECT_LT(volume, ball);
    previous = volume;
    if (s >= 3) {
      EXPECT_NEAR(volume, ball, 0.02 * ball) << s;
    }
    if (s >= 5) {
      EXPECT_NEAR(volume, ball, 0.002 * ball) << s;
    }
  }
  const auto g = MustBuild(Must(Sphere(r, 4)));
  EXPECT_NEAR(g->SignedDistance(Vec3::Zero()), -r, 0.01 * r);
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, 2 * r)), r, 0.01 * r);
  EXPECT_NEAR(g->SignedDistance(Vec3(0.5 * r, -0.2 * r, 0.1 * r)),
              -(r - Vec3(0.5, -0.2, 0.1).norm() * r), 0.01 * r);
}

TEST(EllipsoidTest, IsAScaledSphereCentredAtTheOrigin) {
  const Vec3 radii(0.075, 0.095, 0.115);  // a head
  const TriangleMesh e = Must(Ellipsoid(radii, 4));
  ExpectValidSolid(e);
  const TriangleMesh unit = Must(Sphere(1.0, 4));
  EXPECT_NEAR(SignedVolume(e), radii.prod() * SignedVolume(unit), 1e-12 * radii.prod());
  const double analytic = 4.0 / 3 * kPi * radii.prod();
  EXPECT_NEAR(SignedVolume(e), analytic, 0.01 * analytic);
  EXPECT_NEAR(e.Bounds().min().x(), -radii.x(), 1e-15);
  EXPECT_NEAR(e.Bounds().max().z(), radii.z(), 1e-15);
  for (const Vec3& v : e.vertices) EXPECT_NEAR(v.cwiseQuotient(radii).norm(), 1.0, 1e-12);
  const auto g = MustBuild(e);
  EXPECT_NEAR(g->SignedDistance(Vec3::Zero()), -radii.minCoeff(), 0.01 * radii.minCoeff());
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, radii.z() + 0.01)), 0.01, 1e-6);
  // A palm slab: thin in z.
  const TriangleMesh slab = Must(Ellipsoid(Vec3(0.05, 0.045, 0.012), 3));
  ExpectValidSolid(slab);
  EXPECT_NEAR(MustBuild(slab)->SignedDistance(Vec3::Zero()), -0.012, 0.0003);
}

TEST(LatheTest, ClosedGenusZeroWithSinglePoleVertices) {
  // A spinning top: cone up to a belt, a dome of three points, back to the axis.
  const std::vector<Eigen::Vector2d> profile = {{0, 0},       {0.02, 0.01},  {0.03, 0.012},
                                                {0.03, 0.02}, {0.015, 0.03}, {0, 0.032}};
  const int n = 24;
  const TriangleMesh top = Must(Lathe(profile, n));
  ExpectValidSolid(top);
  EXPECT_EQ(top.vertices.size(), static_cast<size_t>(2 + 4 * n));
  EXPECT_EQ(top.faces.size(), static_cast<size_t>(2 * n + 2 * n * 3));
  EXPECT_EQ(top.vertices.front(), Vec3(0, 0, 0));
  EXPECT_EQ(top.vertices.back(), Vec3(0, 0, 0.032));
  EXPECT_EQ(top.vertices[1], Vec3(0.02, 0, 0.01));  // ring vertices start on +x
  double expected = 0;
  for (size_t i = 0; i + 1 < profile.size(); ++i) {
    expected +=
        FacetedFrustum(profile[i].x(), profile[i + 1].x(), profile[i + 1].y() - profile[i].y(), n);
  }
  EXPECT_NEAR(SignedVolume(top), expected, 1e-12 * expected);
  // Vertices lie on their rings.
  for (size_t i = 1; i + 1 < top.vertices.size(); ++i) {
    const Vec3& v = top.vertices[i];
    const Eigen::Vector2d& p = profile[1 + (i - 1) / n];
    EXPECT_NEAR(std::hypot(v.x(), v.y()), p.x(), 1e-15);
    EXPECT_EQ(v.z(), p.y());
  }
}

TEST(LatheTest, RejectsBadProfiles) {
  using P = std::vector<Eigen::Vector2d>;
  const P good = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  EXPECT_TRUE(Lathe(good, 3).ok());
  ExpectInvalid(Lathe(good, 2), "segments");
  ExpectInvalid(Lathe(good, kMaxSegments + 1), "segments");
  ExpectInvalid(Lathe(P{{0, 0}, {0, 1}}, 8), "at least 3");
  ExpectInvalid(Lathe(P{{0.1, 0}, {1, 0}, {1, 1}, {0, 1}}, 8), "on the axis");
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0}, {1, 1}, {0.1, 1}}, 8), "on the axis");
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0}, {0, 0.5}, {1, 1}, {0, 1}}, 8), "r > 0");
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0}, {-1, 0.5}, {1, 1}, {0, 1}}, 8), "r > 0");
  ExpectInvalid(Lathe(P{{0, 1}, {1, 1}, {1, 0}, {0, 0}}, 8), "counter-clockwise");
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0}, {1, 0}, {1, 1}, {0, 1}}, 8), "coincide");
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0.5}, {0, 0}}, 8), "coincide");
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0}, {2, 0}, {1.5, 0}, {1, 1}, {0, 1}}, 8), "folds back");
  // A bow tie: segments (1,0)-(2,1) and (2,0)-(1,1) cross.
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0}, {2, 1}, {2, 0}, {1, 1}, {0, 1}}, 8), "intersects");
  ExpectInvalid(Lathe(P{{0, 0}, {NAN, 0}, {1, 1}, {0, 1}}, 8), "not finite");
  ExpectInvalid(Lathe(P{{0, 0}, {1, 0}, {INFINITY, 1}, {0, 1}}, 8), "not finite");
}

TEST(CupTest, HollowVolumeIsOuterFrustumMinusCavity) {
  const double rb = 0.03, rt = 0.042, h = 0.1, w = 0.004;
  const TriangleMesh cup = Must(Cup(rb, rt, h, w, kSegments));
  ExpectValidSolid(cup);
  // The inner wall, derived here as the outer line moved by w along its inward unit normal.
  const Eigen::Vector2d dir = Eigen::Vector2d(rt - rb, h).normalized();
  const Eigen::Vector2d inward(-dir.y(), dir.x());
  const Eigen::Vector2d p0 = Eigen::Vector2d(rb, 0) + w * inward;
  auto inner_r = [&](double z) { return p0.x() + (z - p0.y()) * dir.x() / dir.y(); };
  const double r_in_bottom = inner_r(w), r_in_top = inner_r(h);
  const double faceted = FacetedFrustum(rb, rt, h, kSegments) -
                         FacetedFrustum(r_in_bottom, r_in_top, h - w, kSegments);
  EXPECT_NEAR(SignedVolume(cup), faceted, 1e-9 * faceted);
  const double analytic =
      kPi * h / 3 * (rb * rb + rb * rt + rt * rt) -
      kPi * (h - w) / 3 *
          (r_in_bottom * r_in_bottom + r_in_bottom * r_in_top + r_in_top * r_in_top);
  EXPECT_NEAR(SignedVolume(cup), analytic, 0.01 * analytic);
  EXPECT_EQ(cup.Bounds().min().z(), 0);
  EXPECT_EQ(cup.Bounds().max().z(), h);
  EXPECT_NEAR(cup.Bounds().max().x(), rt, 1e-15);
  const auto g = MustBuild(cup);
  EXPECT_GT(g->SignedDistance(Vec3(0, 0, h / 2)), 0);  // the cavity is outside the solid
  EXPECT_FALSE(g->Inside(Vec3(0, 0, h / 2)));
  EXPECT_LT(g->SignedDistance(Vec3(0, 0, w / 2)), 0);  // in the bottom
  const double z = h / 2, mid_wall = 0.5 * (rb + (rt - rb) * z / h + inner_r(z));
  EXPECT_LT(g->SignedDistance(Vec3(mid_wall, 0, z)), 0);  // in the wall
  EXPECT_GT(g->SignedDistance(Vec3(0, 0, h + 0.01)), 0);  // above the opening
}

TEST(CupTest, StraightWallDistancesAreExact) {
  const double r = 0.04, h = 0.1, w = 0.005;
  const auto g = MustBuild(Must(Cup(r, r, h, w, kSegments)));
  const double c = std::cos(kPi / kSegments);
  // On the axis in the cavity: the inner side facets at the inner apothem are the nearest surface.
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, 0.06)), (r - w) * c, 1e-12);
  // In the wall on the +x vertex ray: the outer facets at (w/2)·cos(π/n), the inner vertex edge at
  // w/2.
  EXPECT_NEAR(g->SignedDistance(Vec3(r - w / 2, 0, h / 2)), -(w / 2) * c, 1e-12);
  EXPECT_TRUE(g->Inside(Vec3(r - w / 2, 0, h / 2)));
  // Above the inner bottom, near the axis: the inner bottom at z = w.
  EXPECT_NEAR(g->SignedDistance(Vec3(0.001, 0.002, w + 0.003)), 0.003, 1e-12);
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, w / 2)), -w / 2, 1e-12);
}

TEST(CupTest, RejectsBadParameters) {
  EXPECT_TRUE(Cup(0.03, 0.04, 0.1, 0.004, 3).ok());
  ExpectInvalid(Cup(0, 0.04, 0.1, 0.004, 32), "bottom_radius");
  ExpectInvalid(Cup(0.03, -0.04, 0.1, 0.004, 32), "top_radius");
  ExpectInvalid(Cup(0.03, 0.04, NAN, 0.004, 32), "height");
  ExpectInvalid(Cup(0.03, 0.04, 0.1, 0, 32), "wall");
  ExpectInvalid(Cup(0.03, 0.04, 0.1, 0.03, 32), "less than bottom_radius");  // wall ≥ radius
  ExpectInvalid(Cup(0.03, 0.02, 0.1, 0.025, 32), "top_radius");
  ExpectInvalid(Cup(0.05, 0.005, 0.01, 0.0045, 32), "too thick");  // cavity closes at the top
  ExpectInvalid(Cup(0.03, 0.04, 0.1, 0.1, 32), "less than height");
  ExpectInvalid(Cup(0.03, 0.04, 0.1, 0.004, 2), "segments");
}

TEST(BottleTest, VolumeIsTheSumOfItsFrustums) {
  const double R = 0.035, H = 0.24, rn = 0.012, nh = 0.06;
  const TriangleMesh bottle = Must(Bottle(R, H, rn, nh, kSegments));
  ExpectValidSolid(bottle);
  // Body, 45° shoulder (R − rn = 0.023 high), neck, cap (30 % of the neck, 1.15 × its radius).
  const double shoulder = R - rn, cap_h = 0.3 * nh, cap_r = 1.15 * rn;
  const double body_h = H - nh - shoulder;
  const double faceted = FacetedFrustum(R, R, body_h, kSegments) +
                         FacetedFrustum(R, rn, shoulder, kSegments) +
                         FacetedFrustum(rn, rn, nh - cap_h, kSegments) +
                         FacetedFrustum(cap_r, cap_r, cap_h, kSegments);
  EXPECT_NEAR(SignedVolume(bottle), faceted, 1e-9 * faceted);
  const double analytic = kPi * (R * R * body_h + shoulder / 3 * (R * R + R * rn + rn * rn) +
                                 rn * rn * (nh - cap_h) + cap_r * cap_r * cap_h);
  EXPECT_NEAR(SignedVolume(bottle), analytic, 0.01 * analytic);
  EXPECT_EQ(bottle.Bounds().min().z(), 0);
  EXPECT_EQ(bottle.Bounds().max().z(), H);
  const auto g = MustBuild(bottle);
  EXPECT_LT(g->SignedDistance(Vec3(0, 0, H - 0.001)), 0);            // in the cap
  EXPECT_LT(g->SignedDistance(Vec3(0, 0, 0.05)), 0);                 // in the body
  EXPECT_GT(g->SignedDistance(Vec3(rn + 0.002, 0, H - nh / 2)), 0);  // beside the neck
  EXPECT_NEAR(g->SignedDistance(Vec3(0, 0, H + 0.01)), 0.01, 1e-12);
  // A short bottle: the shoulder shrinks to half of what the neck leaves.
  const TriangleMesh stubby = Must(Bottle(0.04, 0.08, 0.01, 0.04, 32));
  ExpectValidSolid(stubby);
  const double faceted_stubby =
      FacetedFrustum(0.04, 0.04, 0.02, 32) + FacetedFrustum(0.04, 0.01, 0.02, 32) +
      FacetedFrustum(0.01, 0.01, 0.028, 32) + FacetedFrustum(0.0115, 0.0115, 0.012, 32);
  EXPECT_NEAR(SignedVolume(stubby), faceted_stubby, 1e-9 * faceted_stubby);
}

TEST(BottleTest, RejectsBadParameters) {
  ExpectInvalid(Bottle(0, 0.2, 0.01, 0.05, 32), "body_radius");
  ExpectInvalid(Bottle(0.03, 0.2, 0.03, 0.05, 32), "neck_radius");
  ExpectInvalid(Bottle(0.03, 0.2, 0.01, 0.2, 32), "neck_height");
  ExpectInvalid(Bottle(0.03, INFINITY, 0.01, 0.05, 32), "height");
  ExpectInvalid(Bottle(0.03, 0.2, 0.01, 0.05, 1), "segments");
}

TEST(MugTest, CupAndDisjointHandle) {
  const double r = 0.04, h = 0.095, w = 0.004, a = 0.03, tube = 0.006;
  const TriangleMesh mug = Must(Mug(r, h, w, a, tube, kSegments));
  ExpectValidSolid(mug, /*components=*/2);
  const TriangleMesh cup = Must(Cup(r, r, h, w, kSegments));
  const size_t cup_vertices = cup.vertices.size();
  ASSERT_GT(mug.vertices.size(), cup_vertices);
  for (size_t i = 0; i < cup_vertices; ++i) EXPECT_EQ(mug.vertices[i], cup.vertices[i]);
  // The handle lies in x ≥ r + gap and touches that plane (its caps).
  double handle_min_x = INFINITY, handle_max_x = -INFINITY;
  for (size_t i = cup_vertices; i < mug.vertices.size(); ++i) {
    handle_min_x = std::min(handle_min_x, mug.vertices[i].x());
    handle_max_x = std::max(handle_max_x, mug.vertices[i].x());
    EXPECT_GE(mug.vertices[i].z(), h / 2 - a - tube - 1e-15);
    EXPECT_LE(mug.vertices[i].z(), h / 2 + a + tube + 1e-15);
  }
  EXPECT_EQ(handle_min_x, r + kMugHandleGap);
  EXPECT_NEAR(handle_max_x, r + kMugHandleGap + a + tube, 1e-15);
  // Volume: the cup plus the handle by Pappus (octagon-or-finer cross-section swept along a half
  // circle; the chords of the arc lose a little).
  const int sides = std::max(8, kSegments / 4);
  const double handle = PolygonFactor(sides) * tube * tube * kPi * a;
  EXPECT_NEAR(SignedVolume(mug) - SignedVolume(cup), handle, 0.02 * handle);
  EXPECT_LT(SignedVolume(mug) - SignedVolume(cup), handle);

  const auto g = MustBuild(mug);
  const double cx = r + kMugHandleGap, zc = h / 2;
  // In the 0.5 mm gap between the wall (a vertex edge at +x) and the handle's cap plane.
  EXPECT_NEAR(g->SignedDistance(Vec3(r + kMugHandleGap / 2, 0, zc)), kMugHandleGap / 2, 1e-12);
  // In the finger hole between body and handle.
  const Vec3 hole(cx + (a - tube) / 2, 0, zc);
  EXPECT_GT(g->SignedDistance(hole), 0);
  EXPECT_FALSE(g->Inside(hole));
  EXPECT_NEAR(g->SignedDistance(hole), (a - tube) / 2, 0.05 * (a - tube) / 2);
  // In the handle tube, on its centre line: about −tube.
  const Vec3 in_tube(cx + a, 0, zc);
  EXPECT_TRUE(g->Inside(in_tube));
  EXPECT_LT(g->SignedDistance(in_tube), -0.9 * tube);
  EXPECT_GT(g->SignedDistance(in_tube), -tube);
  EXPECT_TRUE(g->Inside(Vec3(cx + 0.001, 0.001, zc + a)));  // just behind the upper cap
  EXPECT_TRUE(g->Inside(Vec3(cx + 0.001, 0.001, zc - a)));  // the lower cap
  // The cup itself: wall inside, cavity outside.
  EXPECT_TRUE(g->Inside(Vec3(-(r - w / 2), 0, zc)));
  EXPECT_GT(g->SignedDistance(Vec3(0, 0, zc)), 0);
}

TEST(MugTest, RejectsBadParameters) {
  ExpectInvalid(Mug(0.04, 0.095, 0.04, 0.03, 0.006, 32), "less than bottom_radius");
  ExpectInvalid(Mug(0.04, 0.095, 0.004, 0, 0.006, 32), "handle_radius");
  ExpectInvalid(Mug(0.04, 0.095, 0.004, 0.03, -1, 32), "handle_tube_radius");
  ExpectInvalid(Mug(0.04, 0.095, 0.004, 0.006, 0.006, 32), "less than handle_radius");
  ExpectInvalid(Mug(0.04, 0.05, 0.004, 0.03, 0.006, 32), "half the height");
  ExpectInvalid(Mug(0.04, 0.095, 0.004, 0.03, 0.006, 0), "segments");
}

TEST(ShapesTest, RejectsBadSizes) {
  ExpectInvalid(Box(Vec3(0.1, 0, 0.1)), "size.y");
  ExpectInvalid(Box(Vec3(NAN, 0.1, 0.1)), "size.x");
  ExpectInvalid(Cylinder(-0.01, 0.1, 16), "radius");
  ExpectInvalid(Cylinder(0.01, 0.1, 2), "segments");
  ExpectInvalid(Sphere(0.1, -1), "subdivisions");
  ExpectInvalid(Sphere(0.1, kMaxSubdivisions + 1), "subdivisions");
  ExpectInvalid(Sphere(0, 2), "radius");
  ExpectInvalid(Ellipsoid(Vec3(0.1, 0.1, 0), 2), "radii.z");
}

TEST(ShapesTest, Deterministic) {
  const TriangleMesh a = Must(Mug(0.04, 0.095, 0.004, 0.03, 0.006, 48));
  const TriangleMesh b = Must(Mug(0.04, 0.095, 0.004, 0.03, 0.006, 48));
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  EXPECT_EQ(0, std::memcmp(a.vertices.data(), b.vertices.data(), a.vertices.size() * sizeof(Vec3)));
  EXPECT_EQ(a.faces, b.faces);
}

// Generated meshes survive an OBJ file: bit for bit in metres; in centimetres every coordinate
// within 1 ulp (most exactly; see core/obj_writer.h), and still closed with the same faces.
TEST(ShapesTest, ObjRoundTrip) {
  const TriangleMesh bottle = Must(Bottle(0.035, 0.24, 0.012, 0.06, 40));
  for (const double scale : {1.0, 0.01}) {
    MeshLoadOptions options;
    options.unit_scale = scale;
    absl::StatusOr<TriangleMesh> back = ParseObj(FormatObj(bottle, scale), "bottle.obj", options);
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_TRUE(back->closed());
    EXPECT_EQ(back->faces, bottle.faces);
    ASSERT_EQ(back->vertices.size(), bottle.vertices.size());
    for (size_t i = 0; i < bottle.vertices.size(); ++i) {
      if (scale == 1.0) {
        EXPECT_EQ(back->vertices[i], bottle.vertices[i]);
      } else {
        for (int k = 0; k < 3; ++k) {
          const double x = bottle.vertices[i][k], y = back->vertices[i][k];
          EXPECT_TRUE(x == y || std::nextafter(x, y) == y) << x << " vs " << y;
        }
      }
    }
  }
}

}  // namespace
}  // namespace fingersynth::democap
