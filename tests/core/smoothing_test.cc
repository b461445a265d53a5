#include "core/smoothing.h"

#include <gtest/gtest.h>

#include <random>

namespace fingersynth {
namespace {

double RmsAngle(const std::vector<Quat>& a, const std::vector<Quat>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) s += std::pow(GeodesicAngle(a[i], b[i]), 2);
  return std::sqrt(s / a.size());
}

TEST(SmoothingTest, ReducesNoiseOnARealisticFingerTrack) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 2.0 * kDegToRad);
  const double dt = 1.0 / 120;
  std::vector<Quat> truth, noisy;
  for (int t = 0; t < 600; ++t) {
    // A flexion of 0–80° at 0.7 Hz with a little abduction, as a finger opening and closing.
    const double flex = 40 * kDegToRad * (1 - std::cos(2 * kPi * 0.7 * t * dt));
    const double abd = 5 * kDegToRad * std::sin(2 * kPi * 0.3 * t * dt);
    const Quat q = QuatExp(Vec3(0, 0, flex)) * QuatExp(Vec3(0, abd, 0));
    truth.push_back(q);
    noisy.push_back(q * QuatExp(Vec3(noise(rng), noise(rng), noise(rng))));
  }
  const std::vector<Quat> smooth = SmoothRotationTrack(noisy, dt, RtsOptions{});
  const double before = RmsAngle(noisy, truth), after = RmsAngle(smooth, truth);
  EXPECT_LT(after, 0.5 * before) << "before " << before * kRadToDeg << "° after "
                                 << after * kRadToDeg << "°";
}

TEST(SmoothingTest, KeepsConstantAndLinearTracks) {
  const double dt = 1.0 / 120;
  std::vector<Quat> constant(100, QuatExp(Vec3(0.3, -0.2, 0.5))), ramp;
  for (int t = 0; t < 200; ++t) ramp.push_back(QuatExp(Vec3(0, 0, 0.01 * t)));
  EXPECT_LT(RmsAngle(SmoothRotationTrack(constant, dt, {}), constant), 1e-9);
  // A constant-velocity model follows a uniform rotation exactly (up to the initial velocity
  // prior).
  const auto smooth_ramp = SmoothRotationTrack(ramp, dt, {});
  EXPECT_LT(RmsAngle(smooth_ramp, ramp), 0.05 * kDegToRad);
}

TEST(SmoothingTest, HandlesSignFlipsAndTinyTracks) {
  std::vector<Quat> track;
  for (int t = 0; t < 50; ++t) {
    Quat q = QuatExp(Vec3(0.02 * t, 0, 0));
    if (t % 2) q = Quat(-q.w(), -q.x(), -q.y(), -q.z());  // same rotation, other hemisphere
    track.push_back(q);
  }
  const auto s = SmoothRotationTrack(track, 1.0 / 60, {});
  for (size_t t = 0; t < s.size(); ++t) EXPECT_LT(GeodesicAngle(s[t], track[t]), 0.5 * kDegToRad);
  EXPECT_EQ(SmoothRotationTrack(std::vector<Quat>{}, 0.01, {}).size(), 0u);
  EXPECT_EQ(SmoothRotationTrack(std::vector<Quat>{Quat::Identity()}, 0.01, {}).size(), 1u);
}

TEST(SmoothingTest, OptionsValidate) {
  EXPECT_TRUE(RtsOptions{}.Validate().ok());
  EXPECT_FALSE((RtsOptions{.measurement_noise_deg = 0}).Validate().ok());
  EXPECT_FALSE((RtsOptions{.process_noise_deg_s2 = -1}).Validate().ok());
}

}  // namespace
}  // namespace fingersynth
