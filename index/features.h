// Wrist-trajectory features: what the k-nearest-neighbour search compares (step 3 of the pipeline).
//
// A segment's wrist trajectory is expressed in a reference frame that makes segments comparable:
// - interaction segments: the collider's frame, re-centred on the collider mesh's bounding-box
//   centre (so that a wrist near a cup and a wrist near a mug, whose meshes have different origins,
//   are compared relative to the object), per frame (the object may move);
// - free segments: a heading-invariant frame. When the hand belongs to a body (the wrist is not the
//   root of its motion), the body root's position with the root's heading (the twist of its global
//   rotation about the up axis) at each frame; when the wrist is the root (a hand-only capture such
//   as ManipNet), the wrist's own position and heading at the segment's first frame.
//
// The feature of a segment resamples that trajectory at `samples` uniformly spaced times (linear
// interpolation of positions, slerp of rotations) and concatenates, per sample, the position
// scaled by w_p/√samples (3 values) and the rotation matrix scaled by w_r/√samples (9 values,
// column-major). The squared Euclidean distance of two features is then
//   (1/n) Σ_t ( w_p² ‖P_t − P'_t‖² + w_r² ‖R_t − R'_t‖_F² ),
// the root-mean-square counterpart of the position and orientation terms of the segment cost
// (1/n) Σ_t ( w_p ‖P_t − P'_t‖ + w_r ‖R_t − R'_t‖_F ), which it bounds within a factor √2 both
// ways; synthesis re-ranks the candidates with the exact cost on the stored per-frame trajectory.
//
// Optionally (FeatureSpec::pca_variance < 1), each index partition projects its features on the
// principal components that keep that fraction of the variance (at most max_dims of them): an
// orthonormal projection, so distances only shrink by the discarded variance.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/json_util.h"
#include "core/math.h"
#include "core/motion.h"
#include "core/status.h"
#include "core/take.h"

namespace fingersynth {

struct FeatureSpec {
  int samples = 8;                // resampled wrist poses per segment, ≥ 2
  double position_weight = 1.0;   // w_p: cost per metre of wrist position difference, ≥ 0
  double rotation_weight = 0.15;  // w_r: cost per unit Frobenius norm of rotation difference, ≥ 0
  int up_axis = 1;  // world up axis for heading frames: 0 = x, 1 = y (BVH convention), 2 = z
  // Principal components kept per index partition: the fewest that explain this fraction of the
  // variance, capped by max_dims; 1 keeps the raw features (no PCA). In (0, 1].
  double pca_variance = 0.995;
  int max_dims = 24;  // ≥ 1

  int raw_dim() const { return samples * 12; }
  absl::Status Validate() const;
  std::string ToJson() const;
  static absl::StatusOr<FeatureSpec> FromJson(std::string_view json, const std::string& name);
  // The same from a parsed object (a manifest's build.features); `context` names it in errors.
  static absl::StatusOr<FeatureSpec> FromJsonObject(const nlohmann::json& j,
                                                    const std::string& context);
};

// A wrist trajectory in its reference frame: one pose per frame.
struct WristTrajectory {
  std::vector<Vec3> positions;  // metres
  std::vector<Quat> rotations;
  int size() const { return static_cast<int>(positions.size()); }
};

// Heading frame of a rigid transform: its translation with the twist of its rotation about `up`.
Iso3 HeadingFrame(const Iso3& transform, int up_axis);

// Reference frame (reference → world) of frame t of a segment [begin, end) of a take's hand.
// `collider` indexes take.colliders for an interaction segment, -1 for a free one.
Iso3 SegmentReferenceFrame(const Take& take, int hand, int collider, int begin, int t, int up_axis);

// The wrist trajectory of frames [begin, end) in the segment's reference frame.
WristTrajectory SegmentWristTrajectory(const Take& take, int hand, int collider, int begin, int end,
                                       int up_axis);

// Raw feature (spec.raw_dim() floats) of a trajectory with ≥ 1 poses.
std::vector<float> RawFeature(const WristTrajectory& trajectory, const FeatureSpec& spec);

// A linear projection y = Bᵀ (x − mean) (identity when basis is empty).
struct FeatureProjection {
  int raw_dim = 0;
  int dim = 0;               // output dimension (raw_dim when there is no basis)
  std::vector<float> mean;   // raw_dim
  std::vector<float> basis;  // raw_dim × dim, row-major (column k = k-th principal axis)
  double kept_variance = 1;  // fraction of the training variance kept

  // Fits on rows × raw_dim features (row-major) following the spec's pca_variance / max_dims.
  static FeatureProjection Fit(const std::vector<float>& features, int rows, int raw_dim,
                               const FeatureSpec& spec);
  std::vector<float> Apply(const float* raw, int rows) const;
};

}  // namespace fingersynth
