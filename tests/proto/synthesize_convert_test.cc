// Synthesize's and SynthesizeStream's conversions (proto/convert_rpc.h): the request (take, options
// that differ, parts; its size and options as the server reads them), the response from output
// motions and hands (tracks checked against rotations known in closed form), the client's reading
// of it bit for bit and its checks, progress messages and result chunks.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "core/bvh.h"
#include "proto/convert_rpc.h"
#include "synth/option_table.h"
#include "tests/proto/test_take.h"

namespace fingersynth::proto {
namespace {

using fingersynth::testing::FingerJointsOf;
using fingersynth::testing::IsError;
using fingersynth::testing::MakeTestTake;
using fingersynth::testing::SameBits;
using fingersynth::testing::SameMatrix;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr auto kInvalid = absl::StatusCode::kInvalidArgument;
constexpr ResponseParts kAllParts{.tracks = true, .channels = true, .bvh = true};

// --- Request ----------------------------------------------------------------------------------

TEST(SynthesizeRequestConvert, CarriesTheTakeTheChangedOptionsAndTheParts) {
  const Take take = MakeTestTake(5);
  const synth::SynthesisOptions defaults;
  synth::SynthesisOptions options;
  options.search_k = 33;
  options.blend_s = 0.1 + 0.2;
  pb::SynthesizeRequest msg;
  SynthesizeRequestToProto(take, options, &defaults,
                           {.tracks = false, .channels = true, .bvh = true}, &msg);
  pb::Take want;
  TakeToProto(take, &want);
  EXPECT_EQ(msg.take().SerializeAsString(), want.SerializeAsString());
  ASSERT_TRUE(msg.has_options());
  std::vector<const google::protobuf::FieldDescriptor*> set;
  msg.options().GetReflection()->ListFields(msg.options(), &set);
  EXPECT_EQ(set.size(), 2u) << msg.options().DebugString();
  EXPECT_EQ(msg.options().search_k(), 33);
  EXPECT_TRUE(SameBits(msg.options().blend_s(), 0.1 + 0.2));
  EXPECT_TRUE(msg.skip_tracks());
  EXPECT_FALSE(msg.skip_channels());
  EXPECT_TRUE(msg.return_bvh());
  const ResponseParts parts = ResponsePartsFromProto(msg);
  EXPECT_FALSE(parts.tracks);
  EXPECT_TRUE(parts.channels);
  EXPECT_TRUE(parts.bvh);
  // Back on the server: the same options.
  synth::SynthesisOptions back;
  GeometryOptions geometry;
  ASSERT_TRUE(SynthesisOptionsFromRequest(msg, &back, &geometry).ok());
  EXPECT_EQ(back.search_k, 33);
  EXPECT_TRUE(SameBits(back.blend_s, 0.1 + 0.2));
  EXPECT_EQ(OptionsJson(back), OptionsJson(options));
}

TEST(SynthesizeRequestConvert, DefaultOptionsSendNoOptionsMessage) {
  const synth::SynthesisOptions defaults;
  pb::SynthesizeRequest msg;
  SynthesizeRequestToProto(MakeTestTake(3), defaults, &defaults, ResponseParts{}, &msg);
  EXPECT_FALSE(msg.has_options()) << "the server keeps its shared engine";
  EXPECT_FALSE(msg.skip_tracks());
  EXPECT_FALSE(msg.skip_channels());
  EXPECT_FALSE(msg.return_bvh());
  // Without a base every option travels.
  SynthesizeRequestToProto(MakeTestTake(3), defaults, nullptr, ResponseParts{}, &msg);
  EXPECT_EQ(msg.options().search_k(), defaults.search_k);
  EXPECT_TRUE(msg.options().has_method());
}

TEST(SynthesizeRequestConvert, TheRequestSizeIsReadFromTheWire) {
  const Take take = MakeTestTake(9);
  pb::Take msg;
  TakeToProto(take, &msg);
  const TakeSize size = TakeSizeOfProto(msg);
  EXPECT_EQ(size.num_frames, 9);
  EXPECT_EQ(size.channels, take.motions[0].motion->skeleton().num_channels() + 6)
      << "the body and the cup's track";
  EXPECT_EQ(size.hands, 2);
  EXPECT_EQ(size.colliders, 3);
  EXPECT_EQ(size.work(), 9 * 2 * 3);
  msg.clear_hands();
  msg.clear_colliders();
  msg.mutable_motions(0)->set_num_frames(100);  // the claim, before any check
  EXPECT_EQ(TakeSizeOfProto(msg).work(), 100) << "no hands or colliders count 1 each";
  EXPECT_EQ(TakeSizeOfProto(pb::Take()).work(), 0);
}

// Found while writing fuzz/fuzz_request.cc: frames × hands × colliders of a request near the
// server's receive limit (~600 MB of empty hands and colliders, 100 000 frames claimed) overflowed
// int64 (undefined behaviour; a wrapped, negative work passed the budget check). It saturates.
TEST(SynthesizeRequestConvert, FuzzRequestWorkSaturatesInsteadOfOverflowing) {
  TakeSize size;
  size.num_frames = 100000;
  size.hands = 150000000;
  size.colliders = 150000000;
  EXPECT_EQ(size.work(), std::numeric_limits<int64_t>::max());
  size.num_frames = std::numeric_limits<int>::max();
  size.hands = std::numeric_limits<int>::max();
  size.colliders = std::numeric_limits<int>::max();
  EXPECT_EQ(size.work(), std::numeric_limits<int64_t>::max());
  size.colliders = 1;
  EXPECT_EQ(size.work(),
            int64_t{std::numeric_limits<int>::max()} * std::numeric_limits<int>::max());
}

TEST(SynthesizeRequestConvert, TheGridCellOptionSetsTheMeshGeometry) {
  GeometryOptions server;
  server.distance_grid = true;
  server.grid.cell_m = 0.002;
  pb::SynthesizeRequest msg;
  synth::SynthesisOptions options;
  GeometryOptions g = server;
  ASSERT_TRUE(SynthesisOptionsFromRequest(msg, &options, &g).ok());
  EXPECT_TRUE(g.distance_grid);
  EXPECT_EQ(g.grid.cell_m, 0.002) << "unset: the server's";
  msg.mutable_options()->set_collider_grid_cell_m(0.0035);
  g = server;
  ASSERT_TRUE(SynthesisOptionsFromRequest(msg, &options, &g).ok());
  EXPECT_TRUE(g.distance_grid);
  EXPECT_EQ(g.grid.cell_m, 0.0035);
  msg.mutable_options()->set_collider_grid_cell_m(0);
  g = server;
  ASSERT_TRUE(SynthesisOptionsFromRequest(msg, &options, &g).ok());
  EXPECT_FALSE(g.distance_grid) << "0: exact queries only";
  msg.mutable_options()->set_search_k(-4);
  EXPECT_TRUE(IsError(SynthesisOptionsFromRequest(msg, &options, &g), kInvalid, "options"));
  EXPECT_TRUE(IsError(SynthesisOptionsFromRequest(msg, &options, &g), kInvalid, "search_k"));
  msg.mutable_options()->clear_search_k();
  msg.mutable_options()->set_method("telepathy");
  EXPECT_TRUE(IsError(SynthesisOptionsFromRequest(msg, &options, &g), kInvalid, "method"));
}

// --- Response ---------------------------------------------------------------------------------

// The take's motions as the output, with the left index finger's base joint set to 90° about z and
// its other two joints to zero: their local rotations are known in closed form.
struct Output {
  Take take = MakeTestTake(6);
  std::vector<Motion> motions;
  std::vector<SynthesizedHand> hands;
  int bent = -1;  // the joint at 90°
};

Output MakeOutput() {
  Output o;
  for (const TakeMotion& m : o.take.motions) o.motions.push_back(*m.motion);
  Motion& body = o.motions[0];
  const std::vector<int>& index = o.take.hands[0].resolved.fingers[1];
  o.bent = index[0];
  for (int j : index) {
    const Joint& joint = body.skeleton().joint(j);
    for (int f = 0; f < body.num_frames(); ++f) {
      for (size_t c = 0; c < joint.channels.size(); ++c) {
        body.mutable_channels()(f, joint.first_channel + c) =
            j == o.bent && joint.channels[c] == ChannelType::kZrotation ? 90.0 : 0.0;
      }
    }
  }
  for (int h = 0; h < static_cast<int>(o.take.hands.size()); ++h)
    o.hands.push_back({h, FingerJointsOf(o.take.hands[h])});
  return o;
}

constexpr char kReport[] = R"({"method": "full", "hands": []})";

TEST(SynthesizeResponseConvert, TracksChannelsAndBvhMatchTheOutput) {
  const Output o = MakeOutput();
  pb::SynthesizeResponse msg;
  ASSERT_TRUE(SynthesizeResponseToProto(o.take, o.motions, o.hands, kReport, kAllParts, &msg).ok());
  EXPECT_EQ(msg.report_json(), kReport);
  ASSERT_EQ(msg.motions_size(), 1);
  EXPECT_EQ(msg.motions(0).id(), "body");
  const Motion::ChannelMatrix& ch = o.motions[0].channels();
  ASSERT_EQ(msg.motions(0).channels_size(), ch.size());
  for (int i = 0; i < msg.motions(0).channels_size(); ++i)
    EXPECT_TRUE(SameBits(msg.motions(0).channels(i), ch.data()[i]));
  EXPECT_EQ(msg.motions(0).bvh(), FormatBvh(o.motions[0]));
  ASSERT_EQ(msg.tracks_size(), 2);
  const pb::FingerTrack& left = msg.tracks(0);
  EXPECT_EQ(left.side(), "left");
  EXPECT_EQ(left.motion(), "body");
  EXPECT_EQ(left.num_frames(), 6);
  const std::vector<int> joints = FingerJointsOf(o.take.hands[0]);
  ASSERT_EQ(left.joints_size(), static_cast<int>(joints.size()));
  for (size_t j = 0; j < joints.size(); ++j)
    EXPECT_EQ(left.joints(j), o.motions[0].skeleton().joint(joints[j]).name);
  EXPECT_EQ(left.joints(0), "LeftHandThumb1");
  EXPECT_EQ(left.joints(3), "LeftHandIndex1");
  ASSERT_EQ(left.rotations_size(), 4 * 6 * static_cast<int>(joints.size()));
  // Frame 5, the index finger: 90° about z = (cos 45°, 0, 0, sin 45°), then two identities (w x y
  // z).
  const int at = 4 * (5 * static_cast<int>(joints.size()) + 3);
  EXPECT_NEAR(left.rotations(at + 0), std::sqrt(0.5), 1e-15);
  EXPECT_EQ(left.rotations(at + 1), 0.0);
  EXPECT_EQ(left.rotations(at + 2), 0.0);
  EXPECT_NEAR(left.rotations(at + 3), std::sqrt(0.5), 1e-15);
  for (int k = 4; k < 12; ++k) EXPECT_EQ(left.rotations(at + k), k % 4 == 0 ? 1.0 : 0.0) << k;
  EXPECT_EQ(msg.tracks(1).side(), "right");
  EXPECT_EQ(msg.tracks(1).joints(0), "RightHandThumb1");
}

TEST(SynthesizeResponseConvert, SkippedPartsAreLeftOut) {
  const Output o = MakeOutput();
  pb::SynthesizeResponse msg;
  ASSERT_TRUE(SynthesizeResponseToProto(o.take, o.motions, o.hands, kReport,
                                        {.tracks = false, .channels = false, .bvh = false}, &msg)
                  .ok());
  EXPECT_EQ(msg.tracks_size(), 0);
  ASSERT_EQ(msg.motions_size(), 1);
  EXPECT_EQ(msg.motions(0).id(), "body");
  EXPECT_EQ(msg.motions(0).channels_size(), 0);
  EXPECT_TRUE(msg.motions(0).bvh().empty());
  // The client asked for neither: it gets the take's motions back unchanged.
  auto out =
      SynthesizeResponseFromProto(msg, o.take, {.tracks = false, .channels = false, .bvh = false});
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_TRUE(SameMatrix(out->motions[0].channels(), o.take.motions[0].motion->channels()));
  EXPECT_TRUE(out->tracks.empty());
  // A client that expects channels refuses the response.
  EXPECT_TRUE(IsError(SynthesizeResponseFromProto(msg, o.take, ResponseParts{}).status(), kInvalid,
                      "motions[0].channels: has 0 values"));
}

TEST(SynthesizeResponseConvert, AnEngineOutputThatDoesNotFitTheTakeIsInternal) {
  Output o = MakeOutput();
  pb::SynthesizeResponse msg;
  std::vector<Motion> none;
  EXPECT_EQ(SynthesizeResponseToProto(o.take, none, o.hands, kReport, kAllParts, &msg).code(),
            absl::StatusCode::kInternal);
  std::vector<SynthesizedHand> hands = o.hands;
  hands[1].take_hand = 2;
  EXPECT_EQ(SynthesizeResponseToProto(o.take, o.motions, hands, kReport, kAllParts, &msg).code(),
            absl::StatusCode::kInternal);
  hands = o.hands;
  hands[0].joints.push_back(10000);
  EXPECT_EQ(SynthesizeResponseToProto(o.take, o.motions, hands, kReport, kAllParts, &msg).code(),
            absl::StatusCode::kInternal);
}

TEST(SynthesizeResponseConvert, RoundTripsBitForBit) {
  const Output o = MakeOutput();
  pb::SynthesizeResponse msg;
  ASSERT_TRUE(SynthesizeResponseToProto(o.take, o.motions, o.hands, kReport, kAllParts, &msg).ok());
  auto out = SynthesizeResponseFromProto(msg, o.take, kAllParts);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->motions.size(), 1u);
  EXPECT_TRUE(SameMatrix(out->motions[0].channels(), o.motions[0].channels()));
  EXPECT_EQ(out->motions[0].skeleton().num_joints(),
            o.take.motions[0].motion->skeleton().num_joints());
  EXPECT_EQ(out->bvh, std::vector<std::string>{FormatBvh(o.motions[0])});
  EXPECT_EQ(out->report_json, kReport);
  ASSERT_EQ(out->tracks.size(), 2u);
  for (size_t h = 0; h < 2; ++h) {
    const HandTrack& t = out->tracks[h];
    EXPECT_EQ(t.side, o.take.hands[h].side);
    EXPECT_EQ(t.motion, 0);
    EXPECT_EQ(t.joint_indices, o.hands[h].joints);
    EXPECT_EQ(t.num_frames, 6);
    ASSERT_EQ(t.rotations.size(), 6 * o.hands[h].joints.size());
    for (int f = 0; f < 6; ++f) {
      for (size_t j = 0; j < t.joint_indices.size(); ++j) {
        const Quat want = o.motions[0].LocalRotation(f, t.joint_indices[j]);
        const Quat& got = t.rotations[f * t.joint_indices.size() + j];
        EXPECT_TRUE(SameBits(got.w(), want.w()) && SameBits(got.x(), want.x()) &&
                    SameBits(got.y(), want.y()) && SameBits(got.z(), want.z()))
            << "frame " << f << " joint " << t.joints[j];
      }
    }
  }
  // The source unit scale (for writing BVH in file units) is the take's.
  Take scaled = o.take;
  auto copy = std::make_shared<Motion>(*scaled.motions[0].motion);
  copy->set_source_unit_scale(0.01);
  scaled.motions[0].motion = copy;
  auto again = SynthesizeResponseFromProto(msg, scaled, kAllParts);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->motions[0].source_unit_scale(), 0.01);
}

TEST(SynthesizeResponseConvert, MalformedResponsesNameTheField) {
  const Output o = MakeOutput();
  pb::SynthesizeResponse good;
  ASSERT_TRUE(
      SynthesizeResponseToProto(o.take, o.motions, o.hands, kReport, kAllParts, &good).ok());
  auto expect = [&](const pb::SynthesizeResponse& m, const std::string& mention) {
    EXPECT_TRUE(
        IsError(SynthesizeResponseFromProto(m, o.take, kAllParts).status(), kInvalid, mention));
  };
  const int cols = o.motions[0].skeleton().num_channels();
  pb::SynthesizeResponse m = good;
  m.mutable_motions(0)->set_id("legs");
  expect(m, "motions[0].id: 'legs' is not a motion of the take");
  m = good;
  *m.add_motions() = good.motions(0);
  expect(m, "motions[1].id: 'body' used twice");
  m = good;
  m.clear_motions();
  expect(m, "motions: no output for the take's motion 'body'");
  m = good;
  m.mutable_motions(0)->mutable_channels()->RemoveLast();
  expect(m, absl::StrCat("motions[0].channels: has ", 6 * cols - 1, " values, expected 6 frames × ",
                         cols));
  m = good;
  m.mutable_motions(0)->set_channels(4 * cols + 4, kNaN);
  expect(
      m,
      "motions[0].channels: frame 4, channel 4 (Xrotation of joint 'Hips') is not a finite number");
  m = good;
  m.mutable_motions(0)->clear_bvh();
  expect(m, "motions[0].bvh: missing");
  m = good;
  m.mutable_tracks()->RemoveLast();
  expect(m, "tracks: 1 tracks for the take's 2 hands");
  m = good;
  m.mutable_tracks(1)->set_side("up");
  expect(m, "tracks[1].side: must be \"left\" or \"right\", got 'up'");
  m = good;
  m.mutable_tracks(1)->set_side("left");
  expect(m, "tracks[1].side: a second track of the left hand");
  m = good;
  m.mutable_tracks(0)->set_motion("legs");
  expect(m, "tracks[0].motion: 'legs' is not a motion of the take");
  m = good;
  m.mutable_tracks(0)->set_joints(2, "LeftHandThumb9");
  expect(m, "tracks[0].joints[2]: no joint 'LeftHandThumb9' in motion 'body'");
  m = good;
  m.mutable_tracks(0)->clear_joints();
  expect(m, "tracks[0].joints: none");
  m = good;
  m.mutable_tracks(0)->set_num_frames(7);
  expect(m, "tracks[0].num_frames: 7, the motion has 6");
  m = good;
  m.mutable_tracks(1)->mutable_rotations()->RemoveLast();
  expect(m, "tracks[1].rotations: has");
  m = good;
  m.mutable_tracks(0)->set_rotations(4 * 3 + 2, kNaN);  // frame 0, joint 3
  expect(m, "tracks[0].rotations: frame 0, joint 'LeftHandIndex1' is not a unit quaternion");
  m = good;
  const int per_frame = 4 * m.tracks(0).joints_size();
  m.mutable_tracks(0)->set_rotations(2 * per_frame, 0.5);  // frame 2, joint 0: its w replaced
  expect(m, "tracks[0].rotations: frame 2, joint 'LeftHandThumb1' is not a unit quaternion");
  m = good;
  m.set_report_json("{\"method\": ");
  expect(m, "report_json: not a JSON text");
  m.clear_report_json();
  expect(m, "report_json: missing");
  // A track of a hand the take does not have.
  Take one_hand = o.take;
  one_hand.hands.pop_back();
  EXPECT_TRUE(IsError(HandTracksFromProto(good, one_hand, {.tracks = false}).status(), kInvalid,
                      "tracks[1].side: the take has no right hand"));
}

// --- SynthesizeStream -------------------------------------------------------------------------

TEST(StreamConvert, ProgressRoundTripsAndIsChecked) {
  pb::SynthesizeStreamMessage msg;
  ProgressToProto("correct", 0.1 + 0.2, &msg);
  ASSERT_TRUE(msg.has_progress());
  auto back = ProgressFromProto(msg.progress());
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->stage, "correct");
  EXPECT_TRUE(SameBits(back->fraction, 0.1 + 0.2));
  for (double bad : {-0.01, 1.0000001, kNaN}) {
    ProgressToProto("search", bad, &msg);
    EXPECT_TRUE(IsError(ProgressFromProto(msg.progress()).status(), kInvalid, "progress.fraction"));
  }
  ProgressToProto("", 0.5, &msg);
  EXPECT_TRUE(
      IsError(ProgressFromProto(msg.progress()).status(), kInvalid, "progress.stage: missing"));
  ProgressToProto("done", 1.0, &msg);
  EXPECT_TRUE(ProgressFromProto(msg.progress()).ok());
}

pb::SynthesizeResponse SomeResponse() {
  const Output o = MakeOutput();
  pb::SynthesizeResponse msg;
  EXPECT_TRUE(SynthesizeResponseToProto(o.take, o.motions, o.hands, kReport, kAllParts, &msg).ok());
  return msg;
}

TEST(StreamConvert, ChunksReassembleToTheSameResponse) {
  const pb::SynthesizeResponse response = SomeResponse();
  const std::string data = response.SerializeAsString();
  for (size_t chunk : {size_t{1000}, data.size(), data.size() + 1, size_t{1} << 20}) {
    SCOPED_TRACE(chunk);
    const int count = ResultChunkCount(data.size(), chunk);
    EXPECT_EQ(count, static_cast<int>((data.size() + chunk - 1) / chunk));
    ResultAssembler assembler;
    for (int i = 0; i < count; ++i) {
      pb::SynthesizeStreamMessage msg;
      ResultChunkToProto(data, chunk, i, &msg);
      ASSERT_TRUE(msg.has_chunk());
      EXPECT_EQ(msg.chunk().index(), i);
      EXPECT_EQ(msg.chunk().count(), count);
      EXPECT_LE(msg.chunk().data().size(), chunk);
      ASSERT_TRUE(assembler.Add(msg.chunk()).ok());
    }
    pb::SynthesizeResponse back;
    ASSERT_TRUE(assembler.Finish(&back).ok());
    EXPECT_EQ(back.SerializeAsString(), data);
  }
  // An empty response is one empty chunk.
  EXPECT_EQ(ResultChunkCount(0, 1024), 1);
  pb::SynthesizeStreamMessage msg;
  ResultChunkToProto("", 1024, 0, &msg);
  ResultAssembler assembler;
  ASSERT_TRUE(assembler.Add(msg.chunk()).ok());
  pb::SynthesizeResponse empty;
  EXPECT_TRUE(assembler.Finish(&empty).ok());
}

TEST(StreamConvert, LostReorderedOrCorruptChunksAreDataLoss) {
  const std::string data = SomeResponse().SerializeAsString();
  const size_t chunk = data.size() / 3 + 1;  // 3 chunks
  ASSERT_EQ(ResultChunkCount(data.size(), chunk), 3);
  auto chunk_msg = [&](int i) {
    pb::SynthesizeStreamMessage msg;
    ResultChunkToProto(data, chunk, i, &msg);
    return msg.chunk();
  };
  constexpr auto kLoss = absl::StatusCode::kDataLoss;
  {
    ResultAssembler a;
    ASSERT_TRUE(a.Add(chunk_msg(0)).ok());
    EXPECT_TRUE(IsError(a.Add(chunk_msg(2)), kLoss, "chunk 2 arrived, expected 1"));
  }
  {
    ResultAssembler a;
    ASSERT_TRUE(a.Add(chunk_msg(0)).ok());
    ASSERT_TRUE(a.Add(chunk_msg(1)).ok());
    pb::SynthesizeResponse out;
    EXPECT_TRUE(IsError(a.Finish(&out), kLoss, "received 2 of 3 chunks"));
  }
  {
    ResultAssembler a;
    pb::SynthesizeResponse out;
    EXPECT_TRUE(IsError(a.Finish(&out), kLoss, "received 0 of -1 chunks"));
  }
  {
    ResultAssembler a;
    ASSERT_TRUE(a.Add(chunk_msg(0)).ok());
    pb::ResultChunk changed = chunk_msg(1);
    changed.set_count(4);
    EXPECT_TRUE(IsError(a.Add(changed), kLoss, "chunk 1 announces 4 chunks, the first 3"));
  }
  {
    ResultAssembler a;
    pb::ResultChunk garbage;
    garbage.set_index(0);
    garbage.set_count(1);
    garbage.set_data("\xff\xff\xff\xff");
    ASSERT_TRUE(a.Add(garbage).ok());
    pb::SynthesizeResponse out;
    EXPECT_TRUE(IsError(a.Finish(&out), kLoss, "result does not parse"));
  }
}

}  // namespace
}  // namespace fingersynth::proto
