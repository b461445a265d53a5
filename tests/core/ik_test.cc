#include "core/ik.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

namespace fingersynth {
namespace {

using Kind = JointLimit::Kind;

constexpr double kMm = 1e-3;

// -------------------------------------------------------------------------------------------------
// Realistic finger chains.
//
// A chain is built the way a rig defines it: each joint has an arbitrary rest frame (the rig's axis
// convention; random here), the anatomical axes (flexion, abduction, bone) are given in base-frame
// coordinates at rest and converted into each joint's frame, the reference rotations are the rest
// rotations between consecutive joint frames, and the bones follow the anatomical bone directions.

Quat RandomRotation(std::mt19937& rng, double max_angle) {
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, max_angle);
  const Vec3 axis = Vec3(g(rng), g(rng), g(rng)).normalized();
  return Quat(Eigen::AngleAxisd(u(rng), axis));
}

Quat UniformRotation(std::mt19937& rng) {
  std::normal_distribution<double> g(0, 1);
  return Quat(g(rng), g(rng), g(rng), g(rng)).normalized();
}

Iso3 RandomRigid(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  Iso3 t = Iso3::Identity();
  t.linear() = UniformRotation(rng).toRotationMatrix();
  t.translation() = Vec3(u(rng), u(rng), u(rng));
  return t;
}

struct JointSpec {
  Kind kind;
  double flex_min_deg, flex_max_deg, abd_min_deg = 0, abd_max_deg = 0;
  double bone_mm;  // to the next joint (or, for the last joint, the tip; see tip_along_last)
  bool left_handed = false;  // twist axis = −(abduction × flexion), a legal rig convention
};

struct FingerSpec {
  Vec3 first_joint;  // joint 0 in the base frame
  std::vector<JointSpec> joints;
  double axis_jitter_rad;       // per-joint deviation of the anatomical axes from a common frame
  double rig_frame_angle;       // how far each joint's rest frame is turned from the anatomical one
  bool tip_along_last = false;  // tip placed bone_mm along the previous bone (zero end-site rule)
};

FingerChainModel BuildFinger(std::mt19937& rng, const FingerSpec& spec) {
  const int n = static_cast<int>(spec.joints.size());
  FingerChainModel c;
  c.offsets.resize(n);
  c.limits.resize(n);
  // Anatomical frame of the finger in the base frame: bone along X, flexion about Z, abduction
  // about Y.
  const Quat finger = RandomRotation(rng, 0.5);
  Quat parent_frame = Quat::Identity();  // rest orientation of F_{i-1} in the base frame
  Vec3 last_bone_dir = Vec3::UnitX();
  std::vector<Vec3> bone_dirs(n);
  std::vector<Quat> frames(n);
  for (int i = 0; i < n; ++i) {
    const JointSpec& js = spec.joints[i];
    const Quat anat = finger * RandomRotation(rng, spec.axis_jitter_rad);
    const Quat frame = anat * RandomRotation(rng, spec.rig_frame_angle);  // the rig's joint frame
    frames[i] = frame;
    JointLimit& l = c.limits[i];
    l.kind = js.kind;
    l.reference = (parent_frame.conjugate() * frame).normalized();
    l.abduction_axis = frame.conjugate() * (anat * Vec3::UnitY());
    l.flexion_axis = frame.conjugate() * (anat * Vec3::UnitZ());
    l.twist_axis = (js.left_handed ? -1.0 : 1.0) * (frame.conjugate() * (anat * Vec3::UnitX()));
    l.flex_min = js.flex_min_deg * kDegToRad;
    l.flex_max = js.flex_max_deg * kDegToRad;
    l.abd_min = js.abd_min_deg * kDegToRad;
    l.abd_max = js.abd_max_deg * kDegToRad;
    bone_dirs[i] = anat * Vec3::UnitX();
    parent_frame = frame;
  }
  // offsets[0] in the base frame; offsets[i + 1] and the tip in the (rest) frame of joint i.
  c.offsets[0] = spec.first_joint;
  for (int i = 0; i + 1 < n; ++i) {
    c.offsets[i + 1] = frames[i].conjugate() * (spec.joints[i].bone_mm * kMm * bone_dirs[i]);
  }
  last_bone_dir = spec.tip_along_last && n >= 2 ? bone_dirs[n - 2] : bone_dirs[n - 1];
  c.tip_offset = frames[n - 1].conjugate() * (spec.joints[n - 1].bone_mm * kMm * last_bone_dir);
  return c;
}

// Index finger: MCP (two-axis), PIP and DIP (hinges); phalanges 45 and 25 mm; the tip (a zero
// end-site offset in ManipNet files) placed 15 mm along the last bone.
FingerSpec IndexSpec() {
  return {Vec3(0.085, 0.012, -0.004),
          {{Kind::kTwoAxis, -20, 90, -20, 20, 45},
           {Kind::kHinge, 0, 110, 0, 0, 25},
           {Kind::kHinge, 0, 80, 0, 0, 15}},
          5 * kDegToRad,
          kPi,
          /*tip_along_last=*/true};
}

// Thumb: CMC (two-axis, left-handed axes), MCP and IP (hinges); 46, 32 and 25 mm; skewed axes.
FingerSpec ThumbSpec() {
  return {Vec3(0.025, -0.02, 0.012),
          {{Kind::kTwoAxis, -15, 55, -30, 40, 46, /*left_handed=*/true},
           {Kind::kHinge, -10, 60, 0, 0, 32},
           {Kind::kHinge, -15, 80, 0, 0, 25}},
          15 * kDegToRad,
          kPi};
}

// A stress rig: the index finger with anatomical axes scattered by up to 35° per joint.
FingerSpec SkewedSpec() {
  FingerSpec s = IndexSpec();
  s.axis_jitter_rad = 0.6;
  return s;
}

struct Rig {
  std::string name;
  FingerChainModel chain;
  Iso3 base;
};

std::vector<Rig> Rigs() {
  std::mt19937 rng(20240611);
  std::vector<Rig> rigs;
  rigs.push_back({"index", BuildFinger(rng, IndexSpec()), RandomRigid(rng)});
  rigs.push_back({"thumb", BuildFinger(rng, ThumbSpec()), RandomRigid(rng)});
  rigs.push_back({"skewed", BuildFinger(rng, SkewedSpec()), RandomRigid(rng)});
  return rigs;
}

// Random limit angles: limited components uniform in their ranges; kept ones small (capture style).
LimitAngles RandomAngles(std::mt19937& rng, const JointLimit& l) {
  auto uni = [&](double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(rng);
  };
  LimitAngles a;
  a.flex = uni(l.flex_min, l.flex_max);
  a.abd = l.kind == Kind::kTwoAxis ? uni(l.abd_min, l.abd_max) : uni(-8 * kDegToRad, 8 * kDegToRad);
  a.twist = uni(-15 * kDegToRad, 15 * kDegToRad);
  return a;
}

std::vector<LimitAngles> RandomPoseAngles(std::mt19937& rng, const FingerChainModel& c) {
  std::vector<LimitAngles> out;
  for (const JointLimit& l : c.limits) out.push_back(RandomAngles(rng, l));
  return out;
}

// The same pose with new limited components (kept components unchanged): reachable from `kept`.
std::vector<LimitAngles> NewLimitedComponents(std::mt19937& rng, const FingerChainModel& c,
                                              std::vector<LimitAngles> kept) {
  for (size_t i = 0; i < kept.size(); ++i) {
    const LimitAngles r = RandomAngles(rng, c.limits[i]);
    kept[i].flex = r.flex;
    if (c.limits[i].kind == Kind::kTwoAxis) kept[i].abd = r.abd;
  }
  return kept;
}

std::vector<Quat> Compose(const FingerChainModel& c, const std::vector<LimitAngles>& a) {
  std::vector<Quat> q;
  for (size_t i = 0; i < a.size(); ++i) q.push_back(ComposeFromLimit(c.limits[i], a[i]));
  return q;
}

Vec3 Tip(const FingerChainModel& c, const Iso3& base, const std::vector<Quat>& q) {
  return ChainPositions(c, base, q).back();
}

double Percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size())));
  return v[k];
}

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

// -------------------------------------------------------------------------------------------------
// Invariants every result must satisfy.

// Bone lengths equal the model's (to 1e-9 m), limits hold, and the kept components are those of the
// initial pose (`kept`: its decomposition). The kept-component test is written without angles so
// that it also holds at gimbal lock (α = ±90°, where only β ± γ is defined):
//   hinge:     R_a(β0)⁻¹ ref⁻¹ q R_t(γ0)⁻¹ is a rotation about the flexion axis;
//   two-axis:  M = ref⁻¹ q R_t(γ0)⁻¹ is R_a(β) R_f(α) for some β, α  ⇔  (M f)·a = 0.
void ExpectValidResult(const FingerChainModel& c, const Iso3& base,
                       const std::vector<LimitAngles>& kept, const IkResult& r,
                       const std::string& where) {
  const int n = c.size();
  ASSERT_EQ(static_cast<int>(r.local_rotations.size()), n) << where;
  EXPECT_TRUE(std::isfinite(r.residual_m)) << where;
  const std::vector<Vec3> p = ChainPositions(c, base, r.local_rotations);
  ASSERT_EQ(static_cast<int>(p.size()), n + 1);
  for (int i = 0; i < n; ++i) {
    const double expected = i + 1 < n ? c.offsets[i + 1].norm() : c.tip_offset.norm();
    EXPECT_NEAR((p[i + 1] - p[i]).norm(), expected, 1e-9) << where << " bone " << i;
  }
  for (int i = 0; i < n; ++i) {
    const JointLimit& l = c.limits[i];
    const Quat& q = r.local_rotations[i];
    EXPECT_TRUE(q.coeffs().allFinite()) << where;
    EXPECT_TRUE(WithinLimit(l, q)) << where << " joint " << i;
    const Quat twist0(Eigen::AngleAxisd(kept[i].twist, l.twist_axis));
    if (l.kind == Kind::kHinge) {
      const Quat abd0(Eigen::AngleAxisd(kept[i].abd, l.abduction_axis));
      const Quat m = abd0.conjugate() * l.reference.conjugate() * q * twist0.conjugate();
      EXPECT_LT((m * l.flexion_axis - l.flexion_axis).norm(), 1e-9) << where << " joint " << i;
    } else if (l.kind == Kind::kTwoAxis) {
      const Quat m = l.reference.conjugate() * q * twist0.conjugate();
      EXPECT_LT(std::abs((m * l.flexion_axis).dot(l.abduction_axis)), 1e-9)
          << where << " joint " << i;
    }
  }
}

std::vector<LimitAngles> Decomposed(const FingerChainModel& c, const std::vector<Quat>& q) {
  std::vector<LimitAngles> out;
  for (int i = 0; i < c.size(); ++i) out.push_back(DecomposeForLimit(c.limits[i], q[i]));
  return out;
}

// -------------------------------------------------------------------------------------------------
// Chain kinematics.

TEST(ChainPositionsTest, FollowsTheFrameConvention) {
  // F_i = F_{i-1} · Translate(offsets[i]) · Rotate(q_i); tip = F_{n-1} · tip_offset.
  FingerChainModel c;
  c.offsets = {Vec3(1, 0, 0), Vec3(2, 0, 0)};
  c.limits.resize(2);
  c.tip_offset = Vec3(0, 3, 0);
  Iso3 base = Iso3::Identity();
  base.translation() = Vec3(0, 0, 5);
  const Quat z90(Eigen::AngleAxisd(kPi / 2, Vec3::UnitZ()));
  const std::vector<Vec3> p = ChainPositions(c, base, {z90, z90});
  ASSERT_EQ(p.size(), 3u);
  EXPECT_TRUE(p[0].isApprox(Vec3(1, 0, 5), 1e-12));
  EXPECT_TRUE(p[1].isApprox(Vec3(1, 2, 5), 1e-12));
  EXPECT_TRUE(p[2].isApprox(Vec3(1, -1, 5), 1e-12));
  EXPECT_TRUE(ChainPositions(c, base, {z90}).empty());  // wrong size: no positions, no crash
}

// -------------------------------------------------------------------------------------------------
// 1–3. Random reachable targets: success, iterations, bone lengths, limits, kept components.

TEST(FingerIkTest, ReachesRandomReachableTargets) {
  constexpr int kTrials = 10000;
  for (const Rig& rig : Rigs()) {
    std::mt19937 rng(42);
    const FingerChainModel& c = rig.chain;
    ASSERT_TRUE(c.Validate().ok()) << c.Validate();
    std::vector<std::vector<LimitAngles>> initial_angles(kTrials);
    std::vector<std::vector<Quat>> initial(kTrials);
    std::vector<Vec3> targets(kTrials);
    for (int t = 0; t < kTrials; ++t) {
      initial_angles[t] = RandomPoseAngles(rng, c);
      initial[t] = Compose(c, initial_angles[t]);
      targets[t] = Tip(c, rig.base, Compose(c, NewLimitedComponents(rng, c, initial_angles[t])));
    }
    std::vector<IkResult> results(kTrials);
    const auto start = std::chrono::steady_clock::now();
    for (int t = 0; t < kTrials; ++t)
      results[t] = SolveFingerIk(c, rig.base, initial[t], targets[t]);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

    int reached = 0;
    std::vector<double> iterations, residuals;
    for (int t = 0; t < kTrials; ++t) {
      const IkResult& r = results[t];
      reached += r.reached && r.residual_m <= 0.1 * kMm;
      iterations.push_back(r.iterations);
      residuals.push_back(r.residual_m);
      EXPECT_LE(r.iterations, 50);
      EXPECT_EQ(r.reached, r.residual_m <= IkOptions().tolerance_m);
      EXPECT_NEAR((Tip(c, rig.base, r.local_rotations) - targets[t]).norm(), r.residual_m, 1e-12);
      ExpectValidResult(c, rig.base, initial_angles[t], r,
                        rig.name + " trial " + std::to_string(t));
    }
    const double rate = static_cast<double>(reached) / kTrials;
    std::printf(
        "[%s] reached %.2f%% of %d targets within 0.1 mm; iterations mean %.2f p50 %.0f p95 %.0f "
        "p99 %.0f max %.0f; residual p99 %.3g mm, max %.3g mm; %.2f us/solve\n",
        rig.name.c_str(), 100 * rate, kTrials, Mean(iterations), Percentile(iterations, 0.5),
        Percentile(iterations, 0.95), Percentile(iterations, 0.99), Percentile(iterations, 1.0),
        Percentile(residuals, 0.99) / kMm, Percentile(residuals, 1.0) / kMm,
        1e6 * seconds / kTrials);
    EXPECT_GE(rate, 0.99) << rig.name;
  }
}

// 2–3 for any target (reachable or not) and initial poses outside the limits (clamped first).
TEST(FingerIkTest, BoneLengthsAndLimitsHoldForAnyTargetAndInitialPose) {
  for (const Rig& rig : Rigs()) {
    std::mt19937 rng(7);
    const FingerChainModel& c = rig.chain;
    const Vec3 first = rig.base * c.offsets[0];
    std::uniform_real_distribution<double> box(-0.15, 0.15), wide(-kPi, kPi), small(-0.3, 0.3);
    for (int t = 0; t < 2000; ++t) {
      std::vector<Quat> initial;
      for (int i = 0; i < c.size(); ++i) {
        // Limited components anywhere (often outside the limits), kept ones moderate.
        initial.push_back(
            ComposeFromLimit(c.limits[i], {wide(rng) / 1.5, wide(rng) / 2, small(rng)}));
      }
      const Vec3 target = first + Vec3(box(rng), box(rng), box(rng));
      const IkResult r = SolveFingerIk(c, rig.base, initial, target);
      // The kept components are the initial pose's (its decomposition, as the solver reads it).
      ExpectValidResult(c, rig.base, Decomposed(c, initial), r,
                        rig.name + " trial " + std::to_string(t));
      EXPECT_LE(r.iterations, 50);
    }
  }
}

// -------------------------------------------------------------------------------------------------
// 4. Unreachable targets.

// Brute force over the limited coordinates (5° grid; kept components from `kept`): the closest tip.
std::vector<Vec3> GridTips(const FingerChainModel& c, const Iso3& base,
                           const std::vector<LimitAngles>& kept) {
  struct Axis1 {
    int joint;
    bool abd;
    double lo, hi;
  };
  std::vector<Axis1> axes;
  for (int i = 0; i < c.size(); ++i) {
    axes.push_back({i, false, c.limits[i].flex_min, c.limits[i].flex_max});
    if (c.limits[i].kind == Kind::kTwoAxis) {
      axes.push_back({i, true, c.limits[i].abd_min, c.limits[i].abd_max});
    }
  }
  std::vector<int> steps;
  size_t total = 1;
  for (const Axis1& a : axes) {
    steps.push_back(1 + static_cast<int>(std::ceil((a.hi - a.lo) / (5 * kDegToRad))));
    total *= steps.back();
  }
  std::vector<Vec3> tips;
  tips.reserve(total);
  std::vector<LimitAngles> angles = kept;
  for (size_t k = 0; k < total; ++k) {
    size_t rest = k;
    for (size_t d = 0; d < axes.size(); ++d) {
      const int s = static_cast<int>(rest % steps[d]);
      rest /= steps[d];
      const double v = axes[d].lo + (axes[d].hi - axes[d].lo) * s / (steps[d] - 1);
      (axes[d].abd ? angles[axes[d].joint].abd : angles[axes[d].joint].flex) = v;
    }
    tips.push_back(Tip(c, base, Compose(c, angles)));
  }
  return tips;
}

TEST(FingerIkTest, UnreachableTargetsGiveTheClosestReachablePoint) {
  for (const Rig& rig : Rigs()) {
    std::mt19937 rng(99);
    const FingerChainModel& c = rig.chain;
    const Vec3 first = rig.base * c.offsets[0];
    double reach = 0;
    for (int i = 1; i < c.size(); ++i) reach += c.offsets[i].norm();
    reach += c.tip_offset.norm();
    // One set of kept components for all trials, so the grid is computed once.
    const std::vector<LimitAngles> kept = RandomPoseAngles(rng, c);
    const std::vector<Vec3> grid = GridTips(c, rig.base, kept);
    std::uniform_real_distribution<double> far(1.2, 2.0);
    std::normal_distribution<double> g(0, 1);
    std::vector<double> excess, iterations;
    for (int t = 0; t < 200; ++t) {
      Vec3 dir;
      if (t % 2 == 0) {
        // Beyond a reachable fingertip, as seen from the first joint: the chain should stretch.
        dir =
            (Tip(c, rig.base, Compose(c, NewLimitedComponents(rng, c, kept))) - first).normalized();
      } else {
        dir = Vec3(g(rng), g(rng), g(rng)).normalized();  // anywhere, also behind the hand
      }
      const Vec3 target = first + far(rng) * reach * dir;
      const std::vector<Quat> initial = Compose(c, NewLimitedComponents(rng, c, kept));
      const IkResult r = SolveFingerIk(c, rig.base, initial, target);
      const std::string where = rig.name + " trial " + std::to_string(t);
      ExpectValidResult(c, rig.base, kept, r, where);
      EXPECT_FALSE(r.reached);
      EXPECT_LE(r.residual_m, (Tip(c, rig.base, initial) - target).norm() + 1e-12) << where;
      double grid_best = std::numeric_limits<double>::infinity();
      for (const Vec3& p : grid) grid_best = std::min(grid_best, (p - target).norm());
      EXPECT_LE(r.residual_m, grid_best + 1 * kMm) << where;
      excess.push_back((r.residual_m - grid_best) / kMm);
      iterations.push_back(r.iterations);
    }
    std::printf(
        "[%s] unreachable: residual - grid best (5 deg grid, %zu poses): median %.3f mm, max %.3f "
        "mm; iterations mean %.1f max %.0f\n",
        rig.name.c_str(), grid.size(), Percentile(excess, 0.5), Percentile(excess, 1.0),
        Mean(iterations), Percentile(iterations, 1.0));
  }
}

// -------------------------------------------------------------------------------------------------
// 5. Limit angles, clamping, trivial solves.

std::vector<JointLimit> AllLimits() {
  std::vector<JointLimit> limits;
  for (const Rig& rig : Rigs()) {
    for (const JointLimit& l : rig.chain.limits) {
      limits.push_back(l);
      JointLimit free = l;
      free.kind = Kind::kFree;
      limits.push_back(free);
    }
  }
  return limits;
}

TEST(LimitAnglesTest, DecomposeComposeRoundTrip) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-80 * kDegToRad, 80 * kDegToRad), any(-kPi, kPi);
  for (const JointLimit& l : AllLimits()) {
    for (int t = 0; t < 2000; ++t) {
      // Angles -> rotation -> angles: exact for limited components inside the limits and
      // |β|, |γ| < 90° (where the decomposition is unique).
      LimitAngles a;
      const double s = std::uniform_real_distribution<double>(0, 1)(rng);
      a.flex = l.kind == Kind::kFree ? any(rng) : l.flex_min + s * (l.flex_max - l.flex_min);
      a.abd = l.kind == Kind::kTwoAxis
                  ? std::uniform_real_distribution<double>(l.abd_min, l.abd_max)(rng)
                  : u(rng);
      a.twist = u(rng);
      const Quat q = ComposeFromLimit(l, a);
      const LimitAngles b = DecomposeForLimit(l, q);
      if (std::abs(std::cos(a.flex)) > 1e-6) {
        EXPECT_NEAR(b.flex, a.flex, 1e-9);
        EXPECT_NEAR(b.abd, a.abd, 1e-9);
        EXPECT_NEAR(b.twist, a.twist, 1e-9);
      }
      // Rotation -> angles -> rotation: exact for any rotation.
      const Quat r = UniformRotation(rng);
      EXPECT_LT(GeodesicAngle(ComposeFromLimit(l, DecomposeForLimit(l, r)), r), 1e-9);
    }
    // The definition: q = reference · R(a, β) · R(f, α) · R(t, γ).
    const LimitAngles a{0.4, -0.1, 0.2};
    const Quat expected = l.reference * Quat(Eigen::AngleAxisd(a.abd, l.abduction_axis)) *
                          Quat(Eigen::AngleAxisd(a.flex, l.flexion_axis)) *
                          Quat(Eigen::AngleAxisd(a.twist, l.twist_axis));
    EXPECT_LT(GeodesicAngle(ComposeFromLimit(l, a), expected), 1e-12);
  }
}

TEST(LimitAnglesTest, GimbalLockAtNinetyDegreesFlexion) {
  // α = 90° turns the twist axis onto the abduction axis: only β + γ is defined. The decomposition
  // still reproduces the rotation and, for a two-axis joint, reports β inside its range when
  // possible.
  JointLimit l;
  l.kind = Kind::kTwoAxis;
  l.flex_min = -20 * kDegToRad;
  l.flex_max = 90 * kDegToRad;
  l.abd_min = -20 * kDegToRad;
  l.abd_max = 20 * kDegToRad;
  l.reference = Quat(Eigen::AngleAxisd(0.3, Vec3(1, 2, 3).normalized()));
  for (double sum_deg : {-50.0, 0.0, 15.0, 70.0}) {
    const LimitAngles a{kPi / 2, 10 * kDegToRad, (sum_deg - 10) * kDegToRad};
    const Quat q = ComposeFromLimit(l, a);
    const LimitAngles b = DecomposeForLimit(l, q);
    EXPECT_NEAR(b.flex, kPi / 2, 1e-9);
    EXPECT_NEAR(b.abd + b.twist, sum_deg * kDegToRad, 1e-9);
    EXPECT_GE(b.abd, l.abd_min - 1e-12);
    EXPECT_LE(b.abd, l.abd_max + 1e-12);
    EXPECT_LT(GeodesicAngle(ComposeFromLimit(l, b), q), 1e-9);
    EXPECT_TRUE(WithinLimit(l, q));
    EXPECT_LT(GeodesicAngle(ClampToLimit(l, q), q), 1e-12);
  }
}

TEST(LimitAnglesTest, ClampToLimitIsIdempotentAndKeepsTheOtherComponents) {
  std::mt19937 rng(5);
  for (const JointLimit& l : AllLimits()) {
    for (int t = 0; t < 2000; ++t) {
      const Quat q = UniformRotation(rng);
      const Quat c1 = ClampToLimit(l, q);
      EXPECT_TRUE(WithinLimit(l, c1));
      EXPECT_LT(GeodesicAngle(ClampToLimit(l, c1), c1), 1e-12);
      if (l.kind == Kind::kFree) {
        EXPECT_LT(GeodesicAngle(c1, q), 1e-15);
        continue;
      }
      // In-limit rotations are returned unchanged.
      if (WithinLimit(l, q)) {
        EXPECT_LT(GeodesicAngle(c1, q), 1e-15);
      }
      // The unlimited components of q survive the clamp (compared as in ExpectValidResult).
      const LimitAngles a = DecomposeForLimit(l, q);
      const Quat twist(Eigen::AngleAxisd(a.twist, l.twist_axis));
      if (l.kind == Kind::kHinge) {
        const Quat abd(Eigen::AngleAxisd(a.abd, l.abduction_axis));
        const Quat m = abd.conjugate() * l.reference.conjugate() * c1 * twist.conjugate();
        EXPECT_LT((m * l.flexion_axis - l.flexion_axis).norm(), 1e-9);
      } else {
        const Quat m = l.reference.conjugate() * c1 * twist.conjugate();
        EXPECT_LT(std::abs((m * l.flexion_axis).dot(l.abduction_axis)), 1e-9);
      }
    }
  }
}

TEST(FingerIkTest, TargetAtTheCurrentTipReturnsAtOnce) {
  for (const Rig& rig : Rigs()) {
    std::mt19937 rng(11);
    for (int t = 0; t < 100; ++t) {
      const std::vector<Quat> initial = Compose(rig.chain, RandomPoseAngles(rng, rig.chain));
      const IkResult r =
          SolveFingerIk(rig.chain, rig.base, initial, Tip(rig.chain, rig.base, initial));
      EXPECT_LE(r.iterations, 1);
      EXPECT_TRUE(r.reached);
      EXPECT_LT(r.residual_m, 1e-12);
      for (int i = 0; i < rig.chain.size(); ++i) {
        EXPECT_LT(GeodesicAngle(r.local_rotations[i], initial[i]), 1e-12);
      }
    }
  }
}

// -------------------------------------------------------------------------------------------------
// 6. Moving an inner joint.

TEST(FingerIkTest, SolveForPointMovesAnInnerJointOnly) {
  for (const Rig& rig : Rigs()) {
    const FingerChainModel& c = rig.chain;
    const int n = c.size();
    std::mt19937 rng(13);
    for (int joint = 1; joint < n; ++joint) {
      int reached = 0;
      constexpr int kTrials = 1000;
      for (int t = 0; t < kTrials; ++t) {
        const std::vector<LimitAngles> a0 = RandomPoseAngles(rng, c);
        const std::vector<Quat> initial = Compose(c, a0);
        const Vec3 target =
            ChainPositions(c, rig.base, Compose(c, NewLimitedComponents(rng, c, a0)))[joint];
        const IkResult r = SolveFingerIkForPoint(c, rig.base, initial, joint, target);
        const std::string where = rig.name + " joint " + std::to_string(joint);
        ExpectValidResult(c, rig.base, a0, r, where);
        const std::vector<Vec3> p = ChainPositions(c, rig.base, r.local_rotations);
        EXPECT_NEAR((p[joint] - target).norm(), r.residual_m, 1e-12) << where;
        reached += r.reached;
        for (int i = joint; i < n; ++i) {
          EXPECT_EQ(r.local_rotations[i].coeffs(), initial[i].coeffs()) << where << " joint " << i;
        }
      }
      std::printf("[%s] SolveFingerIkForPoint(joint %d): reached %.1f%%\n", rig.name.c_str(), joint,
                  100.0 * reached / kTrials);
      EXPECT_GE(reached, 0.99 * kTrials) << rig.name << " joint " << joint;
    }
    // joint == n is the fingertip, as SolveFingerIk; joint 0 cannot move.
    const std::vector<Quat> initial = Compose(c, RandomPoseAngles(rng, c));
    const Vec3 target = rig.base * c.offsets[0] + Vec3(0.03, 0.04, 0.0);
    const IkResult tip = SolveFingerIkForPoint(c, rig.base, initial, n, target);
    const IkResult full = SolveFingerIk(c, rig.base, initial, target);
    EXPECT_EQ(tip.residual_m, full.residual_m);
    EXPECT_EQ(tip.iterations, full.iterations);
    const IkResult base_joint = SolveFingerIkForPoint(c, rig.base, initial, 0, target);
    EXPECT_EQ(base_joint.iterations, 0);
    EXPECT_NEAR(base_joint.residual_m, (rig.base * c.offsets[0] - target).norm(), 1e-12);
    for (int i = 0; i < n; ++i)
      EXPECT_LT(GeodesicAngle(base_joint.local_rotations[i], initial[i]), 1e-12);
  }
}

// -------------------------------------------------------------------------------------------------
// Other chains: free joints, a zero tip offset, more joints.

TEST(FingerIkTest, FreeJointsAndZeroTipOffset) {
  std::mt19937 rng(17);
  FingerSpec spec = IndexSpec();
  spec.joints.push_back({Kind::kHinge, 0, 60, 0, 0, 12});  // a fourth joint (n = 4)
  FingerChainModel c = BuildFinger(rng, spec);
  c.limits[1].kind = Kind::kFree;
  const Iso3 base = RandomRigid(rng);
  ASSERT_TRUE(c.Validate().ok()) << c.Validate();
  int reached = 0;
  for (int t = 0; t < 500; ++t) {
    const std::vector<LimitAngles> a0 = RandomPoseAngles(rng, c);
    const std::vector<Quat> initial = Compose(c, a0);
    const Vec3 target = Tip(c, base, Compose(c, NewLimitedComponents(rng, c, a0)));
    const IkResult r = SolveFingerIk(c, base, initial, target);
    ExpectValidResult(c, base, a0, r, "free trial " + std::to_string(t));
    reached += r.reached;
  }
  EXPECT_GE(reached, 495);
  // A zero tip offset: the tip is the last joint, which the last rotation cannot move.
  c.tip_offset.setZero();
  reached = 0;
  for (int t = 0; t < 100; ++t) {
    const std::vector<LimitAngles> a0 = RandomPoseAngles(rng, c);
    const std::vector<Quat> initial = Compose(c, a0);
    const Vec3 target = Tip(c, base, Compose(c, NewLimitedComponents(rng, c, a0)));
    const IkResult r = SolveFingerIk(c, base, initial, target);
    ExpectValidResult(c, base, a0, r, "zero tip trial " + std::to_string(t));
    reached += r.reached;
    EXPECT_LT(GeodesicAngle(r.local_rotations.back(), initial.back()), 1e-12);
  }
  EXPECT_GE(reached, 98);
}

TEST(FingerIkTest, SingleJointChain) {
  // One two-axis joint (a sub-chain: the MCP moving the end of the proximal phalanx).
  std::mt19937 rng(23);
  FingerChainModel full = BuildFinger(rng, IndexSpec());
  FingerChainModel c;
  c.offsets = {full.offsets[0]};
  c.limits = {full.limits[0]};
  c.tip_offset = full.offsets[1];
  ASSERT_TRUE(c.Validate().ok()) << c.Validate();
  const Iso3 base = RandomRigid(rng);
  for (int t = 0; t < 200; ++t) {
    const std::vector<LimitAngles> a0 = RandomPoseAngles(rng, c);
    const Vec3 target = Tip(c, base, Compose(c, NewLimitedComponents(rng, c, a0)));
    const IkResult r = SolveFingerIk(c, base, Compose(c, a0), target);
    ExpectValidResult(c, base, a0, r, "single joint trial " + std::to_string(t));
    EXPECT_TRUE(r.reached) << r.residual_m;
  }
}

// -------------------------------------------------------------------------------------------------
// 7. Invalid input.

void ExpectInvalid(const FingerChainModel& c, const std::string& message_part) {
  const absl::Status s = c.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << message_part;
  EXPECT_NE(std::string(s.message()).find(message_part), std::string::npos)
      << "message: " << s.message() << "\nexpected to contain: " << message_part;
  // Solving with an invalid chain does not crash: the initial pose, not reached, infinite residual.
  const std::vector<Quat> initial(c.offsets.size(), Quat::Identity());
  const IkResult r = SolveFingerIk(c, Iso3::Identity(), initial, Vec3(0.1, 0, 0));
  EXPECT_FALSE(r.reached);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_TRUE(std::isinf(r.residual_m));
  EXPECT_EQ(r.local_rotations.size(), initial.size());
}

TEST(FingerIkTest, InvalidChainsAndOptionsAreReported) {
  std::mt19937 rng(19);
  const FingerChainModel good = BuildFinger(rng, IndexSpec());
  ASSERT_TRUE(good.Validate().ok());
  {
    FingerChainModel c = good;
    c.offsets.clear();
    c.limits.clear();
    ExpectInvalid(c, "offsets.size() = 0");
    c.offsets.resize(6);
    c.limits.resize(6);
    ExpectInvalid(c, "offsets.size() = 6");
  }
  {
    FingerChainModel c = good;
    c.limits.pop_back();
    ExpectInvalid(c, "limits.size() = 2 != offsets.size() = 3");
  }
  {
    FingerChainModel c = good;
    c.offsets[1].x() = std::nan("");
    ExpectInvalid(c, "offsets[1] is not finite");
    c = good;
    c.tip_offset.z() = std::numeric_limits<double>::infinity();
    ExpectInvalid(c, "tip_offset is not finite");
  }
  {
    FingerChainModel c = good;
    c.limits[2].flex_min = 1.0;
    c.limits[2].flex_max = 0.5;
    ExpectInvalid(c, "limits[2].flex_min > flex_max");
    c = good;
    c.limits[0].abd_min = 0.3;
    c.limits[0].abd_max = -0.3;
    ExpectInvalid(c, "limits[0].abd_min > abd_max");
    c = good;
    c.limits[1].flex_max = 4.0;
    ExpectInvalid(c, "limits[1].flex_min..flex_max is outside [-pi, pi]");
    c = good;
    c.limits[1].flex_min = std::nan("");
    ExpectInvalid(c, "limits[1].flex_min/flex_max are not finite");
  }
  {
    FingerChainModel c = good;
    c.limits[1].flexion_axis *= 1.001;
    ExpectInvalid(c, "limits[1].flexion_axis is not a unit vector");
    c = good;
    c.limits[0].twist_axis =
        (c.limits[0].twist_axis + 1e-3 * c.limits[0].flexion_axis).normalized();
    ExpectInvalid(c, "limits[0].flexion_axis and twist_axis are not orthogonal");
    c = good;
    c.limits[2].abduction_axis.setConstant(std::nan(""));
    ExpectInvalid(c, "limits[2].abduction_axis is not a unit vector");
    c = good;
    c.limits[1].reference = Quat(0.5, 0, 0, 0);
    ExpectInvalid(c, "limits[1].reference is not a unit quaternion");
    c = good;
    c.limits[1].kind = static_cast<Kind>(7);
    ExpectInvalid(c, "limits[1].kind");
  }
  // Axes orthonormal only to 1e-7 are accepted (and orthonormalised internally).
  {
    FingerChainModel c = good;
    c.limits[1].twist_axis =
        (c.limits[1].twist_axis + 1e-7 * c.limits[1].flexion_axis).normalized();
    EXPECT_TRUE(c.Validate().ok()) << c.Validate();
  }

  IkOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.max_iterations = 0;
  EXPECT_NE(std::string(o.Validate().message()).find("max_iterations = 0"), std::string::npos);
  o = IkOptions();
  o.tolerance_m = 0;
  EXPECT_NE(std::string(o.Validate().message()).find("tolerance_m = 0"), std::string::npos);
  o.tolerance_m = std::nan("");
  EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument);

  // Invalid calls return the initial pose, unreached, with an infinite residual.
  const std::vector<Quat> initial(3, Quat::Identity());
  auto expect_failed = [&](const IkResult& r, size_t size) {
    EXPECT_FALSE(r.reached);
    EXPECT_EQ(r.iterations, 0);
    EXPECT_TRUE(std::isinf(r.residual_m));
    EXPECT_EQ(r.local_rotations.size(), size);
  };
  IkOptions bad;
  bad.max_iterations = 0;
  expect_failed(SolveFingerIk(good, Iso3::Identity(), initial, Vec3(0.1, 0, 0), bad), 3);
  expect_failed(SolveFingerIk(good, Iso3::Identity(), {Quat::Identity()}, Vec3(0.1, 0, 0)), 1);
  expect_failed(SolveFingerIk(good, Iso3::Identity(), initial, Vec3(std::nan(""), 0, 0)), 3);
  expect_failed(
      SolveFingerIk(good, Iso3::Identity(), {Quat::Identity(), Quat(0, 0, 0, 0), Quat::Identity()},
                    Vec3(0.1, 0, 0)),
      3);
  expect_failed(SolveFingerIkForPoint(good, Iso3::Identity(), initial, 4, Vec3(0.1, 0, 0)), 3);
  expect_failed(SolveFingerIkForPoint(good, Iso3::Identity(), initial, -1, Vec3(0.1, 0, 0)), 3);
}

}  // namespace
}  // namespace fingersynth
