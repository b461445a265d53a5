#include "core/ik.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

#include "absl/strings/str_cat.h"

// Implementation notes
// --------------------
// Limit angles. The three limit axes are orthonormalised (flexion exact, abduction made orthogonal
// to it, twist = ±(abduction × flexion) with the sign of the given twist axis), so that axes
// orthonormal only to the accepted 1e-6 still give exact round trips. In the proper basis B = [a f
// a×f] the relative rotation reads Bᵀ (reference⁻¹ q) B = Rx(β) Ry(α) Rz(±γ), a Tait-Bryan XYZ
// sequence with flexion in the middle. Of its two solutions (β, α, γ) and (β+π, π−α, γ+π) we return
// the one inside the limits if only one is, else the one with the smaller β² + γ² (so hinge
// flexions beyond 90°, e.g. a PIP at 100°, decompose as expected). At α = ±90° (cos α ≤ 1e-9) the
// twist axis has turned onto the abduction axis and only β ± γ is defined (gimbal lock): kTwoAxis
// gives β the value of its range closest to the sum and the rest to γ; the other kinds give all of
// it to β. An MCP flex_max of 90° sits exactly on this singularity (tests/core/ik_test.cc checks
// the kept components in a lock-proof way).
//
// Solver. The coordinates are the limited angles (α for a hinge, α and β for a two-axis joint; the
// kept components are fixed from the clamped initial pose) and, for a free joint, its rotation.
// Each iteration is one pass of one of:
// - FABRIK (the first phase). Backward pass: the chain is re-hung from the target, inwards; the
//   last joint's frame turns by the shortest arc that points its bone at the target, then each
//   joint k takes the limited angles that best point the bone above it (k−1 → k) from the old
//   position of joint k−1, which gives the frame and position of joint k−1 (a limit-aware backward
//   pass: with a ball-joint pass the joints land off the hinge planes and the projection undoes
//   most of the work). Forward pass (the projection): from the fixed first joint outwards, each
//   joint takes the limited angles that best point its bone at the backward position of the next
//   joint (at the target for the last bone), and positions are rebuilt by forward kinematics. Bone
//   lengths therefore hold exactly and the limits always hold. "Best point" is solved exactly: a
//   hinge is a sinusoid in α, clamped on the circle; a two-axis joint takes the best of its
//   interior critical points and of the optima on the four edges of the (α, β) box; a free joint
//   turns by the shortest arc.
// - Refinement. FABRIK + projection cannot turn the plane of a hinge chain (nothing in it twists
//   the finger about the base-target line) and stalls millimetres off. So once a pass fails to
//   halve the residual (or the residual is below a few tolerances), Levenberg-Marquardt steps in
//   the coordinates take over: Newton steps on ½|e|² with the full Hessian when that is positive
//   definite at the current damping, else Gauss-Newton; coordinates held at a limit by the gradient
//   are left out; steps are clamped to the limits; a step that does not reduce the residual is
//   rejected (it still counts as an iteration) and the damping raised.
// - Restarts. kStallIterations iterations without progress mean a local minimum of the distance
//   within the limits (or an unreachable target). Up to options.max_restarts times, from the best
//   pose so far: first the coordinates sitting at a limit are pushed back into the range (the usual
//   trap: a hinge stretched against its lower limit while the solution needs it bent), then the
//   best seeds of a coarse scan (every coordinate at its minimum, middle or maximum: 3^m poses, at
//   most kMaxSeeds; the scan counts as one iteration) are refined in turn.
// The best pose seen is returned. The loop stops when the residual is within tolerance, when
// max_iterations is spent, or when the last restart has stalled (for an unreachable target the
// result is then the closest point found, normally the closest point of the workspace).
//
// Invalid input (chain, options, initial pose size or values, target, joint index) never crashes:
// the result is the initial rotations as given, iterations = 0, residual_m = +infinity, reached =
// false. Joints the solve does not move (all of them when it returns after 0 iterations; joint..n-1
// in SolveFingerIkForPoint) come back bit for bit as given when they were unit quaternions within
// their limits.

namespace fingersynth {
namespace {

constexpr int kMaxJoints = 5;
// The header speaks of 2..5 joints for a finger; a single joint is accepted too (sub-chains, e.g.
// the MCP alone moving the proximal phalanx, are solved that way by callers).
constexpr int kMinJoints = 1;
constexpr double kUnitTolerance = 1e-6;
constexpr double kTwoPi = 2 * kPi;
// cos α below which the limit decomposition is treated as gimbal-locked.
constexpr double kLockCos = 1e-9;
// Slack on limit ranges at ±π (so ±180 * kDegToRad is accepted).
constexpr double kRangeSlack = 1e-12;

// Solver schedule (see the notes above).
// FABRIK hands over to refinement after a pass that does not multiply the residual by at least
// this...
constexpr double kFabrikProgress = 0.5;
// ...or once the residual is below this many tolerances.
constexpr double kRefineBelow = 4;
// An iteration improving the residual by less than this fraction of the tolerance does not count as
// progress; this many in a row is a stall (local minimum or unreachable target).
constexpr double kStillFraction = 1e-3;
constexpr int kStallIterations = 3;
// Seed scan: levels per coordinate, seeds evaluated at most, seeds kept.
constexpr int kSeedLevels = 3;
constexpr int kMaxSeeds = 81;
constexpr int kKeptSeeds = 3;
// Levenberg-Marquardt damping, relative to the chain length: start and floor.
constexpr double kDampingStart = 1e-2;
constexpr double kDampingMin = 1e-6;
// Largest coordinate change of one refinement step (radians).
constexpr double kMaxStepRad = 0.5;

using Kind = JointLimit::Kind;

// -------------------------------------------------------------------------------------------------
// Angles on the circle.

// x shifted by a multiple of 2π into [lo, lo + 2π).
double ShiftInto(double x, double lo) {
  double y = x - kTwoPi * std::floor((x - lo) / kTwoPi);
  if (y < lo) y += kTwoPi;
  if (y >= lo + kTwoPi) y -= kTwoPi;
  return y;
}

// Angular distance from x to the arc [lo, hi] (0 inside).
double Excess(double x, double lo, double hi) {
  const double y = ShiftInto(x, lo);
  if (y <= hi) return 0;
  return std::min(y - hi, lo + kTwoPi - y);
}

// The point of the arc [lo, hi] closest to x on the circle, as a value in [lo, hi].
double ClampCircular(double x, double lo, double hi) {
  const double y = ShiftInto(x, lo);
  if (y <= hi) return y;
  return (y - hi <= lo + kTwoPi - y) ? hi : lo;
}

bool InArc(double x, double lo, double hi, double* shifted) {
  *shifted = ShiftInto(x, lo);
  return *shifted <= hi;
}

// -------------------------------------------------------------------------------------------------
// Small rotation helpers (no allocation, no Eigen expression temporaries worth mentioning).

Quat AxisAngle(const Vec3& unit_axis, double angle) {
  const double h = 0.5 * angle;
  const double s = std::sin(h);
  return Quat(std::cos(h), s * unit_axis.x(), s * unit_axis.y(), s * unit_axis.z());
}

// Rodrigues: v rotated by `angle` about the unit axis k.
Vec3 RotateAbout(const Vec3& k, double angle, const Vec3& v) {
  const double c = std::cos(angle), s = std::sin(angle);
  return c * v + s * k.cross(v) + ((1 - c) * k.dot(v)) * k;
}

// Angle about the unit axis k that turns x as close as possible to y; false when undefined (x or y
// parallel to k, or zero).
bool BestAngleAbout(const Vec3& k, const Vec3& x, const Vec3& y, double* angle) {
  const double s = k.dot(x.cross(y));
  const double c = x.dot(y) - k.dot(x) * k.dot(y);
  const double scale = x.squaredNorm() * y.squaredNorm();
  if (!(s * s + c * c > 1e-24 * scale) || scale == 0) return false;
  *angle = std::atan2(s, c);
  return true;
}

// -------------------------------------------------------------------------------------------------
// Limit basis and decomposition.

struct LimitBasis {
  Vec3 a, f, c;       // orthonormal, right-handed: c = a × f
  Vec3 t;             // twist axis = twist_sign * c
  double twist_sign;  // +1 or -1
};

LimitBasis MakeBasis(const JointLimit& limit) {
  LimitBasis b;
  b.f = limit.flexion_axis.normalized();
  b.a = (limit.abduction_axis - limit.abduction_axis.dot(b.f) * b.f).normalized();
  b.c = b.a.cross(b.f);
  b.twist_sign = b.c.dot(limit.twist_axis) >= 0 ? 1.0 : -1.0;
  b.t = b.twist_sign * b.c;
  return b;
}

double Violation(const JointLimit& limit, const LimitAngles& x) {
  switch (limit.kind) {
    case Kind::kHinge:
      return Excess(x.flex, limit.flex_min, limit.flex_max);
    case Kind::kTwoAxis:
      return Excess(x.flex, limit.flex_min, limit.flex_max) +
             Excess(x.abd, limit.abd_min, limit.abd_max);
    case Kind::kFree:
      break;
  }
  return 0;
}

LimitAngles Decompose(const JointLimit& limit, const LimitBasis& b, const Quat& q) {
  const Quat rel = limit.reference.normalized().conjugate() * q.normalized();
  const Eigen::Matrix3d r = rel.toRotationMatrix();
  Eigen::Matrix3d basis;
  basis.col(0) = b.a;
  basis.col(1) = b.f;
  basis.col(2) = b.c;
  const Eigen::Matrix3d m = basis.transpose() * r * basis;  // = Rx(β) Ry(α) Rz(twist_sign γ)
  const double sin_flex = m(0, 2);
  const double cos_flex = std::hypot(m(0, 0), m(0, 1));
  const double flex = std::atan2(sin_flex, cos_flex);
  if (cos_flex <= kLockCos) {
    // Rx(β) Ry(±π/2) Rz(γc) = Rx(β ± γc) Ry(±π/2).
    const double sum = std::atan2(m(2, 1), m(1, 1));
    const double dir = sin_flex >= 0 ? 1.0 : -1.0;
    double abd = sum, twist_c = 0;
    if (limit.kind == Kind::kTwoAxis) {
      abd = ClampCircular(sum, limit.abd_min, limit.abd_max);
      twist_c = dir * (sum - abd);
    }
    return {flex, abd, WrapAngle(b.twist_sign * twist_c)};
  }
  const double abd = std::atan2(-m(1, 2), m(2, 2));
  const double twist = b.twist_sign * std::atan2(-m(0, 1), m(0, 0));
  const LimitAngles s1{flex, abd, twist};
  const LimitAngles s2{WrapAngle(kPi - flex), WrapAngle(abd + kPi), WrapAngle(twist + kPi)};
  const double v1 = Violation(limit, s1), v2 = Violation(limit, s2);
  if (v1 != v2) return v1 < v2 ? s1 : s2;
  const double c1 = s1.abd * s1.abd + s1.twist * s1.twist;
  const double c2 = s2.abd * s2.abd + s2.twist * s2.twist;
  return c2 < c1 ? s2 : s1;
}

Quat Compose(const JointLimit& limit, const LimitBasis& b, const LimitAngles& x) {
  return (limit.reference.normalized() * AxisAngle(b.a, x.abd) * AxisAngle(b.f, x.flex) *
          AxisAngle(b.t, x.twist))
      .normalized();
}

bool UnitQuat(const Quat& q) {
  return q.coeffs().allFinite() && std::abs(q.norm() - 1) <= kUnitTolerance;
}

// -------------------------------------------------------------------------------------------------
// Solver state.

// One joint of the (sub-)chain, with everything that stays fixed during a solve.
struct SolverJoint {
  Kind kind;
  Vec3 offset;      // joint position in the parent frame
  Vec3 bone;        // child point (next joint or tip) in this joint's frame
  double bone_len;  // |bone|
  // Local rotation: hinge  pre · R_f(α) · post;  two-axis  pre · R_a(β) · R_f(α) · post;  free: q.
  Quat pre, post;
  Vec3 a, f, c;  // limit basis (c = a × f)
  Vec3 v;        // post · bone: the bone as the flexion rotation sees it
  Vec3 back;     // pre⁻¹ · offset: the bone above this joint, for the backward pass
  double flo, fhi, alo, ahi;
  bool moves_tip;  // false when this bone and all later ones have zero length
};

struct Pose {
  std::array<double, kMaxJoints> flex{}, abd{};
  std::array<Quat, kMaxJoints> q;  // local rotations (kept in sync with flex/abd)
};

struct Chain {
  int n = 0;
  std::array<SolverJoint, kMaxJoints> joints;
  Vec3 base_t;
  Quat base_q;
};

Quat LocalRotation(const SolverJoint& j, double flex, double abd) {
  switch (j.kind) {
    case Kind::kHinge:
      return j.pre * AxisAngle(j.f, flex) * j.post;
    case Kind::kTwoAxis:
      return j.pre * AxisAngle(j.a, abd) * AxisAngle(j.f, flex) * j.post;
    case Kind::kFree:
      break;
  }
  return Quat::Identity();
}

// World joint positions p[0..n-1], tip p[n], and world rotations w[i] of the joint frames.
struct Fk {
  std::array<Vec3, kMaxJoints + 1> p;
  std::array<Quat, kMaxJoints> w;
};

void ForwardKinematics(const Chain& ch, const Pose& pose, Fk* fk) {
  Quat w = ch.base_q;
  Vec3 p = ch.base_t;
  for (int i = 0; i < ch.n; ++i) {
    p = p + w * ch.joints[i].offset;
    w = w * pose.q[i];
    fk->p[i] = p;
    fk->w[i] = w;
  }
  fk->p[ch.n] = p + w * ch.joints[ch.n - 1].bone;
}

// Parent world rotation of joint i.
const Quat& ParentRotation(const Chain& ch, const Fk& fk, int i) {
  return i == 0 ? ch.base_q : fk.w[i - 1];
}

// -------------------------------------------------------------------------------------------------
// Projection of one joint: limited angles that best align the bone with direction u (world).

void AlignHinge(const SolverJoint& j, const Vec3& u, double* flex) {
  double best;
  if (!BestAngleAbout(j.f, j.v, u, &best)) return;
  *flex = ClampCircular(best, j.flo, j.fhi);
}

// Maximises u · R_a(β) R_f(α) v over the box [flo, fhi] × [alo, ahi] (u, v in the pre frame),
// starting from (and never doing worse than) *flex, *abd.
void AlignTwoAxis(const SolverJoint& j, const Vec3& u, const Vec3& v, double* flex, double* abd) {
  auto value = [&](double al, double be) {
    return u.dot(RotateAbout(j.a, be, RotateAbout(j.f, al, v)));
  };
  double best_flex = *flex, best_abd = *abd;
  double best_value = value(best_flex, best_abd);
  auto consider = [&](double al, double be) {
    const double val = value(al, be);
    if (val > best_value) {
      best_value = val;
      best_flex = al;
      best_abd = be;
    }
  };
  // Best β for a given α (unclamped); false when undefined.
  auto best_abd_for = [&](double al, double* be) {
    return BestAngleAbout(j.a, RotateAbout(j.f, al, v), u, be);
  };

  // Interior critical points: with β optimal, the value depends on α only through w_a(α) =
  // a·R_f(α)v = P cos α + Q sin α, and is stationary where w_a matches u's a-component or w_a is
  // extremal.
  const double p_coef = v.dot(j.a), q_coef = v.dot(j.c);
  const double r = std::hypot(p_coef, q_coef);
  const double u_norm = u.norm(), v_norm = v.norm();
  if (r > 1e-12 * v_norm && u_norm > 0) {
    const double phi = std::atan2(q_coef, p_coef);
    std::array<double, 4> cand;
    int m = 0;
    cand[m++] = phi;
    cand[m++] = phi + kPi;
    const double ratio = v_norm * u.dot(j.a) / (u_norm * r);
    if (std::abs(ratio) <= 1) {
      const double d = std::acos(ratio);
      cand[m++] = phi + d;
      cand[m++] = phi - d;
    }
    for (int k = 0; k < m; ++k) {
      double al, be;
      if (!InArc(cand[k], j.flo, j.fhi, &al)) continue;
      if (!best_abd_for(al, &be)) continue;
      double be_in;
      if (!InArc(be, j.alo, j.ahi, &be_in)) continue;
      consider(al, be_in);
    }
  }
  // Edges α = flo, fhi (β optimal, clamped) and β = alo, ahi (α optimal, clamped).
  for (double al : {j.flo, j.fhi}) {
    double be;
    if (best_abd_for(al, &be)) consider(al, ClampCircular(be, j.alo, j.ahi));
  }
  for (double be : {j.alo, j.ahi}) {
    const Vec3 u_be = RotateAbout(j.a, -be, u);
    double al;
    if (BestAngleAbout(j.f, v, u_be, &al)) consider(ClampCircular(al, j.flo, j.fhi), be);
  }
  *flex = best_flex;
  *abd = best_abd;
}

// Re-aims joint i (whose parent frame and position are current in fk) at `goal`, updates pose.q[i].
void ProjectJoint(const Chain& ch, int i, const Fk& fk, const Vec3& goal, Pose* pose) {
  const SolverJoint& j = ch.joints[i];
  if (j.bone_len == 0) return;
  const Vec3 u_world = goal - fk.p[i];
  if (!(u_world.squaredNorm() > 0)) return;
  const Quat& parent = ParentRotation(ch, fk, i);
  switch (j.kind) {
    case Kind::kHinge:
      AlignHinge(j, (parent * j.pre).conjugate() * u_world, &pose->flex[i]);
      break;
    case Kind::kTwoAxis:
      AlignTwoAxis(j, (parent * j.pre).conjugate() * u_world, j.v, &pose->flex[i], &pose->abd[i]);
      break;
    case Kind::kFree: {
      const Vec3 u_parent = parent.conjugate() * u_world;
      pose->q[i] = (Quat::FromTwoVectors(pose->q[i] * j.bone, u_parent) * pose->q[i]).normalized();
      return;
    }
  }
  pose->q[i] = LocalRotation(j, pose->flex[i], pose->abd[i]);
}

// One FABRIK iteration, fk holding the current pose on entry and the new one on exit.
// Backward pass: the chain is re-hung from the target, inwards. The last joint's frame turns by the
// shortest arc that points its bone at the target from the joint's old position; then each joint k
// takes the limited angles that best point the bone below it (k−1 → k) from the old position of
// joint k−1 to the new position of joint k, which fixes the frame and the position of joint k−1.
// With hinges this is what keeps the backward chain a chain the limits allow (a ball-joint backward
// pass puts the joints off the hinge planes, and the projection then undoes most of the pass).
// Forward pass: from the fixed first joint outwards, each joint takes the limited angles that best
// point its bone at the backward position of the next joint (at the target for the last bone);
// positions are rebuilt by forward kinematics as it goes.
void FabrikIteration(const Chain& ch, const Vec3& target, Pose* pose, Fk* fk) {
  const int n = ch.n;
  std::array<Vec3, kMaxJoints + 1> x;  // backward positions
  x[n] = target;
  const SolverJoint& last = ch.joints[n - 1];
  Quat wb = fk->w[n - 1];  // frame of the joint being placed
  const Vec3 old_dir = fk->p[n] - fk->p[n - 1];
  const Vec3 new_dir = target - fk->p[n - 1];
  if (last.bone_len > 0 && new_dir.squaredNorm() > 0) {
    wb = (Quat::FromTwoVectors(old_dir, new_dir) * wb).normalized();
  }
  x[n - 1] = target - wb * last.bone;
  for (int k = n - 1; k >= 1; --k) {
    const SolverJoint& j = ch.joints[k];
    const Vec3 u = wb.conjugate() * (x[k] - fk->p[k - 1]);  // wanted bone k−1 direction, in F_k
    Quat qk = pose->q[k];
    if (j.offset.squaredNorm() > 0 && u.squaredNorm() > 0) {
      double flex = pose->flex[k], abd = pose->abd[k];
      switch (j.kind) {
        case Kind::kHinge: {
          double angle;
          if (BestAngleAbout(j.f, j.post * u, j.back, &angle)) {
            flex = ClampCircular(angle, j.flo, j.fhi);
          }
          qk = LocalRotation(j, flex, abd);
          break;
        }
        case Kind::kTwoAxis:
          AlignTwoAxis(j, j.back, j.post * u, &flex, &abd);
          qk = LocalRotation(j, flex, abd);
          break;
        case Kind::kFree: {
          const Vec3 current = qk.conjugate() * j.offset;
          qk = (qk * Quat::FromTwoVectors(current, u).conjugate()).normalized();
          break;
        }
      }
    }
    wb = wb * qk.conjugate();  // frame of joint k−1
    x[k - 1] = x[k] - wb * j.offset;
  }
  // Forward pass.
  Quat w = ch.base_q;
  Vec3 p = ch.base_t;
  for (int i = 0; i < n; ++i) {
    p = p + w * ch.joints[i].offset;
    fk->p[i] = p;
    ProjectJoint(ch, i, *fk, i + 1 == n ? target : x[i + 1], pose);
    w = w * pose->q[i];
    fk->w[i] = w;
  }
  fk->p[n] = p + w * ch.joints[n - 1].bone;
}

// -------------------------------------------------------------------------------------------------
// Damped least squares refinement.

constexpr int kMaxDofs = 3 * kMaxJoints;

struct Dofs {
  int m = 0;
  std::array<Vec3, kMaxDofs> axis;  // world rotation axis of each coordinate
  std::array<int, kMaxDofs> joint;
  std::array<int, kMaxDofs> type;  // 0 flex, 1 abd, 2..4 free x/y/z
};

void BuildDofs(const Chain& ch, const Pose& pose, const Fk& fk, Dofs* dofs) {
  dofs->m = 0;
  for (int i = 0; i < ch.n; ++i) {
    const SolverJoint& j = ch.joints[i];
    const Quat& parent = ParentRotation(ch, fk, i);
    auto add = [&](const Vec3& axis, int type) {
      dofs->axis[dofs->m] = axis;
      dofs->joint[dofs->m] = i;
      dofs->type[dofs->m] = type;
      ++dofs->m;
    };
    switch (j.kind) {
      case Kind::kHinge:
        add((parent * j.pre) * j.f, 0);
        break;
      case Kind::kTwoAxis: {
        const Quat pa = parent * j.pre;
        add(pa * j.a, 1);
        add((pa * AxisAngle(j.a, pose.abd[i])) * j.f, 0);
        break;
      }
      case Kind::kFree:
        add(Vec3::UnitX(), 2);
        add(Vec3::UnitY(), 3);
        add(Vec3::UnitZ(), 4);
        break;
    }
  }
}

// Applies a coordinate step to the pose, clamping the limited coordinates to their ranges.
void ApplyStep(const Chain& ch, const Dofs& dofs, const std::array<double, kMaxDofs>& step,
               const Fk& fk, Pose* pose) {
  std::array<Vec3, kMaxJoints> free_rot;
  for (int i = 0; i < ch.n; ++i) free_rot[i].setZero();
  for (int k = 0; k < dofs.m; ++k) {
    const int i = dofs.joint[k];
    const SolverJoint& j = ch.joints[i];
    switch (dofs.type[k]) {
      case 0:
        pose->flex[i] = std::clamp(pose->flex[i] + step[k], j.flo, j.fhi);
        break;
      case 1:
        pose->abd[i] = std::clamp(pose->abd[i] + step[k], j.alo, j.ahi);
        break;
      default:
        free_rot[i] += step[k] * dofs.axis[k];
        break;
    }
  }
  for (int i = 0; i < ch.n; ++i) {
    const SolverJoint& j = ch.joints[i];
    if (j.kind == Kind::kFree) {
      const Quat& parent = ParentRotation(ch, fk, i);
      pose->q[i] = (QuatExp(parent.conjugate() * free_rot[i]) * pose->q[i]).normalized();
    } else {
      pose->q[i] = LocalRotation(j, pose->flex[i], pose->abd[i]);
    }
  }
}

// One Levenberg-Marquardt step on F = ½|target − tip|² in the coordinates. The model Hessian is the
// full one (JᵀJ minus the residual-weighted second derivatives of the tip) when that is positive
// definite at the current damping, else the Gauss-Newton JᵀJ: Gauss-Newton alone crawls, and stops
// short of the minimum, when the residual stays large (unreachable targets); the full Hessian near
// a saddle or with a large residual in the redundant directions is indefinite. Coordinates held at
// a limit by the gradient are left out. Returns the trial residual; the pose is updated only if it
// improves.
double DlsIteration(const Chain& ch, const Vec3& target, double lambda, double residual, Pose* pose,
                    Fk* fk) {
  using MatX = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxDofs, kMaxDofs>;
  using VecX = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDofs, 1>;
  Dofs dofs;
  BuildDofs(ch, *pose, *fk, &dofs);
  const Vec3 tip = fk->p[ch.n];
  const Vec3 e = target - tip;
  std::array<Vec3, kMaxDofs> col, arm;
  std::array<int, kMaxDofs> active;
  int ma = 0;
  for (int k = 0; k < dofs.m; ++k) {
    const int i = dofs.joint[k];
    arm[k] = tip - fk->p[i];
    col[k] = dofs.axis[k].cross(arm[k]);
    const double descent = col[k].dot(e);  // −∂F/∂θ_k
    const SolverJoint& j = ch.joints[i];
    bool held = false;
    if (dofs.type[k] == 0) {
      held = (pose->flex[i] >= j.fhi && descent > 0) || (pose->flex[i] <= j.flo && descent < 0);
    } else if (dofs.type[k] == 1) {
      held = (pose->abd[i] >= j.ahi && descent > 0) || (pose->abd[i] <= j.alo && descent < 0);
    }
    if (!held) active[ma++] = k;
  }
  std::array<double, kMaxDofs> step{};
  if (ma > 0) {
    MatX gauss_newton(ma, ma), curvature(ma, ma);
    VecX g(ma);
    for (int x = 0; x < ma; ++x) {
      const int a = active[x];
      g(x) = -col[a].dot(e);
      for (int y = x; y < ma; ++y) {
        const int b = active[y];  // b is not closer to the base than a
        // ∂²tip/∂θa∂θb = ωa × (ωb × (tip − pb)); symmetrised for two coordinates of one free joint.
        Vec3 second = dofs.axis[a].cross(dofs.axis[b].cross(arm[b]));
        if (dofs.joint[a] == dofs.joint[b] && dofs.type[a] >= 2) {
          second = 0.5 * (second + dofs.axis[b].cross(dofs.axis[a].cross(arm[a])));
        }
        gauss_newton(x, y) = gauss_newton(y, x) = col[a].dot(col[b]);
        curvature(x, y) = curvature(y, x) = -e.dot(second);
      }
    }
    const double mu = lambda * lambda;
    MatX damped = gauss_newton + curvature;
    damped.diagonal().array() += mu;
    Eigen::LLT<MatX> llt(damped);
    if (llt.info() != Eigen::Success) {
      damped = gauss_newton;
      damped.diagonal().array() += mu;
      llt.compute(damped);
      if (llt.info() != Eigen::Success) return residual;
    }
    const VecX d = llt.solve(-g);
    const double max_step = d.cwiseAbs().maxCoeff();
    const double scale = max_step > kMaxStepRad ? kMaxStepRad / max_step : 1.0;
    for (int x = 0; x < ma; ++x) step[active[x]] = scale * d(x);
  }
  Pose trial = *pose;
  ApplyStep(ch, dofs, step, *fk, &trial);
  Fk trial_fk;
  ForwardKinematics(ch, trial, &trial_fk);
  const double r = (trial_fk.p[ch.n] - target).norm();
  if (r < residual) {
    *pose = trial;
    *fk = trial_fk;
  }
  return r;
}

// -------------------------------------------------------------------------------------------------
// Set-up and the main loop.

IkResult FailedResult(const std::vector<Quat>& initial) {
  IkResult result;
  result.local_rotations = initial;
  result.iterations = 0;
  result.residual_m = std::numeric_limits<double>::infinity();
  result.reached = false;
  return result;
}

// Builds the solver chain for joints 0..n-1 of `model` whose tip is `tip` (in F_{n-1}), from the
// clamped initial rotations. `unchanged[i]` tells whether initial[i] is a unit quaternion within
// its limit (the solver then returns it bit for bit when it does not move joint i).
void BuildChain(const FingerChainModel& model, const Iso3& base, const std::vector<Quat>& initial,
                int n, const Vec3& tip, Chain* ch, Pose* pose,
                std::array<bool, kMaxJoints>* unchanged) {
  ch->n = n;
  ch->base_t = base.translation();
  ch->base_q = Quat(base.rotation()).normalized();
  for (int i = 0; i < n; ++i) {
    const JointLimit& limit = model.limits[i];
    const LimitBasis b = MakeBasis(limit);
    SolverJoint& j = ch->joints[i];
    j.kind = limit.kind;
    j.offset = model.offsets[i];
    j.bone = i + 1 < n ? model.offsets[i + 1] : tip;
    j.bone_len = j.bone.norm();
    j.a = b.a;
    j.f = b.f;
    j.c = b.c;
    j.flo = limit.flex_min;
    j.fhi = limit.flex_max;
    j.alo = limit.abd_min;
    j.ahi = limit.abd_max;
    const Quat q0 = initial[i].normalized();
    (*unchanged)[i] = std::abs(initial[i].squaredNorm() - 1) <= 1e-15;
    if (limit.kind == Kind::kFree) {
      j.pre = j.post = Quat::Identity();
      j.v = j.bone;
      j.back = j.offset;
      pose->q[i] = q0;
      continue;
    }
    LimitAngles x = Decompose(limit, b, q0);
    if (Violation(limit, x) > 0) (*unchanged)[i] = false;
    x.flex = ClampCircular(x.flex, j.flo, j.fhi);
    const Quat ref = limit.reference.normalized();
    if (limit.kind == Kind::kTwoAxis) {
      x.abd = ClampCircular(x.abd, j.alo, j.ahi);
      j.pre = ref;
    } else {
      j.pre = ref * AxisAngle(b.a, x.abd);
    }
    j.post = AxisAngle(b.t, x.twist);
    j.v = j.post * j.bone;
    j.back = j.pre.conjugate() * j.offset;
    pose->flex[i] = x.flex;
    pose->abd[i] = x.abd;
    pose->q[i] = LocalRotation(j, x.flex, x.abd);
  }
}

// Moves the coordinates that sit at a limit into the interior (a fraction of the range depending on
// `attempt`); if none does, re-seeds all of them. Used to leave a local minimum of the distance.
void Escape(const Chain& ch, int attempt, Pose* pose) {
  static constexpr std::array<double, 4> kFractions = {0.35, 0.7, 0.15, 0.5};
  const double f = kFractions[attempt % kFractions.size()];
  bool moved = false;
  auto push = [&](double* x, double lo, double hi) {
    const double eps = 1e-9 * (hi - lo) + 1e-12;
    if (!(hi - lo > 2 * eps)) return;
    if (*x <= lo + eps) {
      *x = lo + f * (hi - lo);
      moved = true;
    } else if (*x >= hi - eps) {
      *x = hi - f * (hi - lo);
      moved = true;
    }
  };
  for (int pass = 0; pass < 2 && !moved; ++pass) {
    for (int i = 0; i < ch.n; ++i) {
      const SolverJoint& j = ch.joints[i];
      if (j.kind == Kind::kFree || !j.moves_tip) continue;
      if (pass == 0) {
        push(&pose->flex[i], j.flo, j.fhi);
        if (j.kind == Kind::kTwoAxis) push(&pose->abd[i], j.alo, j.ahi);
      } else {
        pose->flex[i] = j.flo + f * (j.fhi - j.flo);
        if (j.kind == Kind::kTwoAxis) pose->abd[i] = j.alo + f * (j.ahi - j.alo);
        moved = true;
      }
    }
  }
  for (int i = 0; i < ch.n; ++i) {
    const SolverJoint& j = ch.joints[i];
    if (j.kind != Kind::kFree && j.moves_tip) {
      pose->q[i] = LocalRotation(j, pose->flex[i], pose->abd[i]);
    }
  }
}

// Coarse scan of the limited coordinates (each at its minimum, middle or maximum; kept components
// and free joints as in `from`): the few seeds closest to the target, best first. All 3^m
// combinations when that is at most kMaxSeeds, else kMaxSeeds of them picked by a fixed
// pseudo-random sequence.
struct Seeds {
  int count = 0;
  std::array<std::array<signed char, 2 * kMaxJoints>, kKeptSeeds> levels;
  std::array<double, kKeptSeeds> residual;
};

void ScanSeeds(const Chain& ch, const Pose& from, const Vec3& target, Seeds* seeds) {
  std::array<std::array<Quat, kSeedLevels>, kMaxJoints> qf, qa;
  int m = 0;  // number of coordinates
  for (int i = 0; i < ch.n; ++i) {
    const SolverJoint& j = ch.joints[i];
    if (j.kind == Kind::kFree || !j.moves_tip) continue;
    for (int l = 0; l < kSeedLevels; ++l) {
      const double t = static_cast<double>(l) / (kSeedLevels - 1);
      qf[i][l] = AxisAngle(j.f, j.flo + t * (j.fhi - j.flo));
      if (j.kind == Kind::kTwoAxis) qa[i][l] = AxisAngle(j.a, j.alo + t * (j.ahi - j.alo));
    }
    m += j.kind == Kind::kTwoAxis ? 2 : 1;
  }
  long total = 1;
  for (int k = 0; k < m && total <= kMaxSeeds; ++k) total *= kSeedLevels;
  const bool exhaustive = total <= kMaxSeeds;
  const int count = exhaustive ? static_cast<int>(total) : kMaxSeeds;
  seeds->count = 0;
  uint32_t rng = 0x9e3779b9u;
  std::array<signed char, 2 * kMaxJoints> lv{};
  for (int s = 0; s < count; ++s) {
    int rest = s;
    for (int k = 0; k < m; ++k) {
      if (exhaustive) {
        lv[k] = static_cast<signed char>(rest % kSeedLevels);
        rest /= kSeedLevels;
      } else {
        rng = rng * 1664525u + 1013904223u;
        lv[k] = static_cast<signed char>((rng >> 16) % kSeedLevels);
      }
    }
    Quat w = ch.base_q;
    Vec3 p = ch.base_t;
    int k = 0;
    for (int i = 0; i < ch.n; ++i) {
      const SolverJoint& j = ch.joints[i];
      p = p + w * j.offset;
      if (!j.moves_tip) {
        w = w * from.q[i];
        continue;
      }
      switch (j.kind) {
        case Kind::kHinge:
          w = w * (j.pre * qf[i][lv[k++]] * j.post);
          break;
        case Kind::kTwoAxis: {
          const int la = lv[k++];
          w = w * (j.pre * qa[i][la] * qf[i][lv[k++]] * j.post);
          break;
        }
        case Kind::kFree:
          w = w * from.q[i];
          break;
      }
    }
    const double r = (p + w * ch.joints[ch.n - 1].bone - target).norm();
    // Insert into the sorted list of the best kKeptSeeds.
    int pos = seeds->count;
    while (pos > 0 && seeds->residual[pos - 1] > r) --pos;
    if (pos >= kKeptSeeds) continue;
    const int last = std::min(seeds->count, kKeptSeeds - 1);
    for (int q = last; q > pos; --q) {
      seeds->residual[q] = seeds->residual[q - 1];
      seeds->levels[q] = seeds->levels[q - 1];
    }
    seeds->residual[pos] = r;
    seeds->levels[pos] = lv;
    seeds->count = std::min(seeds->count + 1, kKeptSeeds);
  }
}

// Sets the pose to seed `s`.
void ApplySeed(const Chain& ch, const Seeds& seeds, int s, Pose* pose) {
  int k = 0;
  for (int i = 0; i < ch.n; ++i) {
    const SolverJoint& j = ch.joints[i];
    if (j.kind == Kind::kFree || !j.moves_tip) continue;
    auto level = [&](double lo, double hi) {
      return lo + (hi - lo) * seeds.levels[s][k++] / (kSeedLevels - 1);
    };
    if (j.kind == Kind::kTwoAxis) pose->abd[i] = level(j.alo, j.ahi);
    pose->flex[i] = level(j.flo, j.fhi);
    pose->q[i] = LocalRotation(j, pose->flex[i], pose->abd[i]);
  }
}

// Solves joints 0..n-1 (n ≥ 1) of the chain for its tip; writes rotations 0..n-1 of result.
void Solve(const Chain& ch, Pose pose, const Vec3& target, const IkOptions& options,
           IkResult* result) {
  Fk fk;
  ForwardKinematics(ch, pose, &fk);
  double residual = (fk.p[ch.n] - target).norm();
  Pose best = pose;
  double best_residual = residual;
  double chain_len = 0;
  for (int i = 0; i < ch.n; ++i) chain_len += ch.joints[i].bone_len;
  const double lambda0 = kDampingStart * chain_len;
  double lambda = lambda0;
  const double still = kStillFraction * options.tolerance_m;
  bool refine = false;  // false: FABRIK passes; true: damped least squares steps
  int stalled = 0;      // consecutive iterations without a worthwhile improvement
  int restarts = 0;
  Seeds seeds;
  bool scanned = false;
  int it = 0;
  while (best_residual > options.tolerance_m && it < options.max_iterations) {
    ++it;
    double r;
    bool handover = false;
    if (!refine) {
      FabrikIteration(ch, target, &pose, &fk);
      r = (fk.p[ch.n] - target).norm();
      handover = !(r < kFabrikProgress * residual) || r < kRefineBelow * options.tolerance_m;
    } else {
      r = DlsIteration(ch, target, lambda, residual, &pose, &fk);
      if (r < residual) {
        lambda = std::max(0.5 * lambda, kDampingMin * chain_len);
      } else {
        lambda *= 4;
        r = residual;  // rejected: the pose is unchanged
      }
    }
    stalled = residual - r < still ? stalled + 1 : 0;
    residual = r;
    if (residual < best_residual) {
      best_residual = residual;
      best = pose;
    }
    if (handover) {
      refine = true;
      if (residual > best_residual) {
        // FABRIK's last pass made things worse: refine from the best pose.
        pose = best;
        ForwardKinematics(ch, pose, &fk);
        residual = best_residual;
      }
    }
    if (stalled >= kStallIterations && best_residual > options.tolerance_m) {
      // A local minimum of the distance (or an unreachable target). First push the coordinates that
      // sit at a limit back into the range (the usual trap: a hinge stretched against its limit
      // while the solution needs it bent); then start from the best seeds of a coarse scan.
      if (restarts >= options.max_restarts) break;
      pose = best;
      const int seed = restarts - 1;
      if (seed >= 0 && !scanned) {
        if (it >= options.max_iterations) break;
        ++it;  // the scan is a pass of its own
        ScanSeeds(ch, pose, target, &seeds);
        scanned = true;
      }
      if (seed >= 0 && seed < seeds.count) {
        ApplySeed(ch, seeds, seed, &pose);
      } else {
        Escape(ch, restarts, &pose);
      }
      ++restarts;
      ForwardKinematics(ch, pose, &fk);
      residual = (fk.p[ch.n] - target).norm();
      stalled = 0;
      lambda = lambda0;
      refine = true;  // FABRIK would straighten the chain back into the trap it came from
    }
  }
  result->iterations = it;
  result->residual_m = best_residual;
  result->reached = best_residual <= options.tolerance_m;
  if (it > 0) {
    for (int i = 0; i < ch.n; ++i) result->local_rotations[i] = best.q[i];
  }
}

absl::Status ValidateInputs(const FingerChainModel& chain, const std::vector<Quat>& initial,
                            const Vec3& target, const IkOptions& options) {
  FS_RETURN_IF_ERROR(chain.Validate());
  FS_RETURN_IF_ERROR(options.Validate());
  if (static_cast<int>(initial.size()) != chain.size()) {
    return absl::InvalidArgumentError(absl::StrCat("initial.size() = ", initial.size(),
                                                   ", the chain has ", chain.size(), " joints"));
  }
  for (size_t i = 0; i < initial.size(); ++i) {
    if (!initial[i].coeffs().allFinite() || initial[i].norm() < 1e-6) {
      return absl::InvalidArgumentError(absl::StrCat("initial[", i, "] is not a rotation"));
    }
  }
  if (!target.allFinite()) return absl::InvalidArgumentError("target is not finite");
  return absl::OkStatus();
}

}  // namespace

// -------------------------------------------------------------------------------------------------
// Public API.

absl::Status FingerChainModel::Validate() const {
  const int n = size();
  if (n < kMinJoints || n > kMaxJoints) {
    return absl::InvalidArgumentError(absl::StrCat("offsets.size() = ", n, "; a finger chain has ",
                                                   kMinJoints, "..", kMaxJoints, " joints"));
  }
  if (limits.size() != offsets.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("limits.size() = ", limits.size(), " != offsets.size() = ", n));
  }
  for (int i = 0; i < n; ++i) {
    if (!offsets[i].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("offsets[", i, "] is not finite"));
    }
  }
  if (!tip_offset.allFinite()) return absl::InvalidArgumentError("tip_offset is not finite");
  for (int i = 0; i < n; ++i) {
    const JointLimit& l = limits[i];
    // Messages are built only on failure (Validate runs on every solve).
    auto bad = [i](const auto&... parts) {
      return absl::InvalidArgumentError(absl::StrCat("limits[", i, "].", parts...));
    };
    if (l.kind != Kind::kHinge && l.kind != Kind::kTwoAxis && l.kind != Kind::kFree) {
      return bad("kind is not a JointLimit::Kind");
    }
    const std::array<std::pair<const char*, const Vec3*>, 3> axes = {
        {{"flexion_axis", &l.flexion_axis},
         {"abduction_axis", &l.abduction_axis},
         {"twist_axis", &l.twist_axis}}};
    for (const auto& [axis_name, axis] : axes) {
      if (!axis->allFinite() || std::abs(axis->norm() - 1) > kUnitTolerance) {
        return bad(axis_name, " is not a unit vector (within 1e-6)");
      }
    }
    for (int p = 0; p < 3; ++p) {
      for (int q = p + 1; q < 3; ++q) {
        if (std::abs(axes[p].second->dot(*axes[q].second)) > kUnitTolerance) {
          return bad(axes[p].first, " and ", axes[q].first, " are not orthogonal (within 1e-6)");
        }
      }
    }
    if (!UnitQuat(l.reference)) {
      return bad("reference is not a unit quaternion (within 1e-6)");
    }
    auto check_range = [&](const char* lo_name, double lo, const char* hi_name,
                           double hi) -> absl::Status {
      if (!std::isfinite(lo) || !std::isfinite(hi)) {
        return bad(lo_name, "/", hi_name, " are not finite");
      }
      if (lo > hi) return bad(lo_name, " > ", hi_name, " (", lo, " > ", hi, " rad)");
      if (lo < -kPi - kRangeSlack || hi > kPi + kRangeSlack) {
        return bad(lo_name, "..", hi_name, " is outside [-pi, pi] (", lo, "..", hi, " rad)");
      }
      return absl::OkStatus();
    };
    if (l.kind != Kind::kFree) {
      FS_RETURN_IF_ERROR(check_range("flex_min", l.flex_min, "flex_max", l.flex_max));
    }
    if (l.kind == Kind::kTwoAxis) {
      FS_RETURN_IF_ERROR(check_range("abd_min", l.abd_min, "abd_max", l.abd_max));
    }
  }
  return absl::OkStatus();
}

absl::Status IkOptions::Validate() const {
  if (max_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_iterations = ", max_iterations, "; must be >= 1"));
  }
  if (max_restarts < 0 || max_restarts > 10) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_restarts = ", max_restarts, "; must be in [0, 10]"));
  }
  if (!(tolerance_m > 0) || !std::isfinite(tolerance_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("tolerance_m = ", tolerance_m, "; must be finite and > 0"));
  }
  return absl::OkStatus();
}

LimitAngles DecomposeForLimit(const JointLimit& limit, const Quat& q) {
  return Decompose(limit, MakeBasis(limit), q);
}

Quat ComposeFromLimit(const JointLimit& limit, const LimitAngles& a) {
  return Compose(limit, MakeBasis(limit), a);
}

Quat ClampToLimit(const JointLimit& limit, const Quat& q) {
  if (limit.kind == Kind::kFree) return q;
  const LimitBasis b = MakeBasis(limit);
  LimitAngles x = Decompose(limit, b, q);
  if (Violation(limit, x) == 0) return q;
  x.flex = ClampCircular(x.flex, limit.flex_min, limit.flex_max);
  if (limit.kind == Kind::kTwoAxis) x.abd = ClampCircular(x.abd, limit.abd_min, limit.abd_max);
  return Compose(limit, b, x);
}

bool WithinLimit(const JointLimit& limit, const Quat& q, double slack_rad) {
  if (limit.kind == Kind::kFree) return true;
  const LimitAngles x = Decompose(limit, MakeBasis(limit), q);
  if (Excess(x.flex, limit.flex_min, limit.flex_max) > slack_rad) return false;
  return limit.kind != Kind::kTwoAxis || Excess(x.abd, limit.abd_min, limit.abd_max) <= slack_rad;
}

void ChainPositions(const FingerChainModel& chain, const Iso3& base,
                    const std::vector<Quat>& local_rotations, std::vector<Vec3>* out) {
  out->clear();
  const int n = chain.size();
  if (local_rotations.size() != chain.offsets.size()) return;
  out->reserve(n + 1);
  Quat w(base.rotation());
  Vec3 p = base.translation();
  for (int i = 0; i < n; ++i) {
    p = p + w * chain.offsets[i];
    w = w * local_rotations[i].normalized();
    out->push_back(p);
  }
  out->push_back(p + w * chain.tip_offset);
}

std::vector<Vec3> ChainPositions(const FingerChainModel& chain, const Iso3& base,
                                 const std::vector<Quat>& local_rotations) {
  std::vector<Vec3> out;
  ChainPositions(chain, base, local_rotations, &out);
  return out;
}

IkResult SolveFingerIk(const FingerChainModel& chain, const Iso3& base,
                       const std::vector<Quat>& initial, const Vec3& target,
                       const IkOptions& options) {
  return SolveFingerIkForPoint(chain, base, initial, chain.size(), target, options);
}

IkResult SolveFingerIkForPoint(const FingerChainModel& chain, const Iso3& base,
                               const std::vector<Quat>& initial, int joint, const Vec3& target,
                               const IkOptions& options) {
  if (!ValidateInputs(chain, initial, target, options).ok() || joint < 0 || joint > chain.size()) {
    return FailedResult(initial);
  }
  const int n = chain.size();
  Chain ch;
  Pose pose;
  std::array<bool, kMaxJoints> unchanged;
  // All n joints are set up (and clamped); only the first `joint` take part in the solve.
  BuildChain(chain, base, initial, n, chain.tip_offset, &ch, &pose, &unchanged);
  IkResult result;
  result.local_rotations.resize(n);
  for (int i = 0; i < n; ++i) result.local_rotations[i] = unchanged[i] ? initial[i] : pose.q[i];
  if (joint == 0) {
    const Vec3 p0 = ch.base_t + ch.base_q * chain.offsets[0];
    result.residual_m = (p0 - target).norm();
    result.reached = result.residual_m <= options.tolerance_m;
    return result;
  }
  if (joint < n) {
    // Sub-chain: joints 0..joint-1, whose tip is joint `joint`.
    ch.n = joint;
    SolverJoint& last = ch.joints[joint - 1];
    last.bone = chain.offsets[joint];
    last.bone_len = last.bone.norm();
    last.v = last.kind == Kind::kFree ? last.bone : Vec3(last.post * last.bone);
  }
  bool later_bones = false;
  for (int i = ch.n - 1; i >= 0; --i) {
    later_bones = later_bones || ch.joints[i].bone_len > 0;
    ch.joints[i].moves_tip = later_bones;
  }
  Solve(ch, pose, target, options, &result);
  return result;
}

}  // namespace fingersynth
