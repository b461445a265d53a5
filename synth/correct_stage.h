// Step 7, the final correction against the real input geometry: every collider of the take except
// those attached to the hand itself (objects, the body, the other hand).
//
// CorrectionChoice::kCorrect: collision correction (core/correction.h push-outs, or shrinking
// toward the mean pose with shrink_steps), an RTS smoother, then correction of the frames the
// smoother pushed back in with the corrections ramped in and out (correction_spread_s), repeated
// until no finger capsule penetrates deeper than max_penetration_m (or max_rounds). Fingers the
// push-out cannot clear restart from fallback poses (the previous frame, the mean pose, flat).
// kMeasureOnly: the smoother, then the penetration measured. kNone: the combined motion as it is.
//
// Frames where no finger can reach a collider (each finger's reach sphere misses every collider's
// bounding box) are skipped: they can never penetrate.
#pragma once

#include "absl/status/statusor.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

// Fills ws->frames (FrameGeometry) for the hand: which frames a finger can reach a collider on,
// and there the placed colliders and each finger's chain base. CorrectMotion calls it; contact
// transfer, which runs after it on the same workspace, reuses the result.
void ComputeFrameGeometry(const HandContext& ctx, Workspace* ws);

absl::StatusOr<CorrectedMotion> CorrectMotion(const HandContext& ctx, CombinedMotion combined,
                                              Workspace* ws);

}  // namespace fingersynth::synth
