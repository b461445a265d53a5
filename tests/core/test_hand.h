// The left hand of the hand-built test skeleton (tests/core/test_skeletons.h) as a HandModel, for
// the correction tests.
#pragma once

#include <gtest/gtest.h>

#include <memory>

#include "core/hand_model.h"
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

}  // namespace fingersynth::testing
