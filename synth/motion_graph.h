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

namespace fingersynth::synth {

struct CostWeights {
  double position = 1.0;     // w_p, per metre of wrist position difference; ≥ 0
  double rotation = 0.15;    // w_r, per unit Frobenius norm of wrist rotation difference; ≥ 0
  double correction = 0.05;  // w_c, per unit of Σ_j ‖R*_j − R_j‖ of the candidate's variant; ≥ 0
  absl::Status Validate() const;
};

// `change` (optional: empty = no correction term) holds the candidate's per-frame correction
// magnitude, one value per frame of `candidate`. Both trajectories need ≥ 1 frame.
double SegmentCost(const WristTrajectory& input, const WristTrajectory& candidate,
                   std::span<const float> change, const CostWeights& weights);

struct GraphPath {
  std::vector<int> choice;  // per layer, the index of the chosen candidate
  double cost = 0;          // total: segment costs + transition costs
};

// `unary[l][i]`: segment cost of candidate i of layer l (every layer needs ≥ 1 candidate);
// `transition(l, i, j)`: cost of going from candidate i of layer l−1 to candidate j of layer l
// (l ≥ 1). Ties go to the lower candidate index (deterministic). InvalidArgument for an empty
// layer or a non-finite cost.
absl::StatusOr<GraphPath> ShortestPath(const std::vector<std::vector<double>>& unary,
                                       const std::function<double(int, int, int)>& transition);

}  // namespace fingersynth::synth
