// The left hand of the hand-built test skeleton (tests/core/test_skeletons.h) as a HandModel, for
// the correction tests.
#pragma once

#include <gtest/gtest.h>

#include <memory>
#include <vector>

#include "core/hand_model.h"
#include "core/ik.h"
#include "tests/core/test_skeletons.h"

namespace fingersynth::testing {

// The left-hand skeleton (fingers along +x, palm facing −y) and its model; fails the test when
// any step fails (call it under ASSERT_NO_FATAL_FAILURE).
inline void BuildLeftTestHand(Skeleton* skeleton, std::unique_ptr<HandModel>* model) {
  *skeleton = MakeHandsSkeleton("", false, false, /*left=*/true, /*right=*/false);
  auto map = DetectHandMap(*skeleton, Side::kLeft);
  ASSERT_TRUE(map.ok()) << map.status();
  auto resolved = ResolveHandMap(*map, *skeleton);
  ASSERT_TRUE(resolved.ok()) << resolved.status();
  auto built = HandModel::Build(*skeleton, *resolved);
  ASSERT_TRUE(built.ok()) << built.status();
  *model = std::make_unique<HandModel>(*std::move(built));
}

// A fixture with that hand at rest: the skeleton, its model, the rest pose's global transforms and
// the index finger's chain base, and index-finger poses by their limit angles (degrees).
class LeftTestHandTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NO_FATAL_FAILURE(BuildLeftTestHand(&skeleton_, &model_));
    Motion motion = MakeRestMotion(skeleton_);
    motion.GlobalTransforms(0, &globals_);
    base_ = model_->ChainBase(globals_, 1);
  }
  std::vector<Quat> IndexPose(double mcp, double pip, double dip, double abd = 0) const {
    const FingerChainModel& c = model_->chain(1);
    return {ComposeFromLimit(c.limits[0], {mcp * kDegToRad, abd * kDegToRad, 0}),
            ComposeFromLimit(c.limits[1], {pip * kDegToRad, 0, 0}),
            ComposeFromLimit(c.limits[2], {dip * kDegToRad, 0, 0})};
  }

  Skeleton skeleton_;
  std::unique_ptr<HandModel> model_;
  std::vector<Iso3> globals_;
  Iso3 base_ = Iso3::Identity();
};

}  // namespace fingersynth::testing
