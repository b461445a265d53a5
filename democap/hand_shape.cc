#include "democap/hand_shape.h"

#include <algorithm>

namespace fingersynth::democap {
namespace {

constexpr double kMcp = 85 * kDegToRad, kPip = 100 * kDegToRad, kDip = 70 * kDegToRad;
constexpr double kThumbCmc = 40 * kDegToRad, kThumbMcp = 50 * kDegToRad, kThumbIp = 70 * kDegToRad;
constexpr double kSpread = 15 * kDegToRad, kOpposition = 55 * kDegToRad;
constexpr int kBisections = 14;

}  // namespace

HandShape HandShape::Lerp(const HandShape& a, const HandShape& b, double t) {
  HandShape s;
  for (int f = 0; f < 5; ++f) {
    s.proximal[f] = a.proximal[f] + t * (b.proximal[f] - a.proximal[f]);
    s.distal[f] = a.distal[f] + t * (b.distal[f] - a.distal[f]);
    s.spread[f] = a.spread[f] + t * (b.spread[f] - a.spread[f]);
  }
  s.opposition = a.opposition + t * (b.opposition - a.opposition);
  return s;
}

std::vector<Quat> FingerRotations(const HandModel& model, int f, const HandShape& s) {
  const FingerChainModel& c = model.chain(f);
  std::vector<Quat> q(c.size());
  if (f == 0) {
    q[0] =
        ComposeFromLimit(c.limits[0], {s.proximal[0] * kThumbCmc, s.opposition * kOpposition, 0});
    q[1] = ComposeFromLimit(c.limits[1], {s.distal[0] * kThumbMcp, 0, 0});
    q[2] = ComposeFromLimit(c.limits[2], {s.distal[0] * kThumbIp, 0, 0});
  } else {
    q[0] = ComposeFromLimit(c.limits[0], {s.proximal[f] * kMcp, s.spread[f] * kSpread, 0});
    q[1] = ComposeFromLimit(c.limits[1], {s.distal[f] * kPip, 0, 0});
    q[2] = ComposeFromLimit(c.limits[2], {s.distal[f] * kDip, 0, 0});
  }
  for (int j = 0; j < c.size(); ++j) q[j] = ClampToLimit(c.limits[j], q[j]);
  return q;
}

void ApplyHandShape(const DemoRig& rig, int side, const HandShape& shape, Pose* pose) {
  const HandModel& model = rig.hands[side];
  for (int f = 0; f < 5; ++f) {
    const std::vector<Quat> q = FingerRotations(model, f, shape);
    const std::vector<int>& joints = model.joints(f);
    for (size_t j = 0; j < joints.size(); ++j) pose->local[joints[j]] = q[j];
  }
}

double FingerDepth(const HandModel& model, int f, const Iso3& hand_world, const HandShape& shape,
                   std::span<const PlacedCollider> colliders) {
  const std::vector<Vec3> pts = ChainPositions(
      model.chain(f), hand_world, FingerRotations(model, f, shape));  // bases hang below the hand
  std::vector<Capsule> caps;
  model.FingerCapsules(f, pts, &caps);
  double depth = 0;
  for (const Capsule& c : caps) depth = std::max(depth, DeepestPenetration(c, colliders, {}).depth);
  return depth;
}

WorldPenetration HandPenetration(const HandModel& model, const Iso3& hand_world,
                                 const HandShape& shape,
                                 std::span<const PlacedCollider> colliders) {
  WorldPenetration worst;
  std::vector<Capsule> caps;
  for (int f = 0; f < 5; ++f) {
    caps.clear();
    model.FingerCapsules(
        f, ChainPositions(model.chain(f), hand_world, FingerRotations(model, f, shape)), &caps);
    for (const Capsule& c : caps) {
      const WorldPenetration p = DeepestPenetration(c, colliders, {});
      if (p.depth > worst.depth) worst = p;
    }
  }
  return worst;
}

WorldPenetration HandPenetrationOfPose(const HandModel& model, const std::vector<Iso3>& globals,
                                       std::span<const PlacedCollider> colliders) {
  WorldPenetration worst;
  std::vector<Capsule> caps;
  model.Capsules(globals, &caps);
  for (const Capsule& c : caps) {
    const WorldPenetration p = DeepestPenetration(c, colliders, {});
    if (p.depth > worst.depth) worst = p;
  }
  return worst;
}

namespace {

// `base` with finger f's parameters (and the thumb's opposition) blended from a to b by t.
HandShape BlendFinger(const HandShape& base, const HandShape& a, const HandShape& b, int f,
                      double t) {
  HandShape s = base;
  s.proximal[f] = a.proximal[f] + t * (b.proximal[f] - a.proximal[f]);
  s.distal[f] = a.distal[f] + t * (b.distal[f] - a.distal[f]);
  s.spread[f] = a.spread[f] + t * (b.spread[f] - a.spread[f]);
  if (f == 0) s.opposition = a.opposition + t * (b.opposition - a.opposition);
  return s;
}

// Largest t in [0, 1] with depth(blend(t)) ≤ tol, assuming blend(0) is clear (bisection; t = 1 if
// clear).
template <typename Blend>
double LastClear(const HandModel& model, int f, const Iso3& hand,
                 std::span<const PlacedCollider> colliders, double tol, Blend blend) {
  if (FingerDepth(model, f, hand, blend(1.0), colliders) <= tol) return 1.0;
  double lo = 0, hi = 1;
  for (int i = 0; i < kBisections; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (FingerDepth(model, f, hand, blend(mid), colliders) <= tol) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return lo;
}

}  // namespace

HandShape CloseOnto(const HandModel& model, const Iso3& hand, const HandShape& from,
                    const HandShape& to, std::span<const PlacedCollider> colliders, double tol,
                    std::array<bool, 5>* touching) {
  HandShape out = from;
  for (int f = 0; f < 5; ++f) {
    // Stage 1: the whole finger closes together.
    auto stage1 = [&](double t) { return BlendFinger(out, from, to, f, t); };
    if (FingerDepth(model, f, hand, stage1(0), colliders) > tol) {
      if (touching) (*touching)[f] = true;
      continue;  // already in contact at the start: leave it (the caller opens it if needed)
    }
    const double t1 = LastClear(model, f, hand, colliders, tol, stage1);
    out = stage1(t1);
    bool touched = t1 < 1.0;
    if (touched) {
      // Stage 2: the distal joints keep closing around the object.
      const double d0 = out.distal[f];
      auto stage2 = [&](double t) {
        HandShape s = out;
        s.distal[f] = d0 + t * (std::max(d0, to.distal[f] + 0.35) - d0);
        return s;
      };
      out = stage2(LastClear(model, f, hand, colliders, tol, stage2));
    }
    if (touching) (*touching)[f] = touched;
  }
  return out;
}

HandShape OpenUntilClear(const HandModel& model, const Iso3& hand, const HandShape& shape,
                         const HandShape& open, std::span<const PlacedCollider> colliders,
                         double tol) {
  HandShape out = shape;
  for (int f = 0; f < 5; ++f) {
    if (FingerDepth(model, f, hand, out, colliders) <= tol) continue;
    // t = 0: fully open, 1: the given shape.
    auto blend = [&](double t) { return BlendFinger(out, open, shape, f, t); };
    if (FingerDepth(model, f, hand, blend(0), colliders) > tol) {
      out = blend(0);  // even open it touches: the caller must move the hand
      continue;
    }
    out = blend(LastClear(model, f, hand, colliders, tol, blend));
  }
  return out;
}

}  // namespace fingersynth::democap
