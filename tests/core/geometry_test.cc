#include "core/geometry.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <map>
#include <new>
#include <random>
#include <thread>
#include <utility>
#include <vector>

#include "tests/test_data.h"

// Counts heap allocations while g_count_allocations is set (for the allocation-free hot path test).
namespace {
std::atomic<bool> g_count_allocations{false};
std::atomic<long> g_allocations{0};
}  // namespace

// noinline: GCC 12 otherwise inlines free() into callers of `new` and warns
// (-Wmismatched-new-delete).
[[gnu::noinline]] void* operator new(std::size_t n) {
  if (g_count_allocations.load(std::memory_order_relaxed)) ++g_allocations;
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
[[gnu::noinline]] void* operator new[](std::size_t n) { return operator new(n); }
[[gnu::noinline]] void operator delete(void* p) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete[](void* p) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete(void* p, std::size_t) noexcept { std::free(p); }
[[gnu::noinline]] void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace fingersynth {
namespace {

// -------------------------------------------------------------------------------------------------
// Test meshes with known geometry.

// Icosphere of radius r centred at c: vertices on the sphere, faces counter-clockwise from outside.
TriangleMesh Icosphere(double r, int subdivisions, const Vec3& c = Vec3::Zero()) {
  const double t = (1 + std::sqrt(5.0)) / 2;
  std::vector<Vec3> v = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                         {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (Vec3& p : v) p.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoints;
    auto mid = [&](int a, int b) {
      const std::pair<int, int> key(std::min(a, b), std::max(a, b));
      if (auto it = midpoints.find(key); it != midpoints.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return midpoints[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> next;
    for (const Eigen::Vector3i& tri : f) {
      const int ab = mid(tri[0], tri[1]), bc = mid(tri[1], tri[2]), ca = mid(tri[2], tri[0]);
      next.emplace_back(tri[0], ab, ca);
      next.emplace_back(tri[1], bc, ab);
      next.emplace_back(tri[2], ca, bc);
      next.emplace_back(ab, bc, ca);
    }
    f = std::move(next);
  }
  TriangleMesh mesh;
  mesh.source = "icosphere";
  for (const Vec3& p : v) mesh.vertices.push_back(c + r * p);
  mesh.faces = f;
  EXPECT_TRUE(FinalizeMesh(&mesh, {}).ok());
  return mesh;
}

// Smallest distance from the centre to a face plane: the polyhedron contains the ball of this
// radius.
double Inradius(const TriangleMesh& mesh, const Vec3& c) {
  double h = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Vec3 &a = mesh.vertices[f[0]], &b = mesh.vertices[f[1]], &d = mesh.vertices[f[2]];
    h = std::min(h, std::abs((a - c).dot((b - a).cross(d - a).normalized())));
  }
  return h;
}

// Axis-aligned box [lo, hi] as 12 triangles, counter-clockwise from outside. `skip_face` (0..5: −x,
// +x, −y, +y, −z, +z) leaves one side open.
TriangleMesh Box(const Vec3& lo, const Vec3& hi, int skip_face = -1) {
  TriangleMesh mesh;
  mesh.source = "box";
  for (int i = 0; i < 8; ++i) {
    mesh.vertices.emplace_back((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(),
                               (i & 4) ? hi.z() : lo.z());
  }
  const int quads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (int q = 0; q < 6; ++q) {
    if (q == skip_face) continue;
    mesh.faces.emplace_back(quads[q][0], quads[q][1], quads[q][2]);
    mesh.faces.emplace_back(quads[q][0], quads[q][2], quads[q][3]);
  }
  EXPECT_TRUE(FinalizeMesh(&mesh, {}).ok());
  return mesh;
}

// Exact signed distance of an axis-aligned box.
double BoxSdf(const Vec3& p, const Vec3& lo, const Vec3& hi) {
  const Vec3 c = (lo + hi) / 2, h = (hi - lo) / 2;
  const Vec3 q = (p - c).cwiseAbs() - h;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

std::shared_ptr<const MeshGeometry> MustBuild(TriangleMesh mesh) {
  absl::StatusOr<std::shared_ptr<const MeshGeometry>> g = MeshGeometry::Build(std::move(mesh));
  EXPECT_TRUE(g.ok()) << g.status();
  return g.ok() ? *g : nullptr;
}

// Independent brute-force unsigned distance: projection onto the plane when it falls inside the
// triangle (barycentric test), else the nearest of the three edges.
double BruteForceDistance(const TriangleMesh& mesh, const Vec3& p) {
  double best = std::numeric_limits<double>::infinity();
  auto segment = [&](const Vec3& a, const Vec3& b) {
    const double t = std::clamp((p - a).dot(b - a) / (b - a).squaredNorm(), 0.0, 1.0);
    return (p - (a + t * (b - a))).norm();
  };
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Vec3 &a = mesh.vertices[f[0]], &b = mesh.vertices[f[1]], &c = mesh.vertices[f[2]];
    const Vec3 n = (b - a).cross(c - a).normalized();
    const Vec3 q = p - n * (p - a).dot(n);
    const double u = (b - a).cross(q - a).dot(n), v = (c - b).cross(q - b).dot(n),
                 w = (a - c).cross(q - c).dot(n);
    double d;
    if (u >= 0 && v >= 0 && w >= 0) {
      d = std::abs((p - a).dot(n));
    } else {
      d = std::min({segment(a, b), segment(b, c), segment(c, a)});
    }
    best = std::min(best, d);
  }
  return best;
}

// -------------------------------------------------------------------------------------------------

// Mesh preparation stops when asked (issue 18, item 1): cancelled from the start, before any
// tree; cancelled during the distance grid, after a few rows, with a Cancelled status; polled
// often enough (at least once per row of grid corners); never cancelled: the same grid as without
// a poll.
TEST(GeometryTest, BuildStopsWhenCancelled) {
  GeometryOptions o;
  o.distance_grid = true;
  int polls = 0;
  o.cancelled = [&polls] { return ++polls > 0; };
  auto at_once = MeshGeometry::Build(Icosphere(0.1, 3), o);
  EXPECT_EQ(at_once.status().code(), absl::StatusCode::kCancelled) << at_once.status();
  EXPECT_EQ(polls, 1);
  std::atomic<int> rows{0};
  o.cancelled = [&rows] { return ++rows > 20; };
  auto midway = MeshGeometry::Build(Icosphere(0.1, 3), o);
  EXPECT_EQ(midway.status().code(), absl::StatusCode::kCancelled) << midway.status();
  EXPECT_NE(midway.status().message().find("cancelled"), std::string::npos);
  std::atomic<int> all{0};
  o.cancelled = [&all] {
    ++all;
    return false;
  };
  auto whole = MeshGeometry::Build(Icosphere(0.1, 3), o);
  ASSERT_TRUE(whole.ok()) << whole.status();
  const DistanceGrid* grid = (*whole)->grid();
  ASSERT_NE(grid, nullptr);
  const double rows_of_corners = std::round(grid->box().sizes().y() / grid->cell() + 1) *
                                 std::round(grid->box().sizes().z() / grid->cell() + 1);
  EXPECT_GE(all.load(), rows_of_corners);
  GeometryOptions plain;
  plain.distance_grid = true;
  auto reference = MeshGeometry::Build(Icosphere(0.1, 3), plain);
  ASSERT_TRUE(reference.ok());
  for (const Vec3& p : {Vec3(0.05, 0.01, 0.0), Vec3(0.12, -0.03, 0.02), Vec3(0, 0, 0.2)}) {
    double a = 0, b = 0;
    EXPECT_EQ(grid->Lookup(p, &a), (*reference)->grid()->Lookup(p, &b));
    EXPECT_EQ(a, b);
  }
}

TEST(GeometryTest, BuildRejectsInvalidMeshes) {
  TriangleMesh empty;
  EXPECT_FALSE(MeshGeometry::Build(empty).ok());
  TriangleMesh bad = Box(Vec3::Zero(), Vec3::Ones());
  bad.faces[3][1] = 8;
  absl::StatusOr<std::shared_ptr<const MeshGeometry>> g = MeshGeometry::Build(bad);
  ASSERT_FALSE(g.ok());
  EXPECT_NE(std::string(g.status().message()).find("box: face 3 references vertex 8"),
            std::string::npos)
      << g.status();
  TriangleMesh nan = Box(Vec3::Zero(), Vec3::Ones());
  nan.vertices[2].y() = std::nan("");
  EXPECT_FALSE(MeshGeometry::Build(nan).ok());
}

TEST(GeometryTest, BuildRecomputesEdgeStatistics) {
  TriangleMesh open = Box(Vec3::Zero(), Vec3::Ones(), 5);
  open.boundary_edges = 0;  // stale, as if nobody had called FinalizeMesh
  open.dropped_degenerate_faces = 2;
  auto g = MustBuild(open);
  ASSERT_TRUE(g);
  EXPECT_FALSE(g->closed());
  EXPECT_EQ(g->mesh().boundary_edges, 4);
  EXPECT_EQ(g->mesh().dropped_degenerate_faces, 2);
}

TEST(GeometryTest, SphereMatchesAnalyticDistanceWithinFacetingError) {
  const double R = 0.05;
  const Vec3 c(0.01, -0.02, 0.03);
  const TriangleMesh mesh = Icosphere(R, 3, c);
  const double h = Inradius(mesh, c);
  ASSERT_GT(h, 0.99 * R);
  auto g = MustBuild(mesh);
  ASSERT_TRUE(g);
  EXPECT_TRUE(g->closed());
  // Largest angle between a face normal and the radial direction at a point of the face.
  double max_angle = 0;
  for (const Eigen::Vector3i& f : mesh.faces) {
    const Vec3 n = (mesh.vertices[f[1]] - mesh.vertices[f[0]])
                       .cross(mesh.vertices[f[2]] - mesh.vertices[f[0]])
                       .normalized();
    for (int k = 0; k < 3; ++k) {
      max_angle = std::max(max_angle,
                           std::acos(std::min(1.0, n.dot((mesh.vertices[f[k]] - c).normalized()))));
    }
  }
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 5000; ++i) {
    const Vec3 p = c + Vec3(u(rng), u(rng), u(rng)) * 2 * R;
    const double rho = (p - c).norm();
    const SurfacePoint sp = g->Query(p);
    // The polyhedron lies between the balls of radius h and R: sd is bracketed by theirs.
    EXPECT_GE(sp.signed_distance, rho - R - 1e-12) << p.transpose();
    EXPECT_LE(sp.signed_distance, rho - h + 1e-12) << p.transpose();
    EXPECT_NEAR(std::abs(sp.signed_distance), (p - sp.closest).norm(), 1e-12);
    const double rc = (sp.closest - c).norm();
    EXPECT_GE(rc, h - 1e-12);
    EXPECT_LE(rc, R + 1e-12);
    EXPECT_NEAR(sp.normal.norm(), 1.0, 1e-9);
    EXPECT_LE(std::acos(std::min(1.0, sp.normal.dot((sp.closest - c) / rc))), max_angle + 1e-9);
    ASSERT_GE(sp.face, 0);
    ASSERT_LT(sp.face, static_cast<int>(mesh.faces.size()));
    if (rho < h - 1e-9) {
      EXPECT_TRUE(g->Inside(p));
      EXPECT_LT(sp.signed_distance, 0);
    }
    if (rho > R + 1e-9) {
      EXPECT_FALSE(g->Inside(p));
      EXPECT_GT(sp.signed_distance, 0);
    }
  }
  EXPECT_TRUE(g->Inside(c));
  EXPECT_NEAR(g->SignedDistance(c), -h, 1e-12);
}

TEST(GeometryTest, BoxMatchesAnalyticSdfExactly) {
  const Vec3 lo(-0.03, -0.02, -0.01), hi(0.05, 0.02, 0.04);
  auto g = MustBuild(Box(lo, hi));
  ASSERT_TRUE(g);
  EXPECT_TRUE(g->closed());
  EXPECT_EQ(g->mesh().faces.size(), 12u);
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vec3> points;
  const Vec3 size = hi - lo;
  for (int i = 0; i < 4000; ++i) {
    points.push_back(lo - 0.5 * size + 2 * size.cwiseProduct(Vec3(u(rng), u(rng), u(rng))));
  }
  // Near edges and corners, inside and outside, and on the grid of the box's own coordinates
  // (segments from such points run along the mesh's edges and vertices: the parity test must
  // retry).
  for (int i = 0; i < 3000; ++i) {
    Vec3 p;
    for (int k = 0; k < 3; ++k) {
      const int choice = static_cast<int>(rng() % 4);
      const double eps = (u(rng) - 0.5) * 2e-3;
      p[k] = choice == 0 ? lo[k] + eps : choice == 1 ? hi[k] + eps : lo[k] + u(rng) * size[k];
      if (choice == 3 && i % 3 == 0) p[k] = (rng() % 2) ? lo[k] : hi[k];
    }
    points.push_back(p);
  }
  for (double x : {lo.x(), 0.0, hi.x()}) {
    for (double y : {lo.y(), 0.0, hi.y()}) {
      for (double z : {lo.z(), 0.0, hi.z()}) points.emplace_back(x, y, z);
    }
  }
  for (const Vec3& p : points) {
    const double truth = BoxSdf(p, lo, hi);
    const SurfacePoint sp = g->Query(p);
    EXPECT_NEAR(sp.signed_distance, truth, 1e-12) << p.transpose();
    if (std::abs(truth) > 1e-12) {
      EXPECT_EQ(g->Inside(p), truth < 0) << p.transpose();
    }
    // Outside, the normal of the closest feature has a positive component along p − closest.
    if (truth > 1e-9) {
      EXPECT_GT(sp.normal.dot(p - sp.closest), 0) << p.transpose();
    }
  }
  // Normals at the middle of a face and near a corner (vertex pseudo-normal = the diagonal
  // direction).
  EXPECT_TRUE(g->Query(Vec3(0.01, 0, 0.1)).normal.isApprox(Vec3::UnitZ(), 1e-12));
  EXPECT_TRUE(
      g->Query(hi + Vec3::Constant(0.01)).normal.isApprox(Vec3::Ones().normalized(), 1e-12));
  EXPECT_TRUE(g->Query(Vec3(hi.x() + 1, 0.0, hi.z() + 1))
                  .normal.isApprox(Vec3(1, 0, 1).normalized(), 1e-12));
}

TEST(GeometryTest, InwardOrientedClosedMeshGetsOutwardNormals) {
  const Vec3 lo = Vec3::Zero(), hi = Vec3::Constant(0.1);
  TriangleMesh inverted = Box(lo, hi);
  for (Eigen::Vector3i& f : inverted.faces) std::swap(f[1], f[2]);
  auto g = MustBuild(inverted);
  ASSERT_TRUE(g);
  const SurfacePoint sp = g->Query(Vec3(0.05, 0.05, 0.2));
  EXPECT_NEAR(sp.signed_distance, 0.1, 1e-12);
  EXPECT_TRUE(sp.normal.isApprox(Vec3::UnitZ(), 1e-12));
  EXPECT_NEAR(g->SignedDistance(Vec3(0.05, 0.05, 0.04)), -0.04, 1e-12);
}

// Appends mesh b's vertices and faces to a (separate components).
TriangleMesh Union(TriangleMesh a, const TriangleMesh& b) {
  const int offset = static_cast<int>(a.vertices.size());
  a.vertices.insert(a.vertices.end(), b.vertices.begin(), b.vertices.end());
  for (const Eigen::Vector3i& f : b.faces) a.faces.push_back(f + Eigen::Vector3i::Constant(offset));
  EXPECT_TRUE(FinalizeMesh(&a, {}).ok());
  return a;
}

// Overlapping closed parts (as in a convex decomposition): the overlap is inside (winding number
// 2), which a plain parity count would get wrong.
TEST(GeometryTest, OverlappingClosedPartsCountAsInside) {
  const Vec3 lo1(0, 0, 0), hi1(0.1, 0.1, 0.1), lo2(0.05, 0.02, 0.03), hi2(0.15, 0.08, 0.07);
  auto g = MustBuild(Union(Box(lo1, hi1), Box(lo2, hi2)));
  ASSERT_TRUE(g);
  EXPECT_TRUE(g->closed());
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.02, 0.17);
  for (int i = 0; i < 3000; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    const double d1 = BoxSdf(p, lo1, hi1), d2 = BoxSdf(p, lo2, hi2);
    if (std::min(std::abs(d1), std::abs(d2)) < 1e-9) continue;
    const bool inside = d1 < 0 || d2 < 0;
    EXPECT_EQ(g->Inside(p), inside) << p.transpose();
    EXPECT_EQ(g->SignedDistance(p) < 0, inside) << p.transpose();
    // Outside both, the soup's distance is the union's.
    if (!inside) {
      EXPECT_NEAR(g->SignedDistance(p), std::min(d1, d2), 1e-12) << p.transpose();
    }
  }
  EXPECT_TRUE(g->Inside(Vec3(0.07, 0.05, 0.05)));  // in both boxes
}

// A hollow box (inner surface oriented inward): the cavity is outside, the shell inside.
TEST(GeometryTest, HollowShellCavityIsOutside) {
  TriangleMesh inner = Box(Vec3::Constant(0.02), Vec3::Constant(0.08));
  for (Eigen::Vector3i& f : inner.faces) std::swap(f[1], f[2]);
  auto g = MustBuild(Union(Box(Vec3::Zero(), Vec3::Constant(0.1)), inner));
  ASSERT_TRUE(g);
  EXPECT_FALSE(g->Inside(Vec3::Constant(0.05)));
  EXPECT_NEAR(g->SignedDistance(Vec3::Constant(0.05)), 0.03, 1e-12);
  EXPECT_TRUE(g->Inside(Vec3(0.01, 0.05, 0.05)));
  EXPECT_NEAR(g->SignedDistance(Vec3(0.01, 0.05, 0.05)), -0.01, 1e-12);
  EXPECT_FALSE(g->Inside(Vec3(0.11, 0.05, 0.05)));
}

// One face flipped: not consistently oriented, so the inside test falls back to parity, which is
// still exact.
TEST(GeometryTest, InconsistentlyOrientedClosedMeshUsesParity) {
  const Vec3 lo = Vec3::Zero(), hi = Vec3::Constant(0.1);
  TriangleMesh mesh = Box(lo, hi);
  std::swap(mesh.faces[4][1], mesh.faces[4][2]);
  auto g = MustBuild(mesh);
  ASSERT_TRUE(g);
  EXPECT_TRUE(g->closed());
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> u(-0.05, 0.15);
  for (int i = 0; i < 2000; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    const double truth = BoxSdf(p, lo, hi);
    if (std::abs(truth) < 1e-9) continue;
    EXPECT_EQ(g->Inside(p), truth < 0) << p.transpose();
    EXPECT_NEAR(g->SignedDistance(p), truth, 1e-12) << p.transpose();
  }
}

// Documented fallback for open meshes: the sign of the closest feature's pseudo-normal.
TEST(GeometryTest, OpenBoxUsesPseudoNormalSign) {
  const Vec3 lo = Vec3::Zero(), hi = Vec3::Constant(0.1);
  auto g = MustBuild(Box(lo, hi, /*skip_face=+z*/ 5));
  ASSERT_TRUE(g);
  EXPECT_FALSE(g->closed());
  EXPECT_EQ(g->mesh().boundary_edges, 4);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.05, 0.15);
  int checked = 0;
  for (int i = 0; i < 3000; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    const double truth = BoxSdf(p, lo, hi);
    const double sd = g->SignedDistance(p);
    if (p.z() < hi.z() - 1e-9) {
      // Below the rim, the missing lid is never the closest feature for points whose closest point
      // is below z = hi: the closed box's answer is exact when the lid is not nearer than the
      // walls.
      if (truth > 0 || hi.z() - p.z() > -truth) {
        EXPECT_NEAR(sd, truth, 1e-12) << p.transpose();
        ++checked;
      }
    } else {
      // Above the opening: inside the walls' column the sign is negative, outside it positive.
      const bool in_column = p.x() > lo.x() && p.x() < hi.x() && p.y() > lo.y() && p.y() < hi.y();
      EXPECT_EQ(sd < 0, in_column) << p.transpose();
      EXPECT_EQ(g->Inside(p), in_column) << p.transpose();
    }
  }
  EXPECT_GT(checked, 1000);
  // Inside the box, below the opening: inside; beside a wall: outside.
  EXPECT_TRUE(g->Inside(Vec3(0.05, 0.05, 0.02)));
  EXPECT_FALSE(g->Inside(Vec3(0.15, 0.05, 0.05)));
}

TEST(GeometryTest, OpenDiscSignFollowsItsNormal) {
  TriangleMesh disc;
  disc.source = "disc";
  disc.vertices.push_back(Vec3::Zero());
  const int n = 32;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * kPi * i / n;
    disc.vertices.emplace_back(0.05 * std::cos(a), 0.05 * std::sin(a), 0);
  }
  for (int i = 0; i < n; ++i) disc.faces.emplace_back(0, 1 + i, 1 + (i + 1) % n);
  ASSERT_TRUE(FinalizeMesh(&disc, {}).ok());
  auto g = MustBuild(disc);
  ASSERT_TRUE(g);
  EXPECT_EQ(g->mesh().boundary_edges, n);
  EXPECT_NEAR(g->SignedDistance(Vec3(0.01, 0.01, 0.02)), 0.02, 1e-12);
  EXPECT_NEAR(g->SignedDistance(Vec3(0.01, 0.01, -0.02)), -0.02, 1e-12);
  EXPECT_FALSE(g->Inside(Vec3(0.01, 0.01, 0.02)));
  EXPECT_TRUE(g->Inside(Vec3(0.01, 0.01, -0.02)));
  // Beyond the rim in the disc's plane: outside (distance to the rim).
  EXPECT_GT(g->SignedDistance(Vec3(0.2, 0, 0)), 0.14);
}

TEST(GeometryTest, NonFiniteQueriesAreHarmless) {
  auto g = MustBuild(Box(Vec3::Zero(), Vec3::Ones()));
  ASSERT_TRUE(g);
  const double nan = std::nan("");
  const SurfacePoint sp = g->Query(Vec3(nan, 0, 0));
  EXPECT_TRUE(std::isnan(sp.signed_distance));
  EXPECT_EQ(sp.face, -1);
  EXPECT_FALSE(g->Inside(Vec3(0, HUGE_VAL, 0)));
  const CapsulePenetration c = g->Capsule(Vec3(nan, 0, 0), Vec3::Zero(), 0.1);
  EXPECT_TRUE(std::isnan(c.depth));
  EXPECT_TRUE(std::isnan(g->Capsule(Vec3::Zero(), Vec3::Ones(), -1).depth));
  // Far but finite points are fine.
  EXPECT_NEAR(g->SignedDistance(Vec3(1e6, 0.5, 0.5)), 1e6 - 1, 1e-6);
}

TEST(CapsuleTest, ThroughSphereDepthIsRadiiMinusAxisDistance) {
  const double R = 0.04;
  const Vec3 c(0.1, 0.2, -0.1);
  const TriangleMesh mesh = Icosphere(R, 4, c);
  const double h = Inradius(mesh, c);
  auto g = MustBuild(mesh);
  ASSERT_TRUE(g);
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  int through = 0, culled = 0;
  for (int i = 0; i < 300; ++i) {
    // A capsule whose axis passes at distance e (0.005 … 0.06) from the centre, with its foot
    // inside the segment.
    Vec3 dir = Vec3(u(rng), u(rng), u(rng)).normalized();
    Vec3 perp = dir.cross(Vec3(u(rng), u(rng), u(rng))).normalized();
    const double e = 0.005 + 0.055 * (u(rng) + 1) / 2;
    const double r = 0.004 + 0.008 * (u(rng) + 1) / 2;
    const Vec3 foot = c + e * perp;
    const double before = 0.03 + 0.05 * (u(rng) + 1) / 2, after = 0.03 + 0.05 * (u(rng) + 1) / 2;
    const Vec3 a = foot - before * dir, b = foot + after * dir;
    const CapsulePenetration p = g->Capsule(a, b, r);
    // sd at the foot is within [e − R, e − h]; the refinement finds the minimum to O(step²).
    const double tol = 2e-4;
    EXPECT_LE(p.depth, std::max(0.0, r + R - e) + 1e-12) << i;
    EXPECT_GE(p.depth, std::max(0.0, r + h - e) - tol) << i;
    EXPECT_LE(p.clearance, e - h - r + tol) << i;
    if (p.depth > 0) {
      EXPECT_DOUBLE_EQ(p.depth, -p.clearance);
    }
    EXPECT_TRUE(p.axis_point.isApprox(a + p.s * (b - a), 1e-12));
    if (p.surface.face < 0) {
      // Culled by the bounding box (only possible when the capsule misses the sphere): the
      // clearance is a lower bound.
      ++culled;
      EXPECT_GT(e, R + r) << i;
      EXPECT_EQ(p.depth, 0) << i;
      EXPECT_GT(p.clearance, 0) << i;
      continue;
    }
    EXPECT_GE(p.clearance, e - R - r - 1e-12) << i;
    EXPECT_NEAR((p.axis_point - foot).norm(), 0.0, 0.01) << i;
    EXPECT_NEAR(p.surface.signed_distance, p.clearance + r, 1e-12);
    if (e < R) ++through;
  }
  EXPECT_GT(through, 150);
  EXPECT_GT(culled, 5);
}

TEST(CapsuleTest, OutsideCapsuleHasZeroDepthAndClearance) {
  const double R = 0.04;
  const TriangleMesh mesh = Icosphere(R, 4);
  const double h = Inradius(mesh, Vec3::Zero());
  auto g = MustBuild(mesh);
  ASSERT_TRUE(g);
  for (const bool cull : {true, false}) {
    CapsuleQueryOptions options;
    options.cull_with_bounds = cull;
    // Axis parallel to x, 1 cm above the sphere: outside with r = 5 mm (culled by the box when
    // culling).
    const Vec3 a(-0.1, 0, 0.05), b(0.1, 0, 0.05);
    const CapsulePenetration p = g->Capsule(a, b, 0.005, options);
    EXPECT_EQ(p.depth, 0);
    EXPECT_GE(p.clearance, 0.05 - R - 0.005 - 1e-12);
    EXPECT_LE(p.clearance, 0.05 - h - 0.005 + 1e-12);
    EXPECT_EQ(p.surface.face < 0, cull);
    // The same axis with r = 2 cm penetrates by about 1 cm.
    const CapsulePenetration q = g->Capsule(a, b, 0.02, options);
    EXPECT_GE(q.depth, 0.02 - (0.05 - h) - 1e-4);
    EXPECT_LE(q.depth, 0.02 - (0.05 - R) + 1e-12);
    EXPECT_EQ(q.clearance, -q.depth);
    EXPECT_NEAR(q.s, 0.5, 0.02);
    // Passing the box's corner: within r of the box (not culled) but 3.8 cm from the sphere.
    const Vec3 m = Vec3::Constant(0.045), d(0.1, -0.1, 0);
    const CapsulePenetration corner = g->Capsule(m - d, m + d, 0.01, options);
    EXPECT_GE(corner.surface.face, 0);
    EXPECT_EQ(corner.depth, 0);
    EXPECT_GE(corner.clearance, m.norm() - R - 0.01 - 1e-12);
    EXPECT_LE(corner.clearance, m.norm() - h - 0.01 + 1e-4);
    EXPECT_NEAR(corner.s, 0.5, 0.02);
  }
  // Far away: culled by the box; the clearance is the distance to the box minus r (a lower bound).
  const CapsulePenetration far = g->Capsule(Vec3(1, 1, 1), Vec3(2, 1, 1), 0.01);
  EXPECT_EQ(far.depth, 0);
  EXPECT_NEAR(far.clearance, std::sqrt(0.96 * 0.96 * 3) - 0.01, 1e-3);
  EXPECT_EQ(far.surface.face, -1);
  EXPECT_EQ(far.s, 0);
  // Degenerate capsule (a sphere).
  const CapsulePenetration ball = g->Capsule(Vec3(0.03, 0, 0), Vec3(0.03, 0, 0), 0.02);
  EXPECT_NEAR(ball.depth, 0.02 + (R - 0.03), R - h + 1e-9);
}

TEST(CapsuleTest, CullGivesTheSameAnswerAsNoCullForNearCapsules) {
  auto g = MustBuild(Icosphere(0.04, 3, Vec3(0.01, 0, 0)));
  ASSERT_TRUE(g);
  CapsuleQueryOptions no_cull;
  no_cull.cull_with_bounds = false;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.08, 0.08);
  int culled = 0, near = 0;
  for (int i = 0; i < 2000; ++i) {
    const Vec3 a(u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng));
    const double r = 0.002 + std::abs(u(rng)) / 8;
    const CapsulePenetration with = g->Capsule(a, b, r), without = g->Capsule(a, b, r, no_cull);
    EXPECT_EQ(with.depth, without.depth) << i;
    if (with.surface.face < 0) {
      ++culled;
      EXPECT_EQ(with.depth, 0);
      EXPECT_LE(with.clearance, without.clearance + 1e-12) << i;  // a lower bound
    } else {
      ++near;
      EXPECT_EQ(with.clearance, without.clearance) << i;
      EXPECT_EQ(with.s, without.s) << i;
    }
  }
  EXPECT_GT(culled, 100);
  EXPECT_GT(near, 100);
}

TEST(CapsuleTest, OptionsValidateAndClamp) {
  CapsuleQueryOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.samples = 1;
  EXPECT_FALSE(options.Validate().ok());
  options.samples = 2;
  options.refine_steps = -1;
  EXPECT_FALSE(options.Validate().ok());
  auto g = MustBuild(Box(Vec3::Zero(), Vec3::Constant(0.1)));
  ASSERT_TRUE(g);
  // Clamped rather than trusted (2 samples, 200 refinement steps at most): still a sensible answer.
  options.samples = -5;
  options.refine_steps = 500;
  const CapsulePenetration p =
      g->Capsule(Vec3(0.05, 0.05, -0.1), Vec3(0.05, 0.05, 0.2), 0.01, options);
  EXPECT_NEAR(p.depth, 0.06, 1e-9);
}

TEST(GeometryTest, ConcurrentQueriesMatchSingleThreaded) {
  auto g = MustBuild(Icosphere(0.05, 4));
  ASSERT_TRUE(g);
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> u(-0.08, 0.08);
  std::vector<Vec3> points(1500);
  for (Vec3& p : points) p = Vec3(u(rng), u(rng), u(rng));
  auto run = [&](std::vector<double>* out) {
    out->resize(points.size() * 3);
    for (size_t i = 0; i < points.size(); ++i) {
      const SurfacePoint sp = g->Query(points[i]);
      (*out)[3 * i] = sp.signed_distance;
      (*out)[3 * i + 1] = sp.face;
      (*out)[3 * i + 2] = g->Capsule(points[i], points[(i + 1) % points.size()], 0.01).depth;
    }
  };
  std::vector<double> reference;
  run(&reference);
  std::vector<std::vector<double>> results(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) threads.emplace_back(run, &results[t]);
  for (std::thread& t : threads) t.join();
  for (int t = 0; t < 4; ++t) EXPECT_EQ(results[t], reference) << "thread " << t;
}

// No answer depends on what a thread asked before (a per-thread cache of recent faces was tried and
// resolved ties by history): every answer is the brute-force one and exactly a fresh thread's —
// the same face among equally near ones too —, on this mesh or on another (also one built where a
// destroyed one was).
TEST(GeometryTest, AnswersDoNotDependOnEarlierQueries) {
  GeometryOptions with_grid;
  with_grid.distance_grid = true;
  with_grid.grid.cell_m = 0.004;
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.07, 0.07);
  std::vector<Vec3> points(600);
  for (Vec3& p : points) p = Vec3(u(rng), u(rng), u(rng));
  for (int round = 0; round < 3; ++round) {
    // Two meshes over the same region, rebuilt each round (so possibly at a freed address).
    absl::StatusOr<std::shared_ptr<const MeshGeometry>> a =
        MeshGeometry::Build(Icosphere(0.05, 3), with_grid);
    absl::StatusOr<std::shared_ptr<const MeshGeometry>> b =
        MeshGeometry::Build(Icosphere(0.03 + 0.005 * round, 2, Vec3(0.01, 0, 0)));
    ASSERT_TRUE(a.ok() && b.ok());
    for (size_t k = 0; k < points.size(); ++k) {
      // Forward, then backward, alternating meshes.
      const size_t i = round == 1 ? points.size() - 1 - k : k;
      const MeshGeometry& g = (i + round) % 2 == 0 ? **a : **b;
      const double expected = BruteForceDistance(g.mesh(), points[i]);
      const SurfacePoint sp = g.Query(points[i]);
      ASSERT_NEAR(std::abs(sp.signed_distance), expected, 1e-12)
          << "round " << round << " point " << i;
      ASSERT_EQ(sp.signed_distance < 0, g.Inside(points[i]));
      // A capsule along a short axis through the point: its exact samples must agree with a fresh
      // thread's answer.
      const Vec3 q = points[i] + Vec3(0.01, 0.004, -0.006);
      const CapsulePenetration here = g.Capsule(points[i], q, 0.008);
      CapsulePenetration fresh;
      SurfacePoint fresh_sp;
      std::thread([&] {
        fresh = g.Capsule(points[i], q, 0.008);
        fresh_sp = g.Query(points[i]);
      }).join();
      ASSERT_EQ(here.depth, fresh.depth) << "round " << round << " point " << i;
      ASSERT_EQ(here.clearance, fresh.clearance);
      ASSERT_EQ(here.surface.face, fresh.surface.face);
      ASSERT_EQ(sp.face, fresh_sp.face);
      ASSERT_EQ(sp.closest, fresh_sp.closest);
    }
  }
}

// The same on a box, whose faces' diagonals are edges shared by two triangles: a point over a
// diagonal is equally near both (the same point, computed from either triangle to the last bit or
// not), and the face found first must not depend on earlier queries.
TEST(GeometryTest, TiesResolveTheSameWhateverWasAskedBefore) {
  const Vec3 lo(-0.03, -0.02, -0.01), hi(0.05, 0.02, 0.04);
  absl::StatusOr<std::shared_ptr<const MeshGeometry>> built = MeshGeometry::Build(Box(lo, hi));
  ASSERT_TRUE(built.ok());
  const MeshGeometry& g = **built;
  std::mt19937 rng(12);
  std::uniform_real_distribution<double> u(0, 1), h(-0.008, 0.012);
  std::vector<Vec3> points;
  for (int i = 0; i < 400; ++i) {
    // On the top face's diagonal lo→hi (in x, y), pushed along z in or out.
    const double t = u(rng);
    points.emplace_back(lo.x() + t * (hi.x() - lo.x()), lo.y() + t * (hi.y() - lo.y()),
                        hi.z() + h(rng));
    points.emplace_back(lo.x() + u(rng) * (hi.x() - lo.x()), lo.y() + u(rng) * (hi.y() - lo.y()),
                        lo.z() + u(rng) * (hi.z() - lo.z()));  // anywhere in between
  }
  std::vector<SurfacePoint> fresh(points.size());
  std::vector<CapsulePenetration> fresh_capsule(points.size());
  const Vec3 step(0.004, -0.003, 0.002);
  std::thread([&] {  // each answer from a fresh thread
    for (size_t i = 0; i < points.size(); ++i) {
      std::thread([&] {
        fresh[i] = g.Query(points[i]);
        fresh_capsule[i] = g.Capsule(points[i], points[i] + step, 0.006);
      }).join();
    }
  })
      .join();
  for (int pass = 0; pass < 2; ++pass) {
    for (size_t k = 0; k < points.size(); ++k) {
      const size_t i = pass == 0 ? k : points.size() - 1 - k;
      const SurfacePoint sp = g.Query(points[i]);
      ASSERT_EQ(sp.face, fresh[i].face) << "point " << i;
      ASSERT_EQ(sp.closest, fresh[i].closest) << "point " << i;
      ASSERT_EQ(sp.signed_distance, fresh[i].signed_distance) << "point " << i;
      const CapsulePenetration c = g.Capsule(points[i], points[i] + step, 0.006);
      ASSERT_EQ(c.surface.face, fresh_capsule[i].surface.face) << "point " << i;
      ASSERT_EQ(c.surface.closest, fresh_capsule[i].surface.closest) << "point " << i;
      ASSERT_EQ(c.depth, fresh_capsule[i].depth) << "point " << i;
    }
  }
}

TEST(GeometryTest, QueriesDoNotAllocate) {
  auto g = MustBuild(Icosphere(0.05, 4));
  ASSERT_TRUE(g);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.08, 0.08);
  std::vector<Vec3> points(2000);
  for (Vec3& p : points) p = Vec3(u(rng), u(rng), u(rng));
  double sum = 0;
  g_allocations = 0;
  g_count_allocations = true;
  for (size_t i = 0; i < points.size(); ++i) {
    sum += g->SignedDistance(points[i]);
    sum += g->Inside(points[i]);
    sum += g->Capsule(points[i], points[(i + 7) % points.size()], 0.01).depth;
  }
  g_count_allocations = false;
  EXPECT_EQ(g_allocations.load(), 0);
  EXPECT_TRUE(std::isfinite(sum));
}

// -------------------------------------------------------------------------------------------------
// Real data.

TEST(RealGeometryTest, AllMeshesBuild) {
  FS_REQUIRE_DATA("manipnet/meshes/cube_med.obj");
  FS_REQUIRE_DATA("ycb/YcbMustardBottle/mesh.obj");
  MeshLoadOptions dm;
  dm.unit_scale = 0.1;
  std::vector<std::pair<std::string, MeshLoadOptions>> files;
  for (const char* name : {"cube_med", "cup1", "cyl_med", "mug1"}) {
    files.emplace_back(std::string("manipnet/meshes/") + name + ".obj", dm);
  }
  for (const char* object : {"YcbMustardBottle", "YcbCrackerBox", "YcbGelatinBox",
                             "YcbTomatoSoupCan", "YcbMasterChefCan", "YcbPottedMeatCan"}) {
    files.emplace_back(std::string("ycb/") + object + "/mesh.obj", MeshLoadOptions{});
    files.emplace_back(std::string("ycb/") + object + "/collision.obj", MeshLoadOptions{});
  }
  for (const auto& [rel, options] : files) {
    absl::StatusOr<TriangleMesh> mesh = LoadMesh(testing::DataPath(rel), options);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    auto g = MustBuild(*std::move(mesh));
    ASSERT_TRUE(g) << rel;
    // A point well outside the box is outside; the box centre of a closed convex-ish object is
    // inside for the boxes and cans.
    const Eigen::AlignedBox3d box = g->bounds();
    const Vec3 far = box.max() + Vec3::Constant(0.05);
    EXPECT_GT(g->SignedDistance(far), 0.05) << rel;
    EXPECT_FALSE(g->Inside(far)) << rel;
    // Against the brute force on a few points.
    std::mt19937 rng(8);
    std::uniform_real_distribution<double> u(0, 1);
    for (int i = 0; i < 30; ++i) {
      const Vec3 p =
          box.min() - Vec3::Constant(0.01) +
          (box.sizes() + Vec3::Constant(0.02)).cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
      EXPECT_NEAR(std::abs(g->SignedDistance(p)), BruteForceDistance(g->mesh(), p), 1e-12) << rel;
    }
  }
}

TEST(RealGeometryTest, CubeMedCentroidIsThreeCentimetresDeep) {
  FS_REQUIRE_DATA("manipnet/meshes/cube_med.obj");
  MeshLoadOptions dm;
  dm.unit_scale = 0.1;
  absl::StatusOr<TriangleMesh> mesh =
      LoadMesh(testing::DataPath("manipnet/meshes/cube_med.obj"), dm);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  auto g = MustBuild(*std::move(mesh));
  ASSERT_TRUE(g);
  EXPECT_TRUE(g->closed());
  Vec3 centroid = Vec3::Zero();
  for (const Vec3& v : g->mesh().vertices) centroid += v / 8;
  EXPECT_GT(centroid.norm(), 0.05);  // the cube is not at its local origin
  EXPECT_NEAR(g->SignedDistance(centroid), -0.03, 0.002);
  EXPECT_TRUE(g->Inside(centroid));
  // The local origin itself is outside the cube.
  EXPECT_FALSE(g->Inside(Vec3::Zero()));
  // Normal at the closest point of a point just outside a face is that face's normal.
  const SurfacePoint sp = g->Query(centroid);
  EXPECT_NEAR(sp.normal.norm(), 1, 1e-12);
  const Vec3 outside = sp.closest + 0.01 * sp.normal;
  EXPECT_NEAR(g->SignedDistance(outside), 0.01, 1e-6);
}

TEST(RealGeometryTest, Cup1IsOpenAndSignedSensibly) {
  FS_REQUIRE_DATA("manipnet/meshes/cup1.obj");
  MeshLoadOptions dm;
  dm.unit_scale = 0.1;
  absl::StatusOr<TriangleMesh> mesh = LoadMesh(testing::DataPath("manipnet/meshes/cup1.obj"), dm);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  auto g = MustBuild(*std::move(mesh));
  ASSERT_TRUE(g);
  EXPECT_FALSE(g->closed());
  // Points just off the surface along the pseudo-normal are outside; just behind it, inside.
  std::mt19937 rng(9);
  int agree = 0, total = 0;
  for (int i = 0; i < 500; ++i) {
    const int f = static_cast<int>(rng() % g->mesh().faces.size());
    const Eigen::Vector3i face = g->mesh().faces[f];
    const Vec3 centre =
        (g->mesh().vertices[face[0]] + g->mesh().vertices[face[1]] + g->mesh().vertices[face[2]]) /
        3;
    const SurfacePoint on = g->Query(centre);
    for (const double d : {1e-4, -1e-4}) {
      ++total;
      agree += (g->SignedDistance(centre + d * on.normal) > 0) == (d > 0);
    }
  }
  EXPECT_GT(agree, 0.99 * total);
}

TEST(RealGeometryTest, QueryCostOnMustardBottle) {
  FS_REQUIRE_DATA("ycb/YcbMustardBottle/mesh.obj");
  absl::StatusOr<TriangleMesh> mesh = LoadMesh(testing::DataPath("ycb/YcbMustardBottle/mesh.obj"));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  const auto t_build = std::chrono::steady_clock::now();
  auto g = MustBuild(*std::move(mesh));
  ASSERT_TRUE(g);
  const double build_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t_build).count();
  const Eigen::AlignedBox3d box = g->bounds();
  std::mt19937 rng(10);
  std::uniform_real_distribution<double> u(0, 1);
  auto random_point = [&](double margin) {
    return Vec3(
        box.min() - Vec3::Constant(margin) +
        (box.sizes() + Vec3::Constant(2 * margin)).cwiseProduct(Vec3(u(rng), u(rng), u(rng))));
  };
  std::vector<Vec3> points(20000);
  for (Vec3& p : points) p = random_point(0.02);
  // Near-surface points (within 1 cm), as in contact checks.
  std::vector<Vec3> near;
  while (near.size() < 20000) {
    const Vec3 p = random_point(0.01);
    if (std::abs(g->SignedDistance(p)) < 0.01) near.push_back(p);
  }
  auto time_us = [](auto&& body, int n) {
    const auto t0 = std::chrono::steady_clock::now();
    body();
    return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0)
               .count() /
           n;
  };
  double sink = 0;
  const double sd_box = time_us(
      [&] {
        for (const Vec3& p : points) sink += g->SignedDistance(p);
      },
      static_cast<int>(points.size()));
  const double sd_near = time_us(
      [&] {
        for (const Vec3& p : near) sink += g->SignedDistance(p);
      },
      static_cast<int>(near.size()));
  const double inside = time_us(
      [&] {
        for (const Vec3& p : points) sink += g->Inside(p);
      },
      static_cast<int>(points.size()));
  const int n_capsules = 5000;
  const double capsule = time_us(
      [&] {
        for (int i = 0; i < n_capsules; ++i) {
          const Vec3& a = near[i];
          const Vec3 b = a + 0.03 * Vec3(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5).normalized();
          sink += g->Capsule(a, b, 0.008).depth;
        }
      },
      n_capsules);
  std::cout << "YcbMustardBottle (" << g->mesh().faces.size() << " triangles): build " << build_ms
            << " ms; SignedDistance " << sd_box << " us/query (points in box + 2 cm), " << sd_near
            << " us/query (within 1 cm of the surface); Inside " << inside
            << " us/query; Capsule (3 cm bone, r 8 mm, near surface, 5 samples + 8 refine) "
            << capsule << " us/query\n";
  EXPECT_TRUE(std::isfinite(sink));
}

}  // namespace
}  // namespace fingersynth
