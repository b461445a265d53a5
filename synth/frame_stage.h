// Step 3–6 of the nearest_frame baseline (RetrievalChoice::kNearestFrames): retrieval frame by
// frame instead of segment by segment. Per input frame, the k database frames of the same hand and
// kind (interaction / free, from step 1's segments; an interaction segment's own collider class
// when the database holds frames of it, unless nearest_frame_any_class) nearest in the pose of the
// reference frame relative to the wrist — the collider's for an interaction segment, the body's
// heading frame for a free one, as index/features.h defines them — are found by exact search; their
// captured finger rotations are averaged (per joint, hemisphere-aligned quaternion mean) and
// slerped toward the database's mean pose by SynthesisOptions::nearest_frame_blend. Only every
// nearest_frame_step_s (rounded to frames) and each segment's last frame are searched; the frames
// between slerp between their searched neighbours (the exact search dominates the cost; 1/30 s is
// 4× cheaper at 120 fps). Step 7 then runs as for every method. The full method's ensemble
// (frame_ensemble, synth/ combine_stage.h) blends toward the same frames.
//
// Pose distance: the reference frame in the wrist's frame, (R, p) = (Rwᵀ, −Rwᵀ pw) for the wrist
// pose (Rw, pw) in the reference frame, as the 12-vector [w_p p, w_r vec(R)] with the database's
// feature weights (FeatureSpec::position_weight, rotation_weight): squared distance
// w_p² ‖Δp‖² + w_r² ‖ΔR‖_F², the per-pose term of the segment features.
//
// The frame indexes (exact kd-trees over the database frames' pose features, per kind and per
// collider class) cost O(database frames) to build — 0.6 s per hand and group at 3e6 frames — so
// each is built when first needed and kept by the Synthesizer (FrameIndexCache): a server pays
// it once, a one-shot command for the groups its take uses.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <utility>

#include "absl/status/statusor.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

inline constexpr int kFramePoseFeatureDim = 12;

// The 12 floats of a wrist pose (position, rotation) given in its reference frame.
void FramePoseFeature(const Vec3& wrist_position, const Quat& wrist_rotation, double w_p,
                      double w_r, float* out);

struct FrameIndex;  // frame_stage.cc

// The frame indexes of a database, per hand and frame group (free frames, interaction frames, the
// interaction frames of one collider class), each built when a call first needs it and then shared
// by every call (thread-safe: a second caller waits for the first one's build).
class FrameIndexCache {
 public:
  FrameIndexCache();
  ~FrameIndexCache();
  // Group −1: free frames; −2: interaction frames; c ≥ 0: interaction frames of class c; of
  // `hand` of `db` (the cache is for one database).
  absl::StatusOr<const FrameIndex*> Get(const Database& db, const DbHand& hand, int group) const;
  // Builds every group of every present hand (a server does this before it reports SERVING).
  absl::Status BuildAll(const Database& db) const;

 private:
  mutable std::mutex mu_;
  mutable std::map<std::pair<const DbHand*, int>, std::unique_ptr<FrameIndex>> built_;
};

absl::StatusOr<CombinedMotion> NearestFrames(const HandContext& ctx, const InputSegments& segments,
                                             Workspace* ws);

}  // namespace fingersynth::synth
