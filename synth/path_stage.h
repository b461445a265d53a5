// Steps 4–5, the path: one candidate per layer. PathChoice::kMotionGraph scores every transition
// between consecutive layers' candidates (finger pose and velocity at the join, cheaper when the
// two were consecutive in the database; synth/motion_graph.h) and takes the shortest path through
// the layers; PathChoice::kCheapest takes each layer's cheapest candidate alone (no transitions).
#pragma once

#include "absl/status/statusor.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

absl::StatusOr<Path> ChoosePath(const HandContext& ctx, const CandidateLayers& layers);

}  // namespace fingersynth::synth
