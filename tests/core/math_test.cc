#include "core/math.h"

#include <gtest/gtest.h>

#include <random>

namespace fingersynth {
namespace {

TEST(EulerTest, ProductOfChannelRotationsInListedOrder) {
  const std::array<Axis, 3> yxz = {1, 0, 2};
  const std::array<double, 3> a = {0.3, -0.5, 1.1};
  const Quat q = EulerToQuat(yxz, a);
  const Eigen::Matrix3d expected =
      (Eigen::AngleAxisd(0.3, Vec3::UnitY()) * Eigen::AngleAxisd(-0.5, Vec3::UnitX()) *
       Eigen::AngleAxisd(1.1, Vec3::UnitZ()))
          .toRotationMatrix();
  EXPECT_TRUE(q.toRotationMatrix().isApprox(expected, 1e-12));
}

TEST(EulerTest, RoundTripAllSixOrdersWithHint) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-kPi, kPi), half(-kPi / 2 + 0.05, kPi / 2 - 0.05);
  const std::array<std::array<Axis, 3>, 6> orders = {
      {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}}};
  for (const auto& order : orders) {
    for (int i = 0; i < 2000; ++i) {
      std::array<double, 3> a = {u(rng), half(rng), u(rng)};
      const Quat q = EulerToQuat(order, a);
      std::array<double, 3> out{};
      QuatToEuler(q, order, a, out);
      for (int k = 0; k < 3; ++k)
        EXPECT_NEAR(out[k], a[k], 1e-9) << "order " << order[0] << order[1] << order[2];
      // Without a hint the angles may differ but the rotation must be the same.
      std::array<double, 3> zero{}, out2{};
      QuatToEuler(q, order, zero, out2);
      EXPECT_LT(GeodesicAngle(EulerToQuat(order, out2), q), 1e-9);
    }
  }
}

TEST(EulerTest, HintPicksTheBranchBeyondPi) {
  // 286.4° as in jesse_dance.bvh: the hint keeps it there rather than wrapping to −73.6°.
  const std::array<Axis, 3> order = {1, 0, 2};
  const std::array<double, 3> a = {286.4078 * kDegToRad, 0.3, 0.1};
  std::array<double, 3> out{};
  QuatToEuler(EulerToQuat(order, a), order, a, out);
  EXPECT_NEAR(out[0], a[0], 1e-9);
}

TEST(EulerTest, GimbalLockStillReproducesTheRotation) {
  const std::array<Axis, 3> order = {2, 1, 0};
  const std::array<double, 3> a = {0.4, kPi / 2, -0.7};
  std::array<double, 3> out{};
  const std::array<double, 3> zero{};
  QuatToEuler(EulerToQuat(order, a), order, zero, out);
  EXPECT_LT(GeodesicAngle(EulerToQuat(order, out), EulerToQuat(order, a)), 1e-6);
}

TEST(QuatTest, LogExpAndGeodesic) {
  const Vec3 v(0.2, -0.4, 0.9);
  EXPECT_TRUE(QuatLog(QuatExp(v)).isApprox(v, 1e-12));
  const Quat a = QuatExp(v);
  const Quat neg(-a.w(), -a.x(), -a.y(), -a.z());
  EXPECT_NEAR(GeodesicAngle(a, neg), 0.0, 1e-7);
  EXPECT_NEAR(GeodesicAngle(Quat::Identity(), a), v.norm(), 1e-12);
  EXPECT_NEAR(WrapAngle(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(WrapAngle(-kPi / 2 - 4 * kPi), -kPi / 2, 1e-12);
}

TEST(QuatTest, SlerpNearMatchesSlerp) {
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  double worst_near = 0;
  int near = 0;
  for (int i = 0; i < 20000; ++i) {
    const Quat a = Quat(Eigen::Vector4d(g(rng), g(rng), g(rng), g(rng))).normalized();
    // Relative rotations from 0 to ~8°, about random axes, on either hemisphere.
    const double angle = 0.14 * u(rng);
    const Vec3 axis = Vec3(g(rng), g(rng), g(rng)).normalized();
    Quat b = a * Quat(Eigen::AngleAxisd(angle, axis));
    if (i % 2) b.coeffs() = -b.coeffs();
    const double t = u(rng);
    const Quat fast = SlerpNear(a, b, t), ref = a.slerp(t, b);
    EXPECT_NEAR(fast.norm(), 1.0, 1e-12);
    const double diff = GeodesicAngle(fast, ref) * kRadToDeg;
    if (std::abs(a.dot(b)) >= kNlerpAbove) {
      ++near;
      worst_near = std::max(worst_near, diff);
    } else {
      EXPECT_EQ(fast.coeffs(), ref.coeffs()) << "far pairs are Eigen's slerp itself";
    }
  }
  EXPECT_GT(near, 5000);
  EXPECT_LT(worst_near, 1e-4) << "degrees";
  // The endpoints are exact (as rotations).
  const Quat a(Eigen::AngleAxisd(0.3, Vec3::UnitX())), b(Eigen::AngleAxisd(0.31, Vec3::UnitX()));
  EXPECT_LT(GeodesicAngle(SlerpNear(a, b, 0), a), 1e-12);
  EXPECT_LT(GeodesicAngle(SlerpNear(a, b, 1), b), 1e-12);
}

}  // namespace
}  // namespace fingersynth
