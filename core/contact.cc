#include "core/contact.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/correction.h"
#include "core/ik.h"

namespace fingersynth {

namespace {

// Signed distance of p (the shape's frame): the grid where allowed and it answers, else exact.
double Distance(const ColliderGeometry& g, const Vec3& p, bool approximate) {
  double d = 0;
  const DistanceGrid* grid = approximate ? g.grid() : nullptr;
  if (grid != nullptr && grid->Lookup(p, &d)) return d;
  return g.SignedDistance(p);
}

}  // namespace

double TipClearance(const Vec3& tip, double radius, std::span<const PlacedCollider> colliders,
                    double cap, bool approximate) {
  double best = cap;
  for (const PlacedCollider& c : colliders) {
    const Vec3 p = c.inverse * tip;
    // Cheap reject: the box is already farther than the best clearance so far.
    if (c.geometry->bounds().exteriorDistance(p) - radius >= best) continue;
    best = std::min(best, Distance(*c.geometry, p, approximate) - radius);
  }
  return best;
}

std::array<double, kNumFingers> TipClearances(const HandModel& model,
                                              const std::vector<Iso3>& globals,
                                              std::span<const PlacedCollider> colliders,
                                              double cap) {
  std::array<double, kNumFingers> out{};
  const std::array<Vec3, kNumFingers> tips = model.Fingertips(globals);
  for (int f = 0; f < kNumFingers; ++f) {
    out[f] = TipClearance(tips[f], model.radius(f, model.num_bones(f) - 1), colliders, cap);
  }
  return out;
}

absl::Status ContactSensorOptions::Validate() const {
  if (curl_samples < 1 || curl_samples > 32) {
    return absl::InvalidArgumentError("curl_samples must be in [1, 32]");
  }
  if (!(curl_max_rad >= 0 && curl_max_rad <= kPi)) {
    return absl::InvalidArgumentError("curl_max_rad must be in [0, π]");
  }
  if (!(cap_m > 0 && cap_m < 1)) return absl::InvalidArgumentError("cap_m must be in (0, 1)");
  return absl::OkStatus();
}

std::vector<Vec3> ContactSensorPoints(const HandModel& model, const Skeleton& skeleton,
                                      const ContactSensorOptions& options) {
  // Rest-pose global transforms: offsets only (parents precede children).
  const int n = skeleton.num_joints();
  std::vector<Iso3> rest(n, Iso3::Identity());
  for (int j = 0; j < n; ++j) {
    const Joint& joint = skeleton.joint(j);
    const Iso3 local(Eigen::Translation3d(joint.offset));
    rest[j] = joint.parent >= 0 ? rest[joint.parent] * local : local;
  }
  const Iso3 to_wrist = rest[model.hand().wrist].inverse();
  std::vector<Vec3> points;
  std::vector<Quat> pose;
  std::vector<Vec3> chain_points;
  for (int f = 0; f < kNumFingers; ++f) {
    const FingerChainModel& chain = model.chain(f);
    const Iso3 base = model.ChainBase(rest, f);
    for (int i = 0; i < options.curl_samples; ++i) {
      const double u =
          options.curl_samples > 1 ? options.curl_max_rad * i / (options.curl_samples - 1) : 0.0;
      pose.assign(chain.size(), Quat::Identity());
      for (int j = 0; j < chain.size(); ++j) {
        const JointLimit& lim = chain.limits[j];
        if (lim.kind == JointLimit::Kind::kFree) continue;
        LimitAngles a = DecomposeForLimit(lim, Quat::Identity());
        a.flex =
            std::clamp(a.flex + u, std::min(lim.flex_min, a.flex), std::max(lim.flex_max, a.flex));
        pose[j] = ComposeFromLimit(lim, a);
      }
      ChainPositions(chain, base, pose, &chain_points);
      points.push_back(to_wrist * chain_points.back());
    }
  }
  return points;
}

void MeasureContactSensors(std::span<const Vec3> points, const Iso3& wrist,
                           std::span<const PlacedCollider> colliders,
                           const ContactSensorOptions& options, float* out) {
  const double cap = options.cap_m;
  for (size_t i = 0; i < points.size(); ++i) {
    const Vec3 p = wrist * points[i];
    double best = cap;
    for (const PlacedCollider& c : colliders) {
      const Vec3 q = c.inverse * p;
      if (c.geometry->bounds().exteriorDistance(q) >= best) continue;
      // The grid where it answers (within its error bound: a sensor is a coarse description),
      // else the exact query.
      best = std::min(best, Distance(*c.geometry, q, true));
    }
    out[i] = static_cast<float>(std::clamp(best, -cap, cap));
  }
}

absl::Status ContactCloseOptions::Validate() const {
  if (!(reach_m > 0 && reach_m < 1)) return absl::InvalidArgumentError("reach_m must be in (0, 1)");
  if (!(target_m >= 0 && target_m < reach_m)) {
    return absl::InvalidArgumentError("target_m must be in [0, reach_m)");
  }
  if (!(max_curl_rad > 0 && max_curl_rad <= kPi)) {
    return absl::InvalidArgumentError("max_curl_rad must be in (0, π]");
  }
  if (scan_steps < 1 || scan_steps > 1000) {
    return absl::InvalidArgumentError("scan_steps must be in [1, 1000]");
  }
  if (bisect_steps < 0 || bisect_steps > 60) {
    return absl::InvalidArgumentError("bisect_steps must be in [0, 60]");
  }
  if (!(max_depth_m >= 0 && max_depth_m < 1)) {
    return absl::InvalidArgumentError("max_depth_m must be in [0, 1)");
  }
  if (!(palm_fraction >= 0 && palm_fraction < 1)) {
    return absl::InvalidArgumentError("palm_fraction must be in [0, 1)");
  }
  return capsule.Validate();
}

namespace {

// A limited joint's rotation with its flexion moved by u, clamped into the limits widened to
// include the original (a captured pose may lie outside them).
Quat CurlJoint(const JointLimit& lim, LimitAngles a, double u) {
  const double lo = std::min(lim.flex_min, a.flex), hi = std::max(lim.flex_max, a.flex);
  a.flex = std::clamp(a.flex + u, lo, hi);
  return ComposeFromLimit(lim, a);
}

// The deepest penetration of a finger's capsules, the palm part of the first bone left out.
double CapsulesDepth(std::span<const Capsule> capsules, std::span<const PlacedCollider> colliders,
                     const ContactCloseOptions& options) {
  double depth = 0;
  for (Capsule c : capsules) {
    if (c.bone == 0) c.a += options.palm_fraction * (c.b - c.a);
    depth = std::max(depth, DeepestPenetration(c, colliders, options.capsule).depth);
  }
  return depth;
}

// The finger's pose at curl u, its tip clearance and its deepest capsule penetration.
struct CurlPath {
  const HandModel& model;
  int finger;
  const Iso3& base;
  const std::vector<Quat>& rotations;
  const ContactCloseOptions& options;
  std::span<const PlacedCollider> colliders;
  std::vector<LimitAngles> angles;  // of `rotations`, per joint
  double radius = 0;
  std::vector<Quat> pose;
  std::vector<Vec3> points;
  std::vector<Capsule> capsules;

  const FingerChainModel& chain() const { return model.chain(finger); }
  void Pose(double u) {
    pose = rotations;
    const FingerChainModel& c = chain();
    for (int j = 0; j < c.size(); ++j) {
      const JointLimit& lim = c.limits[j];
      if (lim.kind != JointLimit::Kind::kFree) pose[j] = CurlJoint(lim, angles[j], u);
    }
  }
  // Poses the finger at u (u = 0: the original rotations) and measures its tip clearance; the
  // capsules' depth (the costly part) is measured when a question needs it (Touches, Depth).
  struct Measure {
    double u = 0, clearance = 0, depth = 0;
    bool has_depth = false;
  };
  double posed_u = std::numeric_limits<double>::quiet_NaN();  // what pose and points hold
  void PoseAt(double u) {
    if (u == posed_u) return;
    if (u == 0) {
      pose = rotations;
    } else {
      Pose(u);
    }
    ChainPositions(chain(), base, pose, &points);
    posed_u = u;
  }
  Measure At(double u) {
    PoseAt(u);
    Measure m;
    m.u = u;
    m.clearance = TipClearance(points.back(), radius, colliders, options.reach_m,
                               options.capsule.approximate);
    return m;
  }
  double Depth(Measure& m) {
    if (!m.has_depth) {
      PoseAt(m.u);
      capsules.clear();  // FingerCapsules appends
      model.FingerCapsules(finger, points, &capsules);
      m.depth = CapsulesDepth(capsules, colliders, options);
      m.has_depth = true;
    }
    return m.depth;
  }
  // A tip within the target touches whatever the depth; else the capsules decide.
  bool Touches(Measure& m) {
    return m.clearance <= options.target_m || Depth(m) > options.max_depth_m;
  }
};

}  // namespace

void CurlFinger(const HandModel& model, int finger, const std::vector<Quat>& rotations, double u,
                std::vector<Quat>* out) {
  const FingerChainModel& c = model.chain(finger);
  *out = rotations;
  if (static_cast<int>(rotations.size()) != c.size()) return;
  for (int j = 0; j < c.size(); ++j) {
    const JointLimit& lim = c.limits[j];
    if (lim.kind != JointLimit::Kind::kFree)
      (*out)[j] = CurlJoint(lim, DecomposeForLimit(lim, rotations[j]), u);
  }
}

double FingerPenetration(const HandModel& model, int finger, const Iso3& base,
                         const std::vector<Quat>& rotations,
                         std::span<const PlacedCollider> colliders,
                         const ContactCloseOptions& options) {
  const std::vector<Vec3> points = ChainPositions(model.chain(finger), base, rotations);
  std::vector<Capsule> capsules;
  model.FingerCapsules(finger, points, &capsules);
  return CapsulesDepth(capsules, colliders, options);
}

ContactCloseResult CloseToContact(const HandModel& model, int finger, const Iso3& base,
                                  const std::vector<Quat>& rotations,
                                  std::span<const PlacedCollider> colliders,
                                  const ContactCloseOptions& options, std::vector<Quat>* out) {
  ContactCloseResult r;
  *out = rotations;
  const FingerChainModel& chain = model.chain(finger);
  if (static_cast<int>(rotations.size()) != chain.size() || colliders.empty()) return r;
  CurlPath path{model, finger, base, rotations, options, colliders};
  path.radius = model.radius(finger, model.num_bones(finger) - 1);
  path.angles.resize(chain.size());
  for (int j = 0; j < chain.size(); ++j) {
    if (chain.limits[j].kind != JointLimit::Kind::kFree) {
      path.angles[j] = DecomposeForLimit(chain.limits[j], rotations[j]);
    }
  }
  CurlPath::Measure m0 = path.At(0);
  r.clearance_before = r.clearance_after = m0.clearance;
  // Out of reach, or already touching: nothing moves (and the depth is not measured).
  if (!(m0.clearance < options.reach_m)) return r;
  r.in_reach = true;
  if (m0.clearance <= options.target_m) {
    r.touching = true;
    return r;
  }
  r.depth_after = path.Depth(m0);
  if (path.Touches(m0)) return r;  // penetrating: left alone
  const double step = options.max_curl_rad / options.scan_steps;
  for (int k = 1; k <= options.scan_steps; ++k) {
    for (const double sign : {1.0, -1.0}) {
      const double u = sign * k * step;
      CurlPath::Measure mo = path.At(u);
      if (!path.Touches(mo)) continue;
      // Bisect (u − sign·step, u]: the outer end touches, the inner one does not.
      double inner = u - sign * step, outer = u;
      CurlPath::Measure mi = inner == 0 ? m0 : path.At(inner);  // does not touch
      for (int b = 0; b < options.bisect_steps; ++b) {
        const double mid = 0.5 * (inner + outer);
        CurlPath::Measure mm = path.At(mid);
        if (path.Touches(mm)) {
          outer = mid;
          mo = mm;
        } else {
          inner = mid;
          mi = mm;
        }
      }
      // The outer end when it does not penetrate too deep, else the inner one (at rest against the
      // surface some other capsule met).
      const bool too_deep = path.Depth(mo) > options.max_depth_m;
      const double chosen = too_deep ? inner : outer;
      CurlPath::Measure& mc = too_deep ? mi : mo;
      r.resting = too_deep;
      r.touching = mc.clearance <= options.target_m;
      r.clearance_after = mc.clearance;
      r.depth_after = path.Depth(mc);
      r.curl_rad = chosen;
      if (chosen != 0) {
        path.PoseAt(chosen);
        *out = path.pose;
      }
      return r;
    }
  }
  return r;
}

}  // namespace fingersynth
