// The options of a synthesis run (one struct; every field documented with its unit, default and
// range, validated by Validate()). synth/option_table.h declares each scalar field once more as
// data — name, unit, range, flag, help — from which the command-line flags, the range checks, the
// report's JSON and the wire protocol's fields are made; tests check the table covers the struct.
#pragma once

#include <optional>
#include <string>

#include "core/correction.h"
#include "core/hand_model.h"
#include "core/segmentation.h"
#include "core/smoothing.h"
#include "synth/weights.h"

namespace fingersynth::synth {

struct SynthesisOptions {
  // Step 1 and 7 parameters. Unset: the database's own (the parameters it was built with, stored in
  // the file), so that input and database are segmented and corrected alike.
  std::optional<SegmentationOptions> segmentation;
  std::optional<CorrectionOptions> correction;
  std::optional<HandModelOptions> hand_model;
  // The method: a choice per stage (synth/method.h lists them): "full", "nearest", "jhs12", …
  std::string method = "full";

  int search_k = 32;  // candidates per input segment from the kNN index; in [1, Database::kMaxK]
  int keep_k = 12;    // candidates kept after exact re-ranking (the motion-graph layer); ≥ 1
                      // (the unknown-class correction term is measured on the probe_k)
  CostWeights cost;
  // Geometry check of the re-ranked candidates (goes past Bitan et al., whose correction term only
  // knows the canonical mesh at the database's own wrist pose): each candidate's fingers, warped
  // onto the input segment, are placed on the input's wrist at penetration_probes evenly spaced
  // frames and their deepest finger-capsule penetration into the input's actual colliders is
  // measured; penetration_weight × the mean depth (metres) is the added cost; 0: off.
  double penetration_weight = 100.0;  // ≥ 0
  int penetration_probes = 3;         // ≥ 1
  int probe_k = 32;  // candidates checked (the cheapest by segment cost); in [1, search_k]
  TransitionWeights transition;
  // Query-time correction of candidates for classes without variants: every this many frames.
  int query_correction_stride = 4;  // ≥ 1
  // The geometry term of the segment cost (CostWeights::geometry > 0): the input's contact
  // sensors at this many evenly spaced frames of each interaction segment. ≥ 1.
  int geometry_samples = 5;
  // The query-time correction cost answers capsule queries from the colliders' distance grids
  // (CapsuleQueryOptions::approximate, normals from the grid's gradient) where they have one: an
  // estimate for ranking, several times faster than the exact tree. true: exact queries, as the
  // output's own correction (step 7) always uses.
  bool query_correction_exact = false;
  // The estimate runs the variants' push-out correction (CorrectionOptions) with at most
  // query_correction_passes push-outs per finger and, unless query_correction_opening, without its
  // opening fallback: a ranking estimate, ~3× cheaper than the whole correction at the same pooled
  // angle error on the unseen-class leave-one-out (docs/performance.md). In [1, 100].
  int query_correction_passes = 2;
  bool query_correction_opening = false;
  // Screening capsule queries (the penetration probes and the estimate above): axis samples and
  // golden-section refinement steps per capsule (CapsuleQueryOptions::samples, refine_steps).
  int screening_capsule_samples = 3;  // in [2, 1000]
  int screening_refine_steps = 0;     // in [0, 200]
  double blend_s = 0.1;               // length of the blend at each join (seconds); ≥ 0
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

  // Step 6 leans the combined motion toward the database's mean pose by this much, keeping the
  // motion around a lean_window_s windowed mean (synth/combine_stage.h LeanTowardMean). In [0, 1].
  double lean_to_mean = 0.0;
  double lean_window_s = 0.5;  // in [0, 10]
  // Confidence: segments whose nearest database candidate is farther than this quantile of the
  // database's own leave-one-take-out nearest-neighbour distances lean further toward the mean
  // pose, by up to confidence_lean at the farthest (synth/combine_stage.h LeanAmounts). 0: off.
  double confidence_lean = 0.0;      // in [0, 1]
  double confidence_quantile = 0.5;  // in [0, 1)
  // The nearest_frame baseline (synth/frame_stage.h): database frames averaged per input frame, and
  // how far their average is slerped toward the database's mean pose (0: not at all, 1: the mean
  // pose). Other methods ignore both.
  int nearest_frame_k = 32;          // in [1, 4096]
  double nearest_frame_blend = 0.5;  // in [0, 1]
  // The frames are searched this far apart (seconds; rounded to whole frames, at least every
  // frame) and each segment's last; the frames between slerp between them. In [0, 1].
  double nearest_frame_step_s = 1.0 / 30;
  // An interaction segment searches the frames of its collider class when the database holds some
  // (a grasp of a ball is matched to grasps of balls, not to taps on a table in the same pose
  // relative to the wrist); with this, every interaction frame whatever its class.
  bool nearest_frame_any_class = false;
  // Methods with EnsembleChoice::kFrames (full and its ablations) slerp their combined motion, per
  // frame and joint, this far toward the nearest_frame baseline's frames (the two retrievals'
  // errors are partly independent, so their blend is nearer the capture than either; 0: off, the
  // frame retrieval is then not run). In [0, 1]. confidence_frames adds up to that much more where
  // the segment candidates are far from the input (the confidence ramp of confidence_lean; 0: off).
  // Only interaction segments are blended unless frame_ensemble_free: there the frame retrieval
  // matches the collider's pose relative to the wrist, which says much about a grasp; in free
  // segments it matches the wrist's pose in the body's heading frame, which says little about a
  // gesture. 0.5: what 7 of the 8 folds of the nested selections chose (docs/quality.md).
  double frame_ensemble = 0.5;     // in [0, 1]
  double confidence_frames = 0.0;  // in [0, 1]
  bool frame_ensemble_free = false;

  // Contact transfer (synth/contact_stage.h; methods with ContactChoice::kTransfer). A database
  // fingertip touched its object when its clearance was within contact_distance_m (the evaluation's
  // contact threshold, synth/metrics.h); an output finger is in contact where at least contact_vote
  // of the combined candidates touched, ramped over contact_ramp_s on either side; it is closed or
  // opened along its curl path (at most contact_max_curl_rad per joint) until its tip is within
  // contact_target_m of the input's surface, when that surface is within contact_reach_m.
  // Which evidence puts a finger in contact ("a+b": either): "votes" (at least contact_vote of the
  // combined candidates touched their own object), "sensors" (at least contact_vote of the
  // contact_sensor_k database frames nearest in contact sensors — the input's surface around the
  // hand, core/contact.h — touched theirs), "proximity" (the output fingertip within
  // contact_proximity_m of the input's surface).
  std::string contact_evidence = "proximity";
  int contact_sensor_k = 16;          // in [1, 4096]
  double contact_proximity_m = 0.01;  // in [0, 0.5]
  double contact_distance_m = 0.005;  // in [0, 0.1]
  double contact_vote = 0.5;          // in (0, 1]
  double contact_ramp_s = 0.1;        // in [0, 10]
  // The closings are smoothed over this long (seconds; in [0, 10]) without letting any frame
  // close further than its own first touch (synth/contact_stage.h).
  double contact_smoothing_s = 0.1;
  double contact_reach_m = 0.02;                 // in (0, 0.5]
  double contact_target_m = 0.001;               // in [0, contact_reach_m)
  double contact_max_curl_rad = 45 * kDegToRad;  // in (0, π]

  bool smooth = true;  // step 7's RTS smoother
  RtsOptions smoother;
  // Step 7 ends when no frame's deepest finger-capsule penetration exceeds this (metres); > 0. The
  // correction itself pushes capsules out to CorrectionOptions::tolerance_m (smaller).
  double max_penetration_m = 0.001;
  // Step 7's correction pushes penetrating capsules out until they are at most this deep (metres;
  // overrides correction->tolerance_m there); in [0, max_penetration_m).
  double final_tolerance_m = 0.0005;
  // Golden-section refinement steps of step 7's capsule queries (CapsuleQueryOptions; the
  // database's own correction parameters keep theirs). Fewer is faster; the deepest point along
  // each bone is then located less precisely (2 and 3 measure the same quality on both evaluations,
  // 2 is 3 % cheaper; docs/performance.md). In [0, 200].
  int final_refine_steps = 2;
  // Step 7 first tries to clear a penetrating finger by moving it toward the database's mean pose
  // (bisection with this many steps on slerp(R, mean, s), when the mean pose itself is clear):
  // the corrected finger ends at the surface, as close to the most typical pose as the contact
  // allows. Otherwise (or with 0) the push-out correction of core/correction.h. In [0, 64].
  int shrink_steps = 0;
  // How step 7 moves a penetrating finger out (core/correction.h CorrectionSolver): "least_change"
  // (the nearest pose in the limited joint angles that clears, core/least_change.h) or "push_out"
  // (greedy FABRIK push-outs of the deepest capsule). The database's own variants keep the solver
  // they were built with.
  std::string final_solver = "least_change";
  int max_rounds = 4;  // smoother + correction rounds after the first correction; ≥ 0
  // After each round's correction, every corrected frame's change is ramped in and out over this
  // long on either side (raised cosine; a frame keeps at least its own correction), then the frames
  // the ramps left penetrating are corrected again. Avoids correction spikes (jerk). Seconds, ≥ 0.
  double correction_spread_s = 0.02;

  // Refuse a take whose finger bone lengths differ from the database's, scaled by the hand's
  // overall scale s (the take's bone lengths summed ÷ the database's), by more than this fraction
  // (of the scaled length) and more than rig_tolerance_min_m. In [0, 10]. A hand that is the
  // database's rig uniformly scaled (a smaller or larger person, a grafted hand) takes the
  // database's local finger rotations as they are: the same rest frames, the same motion.
  double rig_tolerance = 0.1;
  double rig_tolerance_min_m = 0.002;
  // Largest overall scale s (and smallest 1/s) of the take's hand against the database's; 1
  // compares unscaled lengths. In [1, 10].
  double rig_scale_limit = 1.6;
  // A hand the checks above refuse (other bone lengths, other joints per chain, another scale) is
  // retargeted: "on" synthesizes it on the database's rig grafted onto its wrist at its own hand's
  // size and frame (core/graft.h MeasureHand), carries the result onto its own rig (core/
  // retarget.h) and runs step 7 again there with its own capsules. "off" keeps the refusal.
  std::string retarget = "on";
  // The retargeting fingertip pass: the fraction of the way each of the take's fingertips moves
  // toward the database rig's (core/retarget.h RetargetOptions::tip_weight). In [0, 1].
  double retarget_tip_weight = 1.0;
  // … and its IK restarts after a stall (core/ik.h IkOptions::max_restarts; core/retarget.h
  // RetargetOptions::ik says what they cost and buy). In [0, 10].
  int retarget_ik_restarts = 3;

  // Signed-distance grid cell of the take's collider meshes (metres; 0 = exact tree queries only).
  // Read by whoever builds the take's collider geometry — the command line's take loader, the
  // server's mesh cache — not by the engine itself. In [0, 1].
  double collider_grid_cell_m = 0.002;

  absl::Status Validate() const;
};

}  // namespace fingersynth::synth
