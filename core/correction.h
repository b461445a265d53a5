// Collision correction of one hand pose (steps 2 and 7 of the pipeline).
//
// Each finger is checked bone by bone against the colliders (capsule queries). While some capsule
// penetrates deeper than the tolerance, the deepest one is pushed out: its deepest axis point is
// given a target on the surface along the outward normal at exactly the capsule's radius (plus
// contact_margin_m), and FABRIK (with the joint limits) moves that very point there, on the
// sub-chain that ends at it, so only the joints at and before the bone bend. The target sits at
// contact distance, so a finger that was touching stays in contact rather than being thrown clear.
// Joints distal to the bone keep their local rotations.
//
// When the greedy push-outs stall (a finger wrapped around an object against its joint limits), the
// finger is instead opened from its original pose just far enough to clear the surface (bisection),
// which also ends in contact.
//
// Returned per finger joint: the corrected local rotations R*, the change ‖R* − R‖ (Frobenius norm
// of the rotation-matrix difference, as in the segment cost of Bitan et al. 2016) and the
// penetration before/after.
#pragma once

#include <array>
#include <functional>
#include <span>
#include <vector>

#include "core/collider_geometry.h"
#include "core/hand_model.h"
#include "core/ik.h"
#include "core/least_change.h"
#include "core/take.h"

namespace fingersynth {

// How a penetrating finger is moved out (both end at contact distance; see the file comment and
// core/least_change.h).
enum class CorrectionSolver {
  kPushOut,      // greedy: the deepest capsule pushed out by FABRIK on the shortest sub-chain
  kLeastChange,  // the pose nearest the original in the limited joint angles that clears
};

struct CorrectionOptions {
  CorrectionSolver solver = CorrectionSolver::kPushOut;
  LeastChangeOptions least_change;  // used by kLeastChange
  double tolerance_m = 0.0005;      // penetrations up to this depth are accepted (metres); ≥ 0
  double contact_margin_m =
      0.0002;  // pushed-out capsules end this far outside the surface (metres); ≥ 0
  int max_passes_per_finger = 12;  // push-out steps per finger before giving up; ≥ 1
  // The proximal part of each finger's first bone lies in the palm and cannot be moved by the
  // finger's own joints; this fraction of the first bone (from its base) is neither corrected nor
  // counted. [0, 1).
  double palm_fraction_of_first_bone = 0.3;
  // A push-out bends the penetrating bone's own joint first and adds proximal joints only while the
  // finger's deepest penetration stays above accept_ratio × its depth before the step. (0, 1].
  // The default 1 adds them only when the own joint makes no progress at all (later passes finish
  // the job): the smallest change of pose, and on the ManipNet leave-one-take-out evaluation the
  // lowest angle error (13.44° vs 13.62° at 0.5; docs/quality.md).
  double accept_ratio = 1.0;
  // When the push-outs leave the finger deeper than the tolerance, the finger is opened from its
  // original pose (flexion scaled toward flat) by bisection with this many steps; 0 disables the
  // fallback.
  int opening_steps = 16;
  // The push-out's IK. A one- to three-joint sub-chain usually cannot reach its 3-D target exactly
  // and each candidate is judged by the penetration it leaves, so the IK's restarts (which chase
  // an exact solution) are off: they cost ~4.5× the iterations and do not change what clears.
  IkOptions ik = {.max_restarts = 0};
  CapsuleQueryOptions capsule;
  absl::Status Validate() const;
};

// A collider placed in the world at the frame being corrected.
struct PlacedCollider {
  const ColliderGeometry* geometry = nullptr;  // not owned; outlives the PlacedCollider
  Iso3 pose = Iso3::Identity();                // shape → world
  Iso3 inverse = Iso3::Identity();             // world → shape
  static PlacedCollider At(const ColliderGeometry* g, const Iso3& pose) {
    return {g, pose, pose.inverse()};
  }
};

// Deepest penetration of a capsule into any of the colliders (world frame); depth 0 if none.
struct WorldPenetration {
  double depth = 0;
  int collider = -1;
  double s = 0;
  Vec3 axis_point = Vec3::Zero();
  Vec3 normal = Vec3::UnitZ();  // world, outward
  Vec3 surface = Vec3::Zero();  // world
};
WorldPenetration DeepestPenetration(const Capsule& capsule,
                                    std::span<const PlacedCollider> colliders,
                                    const CapsuleQueryOptions& options);

struct FingerCorrection {
  std::vector<Quat> rotations;               // corrected local rotations, base → last joint
  std::vector<double> change;                // per joint ‖R* − R‖ (Frobenius)
  double depth_before = 0, depth_after = 0;  // deepest capsule penetration of this finger (metres)
  int passes = 0;
  int ik_iterations = 0;
};

struct HandCorrection {
  std::array<FingerCorrection, kNumFingers> fingers;
  double depth_before = 0, depth_after = 0;  // over all fingers (metres)
  double magnitude = 0;                      // Σ over joints of ‖R* − R‖
  bool changed = false;
};

// Frobenius norm of the difference of two rotation matrices: 2√2 |sin(θ/2)| for relative angle θ.
double RotationDifferenceNorm(const Quat& a, const Quat& b);

// Corrects the hand of `model` whose current global joint transforms are `globals` (the whole
// skeleton of the hand's motion at one frame); the local rotations are read from `motion` at
// `frame`.
HandCorrection CorrectHandPose(const HandModel& model, const Motion& motion, int frame,
                               const std::vector<Iso3>& globals,
                               std::span<const PlacedCollider> colliders,
                               const CorrectionOptions& options = {});

// The same for one finger given its base frame and local rotations.
FingerCorrection CorrectFinger(const HandModel& model, int finger, const Iso3& base,
                               const std::vector<Quat>& rotations,
                               std::span<const PlacedCollider> colliders,
                               const CorrectionOptions& options = {});
// The same into *out (every field overwritten), reusing its vectors' capacity: a finger that needs
// no correction (the common case) then allocates nothing. `rotations` must not alias out's.
void CorrectFinger(const HandModel& model, int finger, const Iso3& base,
                   const std::vector<Quat>& rotations, std::span<const PlacedCollider> colliders,
                   const CorrectionOptions& options, FingerCorrection* out);

// Colliders of a take placed at a frame, for one hand: every collider except those attached to the
// hand's own joints.
std::vector<PlacedCollider> PlaceColliders(const Take& take, int hand, int frame);
// The same into *out (cleared first), reusing its capacity.
void PlaceColliders(const Take& take, int hand, int frame, std::vector<PlacedCollider>* out);

// Deepest finger-capsule penetration of a pose (metres), counted as the correction counts it.
double PosePenetration(const HandModel& model, const std::vector<Iso3>& globals,
                       std::span<const PlacedCollider> colliders,
                       const CorrectionOptions& options = {});

struct TrackCorrectionStats {
  int frames = 0;
  int frames_changed = 0;
  std::vector<double> depth_before;  // per frame, metres
  std::vector<double> depth_after;   // per frame, metres
  std::vector<double> magnitude;     // per frame Σ_j ‖R* − R‖
  long ik_iterations = 0;
};

// Corrects every frame of one hand of a take and writes the corrected finger rotations into `out`
// (a copy of the hand's motion; other channels untouched). `progress(frame)` is called now and then
// when given.
absl::StatusOr<TrackCorrectionStats> CorrectTakeHand(const Take& take, int hand,
                                                     const HandModel& model,
                                                     const CorrectionOptions& options, Motion* out,
                                                     const std::function<void(int)>& progress = {});

}  // namespace fingersynth
