// Segmentation primitives (step 1 of the pipeline): the proximity of a hand to the colliders,
// hysteresis intervals of interaction, and splitting at wrist-speed minima into segments of bounded
// length.
//
// Proximity d(t) of a hand to a collider is the smallest clearance (signed distance to the surface
// minus the capsule radius; negative when penetrating) over sample points of the hand's finger
// capsules (each joint, each bone's midpoint, each fingertip). A frame is an interaction frame when
// d falls below enter_m, and stays one until d rises above exit_m (hysteresis), for at least
// min_interaction_s. Colliders attached to the hand's own joints are ignored for that hand.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "core/hand_model.h"
#include "core/take.h"

namespace fingersynth {

struct ProximityOptions {
  // Colliders whose bounding box is farther than this from a hand sample are not queried exactly;
  // their distance is then the (smaller, lower-bound) distance to the box. Must exceed the exit
  // threshold. Metres.
  double cull_distance_m = 0.08;
  // SegmentHand computes the signal exactly everywhere (as ComputeProximity without decision
  // thresholds does) instead of only where the hysteresis thresholds or the nearest collider
  // depend on it. The intervals are the same either way; this costs the exact queries.
  bool exact_signal = false;
  absl::Status Validate() const;
};

struct ProximitySignal {
  // frames × colliders: clearance of the hand to each collider (metres; +inf for ignored
  // colliders).
  Eigen::MatrixXd per_collider;
  std::vector<double> distance;  // per frame, the smallest over colliders (+inf with none)
  std::vector<int> nearest;      // per frame, the collider achieving it (-1 with none)
};

// `hand` indexes take.hands; `model` is that hand's HandModel.
//
// Without `decisions` the signal is exact within cull_distance_m (a distance grid only prunes
// exact queries that cannot lower the minimum). With decision thresholds (SegmentHand passes the
// hysteresis's enter_m and exit_m), a frame whose grid bounds [lower, upper] of d(t) (the grid's
// value ∓ its error bound per sample; the box distance below) contain no threshold and leave only
// one collider that can be the nearest takes the grid's estimate (within those bounds) without
// any exact query: every comparison HysteresisIntervals makes — d against each threshold, the
// nearest collider — comes out as for the exact signal. The other frames are exact.
ProximitySignal ComputeProximity(const Take& take, int hand, const HandModel& model,
                                 const ProximityOptions& options = {},
                                 std::span<const double> decisions = {});

struct Interval {
  int begin = 0, end = 0;  // frames [begin, end)
  int collider = -1;       // the collider most often nearest inside the interval (-1: free)
  int length() const { return end - begin; }
};

struct HysteresisOptions {
  double enter_m = 0.012;  // enter an interaction when proximity drops below this (metres)
  double exit_m = 0.025;   // leave it when proximity rises above this (metres); ≥ enter_m
  int min_frames = 12;     // shorter interactions are dropped
  int merge_gap_frames =
      12;  // interactions with the same collider separated by fewer frames are merged
  absl::Status Validate() const;
};

// Interaction intervals of a proximity signal (sorted, disjoint).
std::vector<Interval> HysteresisIntervals(const ProximitySignal& signal,
                                          const HysteresisOptions& options);

// Linear wrist speed (m/s) per frame by central differences, smoothed by a centred moving average
// of `window_frames` (odd; 1 = none).
std::vector<double> WristSpeed(const Motion& motion, int wrist_joint, int window_frames);

// Cut points strictly inside [begin, end) that split it at local minima of `speed` into pieces of
// at least min_len and at most max_len frames (when the interval is shorter than min_len, no cut).
// Deterministic.
std::vector<int> SplitAtSpeedMinima(std::span<const double> speed, int begin, int end, int min_len,
                                    int max_len);

struct SegmentationOptions {
  ProximityOptions proximity;
  HysteresisOptions hysteresis;     // frame counts of this field are ignored: the _s fields rule
  double min_interaction_s = 0.1;   // shortest interaction kept (seconds)
  double merge_gap_s = 0.1;         // merge interactions separated by less (seconds)
  double min_segment_s = 0.25;      // shortest segment after speed splitting (seconds)
  double max_segment_s = 1.0;       // longest segment (seconds)
  double speed_smoothing_s = 0.05;  // moving-average window for wrist speed (seconds)
  // When false, contact is ignored and the whole take is split by wrist speed only (JHS12).
  bool use_interactions = true;
  absl::Status Validate() const;
};

struct Segment {
  int begin = 0, end = 0;  // frames [begin, end)
  int collider = -1;       // index into take.colliders; -1 for a free (gesture) segment
  int length() const { return end - begin; }
  bool interaction() const { return collider >= 0; }
};

// Interaction and free segments covering the whole take for one hand, in order.
absl::StatusOr<std::vector<Segment>> SegmentHand(const Take& take, int hand, const HandModel& model,
                                                 const SegmentationOptions& options = {});

}  // namespace fingersynth
