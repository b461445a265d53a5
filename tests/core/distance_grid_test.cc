// The signed-distance grid: error bound against the analytic sphere, refusal outside, and capsule
// queries that agree with the exact tree near contact.
#include "core/distance_grid.h"

#include <gtest/gtest.h>

#include <random>

#include "core/geometry.h"
#include "tests/core/test_skeletons.h"

namespace fingersynth {
namespace {

TEST(DistanceGrid, TheErrorBoundIsTight) {
  // Distance to a point at a cell centre (a cone): the interpolant there is the mean distance of
  // the eight corners, h√3/2, against the exact 0: the bound is attained.
  DistanceGridOptions o;
  o.cell_m = 0.004;
  o.margin_m = 0.0;
  const Eigen::AlignedBox3d box(Vec3::Zero(), Vec3::Constant(0.04));
  const Vec3 c = Vec3::Constant(0.002);  // centre of the first cell
  auto grid = DistanceGrid::Build([&](const Vec3& p) { return (p - c).norm(); }, box, o);
  double v = 0;
  ASSERT_TRUE(grid->Lookup(c, &v));
  EXPECT_NEAR(v, 0.004 * std::sqrt(3.0) / 2, 1e-6);
  EXPECT_LE(v, grid->error_bound());
  EXPECT_GT(v, 0.99 * grid->error_bound());
}

TEST(DistanceGrid, TrilinearValuesStayWithinTheBoundOfTheAnalyticDistance) {
  const double r = 0.05;
  DistanceGridOptions o;
  o.cell_m = 0.004;
  o.margin_m = 0.02;
  auto grid = DistanceGrid::Build([r](const Vec3& p) { return p.norm() - r; },
                                  Eigen::AlignedBox3d(Vec3::Constant(-r), Vec3::Constant(r)), o);
  EXPECT_NEAR(grid->cell(), 0.004, 1e-12);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.07, 0.07);
  double worst = 0;
  int looked = 0;
  for (int i = 0; i < 20000; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    double v = 0;
    if (!grid->Lookup(p, &v)) continue;
    ++looked;
    worst = std::max(worst, std::abs(v - (p.norm() - r)));
  }
  EXPECT_GT(looked, 15000);
  EXPECT_LE(worst, grid->error_bound());
  EXPECT_LT(worst, 0.5 * grid->error_bound());  // worst near the sphere's centre (a kink)
  double v = 0;
  EXPECT_FALSE(grid->Lookup(Vec3(0.2, 0, 0), &v));
  EXPECT_FALSE(grid->Lookup(Vec3(std::nan(""), 0, 0), &v));
}

TEST(DistanceGrid, CoarsensToStayWithinMaxPointsAndMarksBrokenCells) {
  DistanceGridOptions o;
  o.cell_m = 0.001;
  o.margin_m = 0;
  o.max_points = 20000;
  // A function that jumps (like an open mesh's sign flip) across x = 0.
  auto grid =
      DistanceGrid::Build([](const Vec3& p) { return p.x() < 0 ? -0.1 : 0.1; },
                          Eigen::AlignedBox3d(Vec3::Constant(-0.1), Vec3::Constant(0.1)), o);
  EXPECT_LE(grid->num_points(), 20000);
  EXPECT_GT(grid->cell(), 0.001);
  double v = 0;
  EXPECT_FALSE(grid->Lookup(Vec3(1e-4, 0.01, 0.01), &v));  // the cell across the jump
  EXPECT_TRUE(grid->Lookup(Vec3(0.05, 0.01, 0.01), &v));
  EXPECT_NEAR(v, 0.1, 1e-6);
}

TEST(DistanceGrid, CapsuleQueriesAgreeWithTheExactTree) {
  const double r = 0.04;
  auto exact = MeshGeometry::Build(testing::MakeSphereMesh(r));
  GeometryOptions go;
  go.distance_grid = true;
  auto fast = MeshGeometry::Build(testing::MakeSphereMesh(r), go);
  ASSERT_TRUE(exact.ok() && fast.ok());
  ASSERT_NE((*fast)->grid(), nullptr);
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-0.06, 0.06), rad(0.005, 0.012);
  int penetrating = 0, disagree = 0;
  double worst_depth = 0;
  for (int i = 0; i < 5000; ++i) {
    const Vec3 a(u(rng), u(rng), u(rng));
    const Vec3 b = a + Vec3(u(rng), u(rng), u(rng)) * 0.5;
    const double radius = rad(rng);
    const CapsulePenetration e = (*exact)->Capsule(a, b, radius);
    const CapsulePenetration f = (*fast)->Capsule(a, b, radius);
    if (e.depth > 0) ++penetrating;
    // Near contact the answer is exact; a capsule only the grid answers is clear by more than the
    // grid's error bound, so penetration is never missed by more than the sampling itself.
    if ((e.depth > 1e-4) != (f.depth > 1e-4) && std::abs(e.depth - f.depth) > 1e-4) ++disagree;
    worst_depth = std::max(worst_depth, std::abs(e.depth - f.depth));
    if (f.depth > 0) {
      EXPECT_GE(f.surface.face, 0);  // penetrations carry the exact surface point
      EXPECT_NEAR(f.surface.closest.norm(), r, 2e-3);
    }
  }
  EXPECT_GT(penetrating, 500);
  EXPECT_EQ(disagree, 0);
  EXPECT_LT(worst_depth, 5e-4);
}

TEST(DistanceGrid, TheGradientIsExactForALinearFieldAndMatchesFiniteDifferences) {
  DistanceGridOptions o;
  o.cell_m = 0.004;
  o.margin_m = 0.01;
  const Vec3 n = Vec3(0.3, -0.5, 0.8).normalized();
  const Eigen::AlignedBox3d box(Vec3::Constant(-0.03), Vec3::Constant(0.03));
  auto plane = DistanceGrid::Build([&](const Vec3& p) { return n.dot(p) - 0.002; }, box, o);
  const double r = 0.02;
  auto sphere = DistanceGrid::Build([r](const Vec3& p) { return p.norm() - r; }, box, o);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.035, 0.035);
  int checked = 0;
  for (int i = 0; i < 2000; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    double v = 0, v1 = 0;
    Vec3 g, g1;
    if (!plane->Lookup(p, &v, &g)) continue;
    ASSERT_TRUE(plane->Lookup(p, &v1));
    EXPECT_EQ(v, v1);                 // the same value with or without the gradient
    EXPECT_LT((g - n).norm(), 1e-4);  // trilinear reproduces a linear field and its gradient
    // Finite differences inside one cell of the sphere's field (a step far smaller than a cell,
    // central, skipping points whose step crosses a cell face).
    if (!sphere->Lookup(p, &v, &g)) continue;
    const Vec3 cellpos = (p - sphere->box().min()) / sphere->cell();
    const Vec3 frac = cellpos - cellpos.array().floor().matrix();
    if ((frac.array() < 0.01).any() || (frac.array() > 0.99).any()) continue;
    const double h = 1e-6;
    for (int d = 0; d < 3; ++d) {
      double vp = 0, vm = 0;
      ASSERT_TRUE(sphere->Lookup(p + h * Vec3::Unit(d), &vp));
      ASSERT_TRUE(sphere->Lookup(p - h * Vec3::Unit(d), &vm));
      EXPECT_NEAR(g[d], (vp - vm) / (2 * h), 1e-3);
    }
    ++checked;
    // Away from the centre's kink, the gradient points along the sphere's outward normal.
    if (p.norm() > 0.01) {
      ASSERT_TRUE(sphere->Lookup(p, &v1, &g1));
      EXPECT_GT(g1.normalized().dot(p.normalized()), 0.98);
    }
  }
  EXPECT_GT(checked, 1000);
}

TEST(DistanceGrid, ApproximateCapsuleQueriesCarryTheGridNormalAndClosestPoint) {
  const double r = 0.04;
  GeometryOptions go;
  go.distance_grid = true;
  auto fast = MeshGeometry::Build(testing::MakeSphereMesh(r), go);
  ASSERT_TRUE(fast.ok());
  CapsuleQueryOptions approx;
  approx.approximate = true;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1, 1);
  int penetrating = 0;
  for (int i = 0; i < 2000; ++i) {
    // Short capsules near the surface, inside and out.
    const Vec3 dir = Vec3(u(rng), u(rng), u(rng)).normalized();
    const Vec3 a = dir * (r + 0.01 * u(rng));
    const Vec3 b = a + 0.01 * Vec3(u(rng), u(rng), u(rng));
    const CapsulePenetration f = (*fast)->Capsule(a, b, 0.008, approx);
    if (f.culled) continue;
    EXPECT_EQ(f.surface.face, -1);  // answered from the grid
    const Vec3 radial = f.axis_point.normalized();
    EXPECT_GT(f.surface.normal.dot(radial), 0.97) << f.axis_point.transpose();
    // The closest point lies on the (tessellated) sphere within the grid's error.
    EXPECT_NEAR(f.surface.closest.norm(), r, (*fast)->grid()->error_bound() + 1e-3);
    if (f.depth > 0) ++penetrating;
  }
  EXPECT_GT(penetrating, 500);
}

}  // namespace
}  // namespace fingersynth
