// FABRIK inverse kinematics for one finger chain, with anatomical joint limits.
//
// A finger chain is n joints (n = 1..5) from the finger's base (MCP; CMC for the thumb) to its last
// joint, plus the fingertip. Joint i's frame is
//   F_i = F_{i-1} · Translate(offsets[i]) · Rotate(q_i),
// with F_{-1} the chain's base frame (the world transform of the first joint's parent). The tip is
// F_{n-1} · tip_offset.
//
// Joint limits are expressed on the rotation relative to the joint's reference rotation
// (identity = the skeleton's rest pose), decomposed as
//   q = reference · R(abduction_axis, β) · R(flexion_axis, α) · R(twist_axis, γ):
// - kHinge (PIP, DIP, thumb MCP/IP): α ∈ [flex_min, flex_max]; β and γ are kept from the initial
//   pose.
// - kTwoAxis (MCP, thumb CMC): α ∈ [flex_min, flex_max], β ∈ [abd_min, abd_max]; γ kept from the
//   initial pose.
// - kFree: no limit (tests and unusual rigs).
// Keeping the initial pose's remaining components means a correction changes only what it must:
// captured fingers keep their style, and the solver never snaps a 3-channel capture onto an
// idealised hinge.
//
// The solver alternates FABRIK's backward/forward passes on joint positions with a projection onto
// the limits in angle space, then rebuilds positions by forward kinematics, so bone lengths are
// preserved exactly and every returned rotation satisfies its limit.
#pragma once

#include <vector>

#include "core/math.h"
#include "core/status.h"

namespace fingersynth {

struct JointLimit {
  enum class Kind { kHinge, kTwoAxis, kFree };
  Kind kind = Kind::kHinge;
  // Orthonormal axes in the joint's own frame: flexion (bending toward the palm is positive α),
  // abduction (sideways), twist (along the bone).
  Vec3 flexion_axis = Vec3::UnitZ();
  Vec3 abduction_axis = Vec3::UnitY();
  Vec3 twist_axis = Vec3::UnitX();
  Quat reference = Quat::Identity();
  double flex_min = -10 * kDegToRad, flex_max = 100 * kDegToRad;  // radians
  double abd_min = -25 * kDegToRad, abd_max = 25 * kDegToRad;     // radians (kTwoAxis only)
};

struct FingerChainModel {
  std::vector<Vec3> offsets;       // n: joint i's translation in F_{i-1}, metres
  Vec3 tip_offset = Vec3::Zero();  // fingertip in F_{n-1}, metres
  std::vector<JointLimit> limits;  // n
  absl::Status Validate() const;
  int size() const { return static_cast<int>(offsets.size()); }
};

struct IkOptions {
  int max_iterations =
      50;  // FABRIK iterations (one backward + forward pass + projection each); ≥ 1
  double tolerance_m = 1e-4;  // stop when the tip is this close to the target (metres); > 0
  // Restarts after a stall (a local minimum or an unreachable target; see ik.cc): limit push-back,
  // then the best seeds of a coarse scan. They find the exact solution of hard reachable targets
  // and cost most of the iterations of unreachable ones. In [0, 10].
  int max_restarts = 3;
  absl::Status Validate() const;
};

struct IkResult {
  std::vector<Quat> local_rotations;  // n, each within its limit
  int iterations = 0;
  double residual_m = 0;  // distance tip → target after solving
  bool reached = false;   // residual_m ≤ tolerance_m
};

// Joint-limit angles of a local rotation: α (flexion), β (abduction), γ (twist), radians.
struct LimitAngles {
  double flex = 0, abd = 0, twist = 0;
};
LimitAngles DecomposeForLimit(const JointLimit& limit, const Quat& q);
Quat ComposeFromLimit(const JointLimit& limit, const LimitAngles& a);
// Clamps the limited components of q (the others are kept); returns q unchanged for kFree.
Quat ClampToLimit(const JointLimit& limit, const Quat& q);
bool WithinLimit(const JointLimit& limit, const Quat& q, double slack_rad = 1e-9);

// Forward kinematics of the chain: joint positions (n) and the tip (last element), world frame.
std::vector<Vec3> ChainPositions(const FingerChainModel& chain, const Iso3& base,
                                 const std::vector<Quat>& local_rotations);
// The same into *out (cleared first; empty when the sizes differ), reusing its capacity.
void ChainPositions(const FingerChainModel& chain, const Iso3& base,
                    const std::vector<Quat>& local_rotations, std::vector<Vec3>* out);

// Moves the fingertip to `target` (world). `initial` (n rotations) is the starting pose and
// supplies the components the limits keep. Initial rotations outside their limits are clamped
// first.
IkResult SolveFingerIk(const FingerChainModel& chain, const Iso3& base,
                       const std::vector<Quat>& initial, const Vec3& target,
                       const IkOptions& options = {});

// Moves joint `joint` (0..n-1) or, with joint == n, the tip, to `target`, bending the joints before
// it; the joints from `joint` on keep their local rotations. Same contract as SolveFingerIk.
IkResult SolveFingerIkForPoint(const FingerChainModel& chain, const Iso3& base,
                               const std::vector<Quat>& initial, int joint, const Vec3& target,
                               const IkOptions& options = {});

}  // namespace fingersynth
