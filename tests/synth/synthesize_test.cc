// The synthesis engine against the full demo database (ctest fixture ingest_demo_db; paths in
// FINGERSYNTH_DEMO_DB / FINGERSYNTH_DEMO_DIR): self-synthesis, the correction loop's guarantee
// checked independently, bad inputs and rig refusal.
#include "synth/synthesize.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/bvh.h"
#include "core/correction.h"
#include "synth/evaluate.h"
#include "synth/metrics.h"
#include "tests/test_data.h"

namespace fingersynth::synth {
namespace {

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  if (v == nullptr) return "";
  const std::string s = v;
  return s;
}

// The demo session generated beside the database (test_out/democap.h5 → test_out/democap).
std::string DemoDir() {
  std::string db = Env("FINGERSYNTH_DEMO_DB");
  if (db.size() > 3 && db.substr(db.size() - 3) == ".h5") db.resize(db.size() - 3);
  return db;
}

class DemoSynthesis : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const std::string path = Env("FINGERSYNTH_DEMO_DB");
    if (path.empty()) return;
    auto db = Database::Open(path);
    if (db.ok()) db_ = *db;
  }
  static void TearDownTestSuite() { db_.reset(); }
  void SetUp() override {
    ASSERT_FALSE(Env("FINGERSYNTH_DEMO_DB").empty()) << "run through ctest (fixture demo_db)";
    ASSERT_NE(db_, nullptr) << "cannot open " << Env("FINGERSYNTH_DEMO_DB");
  }
  static Take LoadDemoTake(const std::string& name, const TakeLoadOptions& options = {}) {
    auto take = LoadTake(DemoDir() + "/takes/" + name + ".take.json", options);
    EXPECT_TRUE(take.ok()) << take.status();
    return take.ok() ? *std::move(take) : Take{};
  }
  static std::shared_ptr<const Database> db_;
};
std::shared_ptr<const Database> DemoSynthesis::db_;

// Scores one method on a take.
MetricSummary Score(const Take& take, const SynthesisResult& result, const Synthesizer& engine) {
  std::vector<HandMetrics> hands;
  MetricOptions mo;
  mo.counting = *engine.options().correction;
  for (size_t h = 0; h < take.hands.size(); ++h) {
    const TakeHand& th = take.hands[h];
    auto model =
        HandModel::Build(take.motion_of(th).skeleton(), th.resolved, *engine.options().hand_model);
    EXPECT_TRUE(model.ok());
    auto m = CompareHand(take, static_cast<int>(h), *model, result.motions[th.motion], mo);
    EXPECT_TRUE(m.ok()) << m.status();
    hands.push_back(*m);
  }
  std::vector<const HandMetrics*> ptrs;
  for (const HandMetrics& m : hands) ptrs.push_back(&m);
  return Summarize(ptrs, mo);
}

TEST_F(DemoSynthesis, ATakeInTheDatabaseGetsNearlyItsOwnFingers) {
  // 000_grasp_cup is a training take of the database: its own segments are the nearest candidates.
  const Take take = LoadDemoTake("000_grasp_cup");
  SynthesisOptions options;
  options.average_candidates = 1;  // the chosen candidate alone: it should be the take's own
  options.frame_ensemble = 0;      // the segment retrieval alone (the ensemble's frames average 32)
  auto engine = Synthesizer::Create(db_, options);
  ASSERT_TRUE(engine.ok()) << engine.status();
  auto result = (*engine)->Run(take);
  ASSERT_TRUE(result.ok()) << result.status();
  const MetricSummary self = Score(take, *result, **engine);
  auto mean = (*engine)->HoldMeanPose(take);
  ASSERT_TRUE(mean.ok());
  const MetricSummary still = Score(take, *mean, **engine);
  EXPECT_LT(self.angle_error_deg, 3.0);
  EXPECT_LT(self.angle_error_deg, 0.25 * still.angle_error_deg);
  EXPECT_LT(self.fingertip_error_mm, 5.0);
  EXPECT_GT(self.contact_recall, 0.8);
  // Most segments chose the take itself.
  int own = 0, total = 0;
  for (const HandSynthesis& h : result->hands) {
    for (const SegmentChoice& c : h.segments) {
      own += db_->contents().takes[db_->contents().segments[c.db_segment].take].name == take.name;
      ++total;
    }
  }
  EXPECT_GT(own, 0.8 * total) << own << " of " << total;
}

TEST_F(DemoSynthesis, ContactTransferTouchesWithoutPenetrating) {
  // The full method (contact transfer after step 7) against its no_contact ablation on eval-split
  // takes with contact: more of the
  // capture's fingertip contacts made, none of its closings deeper than step 7 allows (the
  // metric's independent capsule queries), and the report says what it did.
  long moved = 0;
  double recall_full = 0, recall_contact = 0;
  for (const char* name : {"019_tap_table", "029_grasp_ball"}) {
    SCOPED_TRACE(name);
    TakeLoadOptions load;
    load.geometry.distance_grid = true;
    const Take take = LoadDemoTake(name, load);
    SynthesisOptions options;
    options.method = "no_contact";
    auto full = Synthesizer::Create(db_, options);
    ASSERT_TRUE(full.ok());
    options.method = "full";
    auto contact = Synthesizer::Create(db_, options);
    ASSERT_TRUE(contact.ok());
    auto a = (*full)->Run(take);
    auto b = (*contact)->Run(take);
    ASSERT_TRUE(a.ok() && b.ok());
    const MetricSummary sa = Score(LoadDemoTake(name), *a, **full);
    const MetricSummary sb = Score(LoadDemoTake(name), *b, **contact);
    recall_full += sa.contact_recall;
    recall_contact += sb.contact_recall;
    EXPECT_LE(sb.penetration_max_mm, 1.0);
    for (const HandSynthesis& h : b->hands) {
      EXPECT_TRUE(h.contact_transfer);
      EXPECT_LE(h.contact.touching, h.contact.finger_frames);
      EXPECT_LE(h.contact.moved + h.contact.out_of_reach, h.contact.finger_frames);
      moved += h.contact.moved;
      for (double d : h.depth_after) EXPECT_LE(d, (*contact)->options().max_penetration_m);
    }
    for (const HandSynthesis& h : a->hands) EXPECT_FALSE(h.contact_transfer);
    // Contact does not cost the hand its motion.
    EXPECT_LT(sb.jerk_ratio, 1.5);
    EXPECT_GT(sb.speed_ratio, 0.5 * sa.speed_ratio);
  }
  EXPECT_GT(moved, 0) << "nothing was closed: the test proves nothing";
  EXPECT_GE(recall_contact, recall_full);
}

TEST_F(DemoSynthesis, CorrectionLoopEndsWithinTheToleranceOnEveryFrame) {
  // Eval-split takes with contact, checked with an independent count (PosePenetration of the
  // written output motion, the metric's exact capsule queries).
  for (const char* name : {"019_tap_table", "029_grasp_ball"}) {
    SCOPED_TRACE(name);
    TakeLoadOptions load;
    load.geometry.distance_grid = true;
    const Take take = LoadDemoTake(name, load);
    auto engine = Synthesizer::Create(db_);
    ASSERT_TRUE(engine.ok());
    auto result = (*engine)->Run(take);
    ASSERT_TRUE(result.ok()) << result.status();
    const MetricSummary s = Score(LoadDemoTake(name), *result, **engine);
    EXPECT_LE(s.penetration_max_mm, 1.0);
    double before = 0;
    for (const HandSynthesis& h : result->hands) {
      for (double d : h.depth_before) before = std::max(before, d);
      for (double d : h.depth_after) EXPECT_LE(d, (*engine)->options().max_penetration_m);
    }
    // The loop had something to do (otherwise this test proves nothing).
    EXPECT_GT(before, 0.001);
    // And the output is still smooth.
    EXPECT_LT(s.jerk_ratio, 1.5);
  }
}

TEST_F(DemoSynthesis, CancellationStopsTheRunAtEveryStage) {
  const Take take = LoadDemoTake("029_grasp_ball");
  auto engine = Synthesizer::Create(db_);
  ASSERT_TRUE(engine.ok());
  // Cancel after the n-th poll, for n up to the number of polls of a whole run: every stage's
  // check returns CANCELLED, and a run that is never cancelled polls more than a few times.
  int polls = 0;
  auto full = (*engine)->Run(take, {}, [&] {
    ++polls;
    return false;
  });
  ASSERT_TRUE(full.ok()) << full.status();
  ASSERT_GT(polls, 5);
  for (int n : {1, 2, polls / 2, polls - 1, polls}) {
    SCOPED_TRACE(n);
    int seen = 0;
    auto r = (*engine)->Run(take, {}, [&] { return ++seen >= n; });
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled) << r.status();
    EXPECT_NE(std::string(r.status().message()).find("cancelled during"), std::string::npos);
  }
}

TEST_F(DemoSynthesis, OutputChangesOnlyFingerChannels) {
  const Take take = LoadDemoTake("009_gesture");
  auto result = Synthesize(db_, take);
  ASSERT_TRUE(result.ok()) << result.status();
  std::vector<bool> finger_channel(take.motions[0].motion->skeleton().num_channels(), false);
  for (const TakeHand& h : take.hands) {
    for (int j : h.resolved.FingerJoints()) {
      const Joint& joint = take.motion_of(h).skeleton().joint(j);
      for (size_t c = 0; c < joint.channels.size(); ++c)
        finger_channel[joint.first_channel + c] = true;
    }
  }
  const auto& in = take.motions[0].motion->channels();
  const auto& out = result->motions[0].channels();
  ASSERT_EQ(in.rows(), out.rows());
  int changed_fingers = 0;
  for (int c = 0; c < in.cols(); ++c) {
    const double diff = (in.col(c) - out.col(c)).cwiseAbs().maxCoeff();
    if (!finger_channel[c]) {
      EXPECT_EQ(diff, 0) << "channel " << c;
    } else {
      changed_fingers += diff > 1e-6;
    }
  }
  EXPECT_GT(changed_fingers, 0);
  // The report is JSON naming the chosen takes.
  const std::string report = result->ReportJson(take, *db_);
  EXPECT_NE(report.find("\"segments\""), std::string::npos);
  EXPECT_NE(report.find("\"realtime_factor\""), std::string::npos);
}

TEST_F(DemoSynthesis, IgnoresTheInputFingers) {
  // Two inputs that differ only in their finger channels give the same output.
  Take a = LoadDemoTake("009_gesture");
  Take b = LoadDemoTake("009_gesture");
  auto noisy = std::make_shared<Motion>(*b.motions[0].motion);
  for (const TakeHand& h : b.hands) {
    for (int j : h.resolved.FingerJoints()) {
      const Joint& joint = noisy->skeleton().joint(j);
      for (size_t c = 0; c < joint.channels.size(); ++c) {
        noisy->mutable_channels().col(joint.first_channel + c).array() += 25.0;
      }
    }
  }
  b.motions[0].motion = noisy;
  auto ra = Synthesize(db_, a);
  auto rb = Synthesize(db_, b);
  ASSERT_TRUE(ra.ok() && rb.ok());
  for (size_t h = 0; h < ra->hands.size(); ++h) {
    ASSERT_EQ(ra->hands[h].rotations.size(), rb->hands[h].rotations.size());
    for (size_t i = 0; i < ra->hands[h].rotations.size(); ++i) {
      ASSERT_LT(GeodesicAngle(ra->hands[h].rotations[i], rb->hands[h].rotations[i]), 1e-9);
    }
  }
}

// A demo take whose right index bones are 30 % longer (another rig), its motions sharing the
// changed skeleton.
Take WithLongerRightIndex(Take take) {
  auto motion = std::make_shared<Motion>(*take.motions[0].motion);
  std::vector<Joint> joints = motion->skeleton().joints();
  for (const TakeHand& h : take.hands) {
    if (h.side != Side::kRight) continue;
    for (int j : h.resolved.fingers[1]) joints[j].offset *= 1.3;
  }
  *motion = Motion(Skeleton(joints), motion->frame_time(), motion->channels());
  for (TakeMotion& m : take.motions) m.motion = motion;
  return take;
}

TEST_F(DemoSynthesis, WithRetargetOffARigThatDiffersIsRefused) {
  const Take take = WithLongerRightIndex(LoadDemoTake("009_gesture"));
  SynthesisOptions off;
  off.retarget = "off";
  auto result = Synthesize(db_, take, off);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(result.status().message().find("rig differs"), std::string::npos) << result.status();
  EXPECT_NE(result.status().message().find("retarget is off"), std::string::npos);
  EXPECT_NE(result.status().message().find("Index"), std::string::npos) << result.status();

  // A different number of finger joints.
  Take fewer = LoadDemoTake("009_gesture");
  for (TakeHand& h : fewer.hands) {
    if (h.side == Side::kLeft) h.resolved.fingers[4].pop_back();
  }
  auto r2 = Synthesize(db_, fewer, off);
  ASSERT_FALSE(r2.ok());
  EXPECT_NE(r2.status().message().find("finger chains"), std::string::npos) << r2.status();
}

// A hand of another rig is retargeted (retarget on, the default): a demo take whose right index
// bones are 30 % longer comes back with fingers on its own rig, written on its own joints only,
// with no finger deeper than step 7 allows into the take's colliders; its left hand, the
// database's rig, goes the usual way.
TEST_F(DemoSynthesis, AHandOfAnotherRigIsRetargeted) {
  const Take take = WithLongerRightIndex(LoadDemoTake("000_grasp_cup"));
  const Motion* motion = take.motions[0].motion.get();
  auto result = Synthesize(db_, take);
  ASSERT_TRUE(result.ok()) << result.status();
  for (const HandSynthesis& h : result->hands) {
    SCOPED_TRACE(SideName(h.side));
    EXPECT_EQ(h.retarget.on, h.side == Side::kRight);
    const TakeHand& th = take.hands[h.take_hand];
    EXPECT_EQ(h.joints, [&] {
      std::vector<int> own;
      for (const auto& chain : th.resolved.fingers)
        own.insert(own.end(), chain.begin(), chain.end());
      return own;
    }());
    double max_after = 0;
    for (double d : h.depth_after) max_after = std::max(max_after, d);
    EXPECT_LE(max_after, 0.001 + 1e-6);
    if (h.retarget.on) {
      EXPECT_NE(h.retarget.reason.find("Index"), std::string::npos) << h.retarget.reason;
      EXPECT_LT(h.retarget.tip_gap_mean_m, 0.005);
    }
  }
  // Only finger channels change, and the output has the take's skeleton.
  const Motion& out = result->motions[0];
  ASSERT_EQ(out.skeleton().num_joints(), motion->skeleton().num_joints());
  std::vector<bool> finger(out.skeleton().num_joints(), false);
  for (const TakeHand& h : take.hands)
    for (int j : h.resolved.FingerJoints()) finger[j] = true;
  for (int j = 0; j < out.skeleton().num_joints(); ++j) {
    if (finger[j]) continue;
    const Joint& jt = out.skeleton().joint(j);
    for (size_t c = 0; c < jt.channels.size(); ++c) {
      const int col = jt.first_channel + static_cast<int>(c);
      ASSERT_EQ(out.channels().col(col), motion->channels().col(col)) << jt.name;
    }
  }
}

// Real capture of another rig and chirality: ManipNet's hands (a 4-joint thumb, mirrored) from
// the demo database (Mixamo's 3-joint chains). Each is served by the demo hand of its shape, and
// the fingers come back moving, on ManipNet's joints, without penetrating the captured cup.
TEST_F(DemoSynthesis, ManipNetHandsAreRetargetedFromTheDemoRig) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  TakeLoadOptions load;
  load.geometry.distance_grid = true;
  auto full = LoadTake(testing::SourcePath("examples/manipnet/cup1.take.json"), load);
  ASSERT_TRUE(full.ok()) << full.status();
  const Take& take = *full;
  auto result = Synthesize(db_, take);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_EQ(result->hands.size(), 2u);
  for (const HandSynthesis& h : result->hands) {
    SCOPED_TRACE(SideName(h.side));
    ASSERT_TRUE(h.retarget.on);
    EXPECT_NE(h.retarget.reason.find("finger chains of 4/3/3/3/3"), std::string::npos)
        << h.retarget.reason;
    // Mirrored: the right hand is shaped as a left one and grafted from the demo's left hand.
    const char* frame = h.side == Side::kRight ? "LeftHandFrame" : "RightHandFrame";
    EXPECT_NE(h.retarget.graft.find(frame), std::string::npos) << h.retarget.graft;
    EXPECT_EQ(h.num_joints, 16);  // ManipNet's joints
    double max_after = 0;
    for (double d : h.depth_after) max_after = std::max(max_after, d);
    EXPECT_LE(max_after, 0.001 + 1e-6);
    // The fingers move (not a held pose).
    double moved = 0;
    for (int t = 1; t < take.num_frames(); t += 7)
      for (int j = 0; j < h.num_joints; ++j)
        moved = std::max(
            moved,
            GeodesicAngle(h.rotations[static_cast<size_t>(t) * h.num_joints + j], h.rotations[j]));
    EXPECT_GT(moved * kRadToDeg, 10);
  }
}

// A hand that is the database's rig uniformly scaled (a 1.3× larger person, a grafted hand) is
// served: the same local rotations fit the same rest frames. rig_scale_limit bounds the scale, and
// 1 restores the unscaled comparison.
TEST_F(DemoSynthesis, AUniformlyScaledHandIsServed) {
  Take take = LoadDemoTake("009_gesture");
  auto motion = std::make_shared<Motion>(*take.motions[0].motion);
  std::vector<Joint> joints = motion->skeleton().joints();
  for (const TakeHand& h : take.hands) {
    for (const auto& chain : h.resolved.fingers) {
      for (int j : chain) joints[j].offset *= 1.3;
    }
  }
  *motion = Motion(Skeleton(joints), motion->frame_time(), motion->channels());
  for (TakeMotion& m : take.motions) m.motion = motion;
  auto served = Synthesize(db_, take);
  ASSERT_TRUE(served.ok()) << served.status();
  for (const HandSynthesis& h : served->hands) {
    double max_after = 0;
    for (double d : h.depth_after) max_after = std::max(max_after, d);
    EXPECT_LE(max_after, 0.001) << SideName(h.side);
  }
  SynthesisOptions unscaled;
  unscaled.retarget = "off";
  unscaled.rig_scale_limit = 1;
  auto refused = Synthesize(db_, take, unscaled);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("rig differs"), std::string::npos) << refused.status();
  SynthesisOptions tight;
  tight.retarget = "off";
  tight.rig_scale_limit = 1.2;
  refused = Synthesize(db_, take, tight);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("times the database"), std::string::npos)
      << refused.status();
}

TEST_F(DemoSynthesis, BadInputsGiveClearErrors) {
  // Zero frames.
  Take empty = LoadDemoTake("009_gesture");
  for (TakeMotion& m : empty.motions) {
    auto z = std::make_shared<Motion>(*m.motion);
    *z = z->Slice(0, 0);
    m.motion = z;
  }
  auto r = Synthesize(db_, empty);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("no frames"), std::string::npos) << r.status();

  // A NaN channel value names the file, frame and channel.
  Take nan = LoadDemoTake("009_gesture");
  auto m = std::make_shared<Motion>(*nan.motions[0].motion);
  m->mutable_channels()(17, 4) = std::nan("");
  nan.motions[0].motion = m;
  r = Synthesize(db_, nan);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("frame 17"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("not a finite number"), std::string::npos);

  // No hands.
  Take handless = LoadDemoTake("009_gesture");
  handless.hands.clear();
  r = Synthesize(db_, handless);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("no hands"), std::string::npos);

  // Bad options.
  SynthesisOptions bad;
  bad.keep_k = 0;
  EXPECT_FALSE(Synthesizer::Create(db_, bad).ok());
  bad = {};
  bad.max_penetration_m = -1;
  EXPECT_FALSE(Synthesizer::Create(db_, bad).ok());
  EXPECT_FALSE(Synthesizer::Create(nullptr).ok());
}

TEST(TakeInput, HandMapMissingAFingerAndBadMeshIndicesAreRefusedAtLoad) {
  const std::string dir = ::testing::TempDir() + "/fs_synth_bad_inputs";
  std::filesystem::create_directories(dir);
  const std::string demo = DemoDir();
  ASSERT_FALSE(demo.empty()) << "run through ctest";
  // A mesh whose face refers to vertex 9 of 3.
  {
    FILE* f = std::fopen((dir + "/bad.obj").c_str(), "w");
    std::fputs("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", f);
    std::fclose(f);
  }
  const std::string bvh = demo + "/takes/009_gesture.bvh";
  const std::string take_json =
      "{\"name\": \"bad\", \"motions\": [{\"id\": \"body\", \"file\": \"" + bvh +
      "\", \"unit_scale\": 0.01}], \"hands\": [{\"side\": \"left\", \"motion\": \"body\"}],"
      " \"colliders\": [{\"name\": \"x\", \"class\": \"cup\", \"mesh\": \"bad.obj\","
      " \"pose\": {\"type\": \"static\"}}]}";
  auto t = ParseTake(take_json, "bad.take.json", dir);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("bad.obj"), std::string::npos) << t.status();

  // A hand map without its pinky.
  const std::string map_json =
      "{\"side\": \"left\", \"wrist\": \"LeftHand\", \"fingers\": {\"thumb\": [\"LeftHandThumb1\", "
      "\"LeftHandThumb2\", \"LeftHandThumb3\"], \"index\": [\"LeftHandIndex1\", "
      "\"LeftHandIndex2\", "
      "\"LeftHandIndex3\"], \"middle\": [\"LeftHandMiddle1\", \"LeftHandMiddle2\", "
      "\"LeftHandMiddle3\"], "
      "\"ring\": [\"LeftHandRing1\", \"LeftHandRing2\", \"LeftHandRing3\"]}}";
  auto map = ParseHandMapJson(map_json, "left.hand_map.json");
  ASSERT_FALSE(map.ok());
  EXPECT_NE(map.status().message().find("pinky"), std::string::npos) << map.status();
}

TEST_F(DemoSynthesis, EvaluationRunsEveryMethodOnTheSameTake) {
  const Take take = LoadDemoTake("029_grasp_ball");
  auto ev = EvaluateTake(db_, take, StandardMethods({}));
  ASSERT_TRUE(ev.ok()) << ev.status();
  ASSERT_EQ(ev->methods.size(), 10u);
  std::vector<std::string> names;
  for (const MethodResult& m : ev->methods) names.push_back(m.method);
  EXPECT_EQ(names, (std::vector<std::string>{"full", "no_contact", "no_ensemble", "no_correction",
                                             "no_graph", "nearest", "jhs12", "mean_pose",
                                             "mean_pose_corrected", "nearest_frame"}));
  for (const MethodResult& m : ev->methods) {
    SCOPED_TRACE(m.method);
    EXPECT_EQ(m.summary.frames, take.num_frames() * static_cast<int>(take.hands.size()));
    EXPECT_TRUE(std::isfinite(m.summary.angle_error_deg));
  }
  // The take is in the database: the full method must be far better than holding the mean pose.
  EXPECT_LT(ev->methods[0].summary.angle_error_deg, ev->methods[7].summary.angle_error_deg);
  EXPECT_LE(ev->methods[0].summary.penetration_max_mm, 1.0);
  EXPECT_GT(ev->methods[3].summary.penetration_max_mm, ev->methods[0].summary.penetration_max_mm);
}

}  // namespace
}  // namespace fingersynth::synth
