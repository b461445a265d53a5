// Step 3, candidates: for each input segment, the database segments whose finger motion may serve.
//
// Each input segment's wrist trajectory, in its reference frame (index/features.h), queries the kNN
// index of the partition of its hand side and kind (search_k candidates); the exact segment cost
// re-ranks them (synth/motion_graph.h; for interaction segments the correction term uses the
// corrected variant of the input collider's class). A class the database has no variants for takes
// its correction term at query time, by correcting the warped candidates against the actual mesh
// every query_correction_stride frames (capsule queries from the distance grids unless
// query_correction_exact; at most query_correction_passes push-outs per finger, screening capsule
// queries). The probe_k cheapest are placed on the input's wrist at
// penetration_probes frames and their penetration into the input's real colliders is added to the
// cost (penetration_weight); the keep_k cheapest form the segment's layer. Both terms are ≥ 0, so
// the costly correction term is measured in the order of segment cost + penetration and stops as
// soon as a candidate can no longer be among the keep_k (the same layer as measuring them all).
//
// With RotationChoice::kCaptured (JHS12) candidates carry their captured rotations and the cost has
// no correction term.
#pragma once

#include "absl/status/statusor.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

absl::StatusOr<CandidateLayers> FindCandidates(const HandContext& ctx, const InputSegments& input,
                                               Workspace* ws);

}  // namespace fingersynth::synth
