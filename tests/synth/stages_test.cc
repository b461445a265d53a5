// Each stage of the engine alone (synth/stage_types.h), on the demo database (ctest fixture
// demo_db), checked against what its contract says, computed independently where possible: the
// segments tile the take, a layer's costs are the exact segment costs in order, the graph's path
// cost is the sum of its unary and transition costs and no cheaper than it should be, the
// combination of a single candidate is its time warp, and the correction loop meets its bound.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <set>

#include "core/contact.h"
#include "index/features.h"
#include "synth/candidate_source.h"
#include "synth/candidate_stage.h"
#include "synth/combine_stage.h"
#include "synth/correct_stage.h"
#include "synth/frame_stage.h"
#include "synth/motion_graph.h"
#include "synth/path_stage.h"
#include "synth/segment_stage.h"
#include "synth/synthesize.h"
#include "synth/workspace.h"

namespace fingersynth::synth {
namespace {

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? "" : v;
}

class Stages : public ::testing::Test {
 protected:
  void SetUp() override {
    const std::string path = Env("FINGERSYNTH_DEMO_DB");
    ASSERT_FALSE(path.empty()) << "run through ctest (fixture demo_db)";
    auto db = Database::Open(path);
    ASSERT_TRUE(db.ok()) << db.status();
    db_ = *db;
    std::string dir = path.substr(0, path.size() - 3);
    TakeLoadOptions load;
    load.geometry.distance_grid = true;
    auto take = LoadTake(dir + "/takes/029_grasp_ball.take.json", load);
    ASSERT_TRUE(take.ok()) << take.status();
    take_ = *std::move(take);
    PickGraspingHand();
  }
  // An engine with these options, the prepared take and hand 0's context.
  void Start(const SynthesisOptions& options, const StageChoices& stages) {
    auto engine = Synthesizer::Create(db_, options);
    ASSERT_TRUE(engine.ok()) << engine.status();
    engine_ = *engine;
    auto prepared = engine_->Prepare(take_);
    ASSERT_TRUE(prepared.ok()) << prepared.status();
    input_ = std::make_unique<PreparedInput>(*std::move(prepared));
    stages_ = stages;
    ctx_ =
        std::make_unique<HandContext>(engine_->Context(*input_, hand_, stages_, control_, &times_));
  }
  // The hand that grasps the ball (the one with contact segments).
  void PickGraspingHand() {
    for (hand_ = 0; hand_ < static_cast<int>(take_.hands.size()); ++hand_) {
      Start({}, {});
      auto s = SegmentInput(*ctx_);
      ASSERT_TRUE(s.ok()) << s.status();
      for (const Segment& seg : s->segments) {
        if (seg.interaction()) return;
      }
    }
    FAIL() << "no hand of the take has contact";
  }
  std::shared_ptr<const Database> db_;
  Take take_;
  std::shared_ptr<const Synthesizer> engine_;
  std::unique_ptr<PreparedInput> input_;
  StageChoices stages_;
  RunControl control_;
  SynthesisTimes times_;
  std::unique_ptr<HandContext> ctx_;
  int hand_ = 0;
  Workspace ws_;
};

TEST_F(Stages, SegmentsTileTheTakeAndWristSpeedSegmentsAreFree) {
  Start({}, {});
  auto contact = SegmentInput(*ctx_);
  ASSERT_TRUE(contact.ok()) << contact.status();
  ASSERT_FALSE(contact->segments.empty());
  int next = 0, interactions = 0;
  for (const Segment& s : contact->segments) {
    EXPECT_EQ(s.begin, next);
    EXPECT_GT(s.length(), 0);
    next = s.end;
    interactions += s.interaction();
  }
  EXPECT_EQ(next, take_.num_frames());
  EXPECT_GT(interactions, 0) << "a grasp has contact";
  StageChoices speed;
  speed.segmentation = SegmentationChoice::kWristSpeed;
  Start({}, speed);
  auto free = SegmentInput(*ctx_);
  ASSERT_TRUE(free.ok());
  for (const Segment& s : free->segments) EXPECT_FALSE(s.interaction());
}

TEST_F(Stages, LayersHoldTheExactSegmentCostsInOrder) {
  SynthesisOptions options;
  options.penetration_weight = 0;  // the layer's cost is then the segment cost alone
  options.cost.geometry = 150;     // … with the contact sensors' term, recomputed below
  Start(options, {});
  ASSERT_NE(ctx_->contact_frames, nullptr);  // the demo database has contact sensors
  const std::vector<Vec3> points =
      ContactSensorPoints(ctx_->model, ctx_->motion.skeleton(), ctx_->contact_frames->sensors);
  const int q = static_cast<int>(points.size());
  int with_geometry = 0;
  auto segments = SegmentInput(*ctx_);
  ASSERT_TRUE(segments.ok());
  auto layers = FindCandidates(*ctx_, *segments, &ws_);
  ASSERT_TRUE(layers.ok()) << layers.status();
  ASSERT_EQ(layers->layers.size(), segments->segments.size());
  const DatabaseContents& db = db_->contents();
  const DbHand& dh = ctx_->db_hand;
  for (const CandidateLayer& layer : layers->layers) {
    ASSERT_FALSE(layer.ids.empty());
    EXPECT_LE(static_cast<int>(layer.ids.size()), options.keep_k);
    for (size_t i = 1; i < layer.cost.size(); ++i) EXPECT_LE(layer.cost[i - 1], layer.cost[i]);
    // The cheapest candidate's cost, recomputed from the database arrays.
    const DbSegment& s = db.segments[layer.ids[0]];
    EXPECT_EQ(s.hand, ctx_->side() == Side::kLeft ? 0 : 1);
    const bool interaction = s.kind == SegmentKind::kInteraction;
    const WristTrajectory in =
        SegmentWristTrajectory(input_->take, hand_, interaction ? layer.input.collider : -1,
                               layer.input.begin, layer.input.end, db.features.up_axis);
    WristTrajectory cand;
    for (int i = 0; i < s.length(); ++i) {
      const size_t r = static_cast<size_t>(s.row_begin + i);
      cand.positions.emplace_back(dh.wrist_position[3 * r], dh.wrist_position[3 * r + 1],
                                  dh.wrist_position[3 * r + 2]);
      cand.rotations.push_back(ReadQuat(&dh.wrist_rotation[4 * r]));
    }
    std::span<const float> change;
    if (layer.variant_class >= 0)
      change = {&dh.variants[layer.variant_class].change[s.variant_row],
                static_cast<size_t>(s.length())};
    double expected = SegmentCost(in, cand, change, options.cost);
    if (interaction) {
      // The input's sensors at geometry_samples evenly spaced frames, against the candidate's.
      const int n = layer.input.length();
      const int samples = std::min(options.geometry_samples, n);
      std::vector<int> at;
      std::vector<float> sensors(static_cast<size_t>(samples) * q);
      for (int p = 0; p < samples; ++p) {
        at.push_back(samples == 1 ? n / 2
                                  : static_cast<int>(std::lround(p * (n - 1.0) / (samples - 1))));
        std::vector<Iso3> globals;
        ctx_->motion.GlobalTransforms(layer.input.begin + at.back(), &globals);
        const std::vector<PlacedCollider> placed =
            PlaceColliders(input_->take, hand_, layer.input.begin + at.back());
        MeasureContactSensors(points, globals[ctx_->model.hand().wrist], placed,
                              ctx_->contact_frames->sensors, &sensors[static_cast<size_t>(p) * q]);
      }
      const std::span<const float> stored(&dh.contact_sensors[static_cast<size_t>(s.row_begin) * q],
                                          static_cast<size_t>(s.length()) * q);
      const double term = SensorDifference(sensors, at, n, stored, s.length(), q);
      expected += options.cost.geometry * term;
      if (term > 0) ++with_geometry;
    }
    EXPECT_DOUBLE_EQ(layer.cost[0], expected);
  }
  EXPECT_GT(with_geometry, 0);  // the term took part
  // Captured rotations: no variant anywhere.
  StageChoices captured;
  captured.rotations = RotationChoice::kCaptured;
  Start(options, captured);
  auto plain = FindCandidates(*ctx_, *segments, &ws_);
  ASSERT_TRUE(plain.ok());
  for (const CandidateLayer& layer : plain->layers) EXPECT_EQ(layer.variant_class, -1);
}

TEST_F(Stages, TheGraphPathCostsItsUnaryPlusTransitionsAndBeatsTheCheapestChoice) {
  Start({}, {});
  auto segments = SegmentInput(*ctx_);
  ASSERT_TRUE(segments.ok());
  auto layers = FindCandidates(*ctx_, *segments, &ws_);
  ASSERT_TRUE(layers.ok());
  ASSERT_GT(layers->layers.size(), 2u);
  auto graph = ChoosePath(*ctx_, *layers);
  ASSERT_TRUE(graph.ok());
  const auto& ls = layers->layers;
  const auto& segs = db_->contents().segments;
  // Transition cost of any choice, recomputed.
  auto transition = [&](size_t l, int i, int j) {
    const Source a{&ctx_->db_hand, &segs[ls[l - 1].ids[i]], ls[l - 1].variant_class};
    const Source b{&ctx_->db_hand, &segs[ls[l].ids[j]], ls[l].variant_class};
    return TransitionCost(EndState(a, ls[l - 1].input.length(), ctx_->dt, false),
                          EndState(b, ls[l].input.length(), ctx_->dt, true),
                          segs[ls[l - 1].ids[i]].next == ls[l].ids[j],
                          engine_->options().transition);
  };
  auto total = [&](const std::vector<int>& choice) {
    double c = ls[0].cost[choice[0]];
    for (size_t l = 1; l < ls.size(); ++l)
      c += ls[l].cost[choice[l]] + transition(l, choice[l - 1], choice[l]);
    return c;
  };
  EXPECT_NEAR(graph->cost, total(graph->choice), 1e-9 * std::max(1.0, graph->cost));
  for (size_t l = 1; l < ls.size(); ++l) {
    EXPECT_DOUBLE_EQ(graph->transition_cost[l],
                     transition(l, graph->choice[l - 1], graph->choice[l]));
  }
  EXPECT_LE(graph->cost, total(std::vector<int>(ls.size(), 0)) + 1e-12);
  StageChoices cheapest;
  cheapest.path = PathChoice::kCheapest;
  Start({}, cheapest);
  auto first = ChoosePath(*ctx_, *layers);
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->choice, std::vector<int>(ls.size(), 0));
}

TEST_F(Stages, ASingleCandidateCombinesToItsTimeWarpAndTheMeanPoseIsHeld) {
  SynthesisOptions options;
  options.blend_s = 0;
  StageChoices single;
  single.combination = CombinationChoice::kChosenOnly;
  Start(options, single);
  auto segments = SegmentInput(*ctx_);
  ASSERT_TRUE(segments.ok());
  auto layers = FindCandidates(*ctx_, *segments, &ws_);
  ASSERT_TRUE(layers.ok());
  auto path = ChoosePath(*ctx_, *layers);
  ASSERT_TRUE(path.ok());
  const CombinedMotion combined = CombineCandidates(*ctx_, *layers, *path, &ws_);
  const int J = ctx_->num_joints;
  ASSERT_EQ(combined.track.frames, take_.num_frames());
  for (size_t l = 0; l < layers->layers.size(); ++l) {
    const CandidateLayer& layer = layers->layers[l];
    const Source src{&ctx_->db_hand, &db_->contents().segments[layer.ids[path->choice[l]]],
                     layer.variant_class};
    std::vector<Quat> want(static_cast<size_t>(layer.input.length()) * J);
    WarpInto(src, layer.input.length(), J, want.data());
    for (int i = 0; i < layer.input.length(); ++i) {
      for (int j = 0; j < J; ++j) {
        EXPECT_EQ(combined.track.Frame(layer.input.begin + i)[j].coeffs(),
                  want[static_cast<size_t>(i) * J + j].coeffs());
      }
    }
  }
  EXPECT_FALSE(combined.held);
  const CombinedMotion mean = HoldMeanPose(*ctx_);
  EXPECT_TRUE(mean.held);
  for (int t = 0; t < mean.track.frames; t += 17) {
    for (int j = 0; j < J; ++j)
      EXPECT_EQ(mean.track.Frame(t)[j].coeffs(), ctx_->mean_pose[j].coeffs());
  }
}

// The take is in the demo database: with one neighbour and no blend, nearly every frame's nearest
// database frame is the frame itself (distance 0), so its captured rotations come back (floats);
// a blend of 1 gives the mean pose on every frame.
TEST_F(Stages, NearestFramesOfATakeInTheDatabaseAreItsOwnFramesAndBlendOneIsTheMeanPose) {
  bool in_db = false;
  for (const DbTake& t : db_->contents().takes) in_db = in_db || t.name == take_.name;
  ASSERT_TRUE(in_db) << take_.name << " should be in the demo database";
  SynthesisOptions options;
  options.nearest_frame_k = 1;
  options.nearest_frame_blend = 0;
  options.nearest_frame_step_s = 0;  // every frame searched
  StageChoices stages;
  stages.retrieval = RetrievalChoice::kNearestFrames;
  Start(options, stages);
  auto segments = SegmentInput(*ctx_);
  ASSERT_TRUE(segments.ok());
  auto own = NearestFrames(*ctx_, *segments, &ws_);
  ASSERT_TRUE(own.ok()) << own.status();
  ASSERT_EQ(own->track.frames, take_.num_frames());
  const TakeHand& th = take_.hands[hand_];
  const std::vector<int> joints = th.resolved.FingerJoints();
  ASSERT_EQ(static_cast<int>(joints.size()), own->track.joints);
  int same = 0;
  for (int t = 0; t < own->track.frames; ++t) {
    double worst = 0;
    for (size_t j = 0; j < joints.size(); ++j) {
      worst = std::max(worst, GeodesicAngle(own->track.Frame(t)[j],
                                            take_.motion_of(th).LocalRotation(t, joints[j])));
    }
    same += worst < 1e-3 * kDegToRad * 10;  // float storage: ~1e-5°
  }
  EXPECT_GE(same, 0.9 * own->track.frames) << same << " of " << own->track.frames;
  options.nearest_frame_blend = 1;
  Start(options, stages);
  auto mean = NearestFrames(*ctx_, *segments, &ws_);
  ASSERT_TRUE(mean.ok());
  for (int t = 0; t < mean->track.frames; t += 7) {
    for (int j = 0; j < mean->track.joints; ++j) {
      EXPECT_LT(GeodesicAngle(mean->track.Frame(t)[j], ctx_->mean_pose[j]), 1e-9) << t << " " << j;
    }
  }
}

// An interaction segment's frames come from database frames of its own collider class (one
// neighbour, no blend: each output frame is some database frame's captured rotations; brute force
// over the hand's frames finds which, and its segment's class is the input's). The take is in the
// database, so its own frames (distance 0) would win whatever the class: its colliders are
// relabelled as another class the hand touched in the database, whose frames must then be used.
TEST_F(Stages, NearestFramesOfAnInteractionSegmentComeFromItsClass) {
  const DatabaseContents& c = db_->contents();
  const DbHand& dh = db_->contents().hands[take_.hands[hand_].side == Side::kLeft ? 0 : 1];
  std::set<std::string> own;
  for (const auto& collider : take_.colliders) own.insert(collider.class_name);
  std::string other;
  for (int f = 0; f < dh.num_frames() && other.empty(); ++f) {
    const DbSegment& s = c.segments[dh.frame_segment[f]];
    if (s.interaction() && !own.count(c.classes[s.class_id].name))
      other = c.classes[s.class_id].name;
  }
  ASSERT_FALSE(other.empty());
  for (auto& collider : take_.colliders) collider.class_name = other;
  SynthesisOptions options;
  options.nearest_frame_k = 1;
  options.nearest_frame_blend = 0;
  options.nearest_frame_step_s = 0;
  StageChoices stages;
  stages.retrieval = RetrievalChoice::kNearestFrames;
  Start(options, stages);
  auto segments = SegmentInput(*ctx_);
  ASSERT_TRUE(segments.ok());
  auto out = NearestFrames(*ctx_, *segments, &ws_);
  ASSERT_TRUE(out.ok()) << out.status();
  const int J = ctx_->num_joints;
  int checked = 0;
  for (const Segment& seg : segments->segments) {
    if (!seg.interaction()) continue;
    const std::string& cls = take_.colliders[seg.collider].class_name;
    for (int t = seg.begin; t < seg.end; t += 5, ++checked) {
      int found = -1;
      for (int f = 0; f < dh.num_frames() && found < 0; ++f) {
        bool same = true;
        for (int j = 0; j < J && same; ++j) {
          const float* r = &dh.rotations[(static_cast<size_t>(f) * J + j) * 4];
          const Quat q(r[0], r[1], r[2], r[3]);
          same = GeodesicAngle(q, out->track.Frame(t)[j]) < 1e-6;
        }
        if (same) found = f;
      }
      ASSERT_GE(found, 0) << "frame " << t << " is no database frame";
      const DbSegment& s = c.segments[dh.frame_segment[found]];
      ASSERT_TRUE(s.interaction()) << t;
      ASSERT_EQ(c.classes[s.class_id].name, cls) << t;
    }
  }
  EXPECT_GT(checked, 10);
}

// Searching every few frames: the searched frames (every step-th of each segment and its last) are
// what searching every frame gives there, and the frames between lie on the slerp between them.
TEST_F(Stages, NearestFramesSearchedEveryFewFramesSlerpBetween) {
  SynthesisOptions options;
  options.nearest_frame_step_s = 0;
  StageChoices stages;
  stages.retrieval = RetrievalChoice::kNearestFrames;
  Start(options, stages);
  auto segments = SegmentInput(*ctx_);
  ASSERT_TRUE(segments.ok());
  auto every = NearestFrames(*ctx_, *segments, &ws_);
  ASSERT_TRUE(every.ok()) << every.status();
  const int step = 4;
  options.nearest_frame_step_s = step * ctx_->dt;
  Start(options, stages);
  auto sparse = NearestFrames(*ctx_, *segments, &ws_);
  ASSERT_TRUE(sparse.ok()) << sparse.status();
  const int J = every->track.joints;
  int checked = 0;
  for (const Segment& seg : segments->segments) {
    std::vector<int> at;
    for (int i = 0; i < seg.length(); i += step) at.push_back(i);
    if (at.back() != seg.length() - 1) at.push_back(seg.length() - 1);
    for (size_t s = 0; s < at.size(); ++s) {
      const int t = seg.begin + at[s];
      for (int j = 0; j < J; ++j) {
        ASSERT_LT(GeodesicAngle(sparse->track.Frame(t)[j], every->track.Frame(t)[j]), 1e-9) << t;
      }
      if (s + 1 == at.size()) continue;
      const int a = seg.begin + at[s], b = seg.begin + at[s + 1];
      for (int i = a + 1; i < b; ++i, ++checked) {
        const double u = static_cast<double>(i - a) / (b - a);
        for (int j = 0; j < J; ++j) {
          const Quat& qa = every->track.Frame(a)[j];
          const Quat& qb = every->track.Frame(b)[j];
          const double whole = GeodesicAngle(qa, qb);
          EXPECT_NEAR(GeodesicAngle(qa, sparse->track.Frame(i)[j]), u * whole, 1e-6) << i;
          EXPECT_NEAR(GeodesicAngle(qb, sparse->track.Frame(i)[j]), (1 - u) * whole, 1e-6) << i;
        }
      }
    }
  }
  EXPECT_GT(checked, take_.num_frames() / 2);
}

// LeanTowardMean against hand-computed cases: a still pose with no window moves the given fraction
// of its angle to the mean pose; with a window over the whole take its mean moves and the motion
// around it (the rotation between consecutive frames) is kept exactly.
TEST_F(Stages, LeaningTowardTheMeanMovesThePoseAndKeepsTheMotion) {
  SynthesisOptions options;
  options.lean_window_s = 0;
  Start(options, {});
  const int J = ctx_->num_joints, F = 200;
  Track still{F, J, std::vector<Quat>(static_cast<size_t>(F) * J)};
  const Quat offset(Eigen::AngleAxisd(0.8, Vec3(0.3, 1, 0.2).normalized()));
  for (int t = 0; t < F; ++t) {
    for (int j = 0; j < J; ++j) still.Frame(t)[j] = ctx_->mean_pose[j] * offset;
  }
  LeanTowardMean(*ctx_, 0.25, &still);
  for (int t = 0; t < F; t += 37) {
    for (int j = 0; j < J; ++j)
      EXPECT_NEAR(GeodesicAngle(still.Frame(t)[j], ctx_->mean_pose[j]), 0.75 * 0.8, 1e-9);
  }
  options.lean_window_s = 10;  // longer than the track: the windowed mean is the whole track's
  Start(options, {});
  const int n = 2 * static_cast<int>(0.5 * options.lean_window_s / ctx_->dt) / 3;
  ASSERT_GT(n, 20);
  Track moving{n, J, std::vector<Quat>(static_cast<size_t>(n) * J)};
  for (int t = 0; t < n; ++t) {
    const Quat wobble(Eigen::AngleAxisd(0.3 * std::sin(0.5 * t), Vec3::UnitX()));
    for (int j = 0; j < J; ++j) moving.Frame(t)[j] = ctx_->mean_pose[j] * offset * wobble;
  }
  const Track before = moving;
  LeanTowardMean(*ctx_, 0.5, &moving);
  double moved = 0;
  for (int t = 0; t + 1 < n; ++t) {
    for (int j = 0; j < J; ++j) {
      const Quat step0 = before.Frame(t)[j].conjugate() * before.Frame(t + 1)[j];
      const Quat step1 = moving.Frame(t)[j].conjugate() * moving.Frame(t + 1)[j];
      EXPECT_NEAR(GeodesicAngle(step0, step1), 0, 1e-9) << t << " " << j;
      moved += GeodesicAngle(before.Frame(t)[j], moving.Frame(t)[j]);
    }
  }
  EXPECT_GT(moved / ((n - 1) * J), 0.3);  // the pose did move (half of its 0.8 rad offset)
  Track untouched = before;
  LeanTowardMean(*ctx_, 0, &untouched);
  for (size_t k = 0; k < before.q.size(); ++k) {
    ASSERT_EQ(untouched.q[k].coeffs(), before.q[k].coeffs()) << k;
  }
}

// Confidence: each layer's nearest distance is placed in the database's own nearest-neighbour
// distances (recomputed here by brute force over the partition's features); the lean amounts are
// confidence_lean × (q − q0) / (1 − q0) inside each layer, 0 below q0, and ramp between layers.
TEST_F(Stages, ConfidenceLeansByTheQuantileOfTheNearestDistance) {
  SynthesisOptions options;
  options.confidence_lean = 0.6;
  options.confidence_quantile = 0.5;
  options.blend_s = 0;  // no ramps: the amounts are the layers' own
  Start(options, {});
  auto segments = SegmentInput(*ctx_);
  ASSERT_TRUE(segments.ok());
  auto layers = FindCandidates(*ctx_, *segments, &ws_);
  ASSERT_TRUE(layers.ok()) << layers.status();
  const DatabaseContents& c = db_->contents();
  for (const CandidateLayer& l : layers->layers) {
    ASSERT_GE(l.partition, 0);
    const DbPartition& p = c.partitions[l.partition];
    const int n = static_cast<int>(p.segments.size()), dim = p.projection.dim;
    // The database's own nearest other-take distance of each segment, brute force.
    std::vector<float> self;
    for (int i = 0; i < n; ++i) {
      float best = std::numeric_limits<float>::infinity();
      for (int k = 0; k < n; ++k) {
        if (c.segments[p.segments[k]].take == c.segments[p.segments[i]].take) continue;
        float d = 0;
        for (int x = 0; x < dim; ++x) {
          const float e = p.features[i * dim + x] - p.features[k * dim + x];
          d += e * e;
        }
        best = std::min(best, d);
      }
      if (std::isfinite(best)) self.push_back(best);
    }
    ASSERT_FALSE(self.empty());
    int below = 0;
    for (float d : self) below += d <= l.nearest_sq_distance;
    // The engine searches each segment's 32 nearest for another take (approximate kNN): allow a
    // few segments' difference.
    EXPECT_NEAR(l.distance_quantile, static_cast<double>(below) / self.size(), 0.05);
  }
  const std::vector<double> a = LeanAmounts(*ctx_, *layers, take_.num_frames());
  ASSERT_EQ(static_cast<int>(a.size()), take_.num_frames());
  for (const CandidateLayer& l : layers->layers) {
    const double want = 0.6 * std::clamp((l.distance_quantile - 0.5) / 0.5, 0.0, 1.0);
    for (int t = l.input.begin; t < l.input.end; ++t) ASSERT_NEAR(a[t], want, 1e-12) << t;
  }
  options.confidence_lean = 0;
  Start(options, {});
  for (double x : LeanAmounts(*ctx_, *layers, take_.num_frames())) ASSERT_EQ(x, 0.0);
}

// The ensemble's weights against hand-made layers: frame_ensemble + confidence_frames × the
// layer's confidence on interaction layers, 0 on free ones unless frame_ensemble_free, clamped to
// 1; with blend_s the step at a join is the centred moving average of the two values.
TEST_F(Stages, EnsembleWeightsFollowTheLayersKindAndConfidence) {
  SynthesisOptions options;
  options.blend_s = 0;
  options.frame_ensemble = 0.25;
  options.confidence_frames = 0.5;
  options.confidence_quantile = 0.5;
  Start(options, {});
  CandidateLayers layers;
  layers.layers.resize(3);
  layers.layers[0].input = {0, 40, 0};  // interaction, quantile 0.9 → 0.25 + 0.5 × 0.8
  layers.layers[0].distance_quantile = 0.9;
  layers.layers[1].input = {40, 80, -1};  // free
  layers.layers[1].distance_quantile = 1.0;
  layers.layers[2].input = {80, 120, 1};  // interaction, quantile below q0 → 0.25
  layers.layers[2].distance_quantile = 0.2;
  std::vector<double> a = EnsembleAmounts(*ctx_, layers, 120);
  ASSERT_EQ(a.size(), 120u);
  for (int t = 0; t < 40; ++t) ASSERT_NEAR(a[t], 0.65, 1e-12) << t;
  for (int t = 40; t < 80; ++t) ASSERT_EQ(a[t], 0.0) << t;
  for (int t = 80; t < 120; ++t) ASSERT_NEAR(a[t], 0.25, 1e-12) << t;
  options.frame_ensemble_free = true;
  options.frame_ensemble = 0.75;  // 0.75 + 0.5 × 1 on the free layer: clamped to 1
  Start(options, {});
  a = EnsembleAmounts(*ctx_, layers, 120);
  for (int t = 40; t < 80; ++t) ASSERT_EQ(a[t], 1.0) << t;
  // Ramps: blend_s covering 2·h + 1 frames; the frame after a join averages h + 1 values of the
  // new layer and h of the old one.
  options.frame_ensemble_free = false;
  options.frame_ensemble = 0.25;
  options.blend_s = 10 * ctx_->dt;
  Start(options, {});
  a = EnsembleAmounts(*ctx_, layers, 120);
  const int h = static_cast<int>(std::lround(0.5 * options.blend_s / ctx_->dt));
  ASSERT_GT(h, 0);
  EXPECT_NEAR(a[40], 0.65 * h / (2 * h + 1), 1e-12);
  EXPECT_NEAR(a[20], 0.65, 1e-12);
  EXPECT_NEAR(a[60], 0.0, 1e-12);
  // Off: no weight anywhere.
  options.frame_ensemble = 0;
  options.confidence_frames = 0;
  Start(options, {});
  for (double x : EnsembleAmounts(*ctx_, layers, 120)) ASSERT_EQ(x, 0.0);
}

// The blend itself: weight 0 keeps a frame, 1 gives the frame retrieval's rotations, 0.5 the
// geodesic midpoint (equal angles to both), whatever the quaternions' signs.
TEST_F(Stages, EnsembleBlendSlerpsEachFrameTowardTheFrameRetrieval) {
  const int F = 3, J = 4;
  Track track{F, J, std::vector<Quat>(F * J)}, frames = track;
  for (int t = 0; t < F; ++t) {
    for (int j = 0; j < J; ++j) {
      track.Frame(t)[j] = Quat(Eigen::AngleAxisd(0.1 * (j + 1), Vec3::UnitX()));
      const Quat f(Eigen::AngleAxisd(0.7, Vec3(0.2, 1, 0.1 * j).normalized()));
      frames.Frame(t)[j] = j % 2 ? Quat(-f.w(), -f.x(), -f.y(), -f.z()) : f;  // either sign
    }
  }
  const Track before = track;
  BlendTowardFrames({0.0, 1.0, 0.5}, frames, &track);
  for (int j = 0; j < J; ++j) {
    EXPECT_EQ(track.Frame(0)[j].coeffs(), before.Frame(0)[j].coeffs());
    EXPECT_NEAR(GeodesicAngle(track.Frame(1)[j], frames.Frame(1)[j]), 0, 1e-9);
    const double whole = GeodesicAngle(before.Frame(2)[j], frames.Frame(2)[j]);
    EXPECT_NEAR(GeodesicAngle(track.Frame(2)[j], before.Frame(2)[j]), whole / 2, 1e-9);
    EXPECT_NEAR(GeodesicAngle(track.Frame(2)[j], frames.Frame(2)[j]), whole / 2, 1e-9);
  }
}

// End to end: with weight 1 on every segment, segment retrieval followed by step 7 (no_contact)
// gives what the nearest_frame baseline gives (the same frames, the same step 7); with weight 0
// the output is no_contact's own.
TEST_F(Stages, FullEnsembleOfWeightOneIsTheFrameRetrieval) {
  auto run = [&](const std::string& method, double weight) {
    SynthesisOptions options;
    options.method = method;
    options.frame_ensemble = weight;
    options.frame_ensemble_free = true;
    auto engine = Synthesizer::Create(db_, options);
    EXPECT_TRUE(engine.ok()) << engine.status();
    auto result = (*engine)->Run(take_);
    EXPECT_TRUE(result.ok()) << result.status();
    return *std::move(result);
  };
  const SynthesisResult frames = run("nearest_frame", 0);
  const SynthesisResult ensemble = run("no_contact", 1);
  const SynthesisResult plain = run("no_contact", 0);
  const TakeHand& th = take_.hands[hand_];
  const std::vector<int> joints = th.resolved.FingerJoints();
  const Motion& a = frames.motions[th.motion];
  const Motion& b = ensemble.motions[th.motion];
  const Motion& c = plain.motions[th.motion];
  double same = 0, differs = 0;
  for (int t = 0; t < a.num_frames(); ++t) {
    for (int j : joints) {
      same += GeodesicAngle(a.LocalRotation(t, j), b.LocalRotation(t, j));
      differs += GeodesicAngle(c.LocalRotation(t, j), b.LocalRotation(t, j));
    }
  }
  const double n = static_cast<double>(a.num_frames()) * joints.size();
  EXPECT_LT(same / n * kRadToDeg, 0.01);
  EXPECT_GT(differs / n * kRadToDeg, 1.0);  // the two retrievals do differ on this take
}

TEST_F(Stages, CorrectionMeetsItsBoundMeasureOnlyMeasuresAndNoneLeavesTheMotion) {
  const SynthesisOptions options;
  Start(options, {});
  auto segments = SegmentInput(*ctx_);
  auto layers = FindCandidates(*ctx_, *segments, &ws_);
  auto path = ChoosePath(*ctx_, *layers);
  ASSERT_TRUE(path.ok());
  const CombinedMotion combined = CombineCandidates(*ctx_, *layers, *path, &ws_);
  auto corrected = CorrectMotion(*ctx_, combined, &ws_);
  ASSERT_TRUE(corrected.ok());
  double before = 0, after = 0;
  for (double d : corrected->depth_before) before = std::max(before, d);
  for (double d : corrected->depth_after) after = std::max(after, d);
  EXPECT_GT(before, options.max_penetration_m)
      << "this take must give step 7 work (or the test proves nothing)";
  if (corrected->rounds < options.max_rounds) {
    EXPECT_LE(after, options.max_penetration_m);
  }
  EXPECT_GT(corrected->frames_corrected, 0);

  StageChoices measure;
  measure.correction = CorrectionChoice::kMeasureOnly;
  Start(options, measure);
  auto measured = CorrectMotion(*ctx_, combined, &ws_);
  ASSERT_TRUE(measured.ok());
  EXPECT_EQ(measured->depth_before, measured->depth_after);
  EXPECT_EQ(measured->frames_corrected, 0);

  StageChoices none;
  none.correction = CorrectionChoice::kNone;
  Start(options, none);
  auto untouched = CorrectMotion(*ctx_, combined, &ws_);
  ASSERT_TRUE(untouched.ok());
  EXPECT_TRUE(untouched->depth_after.empty());
  ASSERT_EQ(untouched->track.q.size(), combined.track.q.size());
  for (size_t k = 0; k < combined.track.q.size(); ++k)
    EXPECT_EQ(untouched->track.q[k].coeffs(), combined.track.q[k].coeffs());
}

TEST_F(Stages, AReusedWorkspaceGivesTheSameOutput) {
  Start({}, {});
  Workspace ws;
  auto a = engine_->Run(take_, RunControl{}, &ws);
  auto b = engine_->Run(take_, RunControl{}, &ws);
  auto c = engine_->Run(take_);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  for (size_t h = 0; h < a->hands.size(); ++h) {
    ASSERT_EQ(a->hands[h].rotations.size(), c->hands[h].rotations.size());
    for (size_t k = 0; k < a->hands[h].rotations.size(); ++k) {
      EXPECT_EQ(a->hands[h].rotations[k].coeffs(), b->hands[h].rotations[k].coeffs());
      EXPECT_EQ(a->hands[h].rotations[k].coeffs(), c->hands[h].rotations[k].coeffs());
    }
  }
}

}  // namespace
}  // namespace fingersynth::synth
