// Grafting a hand rig onto a finger-less wrist (core/graft.h), against analytic truth: a body
// whose forearm points along +x with the up axis +y, and a rig turned by a known rotation in its
// own wrist frame; the grafted hand must point along the forearm with its palm down, at the scale
// the rule gives, with every original channel unchanged.
#include "core/graft.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <limits>

#include "core/bvh.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

// Root (hips) → spine → head (up +y) and → shoulder → forearm → wrist along +x (a right arm in a
// T-pose), 3 frames of arbitrary channels.
Motion ArmClip() {
  std::vector<Joint> j(6);
  const std::vector<ChannelType> rot = {ChannelType::kZrotation, ChannelType::kXrotation,
                                        ChannelType::kYrotation};
  j[0] = {"Hips",
          -1,
          Vec3::Zero(),
          {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition,
           ChannelType::kZrotation, ChannelType::kXrotation, ChannelType::kYrotation}};
  j[1] = {"Head", 0, Vec3(0, 0.6, 0), rot};
  j[1].end_site = Vec3(0, 0.1, 0);
  j[2] = {"RightArm", 0, Vec3(0.2, 0.45, 0), rot};
  j[3] = {"RightForeArm", 2, Vec3(0.3, 0, 0), rot};
  j[4] = {"RightHand", 3, Vec3(0.25, 0, 0), rot};
  j[5] = {"RightHandStub", 4, Vec3(0.02, 0, 0), rot};  // a degenerate stub, like CMU's
  j[5].end_site = Vec3(0.01, 0, 0);
  Skeleton sk(j);
  Motion::ChannelMatrix ch(3, sk.num_channels());
  for (int r = 0; r < ch.rows(); ++r)
    for (int c = 0; c < ch.cols(); ++c) ch(r, c) = 0.37 * r - 1.3 * c + 0.1 * r * c;
  return Motion(sk, 1.0 / 30, ch);
}

// A right-hand rig in its wrist frame, canonical before `turn`: fingers along +x (middle base at
// 9 cm), the thumb side −z, so its palm normal (c × a) is −y (a right hand of a body facing −z).
HandRig Rig(const Quat& turn) {
  HandRig rig;
  rig.side = Side::kRight;
  rig.chain_lengths = {3, 3, 3, 3, 3};
  const double z[kNumFingers] = {-0.03, -0.02, 0.0, 0.02, 0.035};
  for (int f = 0; f < kNumFingers; ++f) {
    rig.rest_offsets.push_back(turn * Vec3(f == 0 ? 0.03 : 0.09, 0, z[f]));
    rig.rest_offsets.push_back(turn * Vec3(0.04, 0, 0));
    rig.rest_offsets.push_back(turn * Vec3(0.025, 0, 0));
  }
  return rig;
}

TEST(Graft, TheHandFollowsTheForearmPalmDownAtTheRulesScale) {
  const Motion clip = ArmClip();
  const Quat turn(Eigen::AngleAxisd(0.7, Vec3(0.2, 0.9, -0.4).normalized()));
  auto g = GraftHand(clip, "RightHand", Rig(turn));
  ASSERT_TRUE(g.ok()) << g.status();
  const Skeleton& sk = g->motion.skeleton();
  // Scale: 0.64 × the forearm's 0.25 m over the rig's 0.09 + 0.04 + 0.025 m.
  EXPECT_NEAR(g->scale, kGraftHandToForearm * 0.25 / 0.155, 1e-12);
  // The rest pose's world positions (zero rotations everywhere, the hand frame's held rotation).
  std::vector<Iso3> globals;
  Motion rest = g->motion;
  rest.mutable_channels().setZero();
  const int frame = sk.Find(g->map.wrist);
  ASSERT_GE(frame, 0);
  for (int t = 0; t < rest.num_frames(); ++t)
    rest.SetLocalRotation(t, frame, g->motion.LocalRotation(0, frame));
  rest.GlobalTransforms(0, &globals);
  const Vec3 wrist = globals[sk.Find("RightHand")].translation();
  auto at = [&](int f, int k) { return globals[sk.Find(g->map.fingers[f][k])].translation(); };
  // The middle finger's base along the forearm (+x) at the scaled 9 cm.
  EXPECT_LT((at(2, 0) - (wrist + Vec3(0.09 * g->scale, 0, 0))).norm(), 1e-9);
  // The palm facing down (the body's down, −y), so the thumb side is −z for this right hand along
  // +x: the index base lies at −z of the pinky's.
  EXPECT_NEAR((at(1, 0) - at(4, 0)).normalized().dot(-Vec3::UnitZ()), 1, 1e-9);
  // The chains straight along +x, each bone scaled.
  EXPECT_LT((at(2, 2) - at(2, 1) - Vec3(0.025 * g->scale, 0, 0)).norm(), 1e-9);
  // Names, tips and the map.
  EXPECT_EQ(g->map.fingers[0][0], "RightHandThumb1");
  EXPECT_EQ(g->map.fingers[4][2], "RightHandPinky3");
  ASSERT_TRUE(sk.joint(sk.Find("RightHandIndex3")).end_site.has_value());
  EXPECT_NEAR(sk.joint(sk.Find("RightHandIndex3")).end_site->norm(),
              kGraftTipRatio * 0.025 * g->scale, 1e-12);
  EXPECT_TRUE(ResolveHandMap(g->map, sk).ok());
}

// Real conventions: jesse_dance's own hands (Perception Neuron naming, a T-pose body) taken as the
// rig and grafted back onto its wrists at their own size must land where they were: the canonical
// frames of rig and body agree, so the hand frame turns by little and the fingertips are near
// their captured rest positions.
TEST(Graft, ABodysOwnHandGraftedBackLandsWhereItWas) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  BvhReadOptions cm;
  cm.unit_scale = 0.01;
  auto clip = ReadBvh(testing::DataPath("edge/jesse_dance.bvh"), cm);
  ASSERT_TRUE(clip.ok()) << clip.status();
  const Skeleton& sk = clip->skeleton();
  std::vector<Vec3> rest(sk.num_joints(), Vec3::Zero());
  for (int j = 0; j < sk.num_joints(); ++j)
    rest[j] =
        (sk.joint(j).parent >= 0 ? rest[sk.joint(j).parent] : Vec3::Zero()) + sk.joint(j).offset;
  for (Side side : {Side::kLeft, Side::kRight}) {
    SCOPED_TRACE(SideName(side));
    auto map = DetectHandMap(sk, side);
    ASSERT_TRUE(map.ok()) << map.status();
    auto resolved = ResolveHandMap(*map, sk);
    ASSERT_TRUE(resolved.ok());
    HandRig rig;
    rig.side = side;
    double length = 0;
    for (int f = 0; f < kNumFingers; ++f) {
      const std::vector<int>& chain = resolved->fingers[f];
      rig.chain_lengths[f] = static_cast<int>(chain.size());
      for (size_t i = 0; i < chain.size(); ++i) {
        // The first joint from the wrist itself (Perception Neuron has in-hand joints between).
        rig.rest_offsets.push_back(i == 0 ? rest[chain[0]] - rest[resolved->wrist]
                                          : sk.joint(chain[i]).offset);
        if (f == 2) length += rig.rest_offsets.back().norm();
      }
    }
    GraftOptions o;
    o.hand_length_m = length;  // its own size
    auto g = GraftHand(*clip, map->wrist, rig, o);
    ASSERT_TRUE(g.ok()) << g.status();
    EXPECT_NEAR(g->scale, 1, 1e-12);
    const Skeleton& gs = g->motion.skeleton();
    const Quat held = g->motion.LocalRotation(0, gs.Find(g->map.wrist));
    EXPECT_LT(GeodesicAngle(held, Quat::Identity()) * kRadToDeg, 20) << "the hand frame turns";
    // Rest pose of the grafted chains: the hand frame's rotation, then the rig's offsets.
    double worst = 0;
    for (int f = 0; f < kNumFingers; ++f) {
      Vec3 p = rest[resolved->wrist];
      for (size_t i = 0; i < resolved->fingers[f].size(); ++i) {
        p += held * gs.joint(gs.Find(g->map.fingers[f][i])).offset;
        worst = std::max(worst, (p - rest[resolved->fingers[f][i]]).norm());
      }
    }
    EXPECT_LT(worst, 0.15 * length) << "a grafted joint far from the captured one";
    std::printf("%s: hand frame %.1f°, worst joint %.1f mm of a %.0f mm hand\n", SideName(side),
                GeodesicAngle(held, Quat::Identity()) * kRadToDeg, worst * 1e3, length * 1e3);
  }
}

TEST(Graft, EveryOriginalChannelIsUnchangedThroughABvhRoundTrip) {
  const Motion clip = ArmClip();
  auto g = GraftHand(clip, "RightHand", Rig(Quat::Identity()));
  ASSERT_TRUE(g.ok()) << g.status();
  const std::string path =
      (std::filesystem::temp_directory_path() / ("fs_graft_" + std::to_string(::getpid()) + ".bvh"))
          .string();
  ASSERT_TRUE(WriteBvh(g->motion, path).ok());
  auto back = ReadBvh(path);
  ASSERT_TRUE(back.ok()) << back.status();
  std::filesystem::remove(path);
  const Skeleton& a = clip.skeleton();
  const Skeleton& b = back->skeleton();
  EXPECT_EQ(b.num_joints(), a.num_joints() + 1 + 15);
  for (int j = 0; j < a.num_joints(); ++j) {
    const int k = b.Find(a.joint(j).name);
    ASSERT_GE(k, 0) << a.joint(j).name;
    EXPECT_LT((a.joint(j).offset - b.joint(k).offset).norm(), 1e-12);
    ASSERT_EQ(a.joint(j).channels, b.joint(k).channels);
    for (int t = 0; t < clip.num_frames(); ++t) {
      for (size_t c = 0; c < a.joint(j).channels.size(); ++c) {
        EXPECT_EQ(clip.channels()(t, a.joint(j).first_channel + c),
                  back->channels()(t, b.joint(k).first_channel + c))
            << a.joint(j).name << " frame " << t;
      }
    }
  }
  // The held hand frame reads back the same on every frame.
  const int f = b.Find(g->map.wrist);
  EXPECT_LT(GeodesicAngle(back->LocalRotation(0, f), back->LocalRotation(2, f)), 1e-9);
}

TEST(Graft, NamesTakenGetAPrefixAndBadInputIsRefused) {
  Motion clip = ArmClip();
  std::vector<Joint> j = clip.skeleton().joints();
  j[5].name = "RightHandIndex1";  // CMU's stub name
  clip = Motion(Skeleton(j), clip.frame_time(), clip.channels());
  auto g = GraftHand(clip, "RightHand", Rig(Quat::Identity()));
  ASSERT_TRUE(g.ok()) << g.status();
  EXPECT_EQ(g->map.fingers[1][0], "fs_RightHandIndex1");
  EXPECT_FALSE(GraftHand(clip, "Nope", Rig(Quat::Identity())).ok());
  EXPECT_FALSE(GraftHand(clip, "Hips", Rig(Quat::Identity())).ok());  // no forearm
  HandRig bad = Rig(Quat::Identity());
  bad.rest_offsets.pop_back();
  EXPECT_FALSE(GraftHand(clip, "RightHand", bad).ok());
  GraftOptions o;
  o.hand_length_m = 0.2;  // given: the scale follows it
  g = GraftHand(clip, "RightHand", Rig(Quat::Identity()), o);
  ASSERT_TRUE(g.ok());
  EXPECT_NEAR(g->scale, 0.2 / 0.155, 1e-12);
  // Lengths no rig means are refused, naming the field (1e300 m made every offset infinite).
  for (double length : {0.0, -0.2, 1e-4, 1e300, std::numeric_limits<double>::infinity()}) {
    GraftOptions wrong;
    wrong.hand_length_m = length;
    auto r = GraftHand(clip, "RightHand", Rig(Quat::Identity()), wrong);
    ASSERT_FALSE(r.ok()) << length;
    EXPECT_NE(r.status().message().find("hand_length_m must be in [0.001, 100] m"),
              std::string::npos)
        << r.status();
  }
  o.palm_normal = Vec3::UnitX();  // parallel to the forearm
  EXPECT_FALSE(GraftHand(clip, "RightHand", Rig(Quat::Identity()), o).ok());
}

}  // namespace
}  // namespace fingersynth
