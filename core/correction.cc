#include "core/correction.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/check.h"

namespace fingersynth {

absl::Status CorrectionOptions::Validate() const {
  if (!(tolerance_m >= 0 && std::isfinite(tolerance_m))) {
    return absl::InvalidArgumentError("correction.tolerance_m must be finite and ≥ 0");
  }
  if (!(contact_margin_m >= 0 && std::isfinite(contact_margin_m))) {
    return absl::InvalidArgumentError("correction.contact_margin_m must be finite and ≥ 0");
  }
  if (max_passes_per_finger < 1)
    return absl::InvalidArgumentError("correction.max_passes_per_finger must be ≥ 1");
  if (opening_steps < 0) return absl::InvalidArgumentError("correction.opening_steps must be ≥ 0");
  if (!(accept_ratio > 0 && accept_ratio <= 1))
    return absl::InvalidArgumentError("correction.accept_ratio must be in (0, 1]");
  if (!(palm_fraction_of_first_bone >= 0 && palm_fraction_of_first_bone < 1)) {
    return absl::InvalidArgumentError("correction.palm_fraction_of_first_bone must be in [0, 1)");
  }
  FS_RETURN_IF_ERROR(ik.Validate());
  FS_RETURN_IF_ERROR(least_change.Validate());
  return capsule.Validate();
}

double RotationDifferenceNorm(const Quat& a, const Quat& b) {
  return 2.0 * std::sqrt(2.0) * std::sin(0.5 * GeodesicAngle(a, b));
}

WorldPenetration DeepestPenetration(const Capsule& capsule,
                                    std::span<const PlacedCollider> colliders,
                                    const CapsuleQueryOptions& options) {
  WorldPenetration best;
  for (size_t c = 0; c < colliders.size(); ++c) {
    const PlacedCollider& pc = colliders[c];
    const CapsulePenetration p = pc.geometry->Capsule(
        pc.inverse * capsule.a, pc.inverse * capsule.b, capsule.radius, options);
    if (p.depth > best.depth) {
      best.depth = p.depth;
      best.collider = static_cast<int>(c);
      best.s = p.s;
      best.axis_point = pc.pose * p.axis_point;
      best.normal = pc.pose.linear() * p.surface.normal;
      best.surface = pc.pose * p.surface.closest;
    }
  }
  return best;
}

namespace {

// Deepest penetrating capsule of a finger in a given pose; `s` is returned along the whole bone.
struct FingerDeepest {
  WorldPenetration pen;
  int bone = -1;
};

// With a finite `stop_above`, the search ends at the first capsule deeper than it (the answer is
// then only known to exceed it: for the yes/no questions of a bisection).
FingerDeepest FindDeepest(const HandModel& model, int finger, const std::vector<Vec3>& points,
                          std::span<const PlacedCollider> colliders,
                          const CorrectionOptions& options, std::vector<Capsule>* scratch,
                          double stop_above = std::numeric_limits<double>::infinity()) {
  scratch->clear();
  model.FingerCapsules(finger, points, scratch);
  FingerDeepest d;
  const double f = options.palm_fraction_of_first_bone;
  for (Capsule c : *scratch) {
    if (c.bone == 0) c.a += f * (c.b - c.a);
    WorldPenetration p = DeepestPenetration(c, colliders, options.capsule);
    if (c.bone == 0) p.s = f + p.s * (1 - f);
    if (p.depth > d.pen.depth) {
      d.pen = p;
      d.bone = c.bone;
      if (d.pen.depth > stop_above) break;
    }
  }
  return d;
}

// FindDeepest of the chain in pose q. The points and capsules are per-thread scratch: this runs for
// every finger of every frame of a correction, and the clear case must not allocate for them.
FingerDeepest FindDeepestAt(const HandModel& model, int finger, const Iso3& base,
                            const std::vector<Quat>& q, std::span<const PlacedCollider> colliders,
                            const CorrectionOptions& options,
                            double stop_above = std::numeric_limits<double>::infinity()) {
  thread_local std::vector<Vec3> points;
  thread_local std::vector<Capsule> capsules;
  ChainPositions(model.chain(finger), base, q, &points);
  return FindDeepest(model, finger, points, colliders, options, &capsules, stop_above);
}

// The greedy push-outs of CorrectFinger from out->rotations, whose deepest capsule is `deepest`;
// leaves the least-penetrating pose seen in out->rotations and its depth in out->depth_after.
void PushOut(const HandModel& model, int finger, const Iso3& base,
             std::span<const PlacedCollider> colliders, const CorrectionOptions& options,
             FingerDeepest deepest, FingerCorrection* result) {
  const FingerChainModel& chain = model.chain(finger);
  FingerCorrection& out = *result;
  // Per-thread scratch: a penetrating finger is corrected on many frames of a call, and its
  // buffers keep their capacity from one finger to the next.
  struct Scratch {
    std::vector<Quat> best_rotations, sub_initial, best_pose, candidate;
    FingerChainModel sub;
    std::vector<Iso3> frames;
  };
  thread_local Scratch scratch;
  std::vector<Quat>& best_rotations = scratch.best_rotations;
  best_rotations = out.rotations;
  double best_depth = deepest.pen.depth;
  const int n = chain.size();
  FingerChainModel& sub = scratch.sub;
  std::vector<Quat>& sub_initial = scratch.sub_initial;
  std::vector<Iso3>& frames = scratch.frames;
  frames.resize(n);
  while (deepest.pen.depth > options.tolerance_m && out.passes < options.max_passes_per_finger) {
    ++out.passes;
    int bone = deepest.bone;
    double s = deepest.pen.s;
    if (s < 1e-3 && bone > 0) {  // the joint itself: the end of the previous bone
      --bone;
      s = 1.0;
    }
    const double radius = model.radius(finger, deepest.bone);
    const Vec3 target =
        deepest.pen.surface + deepest.pen.normal * (radius + options.contact_margin_m);
    // Joint frames F_0 … F_{n-1} of the current pose.
    Iso3 f = base;
    for (int j = 0; j < n; ++j) {
      f = f * Eigen::Translation3d(chain.offsets[j]) * out.rotations[j];
      frames[j] = f;
    }
    // Innermost first: bend only the penetrating bone's own joint; if that cannot reach, add the
    // joints before it one by one. The sub-chain's "tip" is the deepest axis point, rigid in the
    // bone's frame.
    const Vec3 point_offset = s * (bone + 1 < n ? chain.offsets[bone + 1] : chain.tip_offset);
    // Each candidate is judged by the penetration it leaves (the target is only a guide: a one- or
    // two-joint sub-chain usually cannot reach a 3-D point exactly but may still clear the
    // surface).
    std::vector<Quat>& best_pose = scratch.best_pose;
    best_pose = out.rotations;
    FingerDeepest best_after = deepest;
    std::vector<Quat>& candidate = scratch.candidate;
    for (int first = bone; first >= 0; --first) {
      sub.offsets.assign(chain.offsets.begin() + first, chain.offsets.begin() + bone + 1);
      sub.limits.assign(chain.limits.begin() + first, chain.limits.begin() + bone + 1);
      sub.tip_offset = point_offset;
      sub_initial.assign(out.rotations.begin() + first, out.rotations.begin() + bone + 1);
      const Iso3 sub_base = first == 0 ? base : frames[first - 1];
      const IkResult ik = SolveFingerIk(sub, sub_base, sub_initial, target, options.ik);
      out.ik_iterations += ik.iterations;
      if (ik.local_rotations.size() != sub_initial.size()) continue;
      candidate = out.rotations;
      std::copy(ik.local_rotations.begin(), ik.local_rotations.end(), candidate.begin() + first);
      const FingerDeepest after = FindDeepestAt(model, finger, base, candidate, colliders, options);
      if (after.pen.depth < best_after.pen.depth - 1e-7) {
        best_after = after;
        best_pose = candidate;
      }
      // Innermost first: stop at the first sub-chain that solves the penetration or makes real
      // progress (later passes finish the job); longer chains move more of the finger than needed.
      const bool progress = best_after.pen.depth < deepest.pen.depth - 1e-7;
      if (progress && best_after.pen.depth <=
                          std::max(options.tolerance_m, options.accept_ratio * deepest.pen.depth))
        break;
    }
    if (best_after.pen.depth >= deepest.pen.depth - 1e-7) break;  // no sub-chain helps: stop
    out.rotations = best_pose;
    deepest = best_after;  // FindDeepest of best_pose, computed when it was a candidate
    if (deepest.pen.depth < best_depth) {
      best_depth = deepest.pen.depth;
      best_rotations = out.rotations;
    }
  }
  // Keep the least-penetrating pose seen (a late pass can overshoot into another collider).
  out.rotations = best_rotations;
  out.depth_after = best_depth;
}

// The fallback of CorrectFinger when the solver left the finger deeper than the tolerance.
void OpenFinger(const HandModel& model, int finger, const Iso3& base,
                const std::vector<Quat>& rotations, std::span<const PlacedCollider> colliders,
                const CorrectionOptions& options, FingerCorrection* result) {
  const FingerChainModel& chain = model.chain(finger);
  const int n = chain.size();
  FingerCorrection& out = *result;
  thread_local std::vector<Quat> opened_scratch;
  const double best_depth = out.depth_after;
  {
    // The greedy push-outs got stuck (typically a finger wrapped around an object against its
    // limits). Fall back to opening the finger: scale every joint's flexion toward zero (flat, or
    // flex_min when zero is outside the limit) by t ∈ [0, 1] from the original pose, and bisect for
    // the smallest t that clears the surface, so the finger ends touching it.
    auto opened = [&](double t) -> const std::vector<Quat>& {
      std::vector<Quat>& q = opened_scratch;
      q = rotations;
      for (int j = 0; j < n; ++j) {
        const JointLimit& lim = chain.limits[j];
        if (lim.kind == JointLimit::Kind::kFree) continue;
        LimitAngles a = DecomposeForLimit(lim, ClampToLimit(lim, rotations[j]));
        const double open = std::clamp(0.0, lim.flex_min, lim.flex_max);
        a.flex += t * (open - a.flex);
        q[j] = ComposeFromLimit(lim, a);
      }
      return q;
    };
    auto depth_of = [&](const std::vector<Quat>& q, double stop_above) {
      return FindDeepestAt(model, finger, base, q, colliders, options, stop_above).pen.depth;
    };
    const double open_depth = depth_of(opened(1.0), std::numeric_limits<double>::infinity());
    if (open_depth < best_depth) {
      double lo = 0, hi = 1, hi_depth = open_depth;
      for (int i = 0; i < options.opening_steps && hi_depth <= options.tolerance_m; ++i) {
        const double mid = 0.5 * (lo + hi);
        // Only whether it clears matters unless it does (then the depth is the full answer).
        const double d = depth_of(opened(mid), options.tolerance_m);
        if (d <= options.tolerance_m) {
          hi = mid, hi_depth = d;
        } else {
          lo = mid;
        }
      }
      out.rotations = opened(hi);
      out.depth_after = hi_depth;
    }
  }
}

}  // namespace

FingerCorrection CorrectFinger(const HandModel& model, int finger, const Iso3& base,
                               const std::vector<Quat>& rotations,
                               std::span<const PlacedCollider> colliders,
                               const CorrectionOptions& options) {
  FingerCorrection out;
  CorrectFinger(model, finger, base, rotations, colliders, options, &out);
  return out;
}

void CorrectFinger(const HandModel& model, int finger, const Iso3& base,
                   const std::vector<Quat>& rotations, std::span<const PlacedCollider> colliders,
                   const CorrectionOptions& options, FingerCorrection* result) {
  FS_DCHECK(&rotations != &result->rotations);
  FingerCorrection& out = *result;
  out.rotations.assign(rotations.begin(), rotations.end());
  out.passes = 0;
  out.ik_iterations = 0;
  auto clear = [&](double depth) {  // nothing to do (the common case)
    out.depth_before = out.depth_after = depth;
    out.change.assign(rotations.size(), 0.0);
  };
  if (options.solver == CorrectionSolver::kLeastChange) {
    // The solve's first evaluation is the original pose's check (the same capsule queries and the
    // same maximum as FindDeepest), so it is not asked twice.
    thread_local LeastChangeResult lc;
    SolveLeastChange(model, finger, base, rotations, colliders, options.tolerance_m,
                     options.contact_margin_m, options.palm_fraction_of_first_bone, options.capsule,
                     options.least_change, &lc);
    if (!(lc.initial_depth > options.tolerance_m)) return clear(lc.initial_depth);
    out.depth_before = lc.initial_depth;
    out.passes = std::max(1, lc.iterations);
    out.rotations = lc.rotations;
    out.depth_after = lc.depth;
  } else {
    const FingerDeepest deepest =
        FindDeepestAt(model, finger, base, out.rotations, colliders, options);
    if (!(deepest.pen.depth > options.tolerance_m)) return clear(deepest.pen.depth);
    out.depth_before = deepest.pen.depth;
    PushOut(model, finger, base, colliders, options, deepest, &out);
  }
  if (out.depth_after > options.tolerance_m && options.opening_steps > 0)
    OpenFinger(model, finger, base, rotations, colliders, options, &out);
  out.change.resize(rotations.size());
  for (size_t j = 0; j < rotations.size(); ++j)
    out.change[j] = RotationDifferenceNorm(rotations[j], out.rotations[j]);
}

HandCorrection CorrectHandPose(const HandModel& model, const Motion& motion, int frame,
                               const std::vector<Iso3>& globals,
                               std::span<const PlacedCollider> colliders,
                               const CorrectionOptions& options) {
  HandCorrection h;
  for (int f = 0; f < kNumFingers; ++f) {
    FingerCorrection& fc = h.fingers[f];
    fc = CorrectFinger(model, f, model.ChainBase(globals, f),
                       model.ChainRotations(motion, frame, f), colliders, options);
    h.depth_before = std::max(h.depth_before, fc.depth_before);
    h.depth_after = std::max(h.depth_after, fc.depth_after);
    for (double c : fc.change) h.magnitude += c;
    h.changed = h.changed || fc.passes > 0;
  }
  return h;
}

std::vector<PlacedCollider> PlaceColliders(const Take& take, int hand, int frame) {
  std::vector<PlacedCollider> placed;
  PlaceColliders(take, hand, frame, &placed);
  return placed;
}

void PlaceColliders(const Take& take, int hand, int frame, std::vector<PlacedCollider>* out) {
  std::vector<PlacedCollider>& placed = *out;
  placed.clear();
  const TakeHand& h = take.hands[hand];
  const Skeleton& sk = take.motion_of(h).skeleton();
  for (int c = 0; c < static_cast<int>(take.colliders.size()); ++c) {
    const Collider& col = take.colliders[c];
    if (col.pose.kind == ColliderPoseSource::Kind::kJoint && col.pose.motion == h.motion &&
        sk.IsAncestor(h.resolved.wrist, col.pose.joint)) {
      continue;  // attached to this hand
    }
    placed.push_back(PlacedCollider::At(col.geometry.get(), take.ColliderPose(c, frame)));
  }
}

double PosePenetration(const HandModel& model, const std::vector<Iso3>& globals,
                       std::span<const PlacedCollider> colliders,
                       const CorrectionOptions& options) {
  std::vector<Capsule> scratch;
  std::vector<Vec3> points;
  double depth = 0;
  for (int f = 0; f < kNumFingers; ++f) {
    model.FingerPoints(globals, f, &points);
    depth = std::max(depth, FindDeepest(model, f, points, colliders, options, &scratch).pen.depth);
  }
  return depth;
}

absl::StatusOr<TrackCorrectionStats> CorrectTakeHand(const Take& take, int hand,
                                                     const HandModel& model,
                                                     const CorrectionOptions& options, Motion* out,
                                                     const std::function<void(int)>& progress) {
  FS_RETURN_IF_ERROR(options.Validate());
  if (hand < 0 || hand >= static_cast<int>(take.hands.size())) {
    return absl::InvalidArgumentError(absl::StrCat(take.source, ": no hand ", hand));
  }
  const Motion& motion = take.motion_of(take.hands[hand]);
  *out = motion;
  TrackCorrectionStats stats;
  stats.frames = motion.num_frames();
  stats.depth_before.resize(stats.frames);
  stats.depth_after.resize(stats.frames);
  stats.magnitude.resize(stats.frames);
  std::vector<Iso3> globals;
  for (int t = 0; t < stats.frames; ++t) {
    if (progress && t % 64 == 0) progress(t);
    motion.GlobalTransforms(t, &globals);
    const std::vector<PlacedCollider> colliders = PlaceColliders(take, hand, t);
    const HandCorrection hc = CorrectHandPose(model, motion, t, globals, colliders, options);
    stats.depth_before[t] = hc.depth_before;
    stats.depth_after[t] = hc.depth_after;
    stats.magnitude[t] = hc.magnitude;
    if (hc.changed) ++stats.frames_changed;
    for (int f = 0; f < kNumFingers; ++f) {
      stats.ik_iterations += hc.fingers[f].ik_iterations;
      if (hc.fingers[f].passes == 0) continue;
      const std::vector<int>& joints = model.joints(f);
      for (size_t j = 0; j < joints.size(); ++j)
        out->SetLocalRotation(t, joints[j], hc.fingers[f].rotations[j]);
    }
  }
  if (progress) progress(stats.frames);
  return stats;
}

}  // namespace fingersynth
