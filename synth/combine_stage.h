// Step 6, combination: each chosen candidate's finger rotations (the variant R* of the input class
// when there is one, else the captured R) are time-warped onto their input segment; with
// CombinationChoice::kAverage they are averaged with the layer's next best average_candidates − 1
// (ranked by Path::rank: segment cost, or the graph's min-marginals with average_by_path; equal
// weights, per-joint quaternion mean). Joins are blended by spreading the jump over blend_s on both
// sides (smoothstep). RetrievalChoice::kMeanPose holds the database's mean pose instead.
#pragma once

#include "synth/stage_types.h"

namespace fingersynth::synth {

CombinedMotion CombineCandidates(const HandContext& ctx, const CandidateLayers& layers,
                                 const Path& path, Workspace* ws);
// The mean pose on every frame.
CombinedMotion HoldMeanPose(const HandContext& ctx);

}  // namespace fingersynth::synth
