// The synthesis engine: finger motion for a take's hands from a database (steps 1 and 3–7 of the
// pipeline, ../shared/DESIGN.md).
//
// Per hand of the input take:
//  1. Segmentation. The input's finger channels are ignored: they are first replaced by the
//     database's mean hand pose (so proximity is measured with a plausible, open-ish hand), then the
//     hand is segmented exactly as ingest segments the capture (by default with the database's own
//     segmentation parameters).
//  3. Candidates. Each input segment's wrist trajectory, in its reference frame (index/features.h),
//     queries the kNN index of the partition of its hand side and kind (search_k candidates); the
//     exact segment cost re-ranks them (synth/motion_graph.h; for interaction segments the
//     correction term uses the corrected variant of the input collider's class). The probe_k
//     cheapest are then placed on the input's wrist at a few frames and their penetration into the
//     input's real colliders is added to the cost (penetration_weight); the keep_k best form the
//     segment's layer. A class the database has no variants for takes candidates from all
//     interaction segments; their correction term is measured at query time by correcting them
//     against the actual mesh.
//  4–5. Transition costs between consecutive layers and the shortest path through the graph.
//  6. Combination: each chosen candidate's finger rotations (the variant R* of the input class
//     when there is one, else the captured R) are time-warped onto their input segment and
//     averaged with the layer's next cheapest (average_candidates, average_by_path); joins are
//     blended by spreading the jump over blend_s on both sides.
//  7. Final correction against the real input geometry (every collider of the take except those
//     attached to the hand itself: objects, the body, the other hand), an RTS smoother, then
//     correction of the frames the smoother pushed back in with the corrections ramped in and out
//     (correction_spread_s), repeated until no finger capsule penetrates deeper than
//     max_penetration_m (or max_rounds). Fingers the push-out cannot clear restart from fallback
//     poses (the previous frame, the mean pose, flat).
//
// The input take's rig must match the database's: the same finger joints per chain and bone lengths
// within rig_tolerance; otherwise Run() refuses it (retargeting is not implemented yet).
//
// A Synthesizer is immutable once created and Run() is const and thread-safe: one engine can serve
// concurrent requests (the service keeps one per database).
#pragma once

#include <functional>
#include <nlohmann/json.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/correction.h"
#include "core/hand_model.h"
#include "core/segmentation.h"
#include "core/smoothing.h"
#include "core/take.h"
#include "index/database.h"
#include "synth/motion_graph.h"

namespace fingersynth::synth {

struct SynthesisOptions {
  // Step 1 and 7 parameters. Unset: the database's own (the parameters it was built with, stored in
  // the file), so that input and database are segmented and corrected alike.
  std::optional<SegmentationOptions> segmentation;
  std::optional<CorrectionOptions> correction;
  std::optional<HandModelOptions> hand_model;
  // false: the input is segmented by wrist speed only, ignoring contact (JHS12); every segment is
  // then a free one. Overrides segmentation->use_interactions.
  bool interaction_segmentation = true;

  int search_k = 32;  // candidates per input segment from the kNN index; in [1, Database::kMaxK]
  int keep_k = 12;    // candidates kept after exact re-ranking (the motion-graph layer); ≥ 1
                      // (the unknown-class correction term is measured on the probe_k)
  CostWeights cost;
  // Geometry check of the re-ranked candidates (goes past Bitan et al., whose correction term only
  // knows the canonical mesh at the database's own wrist pose): each candidate's fingers, warped
  // onto the input segment, are placed on the input's wrist at penetration_probes evenly spaced
  // frames and their deepest finger-capsule penetration into the input's actual colliders is
  // measured; penetration_weight × the mean depth (metres) is added to the segment cost. 0 disables.
  double penetration_weight = 100.0;  // ≥ 0
  int penetration_probes = 3;        // ≥ 1
  int probe_k = 32;  // candidates checked (the cheapest by segment cost); in [1, search_k]
  TransitionWeights transition;
  // false: each segment takes its cheapest candidate alone (no transition costs, no graph).
  bool use_motion_graph = true;
  // Interaction candidates use their corrected variant for the input's collider class (R*); false:
  // the captured rotations R (JHS12, which has no interaction terms).
  bool use_variants = true;
  // Query-time correction of candidates for classes without variants: every this many frames.
  int query_correction_stride = 4;  // ≥ 1
  double blend_s = 0.1;             // length of the blend at each join (seconds); ≥ 0
  // Step 6 averages the finger motion of this many candidates per segment: the chosen one and the
  // layer's next cheapest (time-warped, equal weights, per-joint quaternion mean). 1 = the chosen
  // candidate alone (Bitan et al.); larger trades detail for robustness when the database holds
  // nothing close to the input. In [1, keep_k].
  int average_candidates = 6;
  // Which of the layer's other candidates are averaged: false = the cheapest by segment cost;
  // true = the cheapest by the whole path through them (the motion graph's min-marginals, so the
  // graph decides every averaged candidate, not only the chosen one). Measured in docs/quality.md:
  // on the demo evaluation split it lowers the angle error from 5.74° to 4.96°, on ManipNet
  // leave-one-take-out it raises it from 13.48° to 13.57°, so it is off by default.
  bool average_by_path = false;

  bool final_correction = true;  // step 7's collision correction
  bool smooth = true;            // step 7's RTS smoother
  RtsOptions smoother;
  // Step 7 ends when no frame's deepest finger-capsule penetration exceeds this (metres); > 0. The
  // correction itself pushes capsules out to CorrectionOptions::tolerance_m (smaller).
  double max_penetration_m = 0.001;
  // Step 7's correction pushes penetrating capsules out until they are at most this deep (metres;
  // overrides correction->tolerance_m there); in [0, max_penetration_m).
  double final_tolerance_m = 0.0005;
  // Golden-section refinement steps of step 7's capsule queries (CapsuleQueryOptions; the database's
  // own correction parameters keep theirs). Fewer is faster; the deepest point along each bone is
  // then located less precisely (2 and 3 measure the same quality on both evaluations, 2 is 3 %
  // cheaper; docs/performance.md). In [0, 200].
  int final_refine_steps = 2;
  // Step 7 first tries to clear a penetrating finger by moving it toward the database's mean pose
  // (bisection with this many steps on slerp(R, mean, s), when the mean pose itself is clear):
  // the corrected finger ends at the surface, as close to the most typical pose as the contact
  // allows. Otherwise (or with 0) the push-out correction of core/correction.h. In [0, 64].
  int shrink_steps = 0;
  int max_rounds = 4;  // smoother + correction rounds after the first correction; ≥ 0
  // After each round's correction, every corrected frame's change is ramped in and out over this
  // long on either side (raised cosine; a frame keeps at least its own correction), then the frames
  // the ramps left penetrating are corrected again. Avoids correction spikes (jerk). Seconds, ≥ 0.
  double correction_spread_s = 0.02;

  // Refuse a take whose finger bone lengths differ from the database's by more than this fraction
  // (of the database's length) and more than rig_tolerance_min_m. In [0, 10].
  double rig_tolerance = 0.1;
  double rig_tolerance_min_m = 0.002;

  absl::Status Validate() const;
};

// What was chosen for one input segment.
struct SegmentChoice {
  Segment input;                 // frames and collider of the input segment
  std::string collider_class;    // "" for a free segment
  bool class_has_variants = false;
  int candidates = 0;            // size of the layer
  int db_segment = -1;           // chosen DatabaseContents::segments index
  double segment_cost = 0;       // its exact segment cost
  double transition_cost = 0;    // from the previous segment's choice (0 for the first)
  double nearest_cost = 0;       // the cheapest segment cost of the layer
};

struct HandSynthesis {
  int take_hand = 0;  // index into Take::hands
  Side side = Side::kRight;
  int num_joints = 0;  // J, the finger joints (chains thumb … pinky, base → last)
  std::vector<int> joints;            // their joint indices in the hand's motion
  std::vector<SegmentChoice> segments;
  double path_cost = 0;
  std::vector<Quat> rotations;  // F × J output local rotations
  // Deepest finger-capsule penetration per frame (metres) of the combined motion before step 7 and
  // of the output.
  std::vector<double> depth_before, depth_after;
  int frames_corrected = 0;  // frames step 7 changed
  int rounds = 0;            // smoother + correction rounds run
  int fallbacks = 0;         // (frame, finger) corrections restarted from a fallback pose
};

struct SynthesisTimes {  // seconds
  double prepare = 0;    // rig checks, input fingers replaced by the mean pose
  double segment = 0;
  double search = 0;     // features + kNN
  double cost = 0;       // exact re-ranking (and query-time correction)
  double graph = 0;      // transition costs + shortest path
  double combine = 0;
  double correct = 0;
  double smooth = 0;
  double write = 0;      // rotations into the output motions' channels
  double total = 0;
};

// The stage times as JSON ({"prepare": s, …, "total": s}), as the report, eval and bench print them.
nlohmann::json SynthesisTimesJson(const SynthesisTimes& times);

struct SynthesisResult {
  // One per take motion (Take::motions order): the input with every hand's finger channels
  // written; every other channel unchanged.
  std::vector<Motion> motions;
  std::vector<HandSynthesis> hands;
  SynthesisTimes times;
  // The JSON report: segments, chosen candidates (take, frames), costs, penetration before/after,
  // time per stage.
  std::string ReportJson(const Take& take, const Database& db) const;
};

class Synthesizer {
 public:
  static absl::StatusOr<std::shared_ptr<const Synthesizer>> Create(
      std::shared_ptr<const Database> db, const SynthesisOptions& options = {});

  // Synthesizes every hand of the take. `progress(stage, fraction)` is called now and then.
  // `cancelled` (optional) is polled between stages and every 64 frames of step 7's passes; once it
  // returns true, Run returns CANCELLED (the service maps deadlines and client cancellation to it).
  absl::StatusOr<SynthesisResult> Run(
      const Take& take, const std::function<void(const char*, double)>& progress = {},
      const std::function<bool()>& cancelled = {}) const;

  // Baseline: the database's mean hand pose held still (rig checks as in Run).
  absl::StatusOr<SynthesisResult> HoldMeanPose(const Take& take) const;

  // The effective options (database parameters filled in).
  const SynthesisOptions& options() const { return options_; }
  const Database& database() const { return *db_; }
  // Mean local rotation per finger joint of a side (J quaternions), empty when absent.
  const std::vector<Quat>& mean_pose(Side side) const { return mean_pose_[static_cast<int>(side)]; }

  // Checks that the take's hand rig matches the database's (see SynthesisOptions::rig_tolerance).
  absl::Status CheckRig(const Take& take, int hand) const;

 private:
  Synthesizer() = default;
  std::shared_ptr<const Database> db_;
  SynthesisOptions options_;
  std::array<std::vector<Quat>, 2> mean_pose_;
};

// One-shot convenience: Create + Run.
absl::StatusOr<SynthesisResult> Synthesize(std::shared_ptr<const Database> db, const Take& take,
                                           const SynthesisOptions& options = {});

}  // namespace fingersynth::synth
