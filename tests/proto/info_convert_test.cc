// GetDatabaseInfo's conversions (proto/convert_rpc.h): DescribeDatabase against a database's
// contents built by hand (chain lengths of exactly representable offsets, segment counts per hand),
// the ServerInfo ↔ DatabaseInfo round trip bit for bit, and malformed messages naming the field.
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

// Two hands: left with 3 joints per finger (15), right with 2 per finger (10); rest offsets
// chosen so that every length is exact in binary: (0.375, 0.5, 0) has length 0.625.
DatabaseContents HandBuiltContents() {
  DatabaseContents c;
  c.build_id = "build-7";
  c.manifest_json = R"({"name": "studio", "takes": []})";
  c.features.samples = 6;
  c.features.up_axis = 2;
  c.takes = {{"a", "a.take.json", 100, 1.0 / 120}, {"b", "b.take.json", 50, 1.0 / 60}};
  c.classes = {{"cup", "cup.obj", {0, 0, 0}}, {"table", "table.obj", {0, 0, 0}}};
  for (int s = 0; s < 2; ++s) {
    DbHand& h = c.hands[s];
    h.present = true;
    h.side = s == 0 ? Side::kLeft : Side::kRight;
    const int per_finger = s == 0 ? 3 : 2;
    for (int f = 0; f < kNumFingers; ++f) {
      h.chain_lengths[f] = per_finger;
      for (int j = 0; j < per_finger; ++j) {
        h.joints.push_back(absl::StrCat(SideName(h.side), "_", FingerName(f), j));
        // Joint 0 of a chain (its base) is offset from the palm: not part of the chain's length.
        const float scale = j == 0 ? 8.0f : static_cast<float>(f + 1);
        h.rest_offsets.insert(h.rest_offsets.end(), {0.375f * scale, 0.5f * scale, 0.0f});
      }
    }
  }
  for (int i = 0; i < 5; ++i) {
    DbSegment seg;
    seg.hand = i < 3 ? 0 : 1;
    seg.take = i % 2;
    seg.frame_begin = 10 * i;
    seg.frame_end = 10 * i + 7;
    c.segments.push_back(seg);
  }
  return c;
}

TEST(DatabaseInfoConvert, DescribesHandBuiltContents) {
  const DatabaseContents c = HandBuiltContents();
  const ServerInfo info = DescribeDatabase(c, "/srv/studio.h5");
  EXPECT_EQ(info.name, "studio");
  EXPECT_EQ(info.path, "/srv/studio.h5");
  EXPECT_EQ(info.build_id, "build-7");
  EXPECT_EQ(info.num_segments, 5);
  EXPECT_EQ(info.num_takes, 2);
  EXPECT_EQ(info.frame_time_s, 1.0 / 120);  // the first take's
  ASSERT_EQ(info.hands.size(), 2u);
  EXPECT_EQ(info.hands[0].side, Side::kLeft);
  EXPECT_EQ(info.hands[0].num_joints, 15);
  EXPECT_EQ(info.hands[0].num_segments, 3);
  EXPECT_EQ(info.hands[1].side, Side::kRight);
  EXPECT_EQ(info.hands[1].num_joints, 10);
  EXPECT_EQ(info.hands[1].num_segments, 2);
  for (int f = 0; f < kNumFingers; ++f) {
    EXPECT_EQ(info.hands[0].joints_per_finger[f], 3);
    EXPECT_EQ(info.hands[1].joints_per_finger[f], 2);
    // Joints 1 and 2 of a left chain, joint 1 of a right one, each 0.625 × (f + 1) long.
    EXPECT_EQ(info.hands[0].chain_lengths_m[f], 2 * 0.625 * (f + 1));
    EXPECT_EQ(info.hands[1].chain_lengths_m[f], 0.625 * (f + 1));
  }
  EXPECT_EQ(info.collider_classes, (std::vector<std::string>{"cup", "table"}));
  EXPECT_TRUE(info.catalog_classes.empty()) << "the server's to fill";
  EXPECT_EQ(info.feature_samples, 6);
  EXPECT_EQ(info.feature_up_axis, 2);
  EXPECT_EQ(info.max_frames, 0) << "the server's to fill";
}

TEST(DatabaseInfoConvert, NameFallsBackToThePathAndAbsentHandsAreLeftOut) {
  DatabaseContents c = HandBuiltContents();
  c.manifest_json = "not json";
  EXPECT_EQ(DescribeDatabase(c, "db.h5").name, "db.h5");
  c.manifest_json = R"({"name": 3})";
  EXPECT_EQ(DescribeDatabase(c, "db.h5").name, "db.h5");
  c.hands[0].present = false;
  c.takes.clear();
  const ServerInfo info = DescribeDatabase(c, "db.h5");
  ASSERT_EQ(info.hands.size(), 1u);
  EXPECT_EQ(info.hands[0].side, Side::kRight);
  EXPECT_EQ(info.frame_time_s, 0);
}

ServerInfo OddServerInfo() {
  ServerInfo info = DescribeDatabase(HandBuiltContents(), "/srv/studio.h5");
  info.frame_time_s = 1.0 / 3;
  info.hands[1].chain_lengths_m[4] = 0.1 + 0.2;  // not 0.3
  info.hands[0].chain_lengths_m[0] = 5e-324;
  info.catalog_classes = {"cup"};
  info.max_frames = 100000;
  info.max_work = int64_t{1} << 40;
  info.max_in_flight = 16;
  info.max_receive_bytes = int64_t{3} << 31;
  info.server_version = "fingersynth-server 0.1";
  info.server_instance = "host:50051 pid 7";
  info.synthesis_in_flight = 3;
  return info;
}

TEST(DatabaseInfoConvert, RoundTripsBitForBit) {
  const ServerInfo info = OddServerInfo();
  pb::DatabaseInfo msg;
  DatabaseInfoToProto(info, &msg);
  EXPECT_EQ(msg.hands(0).side(), "left");
  EXPECT_EQ(msg.max_work(), int64_t{1} << 40);
  auto back = DatabaseInfoFromProto(msg);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->name, info.name);
  EXPECT_EQ(back->path, info.path);
  EXPECT_EQ(back->build_id, info.build_id);
  EXPECT_EQ(back->num_segments, info.num_segments);
  EXPECT_EQ(back->num_takes, info.num_takes);
  EXPECT_TRUE(SameBits(back->frame_time_s, info.frame_time_s));
  ASSERT_EQ(back->hands.size(), info.hands.size());
  for (size_t h = 0; h < info.hands.size(); ++h) {
    EXPECT_EQ(back->hands[h].side, info.hands[h].side);
    EXPECT_EQ(back->hands[h].num_joints, info.hands[h].num_joints);
    EXPECT_EQ(back->hands[h].num_segments, info.hands[h].num_segments);
    EXPECT_EQ(back->hands[h].joints_per_finger, info.hands[h].joints_per_finger);
    for (int f = 0; f < kNumFingers; ++f) {
      EXPECT_TRUE(SameBits(back->hands[h].chain_lengths_m[f], info.hands[h].chain_lengths_m[f]));
    }
    ASSERT_EQ(back->hands[h].rest_offsets_m.size(), info.hands[h].rest_offsets_m.size());
    EXPECT_GT(info.hands[h].rest_offsets_m.size(), 0u);
    for (size_t j = 0; j < info.hands[h].rest_offsets_m.size(); ++j) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_TRUE(
            SameBits(back->hands[h].rest_offsets_m[j][k], info.hands[h].rest_offsets_m[j][k]));
      }
    }
    EXPECT_EQ(back->hands[h].mirrored, info.hands[h].mirrored);
    auto rig = RigOf(back->hands[h]);
    ASSERT_TRUE(rig.ok()) << rig.status();
    EXPECT_EQ(rig->chain_lengths, info.hands[h].joints_per_finger);
  }
  // A hand without its rig (an older server) is described, but cannot be grafted.
  ServerInfo old = info;
  old.hands[0].rest_offsets_m.clear();
  DatabaseInfoToProto(old, &msg);
  back = DatabaseInfoFromProto(msg);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(IsError(RigOf(back->hands[0]).status(), absl::StatusCode::kFailedPrecondition,
                      "without its rig"));
  EXPECT_EQ(back->collider_classes, info.collider_classes);
  EXPECT_EQ(back->catalog_classes, info.catalog_classes);
  EXPECT_EQ(back->feature_samples, info.feature_samples);
  EXPECT_EQ(back->feature_up_axis, info.feature_up_axis);
  EXPECT_EQ(back->max_frames, info.max_frames);
  EXPECT_EQ(back->max_work, info.max_work);
  EXPECT_EQ(back->max_in_flight, info.max_in_flight);
  EXPECT_EQ(back->max_receive_bytes, info.max_receive_bytes);
  EXPECT_EQ(back->server_version, info.server_version);
  EXPECT_EQ(back->server_instance, info.server_instance);
  EXPECT_EQ(back->synthesis_in_flight, info.synthesis_in_flight);
}

TEST(DatabaseInfoConvert, MalformedMessagesNameTheField) {
  pb::DatabaseInfo good;
  DatabaseInfoToProto(OddServerInfo(), &good);
  ASSERT_TRUE(DatabaseInfoFromProto(good).ok());
  auto expect = [](const pb::DatabaseInfo& m, const std::string& mention) {
    EXPECT_TRUE(IsError(DatabaseInfoFromProto(m).status(), kInvalid, mention));
  };
  expect(pb::DatabaseInfo(), "build_id: missing");
  pb::DatabaseInfo m = good;
  m.mutable_hands(1)->set_side("up");
  expect(m, "hands[1].side: must be \"left\" or \"right\", got 'up'");
  m = good;
  m.mutable_hands(1)->set_side("left");
  expect(m, "hands[1].side: a second left hand");
  m = good;
  m.mutable_hands(0)->mutable_joints_per_finger()->RemoveLast();
  expect(m, "hands[0].joints_per_finger: needs 5 entries, got 4");
  m = good;
  m.mutable_hands(0)->set_joints_per_finger(2, -1);
  expect(m, "hands[0].joints_per_finger[2]");
  m = good;
  m.mutable_hands(0)->clear_chain_lengths_m();
  expect(m, "hands[0].chain_lengths_m: needs 5 entries, got 0");
  m = good;
  m.mutable_hands(1)->set_chain_lengths_m(3, std::numeric_limits<double>::quiet_NaN());
  expect(m, "hands[1].chain_lengths_m[3]");
  m = good;
  m.mutable_hands(1)->mutable_rest_offsets_m()->RemoveLast();
  expect(m, "hands[1].rest_offsets_m: needs 3 numbers per joint");
  m = good;
  m.mutable_hands(0)->set_rest_offsets_m(4, std::numeric_limits<double>::infinity());
  expect(m, "hands[0].rest_offsets_m[4]: not a finite number");
  m = good;
  m.mutable_hands(1)->set_num_joints(11);
  expect(m, "hands[1].num_joints: 11, but joints_per_finger add up to 10");
  m = good;
  m.mutable_hands(1)->set_num_segments(m.num_segments());
  expect(m, "hands: their segments add up to");
  m = good;
  m.mutable_hands(0)->set_num_segments(-2);
  expect(m, "hands[0].num_segments");
  m = good;
  m.set_num_takes(-1);
  expect(m, "num_takes");
  m = good;
  m.set_frame_time_s(std::numeric_limits<double>::infinity());
  expect(m, "frame_time_s");
  m = good;
  m.set_frame_time_s(0);  // with takes
  expect(m, "frame_time_s");
  m = good;
  m.set_collider_classes(1, "");
  expect(m, "collider_classes[1]: empty");
  m = good;
  m.clear_feature_samples();
  expect(m, "feature_samples");
  m = good;
  m.set_feature_up_axis(3);
  expect(m, "feature_up_axis: 3 is not 0 (x), 1 (y) or 2 (z)");
  for (const char* limit : {"max_frames", "max_work", "max_in_flight", "max_receive_bytes"}) {
    SCOPED_TRACE(limit);
    m = good;
    m.GetReflection()->ClearField(&m, m.GetDescriptor()->FindFieldByName(limit));
    expect(m, std::string(limit) + ": 0 (missing?)");
  }
  m = good;
  m.set_synthesis_in_flight(-1);
  expect(m, "synthesis_in_flight: -1");
}

}  // namespace
}  // namespace fingersynth::proto
