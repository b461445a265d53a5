#include "core/segmentation.h"

#include <gtest/gtest.h>

#include "tests/test_data.h"

namespace fingersynth {
namespace {

TEST(HysteresisTest, EntersBelowAndExitsAboveWithMinimumAndMerge) {
  ProximitySignal sig;
  //            0    1    2     3     4     5    6    7    8     9    10   11   12
  sig.distance = {0.1, 0.1, 0.01, 0.02, 0.01, 0.1, 0.1, 0.1, 0.005, 0.1, 0.1, 0.1, 0.1};
  sig.nearest.assign(sig.distance.size(), 0);
  HysteresisOptions o;
  o.enter_m = 0.012;
  o.exit_m = 0.025;
  o.min_frames = 1;
  o.merge_gap_frames = 0;
  auto iv = HysteresisIntervals(sig, o);
  ASSERT_EQ(iv.size(), 2u);
  EXPECT_EQ(iv[0].begin, 2);  // 0.02 at frame 3 does not exit (hysteresis)
  EXPECT_EQ(iv[0].end, 5);
  EXPECT_EQ(iv[1].begin, 8);
  EXPECT_EQ(iv[1].end, 9);
  o.merge_gap_frames = 4;  // gap 5..8 is 3 frames
  iv = HysteresisIntervals(sig, o);
  ASSERT_EQ(iv.size(), 1u);
  EXPECT_EQ(iv[0].end, 9);
  o.merge_gap_frames = 0;
  o.min_frames = 2;  // the one-frame touch is dropped
  EXPECT_EQ(HysteresisIntervals(sig, o).size(), 1u);
}

TEST(SplitTest, CutsAtSpeedMinimaWithinBounds) {
  std::vector<double> speed(1000);
  for (int t = 0; t < 1000; ++t)
    speed[t] = 1.0 + std::cos(2 * kPi * t / 100.0);  // minima at 50, 150, …
  const auto cuts = SplitAtSpeedMinima(speed, 0, 1000, 30, 120);
  ASSERT_FALSE(cuts.empty());
  for (int c : cuts) EXPECT_EQ(c % 100, 50) << c;
  int prev = 0;
  for (int c : cuts) {
    EXPECT_GE(c - prev, 30);
    EXPECT_LE(c - prev, 120);
    prev = c;
  }
  EXPECT_LE(1000 - prev, 120);
  // A flat speed (no minima) is still cut to the maximum length.
  std::vector<double> flat(500, 1.0);
  const auto flat_cuts = SplitAtSpeedMinima(flat, 0, 500, 30, 100);
  prev = 0;
  for (int c : flat_cuts) {
    EXPECT_GE(c - prev, 30);
    EXPECT_LE(c - prev, 100);
    prev = c;
  }
  EXPECT_LE(500 - prev, 100);
  EXPECT_TRUE(SplitAtSpeedMinima(flat, 0, 40, 30, 100).empty());
}

TEST(SegmentationTest, OptionsValidate) {
  SegmentationOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.max_segment_s = 0.3;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.hysteresis.exit_m = 0.001;
  EXPECT_FALSE(o.Validate().ok());
}

// Real data: the frames where the captured fingertips touch the cup (within 5 mm of its surface)
// must lie inside the interaction intervals found from the proximity signal.
TEST(SegmentationTest, ProximityWithADistanceGridIsExactlyTheTreesProximity) {
  // The grid only prunes exact queries that cannot lower the minimum: identical signals.
  FS_REQUIRE_DATA("manipnet/cube_med2/rightHand.bvh");
  const std::string path = testing::SourcePath("examples/manipnet/cube_med2.take.json");
  auto exact = LoadTake(path);
  TakeLoadOptions with_grid;
  with_grid.geometry.distance_grid = true;
  auto gridded = LoadTake(path, with_grid);
  ASSERT_TRUE(exact.ok() && gridded.ok());
  ASSERT_NE(gridded->colliders[0].geometry->grid(), nullptr);
  for (int h = 0; h < 2; ++h) {
    auto model =
        HandModel::Build(exact->motion_of(exact->hands[h]).skeleton(), exact->hands[h].resolved);
    ASSERT_TRUE(model.ok());
    const ProximitySignal a = ComputeProximity(*exact, h, *model);
    const ProximitySignal b = ComputeProximity(*gridded, h, *model);
    ASSERT_EQ(a.distance.size(), b.distance.size());
    int near = 0, inside = 0;
    for (size_t t = 0; t < a.distance.size(); ++t) {
      ASSERT_EQ(a.distance[t], b.distance[t]) << "frame " << t;
      near += a.distance[t] < 0.02;
      inside += a.distance[t] < 0;
    }
    EXPECT_GT(near, 100);   // the comparison covers contact …
    EXPECT_GT(inside, 10);  // … and penetration (the capture sinks into the cube)
  }
}

// With the hysteresis thresholds as decisions, frames the grid's bounds settle take the grid's
// estimate: on the same side of both thresholds as the exact signal, with the same nearest
// collider, so the intervals and segments are those of the exact signal. Every ManipNet take
// (mug1's dense mesh included), both hands.
TEST(SegmentationTest, GridSettledProximityMakesTheExactSignalsDecisions) {
  FS_REQUIRE_DATA("manipnet/mug1/mug1.bvh");
  int settled = 0, total = 0;
  for (const char* name : {"cup1", "mug1", "cube_med2", "cyl_med3"}) {
    SCOPED_TRACE(name);
    TakeLoadOptions with_grid;
    with_grid.geometry.distance_grid = true;
    auto take = LoadTake(
        testing::SourcePath(std::string("examples/manipnet/") + name + ".take.json"), with_grid);
    ASSERT_TRUE(take.ok()) << take.status();
    const SegmentationOptions o;
    const double thresholds[2] = {o.hysteresis.enter_m, o.hysteresis.exit_m};
    for (int h = 0; h < 2; ++h) {
      auto model =
          HandModel::Build(take->motion_of(take->hands[h]).skeleton(), take->hands[h].resolved);
      ASSERT_TRUE(model.ok());
      const ProximitySignal exact = ComputeProximity(*take, h, *model, o.proximity);
      const ProximitySignal fast = ComputeProximity(*take, h, *model, o.proximity, thresholds);
      for (size_t t = 0; t < exact.distance.size(); ++t) {
        const double a = exact.distance[t], b = fast.distance[t];
        ++total;
        settled += a != b;
        for (double th : thresholds) ASSERT_EQ(a < th, b < th) << "frame " << t;
        ASSERT_EQ(exact.nearest[t], fast.nearest[t]) << "frame " << t;
      }
      SegmentationOptions exact_options;
      exact_options.proximity.exact_signal = true;
      auto a = SegmentHand(*take, h, *model, exact_options);
      auto b = SegmentHand(*take, h, *model, o);
      ASSERT_TRUE(a.ok() && b.ok());
      ASSERT_EQ(a->size(), b->size());
      for (size_t i = 0; i < a->size(); ++i) {
        EXPECT_EQ((*a)[i].begin, (*b)[i].begin);
        EXPECT_EQ((*a)[i].end, (*b)[i].end);
        EXPECT_EQ((*a)[i].collider, (*b)[i].collider);
      }
    }
  }
  EXPECT_GT(settled, total / 4) << "the grid should settle many frames without exact queries";
}

TEST(SegmentationTest, ManipNetCup1ContactFramesLieInsideInteractions) {
  FS_REQUIRE_DATA("manipnet/cup1/cup1.bvh");
  auto take = LoadTake(testing::SourcePath("examples/manipnet/cup1.take.json"));
  ASSERT_TRUE(take.ok()) << take.status();
  const ColliderGeometry& cup = *take->colliders[0].geometry;
  for (int h = 0; h < 2; ++h) {
    const TakeHand& hand = take->hands[h];
    auto model = HandModel::Build(take->motion_of(hand).skeleton(), hand.resolved);
    ASSERT_TRUE(model.ok()) << model.status();
    auto segments = SegmentHand(*take, h, *model);
    ASSERT_TRUE(segments.ok()) << segments.status();
    std::vector<char> interaction(take->num_frames(), 0);
    int covered = 0, prev_end = 0;
    for (const Segment& s : *segments) {
      EXPECT_EQ(s.begin, prev_end);
      prev_end = s.end;
      EXPECT_GE(s.length(), 1);
      EXPECT_LE(s.length(), 121);
      for (int t = s.begin; t < s.end; ++t) interaction[t] = s.interaction();
      covered += s.interaction() ? s.length() : 0;
    }
    EXPECT_EQ(prev_end, take->num_frames());
    int contact = 0, inside = 0;
    std::vector<Iso3> globals;
    for (int t = 0; t < take->num_frames(); ++t) {
      take->motion_of(hand).GlobalTransforms(t, &globals);
      const Iso3 to_cup = take->ColliderPose(0, t).inverse();
      bool touching = false;
      for (const Vec3& tip : model->Fingertips(globals)) {
        touching = touching || std::abs(cup.SignedDistance(to_cup * tip)) <= 0.005;
      }
      if (touching) {
        ++contact;
        inside += interaction[t];
      }
    }
    ASSERT_GT(contact, 50) << SideName(hand.side) << " hand never touches the cup?";
    const double recall = static_cast<double>(inside) / contact;
    std::printf(
        "[cup1 %s] %zu segments, interaction covers %.1f%% of frames, contact frames %d, inside "
        "%.1f%%\n",
        SideName(hand.side), segments->size(), 100.0 * covered / take->num_frames(), contact,
        100 * recall);
    EXPECT_GE(recall, 0.90);
  }
}

}  // namespace
}  // namespace fingersynth
