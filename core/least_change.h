// Least-change correction of one finger: the pose closest to the given one, in the joint-limit
// angles, whose capsules do not penetrate the colliders.
//
// The unknowns are the limited angles of the finger's joints (flexion of every hinge, flexion and
// abduction of every two-axis joint; twist and the joints of kind kFree keep their values), x =
// x0 + Δ. The solve is sequential quadratic programming in a trust region:
//   1. pose the finger at x0 + Δ and ask every bone's capsule against every collider for its
//      deepest penetration; a bone that penetrates is watched from then on (so the solve cannot
//      swing back into a surface it has left);
//   2. the original pose is returned at once when it is clear;
//   3. for each watched bone and each collider within active_band_m of its capsule, the tangent
//      plane of the surface at the capsule's closest approach (axis point p, rigid in the bone's
//      frame; surface point s; outward normal n) asks n·(p(x) − s) ≥ r + contact_margin: the
//      capsule just touches the surface, so contact is kept. The planes are re-linearized at
//      every accepted point;
//   4. the planes are linearized in Δ (forward differences of the forward kinematics) and the
//      quadratic programme
//        min ½ Σ w_k Δ_k²   s.t.  the linearized planes (soft, see constraint_softness), the joint
//                                 limits (hard; widened to include x0) and the trust region
//      is solved by dual coordinate ascent (Hildreth's method);
//   5. the QP's solution is accepted when it penetrates less than the current point (by
//      progress_m, or is clear) — or, once the current point is clear, when it stays clear and
//      changes the pose less; the trust region then doubles (up to max_step_rad), else it halves
//      and the step is retried. The solve ends when the step or the trust region falls below
//      step_tolerance_rad, when a clear point's change settles to within it, after
//      stall_iterations rejected trials in a row while not clear, or after max_iterations.
// The objective is the change from the original pose itself (not from the last point), so the
// result is the least change that clears, not the first pose found on the way out; every point
// respects the joint limits, and acceptance makes the solve monotone: it cannot cycle, and a
// penetration the finger's joints cannot remove (the palm itself inside an object) ends it after
// a few halvings. Returned: the last accepted point — the clear point of least change, else the
// least penetrating; the caller decides what to do when it is still deeper than the tolerance
// (core/correction.cc then opens the finger).
#pragma once

#include <span>
#include <vector>

#include "core/hand_model.h"
#include "core/math.h"
#include "core/status.h"

namespace fingersynth {

struct PlacedCollider;
struct CapsuleQueryOptions;

struct LeastChangeOptions {
  // Iterations (planes → QP → trial point); each costs one capsule query per bone and collider.
  // ≥ 1.
  int max_iterations = 16;
  // Contact planes per iteration at most (one per watched bone and nearby collider). ≥ 1.
  int max_planes = 16;
  // A watched bone is constrained against each collider its capsule is closer to than this
  // (metres). (0, 1).
  double active_band_m = 0.003;
  // Converged when a step moves no unknown by more than this (radians). (0, 1).
  double step_tolerance_rad = 2e-3;
  // A trial point that is not clear must penetrate less than the current one by this much to be
  // accepted (metres). ≥ 0.
  double progress_m = 1e-5;
  // A point that is not clear ends the solve after this many rejected trials in a row (the
  // penetration is one the joints cannot remove nearby, e.g. a finger in a handle's hole that is
  // narrower than the finger; the caller's fallbacks take over). ≥ 1.
  int stall_iterations = 2;
  // Trust region: no unknown moves by more than this per iteration (radians). (0, π].
  double max_step_rad = 0.3;
  // Sweeps of the dual coordinate ascent per QP; it stops earlier once a sweep moves no unknown by
  // more than dual_tolerance. ≥ 1.
  int dual_sweeps = 50;
  double dual_tolerance = 1e-7;  // radians; > 0
  // Step of the finite differences of the forward kinematics (radians). > 0.
  double fd_step_rad = 1e-6;
  // The planes are soft constraints with this compliance (m² of squared violation per rad² of
  // change): a plane the joints cannot satisfy (limits, other planes) costs a finite amount
  // instead of making the programme infeasible. Small against a finger's lever arm (~1e-3 m²),
  // so satisfiable planes are met to a few micrometres. ≥ 0.
  double constraint_softness = 1e-9;
  // Weight of an abduction change relative to a flexion change (flexion weighs 1): sideways moves
  // look less natural than curling, so they cost more. > 0.
  double abduction_weight = 2.0;
  // Weight of the change of the finger's base joint (MCP; CMC of the thumb) relative to the other
  // joints: it moves the whole finger. > 0.
  double base_joint_weight = 1.0;
  absl::Status Validate() const;
};

struct LeastChangeResult {
  std::vector<Quat> rotations;  // the least-penetrating pose seen (joints base → last)
  double depth = 0;             // its deepest penetration (metres)
  double initial_depth = 0;     // the original pose's deepest penetration (metres)
  int iterations = 0;           // iterations run (trial points tried)
  int planes = 0;               // contact planes linearized in all
};

// Solves for the finger `finger` of `model` with chain base `base` and original local rotations
// `rotations`. `tolerance_m`, `contact_margin_m` and `palm_fraction` are those of
// CorrectionOptions; `capsule` the query options. The result's vectors are reused.
void SolveLeastChange(const HandModel& model, int finger, const Iso3& base,
                      const std::vector<Quat>& rotations, std::span<const PlacedCollider> colliders,
                      double tolerance_m, double contact_margin_m, double palm_fraction,
                      const CapsuleQueryOptions& capsule, const LeastChangeOptions& options,
                      LeastChangeResult* out);

// The quadratic programme of step 4 on its own (exposed for tests): minimises ½ Σ w_k x_k² subject
// to rows·x ≥ rhs (row i soft with compliance softness[i], 0 = hard) and lo ≤ x ≤ hi, by dual
// coordinate ascent. `rows` is row-major (m × n). Returns the sweeps used. lo ≤ hi must hold.
int SolveDiagonalQp(std::span<const double> w, std::span<const double> rows,
                    std::span<const double> rhs, std::span<const double> softness,
                    std::span<const double> lo, std::span<const double> hi, int max_sweeps,
                    double tolerance, std::span<double> x);

}  // namespace fingersynth
