// The engine's intermediate types: what each stage of a synthesis run takes and gives, per hand.
//
//   HandContext ─► SegmentInput ─► InputSegments
//               ─► FindCandidates ─► CandidateLayers        (segment_stage.h, candidate_stage.h)
//               ─► ChoosePath ─► Path                         (path_stage.h)
//               ─► CombineCandidates ─► CombinedMotion        (combine_stage.h)
//               ─► CorrectMotion ─► CorrectedMotion           (correct_stage.h)
//
// The step numbers are the pipeline's (docs/architecture.md): 1 segmentation, 2 the corrected
// database (offline, ingest), 3 candidates, 4 transitions, 5 the motion graph, 6 combination,
// 7 final correction. Synthesizer::Run (synthesize.cc) composes the stages; a method
// (method.h) chooses one implementation per stage.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/contact.h"
#include "core/hand_model.h"
#include "core/segmentation.h"
#include "core/take.h"
#include "index/database.h"
#include "synth/method.h"
#include "synth/options.h"

namespace fingersynth::synth {

struct Workspace;
class FrameIndexCache;  // synth/frame_stage.h

struct SynthesisTimes {  // seconds
  double prepare = 0;    // rig checks, input fingers replaced by the mean pose
  double segment = 0;
  double search = 0;  // features + kNN
  double cost = 0;    // exact re-ranking (and query-time correction)
  double graph = 0;   // transition costs + shortest path
  double combine = 0;
  double contact = 0;   // contact transfer
  double retarget = 0;  // transfer to the take's own rig (its step 7 counts as correct/smooth)
  double correct = 0;
  double smooth = 0;
  double write = 0;  // rotations into the output motions' channels
  double total = 0;
};

// Progress and cancellation of one run. `progress(stage, fraction)` is called now and then;
// `cancelled` (optional) is polled between stages and every 64 frames of step 7's passes.
struct RunControl {
  std::function<void(const char*, double)> progress;
  std::function<bool()> cancelled;
};

// The database frames of one hand that contact transfer's sensor evidence searches
// (synth/contact_stage.h): those whose contact sensors saw a surface, indexed by their sensors.
struct ContactFrames {
  ContactSensorOptions sensors;           // the database's (its build parameters)
  std::vector<int> frames;                // index row → the hand's database frame
  std::shared_ptr<const KnnIndex> index;  // over their sensors; null when there are none
};

// Everything a stage reads about one hand of the input; immutable during the run.
struct HandContext {
  const Take& input;  // the take with its finger channels replaced by the mean pose
  int hand;           // index into input.hands
  const HandModel& model;
  const Motion& motion;  // input.motion_of(input.hands[hand])
  const Database& database;
  const DbHand& db_hand;  // the database's hand of the same side
  int num_joints;         // J, the database's finger joints (thumb … pinky, base → last)
  double dt;              // frame time (s)
  const std::vector<Quat>& mean_pose;  // J rotations
  const SynthesisOptions& options;
  const StageChoices& stages;
  const RunControl& control;
  int num_hands;  // for progress fractions
  SynthesisTimes* times;
  // Per kNN partition, the database's own leave-one-take-out nearest-neighbour squared feature
  // distances, ascending (Synthesizer::self_nn).
  const std::vector<std::vector<float>>* self_nn = nullptr;
  // The hand's side's contact frames (null: the database has no contact sensors).
  const ContactFrames* contact_frames = nullptr;
  // The database's frame indexes, built once (synth/frame_stage.h; null: built per call).
  const FrameIndexCache* frame_indexes = nullptr;

  Side side() const { return input.hands[hand].side; }
  std::string Who() const;  // "take.json: left hand" for messages
  // Progress within this hand (0 … 1 of the hand's share).
  void Report(const char* stage, double within) const;
  // CANCELLED "synthesis cancelled during <stage>" once control.cancelled returns true.
  absl::Status Stop(const char* stage) const;
};

// A finger-joint track: F × J local rotations, frame-major.
struct Track {
  int frames = 0, joints = 0;
  std::vector<Quat> q;
  Quat* Frame(int t) { return &q[static_cast<size_t>(t) * joints]; }
  const Quat* Frame(int t) const { return &q[static_cast<size_t>(t) * joints]; }
};

// Step 1's output: the hand's segments, covering the take in order.
struct InputSegments {
  std::vector<Segment> segments;
};

// Step 3's output for one input segment: its candidates, cheapest first.
struct CandidateLayer {
  Segment input;  // the input segment (a free one when the database has no interaction segments)
  std::string collider_class;  // "" for a free segment
  bool class_has_variants = false;
  int variant_class = -1;    // the variant the candidates' rotations come from (-1: captured)
  std::vector<int> ids;      // DatabaseContents::segments indices
  std::vector<double> cost;  // their segment costs (ascending)
  // Confidence: the kNN partition searched and the nearest squared feature distance found, and its
  // place in the partition's self_nn distribution (fraction of database segments whose own nearest
  // neighbour is closer; 0 … 1, 0 when unknown).
  int partition = -1;
  double nearest_sq_distance = 0;
  double distance_quantile = 0;
};
struct CandidateLayers {
  std::vector<CandidateLayer> layers;
};

// Steps 4–5's output: one candidate per layer.
struct Path {
  std::vector<int> choice;              // index into each layer's ids
  std::vector<double> transition_cost;  // from the previous layer's choice (0 for the first)
  // Per layer and candidate, the cost that ranks the candidates averaged in step 6 (the segment
  // cost, or with average_by_path the cheapest whole path through the candidate).
  std::vector<std::vector<double>> rank;
  double cost = 0;
};

// Step 6's output. `held`: one pose held still on every frame (written as such).
struct CombinedMotion {
  Track track;
  bool held = false;
  // F × 5 (thumb … pinky): the fraction of the combined candidates whose captured fingertip
  // touched their own object there (synth/contact_stage.h); empty when there are no candidates
  // or the database has no tip clearances.
  std::vector<float> contact_votes;
};

// Step 7's output.
struct CorrectedMotion {
  Track track;
  bool held = false;
  // Deepest finger-capsule penetration per frame (m) before step 7 and of the output (empty when
  // step 7 did nothing).
  std::vector<double> depth_before, depth_after;
  int frames_corrected = 0;
  int rounds = 0;
  int fallbacks = 0;
  // Frames the correction changed again in a round after the first (the smoother or a ramp left
  // them penetrating), and whether the rounds stopped at max_rounds with a frame still over
  // max_penetration_m.
  int frames_multi_round = 0;
  bool max_rounds_reached = false;
};

// What contact transfer (synth/contact_stage.h) did, per hand.
struct ContactTransferStats {
  long finger_frames = 0;  // (frame, finger) pairs with amount a > 0
  long moved = 0;          // … the curl path moved
  long touching = 0;       // … whose tip touches the surface afterwards (already, or by the move)
  long resting = 0;        // … stopped where another phalanx met the surface first
  long out_of_reach = 0;   // … whose tip was farther than the reach from every surface
  long backed_off = 0;     // … whose closing the exact check refused (the grid misjudged it)
};

}  // namespace fingersynth::synth
