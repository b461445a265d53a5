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
// Confidence, per frame: how far each layer's nearest kNN distance lies above the
// confidence_quantile q0 of the database's own leave-one-take-out nearest-neighbour distances,
// (q − q0) / (1 − q0) clamped to [0, 1] (0 where the layers carry no quantile: confidence off),
// the steps between layers ramped by a centred moving average over blend_s.
std::vector<double> ConfidenceRamp(const HandContext& ctx, const CandidateLayers& layers,
                                   int frames);
// Per-frame lean amounts: lean_to_mean + confidence_lean × the confidence ramp, in [0, 1].
std::vector<double> LeanAmounts(const HandContext& ctx, const CandidateLayers& layers, int frames);
// Per-frame weights of the ensemble with frame retrieval: per interaction layer (and free layer
// with frame_ensemble_free) frame_ensemble + confidence_frames × its confidence value, 0 on the
// others, the steps between layers ramped over blend_s; in [0, 1].
std::vector<double> EnsembleAmounts(const HandContext& ctx, const CandidateLayers& layers,
                                    int frames);
// The ensemble: each frame's rotations slerped toward `frames`' (the nearest_frame retrieval of
// the same input, synth/frame_stage.h) by that frame's amount, per joint.
void BlendTowardFrames(const std::vector<double>& amounts, const Track& frames, Track* track);
// The mean pose on every frame.
CombinedMotion HoldMeanPose(const HandContext& ctx);

}  // namespace fingersynth::synth
