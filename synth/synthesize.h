// The synthesis engine: finger motion for a take's hands from a database (steps 1 and 3–7 of the
// pipeline; docs/architecture.md explains the steps, the stages and where to extend them).
//
// Per hand of the input take, Run composes five stages over explicit types (synth/stage_types.h),
// each chosen by the method (synth/method.h):
//  1.   SegmentInput       (segment_stage.h)    the hand's segments          → InputSegments
//  3.   FindCandidates     (candidate_stage.h)  kNN, exact costs, probes     → CandidateLayers
//  4–5. ChoosePath         (path_stage.h)       transitions, motion graph    → Path
//  6.   CombineCandidates  (combine_stage.h)    time warp, average, blend    → CombinedMotion
//  7.   CorrectMotion      (correct_stage.h)    correction + smoother loop   → CorrectedMotion
// (step 2, the corrected database, is ingest's). The options are synth/options.h.
//
// A take hand whose rig is not the database's (other finger joints per chain, bone lengths beyond
// rig_tolerance, a scale beyond rig_scale_limit) is retargeted (options retarget, on by default):
// the stages run on the database's rig grafted onto the take's wrist at the take's own hand size
// and frame (core/graft.h), the result is carried onto the take's own rig (core/retarget.h), and
// step 7 runs again there with the take's own capsules. With retarget off such a hand is refused.
//
// A Synthesizer is immutable once created and Run() is const and thread-safe: one engine can serve
// concurrent requests (the service keeps one per database), each with its own Workspace.
#pragma once

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/take.h"
#include "index/database.h"
#include "synth/method.h"
#include "synth/options.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

// What was chosen for one input segment.
struct SegmentChoice {
  Segment input;               // frames and collider of the input segment
  std::string collider_class;  // "" for a free segment
  bool class_has_variants = false;
  int candidates = 0;          // size of the layer
  int db_segment = -1;         // chosen DatabaseContents::segments index
  double segment_cost = 0;     // its exact segment cost
  double transition_cost = 0;  // from the previous segment's choice (0 for the first)
  double nearest_cost = 0;     // the cheapest segment cost of the layer
};

// What retargeting did for one hand (HandSynthesis::retarget).
struct RetargetReport {
  bool on = false;            // the hand was retargeted
  std::string reason;         // why: the rig check's finding
  std::string graft;          // the database rig's graft (core/graft.h GraftResult::note)
  int tip_solves = 0;         // (frame, finger) pairs the fingertip pass moved
  double tip_gap_mean_m = 0;  // take's fingertip → database rig's after the transfer
  double tip_gap_max_m = 0;
  // Deepest penetration of the take's own capsules right after the transfer, and what its own
  // step 7 then did.
  double depth_after_transfer_max_m = 0;
  int frames_corrected = 0;
};

struct HandSynthesis {
  int take_hand = 0;  // index into Take::hands
  Side side = Side::kRight;
  int num_joints = 0;       // J, the finger joints (chains thumb … pinky, base → last)
  std::vector<int> joints;  // their joint indices in the hand's motion
  std::vector<SegmentChoice> segments;
  double path_cost = 0;
  std::vector<Quat> rotations;  // F × J output local rotations
  // Deepest finger-capsule penetration per frame (metres) of the combined motion before step 7 and
  // of the output.
  std::vector<double> depth_before, depth_after;
  int frames_corrected = 0;         // frames step 7 changed
  int rounds = 0;                   // smoother + correction rounds run
  int fallbacks = 0;                // (frame, finger) corrections restarted from a fallback pose
  int frames_multi_round = 0;       // frames step 7 changed again after its first round
  bool max_rounds_reached = false;  // step 7 stopped at max_rounds still over the limit
  // Contact transfer (synth/contact_stage.h): what it did with the (frame, finger) pairs.
  bool contact_transfer = false;  // the method ran it (the report then says what it did)
  ContactTransferStats contact;
  RetargetReport retarget;
};

// The stage times as JSON ({"prepare": s, …, "total": s}), as report, eval and bench print them.
nlohmann::json SynthesisTimesJson(const SynthesisTimes& times);

struct SynthesisResult {
  // One per take motion (Take::motions order): the input with every hand's finger channels
  // written; every other channel unchanged.
  std::vector<Motion> motions;
  std::vector<HandSynthesis> hands;
  SynthesisTimes times;
  std::string method;      // the method that ran
  nlohmann::json options;  // the effective options (synth/option_table.h's OptionsJson)
  // The finger capsules' model and how penetration was counted ({"hand_model": …, "correction":
  // …}, core/options_json.h): what a viewer needs to draw the same capsules and depths.
  nlohmann::json model;
  // The JSON report: method and options, segments, chosen candidates (take, frames), costs,
  // penetration before/after, time per stage.
  std::string ReportJson(const Take& take, const Database& db) const;
};

// A take ready for the stages: its finger channels replaced by the database's mean pose (nothing
// after this reads the input's own fingers), each hand's model and finger joints.
// For a retargeted hand, `take` holds the database's rig grafted onto the hand's wrist (the proxy
// the stages run on), and `retargeted` the take's own hand.
struct RetargetedHand {
  TakeHand hand;                // the take's own hand
  HandModel model;              // … its model
  std::vector<int> joints;      // … its finger joints, thumb … pinky, base → last
  std::vector<Quat> mean_pose;  // the database's mean pose carried onto it (step 7's fallback)
  RetargetReport report;        // reason and graft filled in
};
struct PreparedInput {
  Take take;
  std::vector<HandModel> models;
  std::vector<std::vector<int>> joints;  // per hand: the finger joints, thumb … pinky, base → last
  std::vector<std::optional<RetargetedHand>> retargeted;  // per hand; empty = the database's rig
};

class Synthesizer {
 public:
  // `share`: an engine of the same database whose lazily built per-database indexes (the frame
  // indexes, synth/frame_stage.h) this one reuses instead of building its own (the service's
  // per-request engines for non-default options share its default engine's).
  static absl::StatusOr<std::shared_ptr<const Synthesizer>> Create(
      std::shared_ptr<const Database> db, const SynthesisOptions& options = {},
      const Synthesizer* share = nullptr);

  // Synthesizes every hand of the take with the options' method. Once control.cancelled returns
  // true, Run returns CANCELLED (the service maps deadlines and client cancellation to it). `ws`:
  // scratch memory reused across calls (one run at a time per workspace); null = a fresh one.
  absl::StatusOr<SynthesisResult> Run(const Take& take, const RunControl& control,
                                      Workspace* ws = nullptr) const;
  absl::StatusOr<SynthesisResult> Run(const Take& take,
                                      const std::function<void(const char*, double)>& progress = {},
                                      const std::function<bool()>& cancelled = {}) const {
    return Run(take, RunControl{progress, cancelled});
  }

  // Builds now what calls would otherwise build on first use (the frame indexes, when the options
  // use frame retrieval: frame_ensemble, confidence_frames, the nearest_frame method), so that no
  // call pays for it (the server calls this before it reports SERVING).
  absl::Status Prewarm() const;

  // Baseline: the database's mean hand pose held still (the "mean_pose" method).
  absl::StatusOr<SynthesisResult> HoldMeanPose(const Take& take) const;

  // The effective options (database parameters filled in) and their method.
  const SynthesisOptions& options() const { return options_; }
  const MethodSpec& method() const { return *method_; }
  const Database& database() const { return *db_; }
  // Mean local rotation per finger joint of a side (J quaternions), empty when absent.
  const std::vector<Quat>& mean_pose(Side side) const { return mean_pose_[static_cast<int>(side)]; }
  const std::vector<float>& self_nn(int partition) const { return self_nn_[partition]; }

  // Checks that the take's hand rig matches the database's (see SynthesisOptions::rig_tolerance);
  // FAILED_PRECONDITION saying how it differs. Run retargets such a hand unless retarget is off.
  absl::Status CheckRig(const Take& take, int hand) const;

  // What Run does before and around the stages, for callers that run stages alone (tests, tools):
  // the checked, prepared take, and one hand's context (it points into `input`).
  absl::StatusOr<PreparedInput> Prepare(const Take& take) const;
  HandContext Context(const PreparedInput& input, int hand, const StageChoices& stages,
                      const RunControl& control, SynthesisTimes* times) const;

 private:
  Synthesizer() = default;
  absl::StatusOr<SynthesisResult> RunStages(const Take& take, const MethodSpec& method,
                                            const RunControl& control, Workspace* ws) const;
  // A retargeted hand's result on the grafted rig carried onto the take's own rig and step 7 run
  // there; fills hs's joints and retarget report.
  absl::StatusOr<CorrectedMotion> CarryToOwnRig(const Take& take, const PreparedInput& input,
                                                int hand, const StageChoices& stages,
                                                const RunControl& control,
                                                CorrectedMotion corrected, Workspace* ws,
                                                SynthesisTimes* times, HandSynthesis* hs) const;
  std::shared_ptr<const Database> db_;
  SynthesisOptions options_;
  const MethodSpec* method_ = nullptr;
  std::array<std::vector<Quat>, 2> mean_pose_;
  // Per kNN partition: each segment's squared feature distance to its nearest segment of another
  // take (the database's own leave-one-take-out nearest-neighbour distances), ascending. Confidence
  // places an input segment's nearest distance in this distribution.
  std::vector<std::vector<float>> self_nn_;
  std::array<ContactFrames, 2> contact_frames_;  // per side (synth/contact_stage.h)
  std::array<HandRig, 2> rigs_;                  // per side: the database's rig (index RigOf)
  std::shared_ptr<const FrameIndexCache> frame_indexes_;  // built on first use, shareable
};

// One-shot convenience: Create + Run.
absl::StatusOr<SynthesisResult> Synthesize(std::shared_ptr<const Database> db, const Take& take,
                                           const SynthesisOptions& options = {});

}  // namespace fingersynth::synth
