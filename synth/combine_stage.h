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
// Leans a track toward the database's mean pose by `amount` ∈ [0, 1] while keeping its motion:
// each frame's rotation q_t is split into its windowed mean m_t (lean_window_s, centred) and the
// motion around it, m_t⁻¹ q_t; the mean part is slerped toward the mean pose and the motion put
// back, q_t ← slerp(m_t, mean, amount) · m_t⁻¹ q_t. With a zero window the whole pose is slerped
// (the motion shrinks with it). amount 0 leaves the track alone.
void LeanTowardMean(const HandContext& ctx, double amount, Track* track);
// The same with one amount per frame (amounts.size() == track->frames).
void LeanTowardMean(const HandContext& ctx, const std::vector<double>& amounts, Track* track);
// Per-frame lean amounts: lean_to_mean plus, with confidence_lean > 0, confidence_lean × how far
// each layer's nearest distance lies above the confidence_quantile of the database's own
// nearest-neighbour distances, (q − q0) / (1 − q0) clamped to [0, 1]; joins ramped over blend_s.
std::vector<double> LeanAmounts(const HandContext& ctx, const CandidateLayers& layers, int frames);
// The mean pose on every frame.
CombinedMotion HoldMeanPose(const HandContext& ctx);

}  // namespace fingersynth::synth
