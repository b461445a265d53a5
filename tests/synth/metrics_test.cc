// Evaluation metrics against known answers: a capture compared with itself, a known rotation
// offset, known contacts against an analytic box.
#include "synth/metrics.h"

#include <gtest/gtest.h>

#include "../test_data.h"

namespace fingersynth::synth {
namespace {

Take LoadCup1() {
  auto take = LoadTake(testing::SourcePath("examples/manipnet/cup1.take.json"));
  EXPECT_TRUE(take.ok()) << take.status();
  return take.ok() ? *std::move(take) : Take{};
}

TEST(Metrics, ACaptureAgainstItselfIsPerfect) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  const Take take = LoadCup1();
  for (size_t h = 0; h < take.hands.size(); ++h) {
    const TakeHand& th = take.hands[h];
    auto model = HandModel::Build(take.motion_of(th).skeleton(), th.resolved);
    ASSERT_TRUE(model.ok());
    auto m = CompareHand(take, static_cast<int>(h), *model, take.motion_of(th));
    ASSERT_TRUE(m.ok()) << m.status();
    const MetricSummary s = Summarize({&*m});
    EXPECT_NEAR(s.angle_error_deg, 0, 1e-9);
    EXPECT_NEAR(s.fingertip_error_mm, 0, 1e-9);
    EXPECT_NEAR(s.fingertip_error_pct, 0, 1e-9);
    EXPECT_NEAR(s.bone_direction_error_deg, 0, 1e-6);
    EXPECT_GT(m->hand_length_m, 0.1);  // an adult hand, in metres
    EXPECT_LT(m->hand_length_m, 0.3);
    EXPECT_NEAR(s.penetration_max_mm, s.capture_penetration_max_mm, 1e-12);
    EXPECT_GT(m->contact_tp, 0);  // cup1 has contacts
    EXPECT_EQ(m->contact_fp, 0);
    EXPECT_EQ(m->contact_fn, 0);
    EXPECT_NEAR(s.jerk_ratio, 1.0, 1e-12);
  }
}

TEST(Metrics, AKnownRotationOffsetGivesItsAngle) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  const Take take = LoadCup1();
  const TakeHand& th = take.hands[1];
  auto model = HandModel::Build(take.motion_of(th).skeleton(), th.resolved);
  ASSERT_TRUE(model.ok());
  Motion out = take.motion_of(th);
  // One joint (the index PIP) turned by 12° about its x axis on every frame: mean over J joints.
  const int joint = th.resolved.fingers[1][1];
  const Quat turn(Eigen::AngleAxisd(12 * kDegToRad, Vec3::UnitX()));
  for (int t = 0; t < out.num_frames(); ++t)
    out.SetLocalRotation(t, joint, out.LocalRotation(t, joint) * turn);
  auto m = CompareHand(take, 1, *model, out);
  ASSERT_TRUE(m.ok());
  const int J = static_cast<int>(th.resolved.FingerJoints().size());
  for (int t = 0; t < m->frames; t += 97) EXPECT_NEAR(m->angle_error_deg[t], 12.0 / J, 1e-6) << t;
  // The fingertip moves, the other fingers' tips do not: error > 0 but bounded by the index tip's
  // displacement (≤ 2 sin(6°) × its distance to the PIP) / 5.
  EXPECT_GT(Summarize({&*m}).fingertip_error_mm, 0.1);
  EXPECT_LT(Summarize({&*m}).fingertip_error_mm, 2 * std::sin(6 * kDegToRad) * 60 / 5);
  EXPECT_NEAR(Summarize({&*m}).fingertip_error_pct,
              Summarize({&*m}).fingertip_error_mm / 10 / m->hand_length_m, 1e-9);
}

// Bone directions ignore twist about a bone and see a swing of it: the index's last joint turned
// 12° about its own bone (to the fingertip) leaves every direction as it was; turned 12° about an
// axis across that bone, it moves that one bone of J by exactly 12°.
TEST(Metrics, BoneDirectionsIgnoreTwistAndSeeSwing) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  const Take take = LoadCup1();
  const TakeHand& th = take.hands[1];
  auto model = HandModel::Build(take.motion_of(th).skeleton(), th.resolved);
  ASSERT_TRUE(model.ok());
  const int dip = th.resolved.fingers[1].back();
  const Vec3 bone = model->chain(1).tip_offset.normalized();  // DIP → tip in the DIP's frame
  const int J = static_cast<int>(th.resolved.FingerJoints().size());
  for (const bool twist : {true, false}) {
    SCOPED_TRACE(twist ? "twist" : "swing");
    const Vec3 axis = twist ? bone : bone.cross(Vec3::UnitZ()).normalized();
    const Quat turn(Eigen::AngleAxisd(12 * kDegToRad, axis));
    Motion out = take.motion_of(th).Slice(0, 300);
    Take short_take = take;
    for (TakeMotion& tm : short_take.motions)
      tm.motion = std::make_shared<Motion>(tm.motion->Slice(0, 300));
    for (int t = 0; t < out.num_frames(); ++t)
      out.SetLocalRotation(t, dip, out.LocalRotation(t, dip) * turn);
    auto m = CompareHand(short_take, 1, *model, out);
    ASSERT_TRUE(m.ok()) << m.status();
    for (int t = 0; t < m->frames; t += 37) {
      if (twist) {
        EXPECT_NEAR(m->bone_direction_error_deg[t], 0, 1e-6) << t;
      } else {
        EXPECT_NEAR(m->bone_direction_error_deg[t], 12.0 / J, 1e-6) << t;
      }
      EXPECT_NEAR(m->angle_error_deg[t], 12.0 / J, 1e-6) << t;
    }
  }
}

TEST(Metrics, SpeedIsTheCapturesForItselfZeroHeldStillAndKnownForAConstantSpin) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  const Take take = LoadCup1();
  const TakeHand& th = take.hands[1];
  auto model = HandModel::Build(take.motion_of(th).skeleton(), th.resolved);
  ASSERT_TRUE(model.ok());
  const Motion& cap = take.motion_of(th);
  auto same = CompareHand(take, 1, *model, cap);
  ASSERT_TRUE(same.ok());
  const MetricSummary s = Summarize({&*same});
  EXPECT_GT(s.capture_speed_deg_s, 1.0);  // captured fingers move
  EXPECT_NEAR(s.speed_ratio, 1.0, 1e-12);
  // Every finger joint held at its frame-0 rotation: speed 0.
  Motion still = cap;
  const std::vector<int> joints = th.resolved.FingerJoints();
  for (int t = 0; t < still.num_frames(); ++t) {
    for (int j : joints) still.SetLocalRotation(t, j, cap.LocalRotation(0, j));
  }
  auto held = CompareHand(take, 1, *model, still);
  ASSERT_TRUE(held.ok());
  EXPECT_NEAR(Summarize({&*held}).speed_deg_s, 0.0, 1e-9);  // acos rounding of equal rotations
  EXPECT_NEAR(Summarize({&*held}).speed_ratio, 0.0, 1e-9);
  // Every finger joint spinning at a constant 2° per frame about x: speed 2° / frame_time.
  Motion spin = cap;
  for (int t = 0; t < spin.num_frames(); ++t) {
    const Quat q(Eigen::AngleAxisd(2 * t * kDegToRad, Vec3::UnitX()));
    for (int j : joints) spin.SetLocalRotation(t, j, q);
  }
  auto spun = CompareHand(take, 1, *model, spin);
  ASSERT_TRUE(spun.ok());
  EXPECT_NEAR(Summarize({&*spun}).speed_deg_s, 2.0 / cap.frame_time(), 1e-6);
}

TEST(Metrics, MismatchedOutputIsRefused) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  const Take take = LoadCup1();
  auto model = HandModel::Build(take.motion_of(take.hands[0]).skeleton(), take.hands[0].resolved);
  ASSERT_TRUE(model.ok());
  const Motion shorter = take.motion_of(take.hands[0]).Slice(0, 10);
  EXPECT_FALSE(CompareHand(take, 0, *model, shorter).ok());
  EXPECT_FALSE(CompareHand(take, 7, *model, take.motion_of(take.hands[0])).ok());
}

}  // namespace
}  // namespace fingersynth::synth
