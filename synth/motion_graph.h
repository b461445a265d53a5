// The costs and the motion graph of synthesis (steps 3–5 of the pipeline, ../shared/DESIGN.md).
//
// Segment cost (Bitan et al. 2016): for an input segment of n frames and a database candidate of m
// frames, the candidate is time-normalised to n frames (frame i of the input ↔ database position
// i (m−1)/(n−1), positions interpolated, rotations slerped, the per-frame correction magnitude
// interpolated) and
//   C = (1/n) Σ_t ( w_p ‖P_t^I − P_t^D‖ + w_r ‖R_t^I − R_t^D‖_F + w_c Σ_j ‖R*_{t,j} − R_{t,j}‖ ),
// the wrist poses being in their segments' reference frames (index/features.h).
//
// Motion graph: one layer per input segment, each with its candidates and their segment costs;
// edges between consecutive layers carry a transition cost. The chosen sequence minimises the sum
// of all segment and transition costs: dynamic programming over the layers, O(Σ k_l k_{l+1}).
#pragma once

#include <functional>
#include <span>
#include <vector>

#include "core/status.h"
#include "index/features.h"
#include "synth/weights.h"

namespace fingersynth::synth {

// `change` (optional: empty = no correction term) holds the candidate's per-frame correction
// magnitude, one value per frame of `candidate`. Both trajectories need ≥ 1 frame.
double SegmentCost(const WristTrajectory& input, const WristTrajectory& candidate,
                   std::span<const float> change, const CostWeights& weights);

// The geometry term of the segment cost (goes past Bitan et al.): the surface around the hand as
// the contact sensors see it (core/contact.h; fixed in the wrist frame), the input's against the
// candidate's captured ones. `input` holds the input's sensors at the frames `at` of its n-frame
// segment (q values each, in that order); `candidate` the candidate's m frames of q values. Each
// sampled frame is time-normalised as above (sensor values interpolated) and the term is the mean
// over the samples of the root-mean-square sensor difference (metres); the segment cost adds it
// times w_g. 0 without samples.
double SensorDifference(std::span<const float> input, std::span<const int> at, int n,
                        std::span<const float> candidate, int m, int q);

// Transition cost between consecutive candidates (step 4): the finger pose and angular velocity of
// the first candidate at its last frame against the second's at its first frame, both after time
// warping to their input segments:
//   T = f · ( w_pose · (1/J) Σ_j ‖R^a_j − R^b_j‖_F + w_vel · (1/J) Σ_j ‖ω^a_j − ω^b_j‖ ),
// f = consecutive_factor when the second candidate directly follows the first in the database (same
// take and hand: the capture itself joins them), else 1.

// Finger state at one end of a time-warped candidate: per joint, local rotation and angular
// velocity (rad/s, in the joint's local frame, i.e. log(R_t⁻¹ R_{t+1}) / dt).
struct JoinState {
  std::vector<Quat> rotations;
  std::vector<Vec3> velocities;
};

// Both states need the same number (≥ 1) of joints.
double TransitionCost(const JoinState& end_of_previous, const JoinState& start_of_next,
                      bool consecutive, const TransitionWeights& weights);

struct GraphPath {
  std::vector<int> choice;  // per layer, the index of the chosen candidate
  double cost = 0;          // total: segment costs + transition costs
  // through[l][i]: cost of the cheapest complete path that passes through candidate i of layer l
  // (the min-marginal; through[l][choice[l]] == cost). Ranks a layer's candidates by how well they
  // fit the whole sequence, not only their own segment.
  std::vector<std::vector<double>> through;
};

// `unary[l][i]`: segment cost of candidate i of layer l (every layer needs ≥ 1 candidate);
// `transition(l, i, j)`: cost of going from candidate i of layer l−1 to candidate j of layer l
// (l ≥ 1). Ties go to the lower candidate index (deterministic). InvalidArgument for an empty
// layer or a non-finite cost.
absl::StatusOr<GraphPath> ShortestPath(const std::vector<std::vector<double>>& unary,
                                       const std::function<double(int, int, int)>& transition);

}  // namespace fingersynth::synth
