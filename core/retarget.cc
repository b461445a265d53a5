#include "core/retarget.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace fingersynth {
namespace {

// Below this a bone has no direction (two joints at one place) and keeps its rest direction.
constexpr double kNoDirectionM = 1e-9;

// Bone directions of a chain in its base frame at rest: joint i → joint i+1, the last → the tip.
std::vector<Vec3> RestBones(const FingerChainModel& chain) {
  std::vector<Vec3> bones(chain.size());
  for (int i = 0; i < chain.size(); ++i)
    bones[i] = i + 1 < chain.size() ? chain.offsets[i + 1] : chain.tip_offset;
  return bones;
}

}  // namespace

absl::Status RetargetOptions::Validate() const {
  if (!(tip_weight >= 0 && tip_weight <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("retarget tip_weight = ", tip_weight, "; must be in [0, 1]"));
  }
  if (!(tip_tolerance_m > 0) || !std::isfinite(tip_tolerance_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("retarget tip_tolerance_m = ", tip_tolerance_m, "; must be finite and > 0"));
  }
  return ik.Validate();
}

absl::StatusOr<HandRetarget> HandRetarget::Create(const HandModel* source, const HandModel* target,
                                                  const RetargetOptions& options) {
  if (source == nullptr || target == nullptr)
    return absl::InvalidArgumentError("retarget: no hand model");
  FS_RETURN_IF_ERROR(options.Validate());
  const Side ss = source->hand().geometric_side(), ts = target->hand().geometric_side();
  if (ss != ts) {
    return absl::InvalidArgumentError(
        absl::StrCat("retarget: a ", SideName(ss), " hand onto a ", SideName(ts),
                     " hand, by their geometry (mirroring one into the other is not supported)"));
  }
  HandRetarget r;
  r.source_ = source;
  r.target_ = target;
  r.options_ = options;
  for (int f = 0; f < kNumFingers; ++f) {
    const int ns = source->chain(f).size(), nt = target->chain(f).size();
    if (ns < 1 || nt < 1) {
      return absl::InvalidArgumentError(absl::StrCat(
          "retarget: finger ", f, " has no joints in the ", ns < 1 ? "source" : "target"));
    }
    r.match_[f].resize(nt);
    for (int i = 0; i < nt; ++i) {
      const int k = i + ns - nt;  // aligned from the tip
      r.match_[f][i] = k >= 0 ? k : -1;
    }
    r.source_bone_[f] = RestBones(source->chain(f));
    r.target_bone_[f] = RestBones(target->chain(f));
  }
  return r;
}

void HandRetarget::TransferFrame(const std::vector<Iso3>& sg, const std::vector<Iso3>& tg,
                                 std::vector<Quat>* out, RetargetStats* stats) const {
  out->clear();
  const std::array<Vec3, kNumFingers> source_tips = source_->Fingertips(sg);
  std::vector<Quat> local;
  std::vector<Vec3> points;
  FingerChainModel scratch;
  for (int f = 0; f < kNumFingers; ++f) {
    const std::vector<int>& sj = source_->joints(f);
    const int nt = target_->chain(f).size();
    const Quat bs(source_->ChainBase(sg, f).linear());
    const Iso3 base = target_->ChainBase(tg, f);
    const Quat bt(base.linear());
    const FingerChainModel& tc = target_->chain(f);
    local.resize(nt);
    Quat prev = bt;
    Vec3 at = base.translation();  // target joint i's world position
    for (int i = 0; i < nt; ++i) {
      const int k = match_[f][i];
      at += prev * tc.offsets[i];
      Quat t = prev;
      if (k < 0) {
        // No source joint (a split thumb CMC, a metacarpal): the bone swings from its rest
        // direction to aim at where the source has the next matched joint, so the matched bones
        // after it start where the source's do. A rest rotation would keep a rig's rest-pose
        // oddities (ManipNet's thumb CMC lies about 90° from any captured pose at rest).
        int next = i + 1;
        while (next < nt && match_[f][next] < 0) ++next;
        if (next < nt) {
          const Vec3 rest = prev * target_bone_[f][i];
          const Vec3 aim = sg[sj[match_[f][next]]].translation() - at;
          if (rest.norm() > kNoDirectionM && aim.norm() > kNoDirectionM)
            t = (Quat::FromTwoVectors(rest, aim) * prev).normalized();
        }
      } else {
        const Quat delta = Quat(sg[sj[k]].linear()) * bs.conjugate();
        const Vec3 dt = bt * target_bone_[f][i], ds = bs * source_bone_[f][k];
        const Quat align = dt.norm() > kNoDirectionM && ds.norm() > kNoDirectionM
                               ? Quat::FromTwoVectors(dt, ds)
                               : Quat::Identity();
        t = (delta * align * bt).normalized();
      }
      local[i] = (prev.conjugate() * t).normalized();
      prev = t;
    }
    // The fingertip pass, within the target's joint limits widened to the transferred pose: the
    // source's captured poses often lie outside the limits a rest pose gives the target (a rig's
    // thumb especially), and the pass is to move the tip, not to pull the pose back into them.
    FingerChainModel& chain = scratch;
    chain = target_->chain(f);
    for (int i = 0; i < nt; ++i) {
      JointLimit& lim = chain.limits[i];
      if (lim.kind == JointLimit::Kind::kFree) continue;
      const LimitAngles a = DecomposeForLimit(lim, local[i]);
      lim.flex_min = std::min(lim.flex_min, a.flex);
      lim.flex_max = std::max(lim.flex_max, a.flex);
      if (lim.kind == JointLimit::Kind::kTwoAxis) {
        lim.abd_min = std::min(lim.abd_min, a.abd);
        lim.abd_max = std::max(lim.abd_max, a.abd);
      }
    }
    ChainPositions(chain, base, local, &points);
    Vec3 tip = points.back();
    const Vec3 goal = tip + options_.tip_weight * (source_tips[f] - tip);
    if ((goal - tip).norm() > options_.tip_tolerance_m) {
      IkOptions ik = options_.ik;
      ik.tolerance_m = std::max(ik.tolerance_m, options_.tip_tolerance_m);
      const IkResult solved = SolveFingerIk(chain, base, local, goal, ik);
      local = solved.local_rotations;
      ChainPositions(chain, base, local, &points);
      tip = points.back();
      if (stats) ++stats->tip_solves;
    }
    if (stats) {
      const double gap = (tip - source_tips[f]).norm();
      ++stats->finger_frames;
      stats->mean_tip_gap_m += gap;  // a sum until Transfer divides it
      stats->max_tip_gap_m = std::max(stats->max_tip_gap_m, gap);
    }
    out->insert(out->end(), local.begin(), local.end());
  }
}

absl::StatusOr<RetargetStats> HandRetarget::Transfer(const Motion& source, Motion* target) const {
  if (source.num_frames() != target->num_frames()) {
    return absl::InvalidArgumentError(absl::StrCat("retarget: the source has ", source.num_frames(),
                                                   " frames, the target ", target->num_frames()));
  }
  for (const auto* m : {source_, target_}) {
    const Skeleton& sk = (m == source_ ? source : *target).skeleton();
    for (int f = 0; f < kNumFingers; ++f) {
      for (int j : m->joints(f)) {
        if (j < 0 || j >= sk.num_joints())
          return absl::InvalidArgumentError("retarget: a hand model of another skeleton");
      }
    }
  }
  RetargetStats stats;
  std::vector<Iso3> sg, tg;
  std::vector<Quat> rotations;
  for (int t = 0; t < source.num_frames(); ++t) {
    source.GlobalTransforms(t, &sg);
    target->GlobalTransforms(t, &tg);
    TransferFrame(sg, tg, &rotations, &stats);
    int k = 0;
    for (int f = 0; f < kNumFingers; ++f) {
      for (int j : target_->joints(f)) target->SetLocalRotation(t, j, rotations[k++]);
    }
  }
  if (stats.finger_frames > 0) stats.mean_tip_gap_m /= stats.finger_frames;
  return stats;
}

std::array<Vec3, kNumFingers> NormalizedFingertips(const HandModel& model,
                                                   const std::vector<Iso3>& globals,
                                                   double hand_length_m) {
  std::array<Vec3, kNumFingers> tips = model.Fingertips(globals);
  const Iso3 to_wrist = globals[model.hand().wrist].inverse();
  for (Vec3& p : tips) p = to_wrist * p / hand_length_m;
  return tips;
}

}  // namespace fingersynth
