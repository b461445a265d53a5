// QueryNearestSegments' conversions (proto/convert_rpc.h): the request (SegmentQuery) both ways
// with the server's checks in their order, and the response from Database::Search's padded result
// against a hand-built database table, back to the padded layout bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "proto/convert_rpc.h"
#include "tests/proto/test_take.h"

namespace fingersynth::proto {
namespace {

using fingersynth::testing::IsError;
using fingersynth::testing::SameBits;
constexpr auto kInvalid = absl::StatusCode::kInvalidArgument;
constexpr float kInf = std::numeric_limits<float>::infinity();

WristTrajectory OddTrajectory(int frames, int seed) {
  WristTrajectory t;
  for (int i = 0; i < frames; ++i) {
    t.positions.emplace_back(0.1 * i + 1e-15 * seed, 1.0 / (3 + seed), -0.2 * i);
    t.rotations.push_back(i % 2 ? Quat(0.5, 0.5, -0.5, 0.5) : Quat(0, 1, 0, 0));  // exactly unit
  }
  return t;
}

SegmentQuery InteractionQuery() {
  SegmentQuery q;
  q.side = Side::kLeft;
  q.kind = SegmentKind::kInteraction;
  q.collider_class = "cup";
  q.k = 7;
  q.trajectories = {OddTrajectory(5, 1), OddTrajectory(1, 2), OddTrajectory(30, 3)};
  return q;
}

TEST(SegmentQueryConvert, RoundTripsFreeAndInteractionQueries) {
  SegmentQuery free_query = InteractionQuery();
  free_query.side = Side::kRight;
  free_query.kind = SegmentKind::kFree;
  free_query.collider_class.clear();
  for (const SegmentQuery& q : {InteractionQuery(), free_query}) {
    pb::QueryNearestSegmentsRequest msg;
    SegmentQueryToProto(q, &msg);
    EXPECT_EQ(msg.side(), SideName(q.side));
    EXPECT_EQ(msg.kind(), q.kind == SegmentKind::kFree ? "free" : "cup");
    EXPECT_EQ(msg.k(), 7);
    ASSERT_EQ(msg.queries_size(), 3);
    auto back = SegmentQueryFromProto(msg, SegmentQueryLimits{});
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->side, q.side);
    EXPECT_EQ(back->kind, q.kind);
    EXPECT_EQ(back->collider_class, q.collider_class);
    EXPECT_EQ(back->k, q.k);
    ASSERT_EQ(back->trajectories.size(), q.trajectories.size());
    for (size_t t = 0; t < q.trajectories.size(); ++t) {
      ASSERT_EQ(back->trajectories[t].size(), q.trajectories[t].size());
      for (int i = 0; i < q.trajectories[t].size(); ++i) {
        for (int k = 0; k < 3; ++k) {
          EXPECT_TRUE(
              SameBits(back->trajectories[t].positions[i][k], q.trajectories[t].positions[i][k]));
        }
        EXPECT_TRUE(back->trajectories[t].rotations[i].coeffs() ==
                    q.trajectories[t].rotations[i].coeffs());
      }
    }
    // The header alone leaves the trajectories to QueryTrajectoryFromProto.
    auto header = SegmentQueryHeaderFromProto(msg, SegmentQueryLimits{});
    ASSERT_TRUE(header.ok());
    EXPECT_TRUE(header->trajectories.empty());
    auto second = QueryTrajectoryFromProto(msg, 1, SegmentQueryLimits{});
    ASSERT_TRUE(second.ok());
    EXPECT_EQ(second->size(), 1);
  }
}

TEST(SegmentQueryConvert, MalformedRequestsNameTheField) {
  pb::QueryNearestSegmentsRequest good;
  SegmentQueryToProto(InteractionQuery(), &good);
  SegmentQueryLimits limits;
  limits.max_queries = 3;
  limits.max_k = 10;
  limits.max_frames = 30;
  ASSERT_TRUE(SegmentQueryFromProto(good, limits).ok());
  auto expect = [&](const pb::QueryNearestSegmentsRequest& m, absl::StatusCode code,
                    const std::string& mention) {
    EXPECT_TRUE(IsError(SegmentQueryFromProto(m, limits).status(), code, mention));
  };
  pb::QueryNearestSegmentsRequest m = good;
  m.set_side("both");
  expect(m, kInvalid, "side: must be \"left\" or \"right\", got 'both'");
  m = good;
  m.clear_kind();
  expect(m, kInvalid, "kind: \"free\" or a collider class");
  m = good;
  m.set_k(0);
  expect(m, kInvalid, "k: 0 must be in [1, 10]");
  m = good;
  m.set_k(11);
  expect(m, kInvalid, "k: 11 must be in [1, 10]");
  m = good;
  m.clear_queries();
  expect(m, kInvalid, "queries: none");
  m = good;
  TrajectoryToProto(OddTrajectory(2, 0), m.add_queries());
  expect(m, absl::StatusCode::kResourceExhausted, "queries: 4 trajectories, above the limit of 3");
  m = good;
  m.mutable_queries(1)->set_rotations(2, std::numeric_limits<double>::quiet_NaN());
  expect(m, kInvalid, "queries[1].rotations: frame 0 is not finite");
  m = good;
  m.mutable_queries(2)->mutable_positions()->RemoveLast();
  expect(m, kInvalid, "queries[2].positions: needs 3 values per frame");
  m = good;
  TrajectoryToProto(OddTrajectory(31, 0), m.mutable_queries(0));
  expect(m, absl::StatusCode::kResourceExhausted, "queries[0]: 31 frames, above the limit of 30");
  // The header's checks come first: a bad k is reported before a bad trajectory.
  m = good;
  m.set_k(0);
  m.mutable_queries(0)->clear_rotations();
  expect(m, kInvalid, "k: 0");
  EXPECT_TRUE(IsError(QueryTrajectoryFromProto(good, 3, limits).status(), kInvalid,
                      "queries: no trajectory 3 of 3"));
}

// Two takes, five segments: the matches' takes and frames come from this table.
DatabaseContents HandBuiltTable() {
  DatabaseContents c;
  c.takes = {{"take_a", "a.json", 200, 1.0 / 120}, {"take_b", "b.json", 100, 1.0 / 120}};
  const int frames[5][3] = {
      {0, 0, 12}, {1, 5, 40}, {0, 12, 30}, {1, 40, 41}, {0, 30, 90}};  // take, begin, end
  for (const auto& f : frames) {
    DbSegment s;
    s.take = f[0];
    s.frame_begin = f[1];
    s.frame_end = f[2];
    c.segments.push_back(s);
  }
  return c;
}

// Database::Search's layout for 3 queries of k = 3: query 1 found one segment (a partition with one
// segment pads with −1 / +inf), query 2 none.
DatabaseSearchResult PaddedResult() {
  DatabaseSearchResult r;
  r.segments = {4, 0, 2, 3, -1, -1, -1, -1, -1};
  r.sq_dists = {0.125f, 1.0f / 3, 2.5f, 1e-30f, kInf, kInf, kInf, kInf, kInf};
  return r;
}

TEST(SearchResultConvert, PaddingIsLeftOutAndTakesAndFramesComeFromTheTable) {
  const DatabaseContents c = HandBuiltTable();
  pb::QueryNearestSegmentsResponse msg;
  ASSERT_TRUE(SearchResultToProto(PaddedResult(), 3, 3, c, &msg).ok());
  ASSERT_EQ(msg.results_size(), 3);
  ASSERT_EQ(msg.results(0).matches_size(), 3);
  ASSERT_EQ(msg.results(1).matches_size(), 1) << "the padding of a short partition is not a match";
  EXPECT_EQ(msg.results(2).matches_size(), 0);
  const pb::SegmentMatch& first = msg.results(0).matches(0);
  EXPECT_EQ(first.segment_id(), 4);
  EXPECT_EQ(first.distance(), 0.125);
  EXPECT_EQ(first.take(), "take_a");
  EXPECT_EQ(first.frame_begin(), 30);
  EXPECT_EQ(first.frame_end(), 90);
  EXPECT_EQ(msg.results(0).matches(1).take(), "take_a");
  EXPECT_EQ(msg.results(0).matches(1).frame_end(), 12);
  EXPECT_EQ(msg.results(0).matches(2).segment_id(), 2);
  EXPECT_EQ(msg.results(0).matches(2).frame_begin(), 12);
  // The float distance widened exactly.
  EXPECT_TRUE(SameBits(msg.results(0).matches(1).distance(), static_cast<double>(1.0f / 3)));
  const pb::SegmentMatch& only = msg.results(1).matches(0);
  EXPECT_EQ(only.segment_id(), 3);
  EXPECT_EQ(only.take(), "take_b");
  EXPECT_EQ(only.frame_begin(), 40);
  EXPECT_EQ(only.frame_end(), 41);
}

TEST(SearchResultConvert, RoundTripsToTheSamePaddedResultBitForBit) {
  const DatabaseSearchResult want = PaddedResult();
  pb::QueryNearestSegmentsResponse msg;
  ASSERT_TRUE(SearchResultToProto(want, 3, 3, HandBuiltTable(), &msg).ok());
  auto matches = SearchResultFromProto(msg, 3, 3);
  ASSERT_TRUE(matches.ok()) << matches.status();
  ASSERT_EQ(matches->size(), 3u);
  EXPECT_EQ((*matches)[0][0].take, "take_a");
  EXPECT_EQ((*matches)[1][0].frame_begin, 40);
  const DatabaseSearchResult back = PaddedSearchResult(*matches, 3);
  EXPECT_EQ(back.segments, want.segments);
  ASSERT_EQ(back.sq_dists.size(), want.sq_dists.size());
  for (size_t i = 0; i < want.sq_dists.size(); ++i) {
    EXPECT_EQ(std::memcmp(&back.sq_dists[i], &want.sq_dists[i], sizeof(float)), 0) << i;
  }
}

TEST(SearchResultConvert, AnEngineResultThatDoesNotFitIsInternal) {
  const DatabaseContents c = HandBuiltTable();
  pb::QueryNearestSegmentsResponse msg;
  EXPECT_EQ(SearchResultToProto(PaddedResult(), 3, 4, c, &msg).code(), absl::StatusCode::kInternal);
  DatabaseSearchResult r = PaddedResult();
  r.segments[1] = 5;  // 5 segments: 0 … 4
  EXPECT_TRUE(IsError(SearchResultToProto(r, 3, 3, c, &msg), absl::StatusCode::kInternal,
                      "segment id 5 of 5"));
}

TEST(SearchResultConvert, MalformedResponsesNameTheField) {
  pb::QueryNearestSegmentsResponse good;
  ASSERT_TRUE(SearchResultToProto(PaddedResult(), 3, 3, HandBuiltTable(), &good).ok());
  auto expect = [&](const pb::QueryNearestSegmentsResponse& m, const std::string& mention) {
    EXPECT_TRUE(IsError(SearchResultFromProto(m, 3, 3).status(), kInvalid, mention));
  };
  EXPECT_TRUE(IsError(SearchResultFromProto(good, 2, 3).status(), kInvalid,
                      "results: 3 results for 2 queries"));
  EXPECT_TRUE(IsError(SearchResultFromProto(good, 3, 2).status(), kInvalid,
                      "results[0].matches: 3 matches, more than k = 2"));
  pb::QueryNearestSegmentsResponse m = good;
  m.mutable_results(0)->mutable_matches(1)->set_segment_id(-1);
  expect(m, "results[0].matches[1].segment_id: -1 is negative");
  m = good;
  m.mutable_results(1)->mutable_matches(0)->set_distance(std::numeric_limits<double>::infinity());
  expect(m, "results[1].matches[0].distance");
  m = good;
  m.mutable_results(0)->mutable_matches(0)->set_distance(std::numeric_limits<double>::quiet_NaN());
  expect(m, "results[0].matches[0].distance");
  m = good;
  m.mutable_results(0)->mutable_matches(0)->set_distance(-0.5);
  expect(m, "results[0].matches[0].distance");
  m = good;
  m.mutable_results(0)->mutable_matches(2)->set_distance(0.0);
  expect(m, "results[0].matches[2].distance: 0 after 0.333");
  m = good;
  m.mutable_results(0)->mutable_matches(2)->clear_take();
  expect(m, "results[0].matches[2].take: missing");
  m = good;
  m.mutable_results(1)->mutable_matches(0)->set_frame_end(40);
  expect(m, "results[1].matches[0].frame_begin: frames [40, 40) are not a segment");
  m = good;
  m.mutable_results(1)->mutable_matches(0)->set_frame_begin(-3);
  expect(m, "results[1].matches[0].frame_begin");
}

}  // namespace
}  // namespace fingersynth::proto
