// A take built by hand for the conversion tests (no file reader, no database), and bit-exact
// comparisons.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <string>

#include "core/geometry.h"
#include "core/take.h"
#include "tests/core/test_skeletons.h"

namespace fingersynth::testing {

// Same bits (so NaN payloads, −0 and the last ulp count).
inline bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

inline ::testing::AssertionResult SameMatrix(const Motion::ChannelMatrix& a,
                                             const Motion::ChannelMatrix& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure()
           << a.rows() << " × " << a.cols() << " vs " << b.rows() << " × " << b.cols();
  }
  for (Eigen::Index i = 0; i < a.size(); ++i) {
    if (!SameBits(a.data()[i], b.data()[i])) {
      return ::testing::AssertionFailure()
             << "value " << i << ": " << a.data()[i] << " vs " << b.data()[i];
    }
  }
  return ::testing::AssertionSuccess();
}

// Values that are not round numbers, with their last bits set (an inexact copy shows).
inline double OddValue(int t, int c) {
  return 40.0 * std::sin(0.37 * t + 1.3 * c) + 1e-13 * (c + 1) + 0.1;
}

// `frames` frames of the HumanIK two-hand skeleton with every channel at an odd value (the root's
// position near its rest offset, rotations within ±40°).
inline Motion MakeOddMotion(int frames, double dt = 1.0 / 120 + 1e-17) {
  const Skeleton sk = MakeHandsSkeleton();
  Motion::ChannelMatrix ch(frames, sk.num_channels());
  for (int t = 0; t < frames; ++t) {
    for (int c = 0; c < sk.num_channels(); ++c)
      ch(t, c) = c < 3 ? 0.01 * OddValue(t, c) : OddValue(t, c);
  }
  return Motion(sk, dt, ch);
}

// A root-only motion (6 channels) of a moving object.
inline Motion MakeTrackMotion(int frames, double dt) {
  Joint j;
  j.name = "object";
  j.channels = {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition,
                ChannelType::kZrotation, ChannelType::kXrotation, ChannelType::kYrotation};
  Motion::ChannelMatrix ch(frames, 6);
  for (int t = 0; t < frames; ++t) {
    for (int c = 0; c < 6; ++c) ch(t, c) = c < 3 ? 0.001 * OddValue(t, c + 7) : OddValue(t, c + 7);
  }
  return Motion(Skeleton({j}), dt, ch);
}

inline Iso3 OddTransform(double angle, const Vec3& t) {
  Iso3 x = Iso3::Identity();
  x.linear() = Eigen::AngleAxisd(angle, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  x.translation() = t;
  return x;
}

// One motion "body" (both hands, maps detected from the HumanIK preset) and three colliders: a
// static box, a box attached to the hips, a box on a track.
inline Take MakeTestTake(int frames = 12) {
  Take take;
  take.name = "hand_built";
  take.source = "hand_built";
  TakeMotion tm;
  tm.id = "body";
  tm.path = "body.bvh";
  tm.motion = std::make_shared<Motion>(MakeOddMotion(frames));
  take.motions.push_back(tm);
  for (Side side : {Side::kLeft, Side::kRight}) {
    TakeHand h;
    h.side = side;
    h.motion = 0;
    auto map = DetectHandMap(tm.motion->skeleton(), side);
    EXPECT_TRUE(map.ok()) << map.status();
    h.map = *map;
    auto resolved = ResolveHandMap(h.map, tm.motion->skeleton());
    EXPECT_TRUE(resolved.ok()) << resolved.status();
    h.resolved = *resolved;
    take.hands.push_back(h);
  }
  auto box = [](const Vec3& lo, const Vec3& hi) {
    auto g = MeshGeometry::Build(MakeBoxMesh(lo, hi));
    EXPECT_TRUE(g.ok()) << g.status();
    return *g;
  };
  Collider fixed;
  fixed.name = "table";
  fixed.class_name = "table";
  fixed.geometry = box(Vec3(-0.5, -0.02, -0.3), Vec3(0.5, 0.0, 0.3 + 1e-12));
  fixed.pose.offset = OddTransform(0.3, Vec3(0.1, 0.8 + 1e-14, -0.2));
  take.colliders.push_back(fixed);
  Collider attached;
  attached.name = "belt";
  attached.class_name = "box";
  attached.geometry = box(Vec3(-0.1, -0.1, -0.1), Vec3(0.1, 0.1, 0.1));
  attached.pose.kind = ColliderPoseSource::Kind::kJoint;
  attached.pose.motion = 0;
  attached.pose.joint_name = "Hips";
  attached.pose.joint = tm.motion->skeleton().Find("Hips");
  attached.pose.offset = OddTransform(-1.1, Vec3(0, 0.05, 0.1));
  take.colliders.push_back(attached);
  Collider tracked;
  tracked.name = "cup";
  tracked.class_name = "cup";
  tracked.geometry = box(Vec3(-0.04, 0, -0.04), Vec3(0.04, 0.1, 0.04));
  tracked.pose.kind = ColliderPoseSource::Kind::kTrack;
  tracked.pose.track =
      std::make_shared<const Motion>(MakeTrackMotion(frames, tm.motion->frame_time()));
  tracked.pose.offset = OddTransform(2.0, Vec3(0.01, 0.02, 0.03));
  take.colliders.push_back(tracked);
  EXPECT_TRUE(take.Validate().ok()) << take.Validate();
  return take;
}

// The finger joints of a take hand in the engine's order (thumb → pinky, base → last).
inline std::vector<int> FingerJointsOf(const TakeHand& h) {
  std::vector<int> joints;
  for (const std::vector<int>& chain : h.resolved.fingers)
    joints.insert(joints.end(), chain.begin(), chain.end());
  return joints;
}

// The status is `code` and its message contains `mention` (a field path).
inline ::testing::AssertionResult IsError(const absl::Status& s, absl::StatusCode code,
                                          const std::string& mention) {
  if (s.code() == code && s.message().find(mention) != std::string_view::npos)
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "expected " << absl::StatusCodeToString(code)
                                       << " mentioning '" << mention << "', got " << s;
}

}  // namespace fingersynth::testing
