#include "core/hand_model.h"

#include <cmath>

namespace fingersynth {
namespace {

// Rest-pose world positions (all channels zero, root at its offset).
std::vector<Vec3> RestPositions(const Skeleton& sk) {
  std::vector<Vec3> p(sk.num_joints());
  for (int i = 0; i < sk.num_joints(); ++i) {
    const int parent = sk.joint(i).parent;
    p[i] = (parent >= 0 ? p[parent] : Vec3::Zero()) + sk.joint(i).offset;
  }
  return p;
}

Vec3 Perpendicular(const Vec3& v, const Vec3& to) {
  Vec3 r = v - v.dot(to) * to;
  if (r.norm() < 1e-9) r = to.unitOrthogonal();
  return r.normalized();
}

}  // namespace

absl::Status HandModelOptions::Validate() const {
  for (int f = 0; f < kNumFingers; ++f) {
    if (radii_m[f].empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("radii_m.", FingerName(f), ": needs at least one radius"));
    }
    for (double r : radii_m[f]) {
      if (!(r > 0 && std::isfinite(r))) {
        return absl::InvalidArgumentError(
            absl::StrCat("radii_m.", FingerName(f), ": radii must be finite and > 0"));
      }
    }
  }
  if (!(radius_scale > 0 && std::isfinite(radius_scale))) {
    return absl::InvalidArgumentError("radius_scale must be finite and > 0");
  }
  if (!(tip_length_ratio > 0 && std::isfinite(tip_length_ratio))) {
    return absl::InvalidArgumentError("tip_length_ratio must be finite and > 0");
  }
  if (!(tip_length_m >= 0 && std::isfinite(tip_length_m))) {
    return absl::InvalidArgumentError("tip_length_m must be finite and ≥ 0");
  }
  const std::array<std::pair<double, double>, 6> ranges = {
      {{mcp_flex_min_deg, mcp_flex_max_deg},
       {pip_flex_min_deg, pip_flex_max_deg},
       {dip_flex_min_deg, dip_flex_max_deg},
       {thumb_cmc_flex_min_deg, thumb_cmc_flex_max_deg},
       {thumb_mcp_flex_min_deg, thumb_mcp_flex_max_deg},
       {thumb_ip_flex_min_deg, thumb_ip_flex_max_deg}}};
  for (const auto& [lo, hi] : ranges) {
    if (!(lo <= hi) || !std::isfinite(lo) || !std::isfinite(hi) || hi - lo > 360) {
      return absl::InvalidArgumentError(
          "joint limit ranges must be finite with min ≤ max (degrees)");
    }
  }
  if (!(mcp_abd_deg >= 0 && thumb_cmc_abd_deg >= 0)) {
    return absl::InvalidArgumentError("abduction limits must be ≥ 0 degrees");
  }
  return absl::OkStatus();
}

absl::StatusOr<HandModel> HandModel::Build(const Skeleton& sk, const ResolvedHand& hand,
                                           const HandModelOptions& options) {
  FS_RETURN_IF_ERROR(options.Validate());
  HandModel m;
  m.hand_ = hand;
  const std::vector<Vec3> rest = RestPositions(sk);
  const Vec3 wrist = rest[hand.wrist];
  const Vec3 index_base = rest[hand.fingers[1].front()];
  const Vec3 pinky_base = rest[hand.fingers[4].front()];
  Vec3 forward = Vec3::Zero();
  for (int f = 1; f < kNumFingers; ++f) forward += rest[hand.fingers[f].front()] - wrist;
  const Vec3 radial = index_base - pinky_base;  // toward the thumb
  // The joint-limit axes follow the hand map's side, not its geometric side: a mirrored capture
  // (ManipNet's) also twists its finger bases by about 180° about their bones, which turns the
  // frames its other joints flex in back to this convention (tests/core/retarget_test.cc
  // AMirroredCaptureFitsTheLimitsOfItsSidesConvention).
  const Side side = hand.side;
  Vec3 palm = side == Side::kRight ? radial.cross(forward) : forward.cross(radial);
  if (palm.norm() < 1e-9 || radial.norm() < 1e-9) {
    return absl::InvalidArgumentError(
        "hand rest pose is degenerate: the finger bases are collinear with the wrist, so the palm "
        "has no normal");
  }
  palm.normalize();
  const Vec3 ulnar = -radial.normalized();
  const double turn = options.thumb_flexion_turn_deg * kDegToRad;
  const Vec3 thumb_palm = (std::cos(turn) * palm + std::sin(turn) * ulnar).normalized();
  const double d2r = kDegToRad;

  for (int f = 0; f < kNumFingers; ++f) {
    const std::vector<int>& c = hand.fingers[f];
    const int n = static_cast<int>(c.size());
    FingerChainModel& chain = m.chains_[f];
    m.base_parent_[f] = sk.joint(c[0]).parent;  // exists: the chain hangs below the wrist
    chain.offsets.resize(n);
    for (int i = 0; i < n; ++i) chain.offsets[i] = sk.joint(c[i]).offset;
    const Joint& last = sk.joint(c[n - 1]);
    if (hand.tips[f] >= 0) {
      chain.tip_offset = sk.joint(hand.tips[f]).offset;
    } else if (last.end_site && last.end_site->norm() > 1e-9) {
      chain.tip_offset = *last.end_site;
    } else {
      const Vec3 dir = chain.offsets[n - 1].normalized();
      const double len = options.tip_length_m > 0
                             ? options.tip_length_m
                             : options.tip_length_ratio * chain.offsets[n - 1].norm();
      chain.tip_offset = dir * len;
    }
    for (int i = 0; i < n; ++i) {
      if (chain.offsets[i].norm() < 1e-9 && i > 0) {
        return absl::InvalidArgumentError(absl::StrCat(FingerName(f), " finger: joint ",
                                                       sk.joint(c[i]).name,
                                                       " has a zero offset (zero-length bone)"));
      }
    }
    if (chain.tip_offset.norm() < 1e-9) {
      return absl::InvalidArgumentError(
          absl::StrCat(FingerName(f), " finger: zero-length last bone"));
    }
    chain.limits.resize(n);
    for (int i = 0; i < n; ++i) {
      const Vec3 bone = (i + 1 < n ? chain.offsets[i + 1] : chain.tip_offset).normalized();
      const Vec3 s = Perpendicular(f == 0 ? thumb_palm : palm, bone);
      JointLimit& lim = chain.limits[i];
      lim.twist_axis = bone;
      // Positive abduction moves the bone toward the little finger on both hands (the mirror image
      // of a right hand's axis for a left hand).
      lim.abduction_axis = side == Side::kRight ? s : Vec3(-s);
      lim.flexion_axis = bone.cross(s).normalized();
      const bool hinge = i >= n - 2;
      lim.kind = hinge ? JointLimit::Kind::kHinge : JointLimit::Kind::kTwoAxis;
      // Ranges (degrees) for the two-axis base joint(s), the first hinge and the last hinge.
      struct Range {
        double lo, hi, abd;
      };
      const std::array<Range, 3> ranges =
          f == 0
              ? std::array<Range, 3>{{{options.thumb_cmc_flex_min_deg,
                                       options.thumb_cmc_flex_max_deg, options.thumb_cmc_abd_deg},
                                      {options.thumb_mcp_flex_min_deg,
                                       options.thumb_mcp_flex_max_deg, 0},
                                      {options.thumb_ip_flex_min_deg, options.thumb_ip_flex_max_deg,
                                       0}}}
              : std::array<Range, 3>{
                    {{options.mcp_flex_min_deg, options.mcp_flex_max_deg, options.mcp_abd_deg},
                     {options.pip_flex_min_deg, options.pip_flex_max_deg, 0},
                     {options.dip_flex_min_deg, options.dip_flex_max_deg, 0}}};
      const Range& r = ranges[!hinge ? 0 : (i == n - 2 ? 1 : 2)];
      lim.flex_min = r.lo * d2r;
      lim.flex_max = r.hi * d2r;
      if (!hinge) {
        lim.abd_min = -r.abd * d2r;
        lim.abd_max = r.abd * d2r;
      }
    }
    // Radii aligned at the fingertip: the last bone takes the list's last radius.
    const std::vector<double>& list = options.radii_m[f];
    m.radii_[f].resize(n);
    for (int i = 0; i < n; ++i) {
      const int k = static_cast<int>(list.size()) - n + i;
      m.radii_[f][i] = list[std::max(0, k)] * options.radius_scale;
    }
    FS_RETURN_IF_ERROR(WithContext(chain.Validate(), absl::StrCat(FingerName(f), " finger chain")));
  }
  return m;
}

int HandModel::num_capsules() const {
  int n = 0;
  for (const auto& r : radii_) n += static_cast<int>(r.size());
  return n;
}

Iso3 HandModel::ChainBase(const std::vector<Iso3>& globals, int finger) const {
  return globals[base_parent_[finger]];
}

std::vector<Quat> HandModel::ChainRotations(const Motion& motion, int frame, int finger) const {
  std::vector<Quat> q;
  for (int j : hand_.fingers[finger]) q.push_back(motion.LocalRotation(frame, j));
  return q;
}

std::vector<Vec3> HandModel::FingerPoints(const std::vector<Iso3>& globals, int finger) const {
  std::vector<Vec3> p;
  p.reserve(hand_.fingers[finger].size() + 1);
  FingerPoints(globals, finger, &p);
  return p;
}

void HandModel::FingerPoints(const std::vector<Iso3>& globals, int finger,
                             std::vector<Vec3>* out) const {
  const std::vector<int>& c = hand_.fingers[finger];
  out->clear();
  for (int j : c) out->push_back(globals[j].translation());
  out->push_back(globals[c.back()] * chains_[finger].tip_offset);
}

void HandModel::FingerCapsules(int finger, const std::vector<Vec3>& points,
                               std::vector<Capsule>* out) const {
  for (size_t i = 0; i + 1 < points.size(); ++i) {
    out->push_back(
        Capsule{points[i], points[i + 1], radii_[finger][i], finger, static_cast<int>(i)});
  }
}

void HandModel::Capsules(const std::vector<Iso3>& globals, std::vector<Capsule>* out) const {
  out->clear();
  std::vector<Vec3> points;
  for (int f = 0; f < kNumFingers; ++f) {
    FingerPoints(globals, f, &points);
    FingerCapsules(f, points, out);
  }
}

std::array<Vec3, kNumFingers> HandModel::Fingertips(const std::vector<Iso3>& globals) const {
  std::array<Vec3, kNumFingers> tips;
  for (int f = 0; f < kNumFingers; ++f)
    tips[f] = globals[hand_.fingers[f].back()] * chains_[f].tip_offset;
  return tips;
}

}  // namespace fingersynth
