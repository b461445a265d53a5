#include "synth/synthesize.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>

#include "core/json_util.h"
#include "core/options_json.h"

namespace fingersynth::synth {

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

Quat ReadQuat(const float* p) { return Quat(p[0], p[1], p[2], p[3]).normalized(); }

int SideIndex(Side s) { return s == Side::kLeft ? 0 : 1; }

// Where a candidate's finger rotations come from: a class's corrected variant or the capture.
struct Source {
  const DbHand* hand = nullptr;
  const DbSegment* segment = nullptr;
  int variant_class = -1;  // -1: captured rotations
  const float* Row(int i) const {
    const int j4 = hand->num_joints() * 4;
    if (variant_class >= 0) {
      return &hand->variants[variant_class].rotations[static_cast<size_t>(segment->variant_row + i) * j4];
    }
    return &hand->rotations[static_cast<size_t>(segment->row_begin + i) * j4];
  }
  int length() const { return segment->length(); }
};

// Frame i of a source time-warped onto n frames (frame i ↔ source position i (m−1)/(n−1)): J
// rotations into out.
void WarpFrame(const Source& src, int n, int i, int num_joints, Quat* out) {
  const int m = src.length();
  const double u = n == 1 ? 0.0 : static_cast<double>(i) * (m - 1) / (n - 1);
  const int i0 = std::min(static_cast<int>(std::floor(u)), m - 1);
  const int i1 = std::min(i0 + 1, m - 1);
  const double a = u - i0;
  const float* r0 = src.Row(i0);
  const float* r1 = src.Row(i1);
  for (int j = 0; j < num_joints; ++j) {
    const Quat q0 = ReadQuat(r0 + 4 * j);
    out[j] = a == 0 ? q0 : SlerpNear(q0, ReadQuat(r1 + 4 * j), a);
  }
}

// All n frames (n × J rotations).
void WarpInto(const Source& src, int n, int num_joints, Quat* out) {
  for (int i = 0; i < n; ++i) WarpFrame(src, n, i, num_joints, out + static_cast<size_t>(i) * num_joints);
}

// Finger state at the first (start = true) or last frame of a source warped onto n frames of
// spacing dt.
JoinState EndState(const Source& src, int n, double dt, bool start) {
  const int m = src.length();
  const int J = src.hand->num_joints();
  JoinState s;
  s.rotations.resize(J);
  s.velocities.assign(J, Vec3::Zero());
  const int at = start ? 0 : m - 1;
  const float* r = src.Row(at);
  for (int j = 0; j < J; ++j) s.rotations[j] = ReadQuat(r + 4 * j);
  if (m >= 2 && n >= 2) {
    const float* a = src.Row(start ? 0 : m - 2);
    const float* b = src.Row(start ? 1 : m - 1);
    const double scale = static_cast<double>(m - 1) / ((n - 1) * dt);
    for (int j = 0; j < J; ++j) {
      s.velocities[j] = QuatLog(ReadQuat(a + 4 * j).conjugate() * ReadQuat(b + 4 * j)) * scale;
    }
  }
  return s;
}

// A finger-joint track: F × J local rotations.
struct Track {
  int frames = 0, joints = 0;
  std::vector<Quat> q;
  Quat* Frame(int t) { return &q[static_cast<size_t>(t) * joints]; }
};

// Finger chains of a hand model laid out as the database's joints (thumb … pinky, base → last).
std::vector<int> FlatJoints(const HandModel& model) {
  std::vector<int> joints;
  for (int f = 0; f < kNumFingers; ++f) {
    for (int j : model.joints(f)) joints.push_back(j);
  }
  return joints;
}

// What step 7 needs of the input at every frame, computed once for all its passes. `reachable`: can
// any finger reach a collider at all? A finger's capsules lie within its reach sphere (centred on its
// first joint, which the finger's own rotations do not move; radius the chain's bone lengths plus the
// fingertip plus its thickest capsule); a frame where no sphere meets a collider's bounding box can
// never penetrate, so the passes skip it. For reachable frames: the placed colliders and each
// finger's chain base.
struct FrameGeometry {
  std::vector<char> reachable;
  std::vector<std::vector<PlacedCollider>> colliders;
  std::vector<std::array<Iso3, kNumFingers>> bases;
};

FrameGeometry ComputeFrameGeometry(const Take& take, int h, const HandModel& model,
                                   const Motion& motion) {
  std::array<double, kNumFingers> reach{};
  for (int f = 0; f < kNumFingers; ++f) {
    const FingerChainModel& c = model.chain(f);
    double r = c.tip_offset.norm();
    for (int i = 1; i < c.size(); ++i) r += c.offsets[i].norm();
    double thick = 0;
    for (int b = 0; b < model.num_bones(f); ++b) thick = std::max(thick, model.radius(f, b));
    reach[f] = r + thick + 1e-3;
  }
  const int F = motion.num_frames();
  FrameGeometry g;
  g.reachable.assign(F, 0);
  g.colliders.resize(F);
  g.bases.resize(F);
  std::vector<Iso3> globals;
  for (int t = 0; t < F; ++t) {
    std::vector<PlacedCollider> colliders = PlaceColliders(take, h, t);
    if (colliders.empty()) continue;
    motion.GlobalTransforms(t, &globals);
    for (int f = 0; f < kNumFingers; ++f) g.bases[t][f] = model.ChainBase(globals, f);
    for (int f = 0; f < kNumFingers && !g.reachable[t]; ++f) {
      const Vec3 first = g.bases[t][f] * model.chain(f).offsets[0];
      for (const PlacedCollider& c : colliders) {
        if (c.geometry->bounds().exteriorDistance(c.inverse * first) <= reach[f]) {
          g.reachable[t] = 1;
          break;
        }
      }
    }
    if (g.reachable[t]) g.colliders[t] = std::move(colliders);
  }
  return g;
}

// CorrectFinger on each finger of one frame's J rotations (FlatJoints order), given the hand's
// global transforms; visit(result) per finger.
template <class Visit>
void ForEachFinger(const HandModel& model, const std::vector<Iso3>& globals, const Quat* q,
                   std::span<const PlacedCollider> colliders, const CorrectionOptions& options,
                   Visit visit) {
  std::vector<Quat> rot;
  int j0 = 0;
  for (int f = 0; f < kNumFingers; ++f) {
    const int n = static_cast<int>(model.joints(f).size());
    rot.assign(q + j0, q + j0 + n);
    visit(CorrectFinger(model, f, model.ChainBase(globals, f), rot, colliders, options));
    j0 += n;
  }
}

struct CorrectionPass {
  int changed = 0;
  std::vector<int> changed_frames;
  double max_after = 0;
  int fallbacks = 0;  // fingers replaced by a fallback pose
};

// Corrects (or, with measure_only, just measures) every frame of a hand's track against the take's
// colliders; per-frame deepest penetration before/after into the given vectors (when non-null).
// A finger the correction leaves deeper than `accept_m` is restarted from fallback poses, in order:
// the same finger in the previous output frame (continuity), the mean pose, the rest pose (flat),
// each corrected; the first within accept_m wins, else the shallowest.
// Only frames with mask[t] set are examined (the others get depth 0 in before/after); the mask must
// be a subset of geo.reachable.
CorrectionPass CorrectTrack(const HandModel& model, const FrameGeometry& geo,
                            const CorrectionOptions& options, bool measure_only, double accept_m,
                            const std::vector<Quat>& mean_pose, int shrink_steps,
                            const std::vector<char>& mask, Track* track,
                            std::vector<double>* before, std::vector<double>* after,
                            const std::function<bool()>& cancelled) {
  CorrectionPass pass;
  CorrectionOptions opt = options;
  if (measure_only) opt.tolerance_m = std::numeric_limits<double>::infinity();
  CorrectionOptions measure = options;
  measure.tolerance_m = std::numeric_limits<double>::infinity();
  std::vector<Quat> rot, start;
  for (int t = 0; t < track->frames; ++t) {
    // Cancellation (a deadline, a client gone) is looked at every 64 frames; the caller then
    // returns CANCELLED without using the partial pass.
    if (cancelled && t % 64 == 0 && cancelled()) break;
    if (!mask[t]) {
      if (before) (*before)[t] = 0;
      if (after) (*after)[t] = 0;
      continue;
    }
    const std::vector<PlacedCollider>& colliders = geo.colliders[t];
    Quat* q = track->Frame(t);
    int j0 = 0;
    double d_before = 0, d_after = 0;
    bool changed = false;
    for (int f = 0; f < kNumFingers; ++f) {
      const int n = static_cast<int>(model.joints(f).size());
      const Iso3& base = geo.bases[t][f];
      rot.assign(q + j0, q + j0 + n);
      FingerCorrection fc = CorrectFinger(model, f, base, rot, colliders, opt);
      d_before = std::max(d_before, fc.depth_before);
      double depth = fc.passes > 0 ? fc.depth_after : fc.depth_before;
      bool replace = fc.passes > 0;
      // Shrinking toward the mean pose: the smallest step along slerp(R, mean, s) that clears the
      // surface (bisection), when the mean pose itself is clear. It ends at the surface (contact
      // kept) and moves toward the database's most typical pose rather than wherever the push-out
      // leads.
      if (!measure_only && shrink_steps > 0 && fc.passes > 0) {
        auto blend = [&](double u, std::vector<Quat>* out) {
          out->resize(n);
          for (int j = 0; j < n; ++j) (*out)[j] = rot[j].slerp(u, SameHemisphere(mean_pose[j0 + j], rot[j]));
        };
        auto clear = [&](const std::vector<Quat>& r) {
          return CorrectFinger(model, f, base, r, colliders, measure).depth_before;
        };
        blend(1.0, &start);
        if (clear(start) <= opt.tolerance_m) {
          double lo = 0, hi = 1;
          for (int k = 0; k < shrink_steps; ++k) {
            const double mid = 0.5 * (lo + hi);
            blend(mid, &start);
            (clear(start) <= opt.tolerance_m ? hi : lo) = mid;
          }
          blend(hi, &start);
          fc.rotations = start;
          depth = clear(start);
        }
      }
      if (!measure_only && depth > accept_m) {
        for (int alt = 0; alt < 3 && depth > accept_m; ++alt) {
          if (alt == 0) {
            if (t == 0) continue;
            const Quat* prev = track->Frame(t - 1) + j0;
            start.assign(prev, prev + n);
          } else if (alt == 1) {
            start.assign(mean_pose.begin() + j0, mean_pose.begin() + j0 + n);
          } else {
            start.assign(n, Quat::Identity());
          }
          FingerCorrection alt_fc = CorrectFinger(model, f, base, start, colliders, opt);
          const double alt_depth = alt_fc.passes > 0 ? alt_fc.depth_after : alt_fc.depth_before;
          if (alt_depth < depth) {
            fc = std::move(alt_fc);
            depth = alt_depth;
            replace = true;
            ++pass.fallbacks;
          }
        }
      }
      if (replace) {
        std::copy(fc.rotations.begin(), fc.rotations.end(), q + j0);
        changed = true;
      }
      d_after = std::max(d_after, depth);
      j0 += n;
    }
    if (before) (*before)[t] = d_before;
    if (after) (*after)[t] = d_after;
    pass.max_after = std::max(pass.max_after, d_after);
    pass.changed += changed;
    if (changed) pass.changed_frames.push_back(t);
  }
  return pass;
}

// Spreads the corrections of a pass over the neighbouring frames so that they do not show as
// spikes: per joint, d_t = log(S_t⁻¹ C_t) (S before the pass, C after); each frame takes the
// neighbour's delta (within ±w frames) whose magnitude, scaled by a raised-cosine falloff, is
// largest, so every corrected frame keeps at least its own correction and the ramps are smooth.
void SpreadCorrections(const Track& before, int w, Track* after) {
  if (w < 1) return;
  const int F = after->frames, J = after->joints;
  std::vector<Vec3> d(F), out(F);
  std::vector<double> falloff(w + 1);
  for (int k = 0; k <= w; ++k) falloff[k] = 0.5 * (1 + std::cos(kPi * k / (w + 1)));
  for (int j = 0; j < J; ++j) {
    bool any = false;
    for (int t = 0; t < F; ++t) {
      const size_t i = static_cast<size_t>(t) * J + j;
      d[t] = QuatLog(before.q[i].conjugate() * after->q[i]);
      any = any || d[t].squaredNorm() > 1e-12;
    }
    if (!any) continue;
    for (int t = 0; t < F; ++t) {
      double best = -1;
      Vec3 v = Vec3::Zero();
      for (int k = std::max(0, t - w); k <= std::min(F - 1, t + w); ++k) {
        const double m = d[k].norm() * falloff[std::abs(t - k)];
        if (m > best) {
          best = m;
          v = d[k] * falloff[std::abs(t - k)];
        }
      }
      out[t] = v;
    }
    for (int t = 0; t < F; ++t) {
      const size_t i = static_cast<size_t>(t) * J + j;
      after->q[i] = (before.q[i] * QuatExp(out[t])).normalized();
    }
  }
}

void SmoothTrack(const RtsOptions& options, double dt, Track* track) {
  std::vector<Quat> one(track->frames);
  for (int j = 0; j < track->joints; ++j) {
    for (int t = 0; t < track->frames; ++t) one[t] = track->q[static_cast<size_t>(t) * track->joints + j];
    const std::vector<Quat> s = SmoothRotationTrack(one, dt, options);
    for (int t = 0; t < track->frames; ++t) track->q[static_cast<size_t>(t) * track->joints + j] = s[t];
  }
}

// Sets the finger joints of every frame of `motion` to `pose` (J rotations in FlatJoints order):
// frame 0 through SetLocalRotation, then its channel values copied to every frame.
void HoldPose(const std::vector<int>& joints, const std::vector<Quat>& pose, Motion* motion) {
  if (motion->num_frames() == 0) return;
  for (size_t j = 0; j < joints.size(); ++j) motion->SetLocalRotation(0, joints[j], pose[j]);
  auto& ch = motion->mutable_channels();
  for (int joint : joints) {
    const Joint& jt = motion->skeleton().joint(joint);
    for (int c : jt.RotationChannelIndices()) {
      const int col = jt.first_channel + c;
      ch.col(col).setConstant(ch(0, col));
    }
  }
}

void WriteTrack(const std::vector<int>& joints, const Track& track, Motion* motion) {
  for (int t = 0; t < track.frames; ++t) {
    const Quat* q = &track.q[static_cast<size_t>(t) * track.joints];
    for (size_t j = 0; j < joints.size(); ++j) motion->SetLocalRotation(t, joints[j], q[j]);
  }
}

absl::Status CheckFinite(const Take& take) {
  for (const TakeMotion& m : take.motions) {
    const Motion::ChannelMatrix& ch = m.motion->channels();
    if (ch.allFinite()) continue;
    for (int t = 0; t < ch.rows(); ++t) {
      for (int c = 0; c < ch.cols(); ++c) {
        if (!std::isfinite(ch(t, c))) {
          return absl::InvalidArgumentError(absl::StrCat(
              m.path, ": frame ", t, ", channel ", c, " is not a finite number"));
        }
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status SynthesisOptions::Validate() const {
  if (segmentation) FS_RETURN_IF_ERROR(WithContext(segmentation->Validate(), "segmentation"));
  if (correction) FS_RETURN_IF_ERROR(WithContext(correction->Validate(), "correction"));
  if (hand_model) FS_RETURN_IF_ERROR(WithContext(hand_model->Validate(), "hand_model"));
  if (search_k < 1 || search_k > Database::kMaxK) {
    return absl::InvalidArgumentError(absl::StrCat("search_k must be in [1, ", Database::kMaxK, "]"));
  }
  if (keep_k < 1 || keep_k > search_k) {
    return absl::InvalidArgumentError("keep_k must be in [1, search_k]");
  }
  FS_RETURN_IF_ERROR(WithContext(cost.Validate(), "cost"));
  FS_RETURN_IF_ERROR(WithContext(transition.Validate(), "transition"));
  if (!(penetration_weight >= 0 && std::isfinite(penetration_weight))) {
    return absl::InvalidArgumentError("penetration_weight must be finite and ≥ 0");
  }
  if (probe_k < 1 || probe_k > search_k) return absl::InvalidArgumentError("probe_k must be in [1, search_k]");
  if (penetration_probes < 1 || penetration_probes > 1000) {
    return absl::InvalidArgumentError("penetration_probes must be in [1, 1000]");
  }
  if (query_correction_stride < 1 || query_correction_stride > 1000) {
    return absl::InvalidArgumentError("query_correction_stride must be in [1, 1000]");
  }
  if (!(blend_s >= 0 && blend_s <= 10)) return absl::InvalidArgumentError("blend_s must be in [0, 10]");
  if (average_candidates < 1 || average_candidates > keep_k) {
    return absl::InvalidArgumentError("average_candidates must be in [1, keep_k]");
  }
  FS_RETURN_IF_ERROR(WithContext(smoother.Validate(), "smoother"));
  if (!(max_penetration_m > 0 && max_penetration_m < 1)) {
    return absl::InvalidArgumentError("max_penetration_m must be in (0, 1)");
  }
  if (!(final_tolerance_m >= 0 && final_tolerance_m < max_penetration_m)) {
    return absl::InvalidArgumentError("final_tolerance_m must be in [0, max_penetration_m)");
  }
  if (shrink_steps < 0 || shrink_steps > 64) return absl::InvalidArgumentError("shrink_steps must be in [0, 64]");
  if (final_refine_steps < 0 || final_refine_steps > 200) {
    return absl::InvalidArgumentError("final_refine_steps must be in [0, 200]");
  }
  if (!(correction_spread_s >= 0 && correction_spread_s <= 10)) {
    return absl::InvalidArgumentError("correction_spread_s must be in [0, 10]");
  }
  if (max_rounds < 0 || max_rounds > 100) return absl::InvalidArgumentError("max_rounds must be in [0, 100]");
  if (!(rig_tolerance >= 0 && rig_tolerance <= 10)) {
    return absl::InvalidArgumentError("rig_tolerance must be in [0, 10]");
  }
  if (!(rig_tolerance_min_m >= 0 && rig_tolerance_min_m <= 1)) {
    return absl::InvalidArgumentError("rig_tolerance_min_m must be in [0, 1]");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const Synthesizer>> Synthesizer::Create(
    std::shared_ptr<const Database> db, const SynthesisOptions& options) {
  if (db == nullptr) return absl::InvalidArgumentError("Synthesizer: no database");
  FS_RETURN_IF_ERROR(options.Validate());
  std::shared_ptr<Synthesizer> s(new Synthesizer());
  s->db_ = db;
  s->options_ = options;
  const DatabaseContents& c = db->contents();
  // The database's own parameters for whatever the caller left unset.
  FS_ASSIGN_OR_RETURN(nlohmann::json params,
                      ParseJson(c.build_params_json, db->path() + ": /build/params_json"));
  const std::string ctx = db->path() + ": build parameters";
  if (!s->options_.segmentation) {
    SegmentationOptions seg;
    if (params.contains("segmentation")) {
      FS_RETURN_IF_ERROR(SegmentationOptionsFromJson(params["segmentation"], ctx + ".segmentation", &seg));
    }
    s->options_.segmentation = seg;
  }
  if (!s->options_.correction) {
    CorrectionOptions cor;
    if (params.contains("correction")) {
      FS_RETURN_IF_ERROR(CorrectionOptionsFromJson(params["correction"], ctx + ".correction", &cor));
    }
    s->options_.correction = cor;
  }
  if (!s->options_.hand_model) {
    HandModelOptions hm;
    if (params.contains("hand_model")) {
      FS_RETURN_IF_ERROR(HandModelOptionsFromJson(params["hand_model"], ctx + ".hand_model", &hm));
    }
    s->options_.hand_model = hm;
  }
  FS_RETURN_IF_ERROR(s->options_.Validate());
  // Mean pose per side: hemisphere-aligned average of every captured frame, normalised.
  for (int side = 0; side < 2; ++side) {
    const DbHand& h = c.hands[side];
    if (!h.present || h.num_frames() == 0) continue;
    const int J = h.num_joints();
    std::vector<Eigen::Vector4d> sum(J, Eigen::Vector4d::Zero());
    std::vector<Quat> ref(J);
    for (int j = 0; j < J; ++j) ref[j] = ReadQuat(&h.rotations[4 * j]);
    for (int t = 0; t < h.num_frames(); ++t) {
      for (int j = 0; j < J; ++j) {
        const Quat q = SameHemisphere(ReadQuat(&h.rotations[(static_cast<size_t>(t) * J + j) * 4]), ref[j]);
        sum[j] += Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
      }
    }
    s->mean_pose_[side].resize(J);
    for (int j = 0; j < J; ++j) {
      const Eigen::Vector4d v = sum[j].normalized();
      s->mean_pose_[side][j] = Quat(v[0], v[1], v[2], v[3]);
    }
  }
  return std::shared_ptr<const Synthesizer>(std::move(s));
}

absl::Status Synthesizer::CheckRig(const Take& take, int hand) const {
  const TakeHand& th = take.hands[hand];
  const DbHand& dh = db_->contents().hands[SideIndex(th.side)];
  const std::string who = absl::StrCat(take.source, ": ", SideName(th.side), " hand");
  if (!dh.present) {
    return absl::FailedPreconditionError(absl::StrCat(
        who, ": the database ", db_->path(), " has no ", SideName(th.side),
        "-hand capture (mirroring / retargeting is not supported yet)"));
  }
  std::array<int, kNumFingers> lengths;
  for (int f = 0; f < kNumFingers; ++f) lengths[f] = static_cast<int>(th.resolved.fingers[f].size());
  if (lengths != dh.chain_lengths) {
    auto list = [](const std::array<int, kNumFingers>& a) {
      return absl::StrCat(a[0], "/", a[1], "/", a[2], "/", a[3], "/", a[4]);
    };
    return absl::FailedPreconditionError(absl::StrCat(
        who, ": the rig differs from the database's: finger chains of ", list(lengths),
        " joints (thumb/index/middle/ring/pinky) against ", list(dh.chain_lengths),
        "; retargeting to another hand rig is not supported yet"));
  }
  const Skeleton& skel = take.motion_of(th).skeleton();
  int j = 0;
  for (int f = 0; f < kNumFingers; ++f) {
    for (int joint : th.resolved.fingers[f]) {
      const double mine = skel.joint(joint).offset.norm();
      const Vec3 theirs(dh.rest_offsets[3 * j], dh.rest_offsets[3 * j + 1], dh.rest_offsets[3 * j + 2]);
      const double ref = theirs.norm();
      const double diff = std::abs(mine - ref);
      if (diff > options_.rig_tolerance * ref && diff > options_.rig_tolerance_min_m) {
        return absl::FailedPreconditionError(absl::StrCat(
            who, ": the rig differs from the database's: bone to ", skel.joint(joint).name, " is ",
            mine * 1e3, " mm long against the database's ", ref * 1e3, " mm (", dh.joints[j],
            "; tolerance ", options_.rig_tolerance * 100,
            " %); retargeting to another hand rig is not supported yet"));
      }
      ++j;
    }
  }
  return absl::OkStatus();
}

namespace {

absl::Status CheckTake(const Take& take) {
  if (take.motions.empty() || take.num_frames() == 0) {
    return absl::InvalidArgumentError(absl::StrCat(take.source, ": the take has no frames"));
  }
  if (take.hands.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(take.source, ": the take has no hands"));
  }
  FS_RETURN_IF_ERROR(take.Validate());
  return CheckFinite(take);
}

}  // namespace

absl::StatusOr<SynthesisResult> Synthesizer::HoldMeanPose(const Take& take) const {
  FS_RETURN_IF_ERROR(CheckTake(take));
  SynthesisResult result;
  for (const TakeMotion& m : take.motions) result.motions.push_back(*m.motion);
  for (int h = 0; h < static_cast<int>(take.hands.size()); ++h) {
    FS_RETURN_IF_ERROR(CheckRig(take, h));
    const TakeHand& th = take.hands[h];
    HandSynthesis hs;
    hs.take_hand = h;
    hs.side = th.side;
    for (int f = 0; f < kNumFingers; ++f) {
      for (int j : th.resolved.fingers[f]) hs.joints.push_back(j);
    }
    hs.num_joints = static_cast<int>(hs.joints.size());
    const std::vector<Quat>& pose = mean_pose(th.side);
    HoldPose(hs.joints, pose, &result.motions[th.motion]);
    hs.rotations.reserve(static_cast<size_t>(take.num_frames()) * hs.num_joints);
    for (int t = 0; t < take.num_frames(); ++t) hs.rotations.insert(hs.rotations.end(), pose.begin(), pose.end());
    result.hands.push_back(std::move(hs));
  }
  return result;
}

absl::StatusOr<SynthesisResult> Synthesizer::Run(
    const Take& take, const std::function<void(const char*, double)>& progress,
    const std::function<bool()>& cancelled) const {
  const Clock::time_point t_all = Clock::now();
  Clock::time_point t0 = t_all;
  SynthesisResult result;
  SynthesisTimes& times = result.times;
  const SynthesisOptions& o = options_;
  const DatabaseContents& db = db_->contents();
  FS_RETURN_IF_ERROR(CheckTake(take));
  const int F = take.num_frames();
  const double dt = take.frame_time();
  const int num_hands = static_cast<int>(take.hands.size());
  for (int h = 0; h < num_hands; ++h) FS_RETURN_IF_ERROR(CheckRig(take, h));

  // The input with its finger channels replaced by the database's mean pose: nothing below reads
  // the input's own fingers.
  Take input = take;
  std::vector<HandModel> models;
  std::vector<std::vector<int>> flat(num_hands);
  {
    std::vector<std::shared_ptr<Motion>> copies(take.motions.size());
    for (int h = 0; h < num_hands; ++h) {
      const TakeHand& th = take.hands[h];
      FS_ASSIGN_OR_RETURN(HandModel model,
                          WithContext(HandModel::Build(take.motion_of(th).skeleton(), th.resolved,
                                                       *o.hand_model),
                                      absl::StrCat(take.source, ": ", SideName(th.side), " hand")));
      flat[h] = FlatJoints(model);
      models.push_back(std::move(model));
      if (!copies[th.motion]) copies[th.motion] = std::make_shared<Motion>(*take.motions[th.motion].motion);
      HoldPose(flat[h], mean_pose(th.side), copies[th.motion].get());
    }
    for (size_t m = 0; m < copies.size(); ++m) {
      if (copies[m]) input.motions[m].motion = copies[m];
    }
  }
  for (const TakeMotion& m : take.motions) result.motions.push_back(*m.motion);
  times.prepare = Seconds(t0);

  for (int h = 0; h < num_hands; ++h) {
    const TakeHand& th = input.hands[h];
    const HandModel& model = models[h];
    const Motion& motion = input.motion_of(th);
    const int side = SideIndex(th.side);
    const DbHand& dh = db.hands[side];
    const int J = dh.num_joints();
    auto report = [&](const char* stage, double within) {
      if (progress) progress(stage, (h + within) / num_hands);
    };
    auto stop = [&](const char* stage) {
      return cancelled && cancelled()
                 ? absl::CancelledError(absl::StrCat("synthesis cancelled during ", stage))
                 : absl::OkStatus();
    };
    HandSynthesis hs;
    hs.take_hand = h;
    hs.side = th.side;
    hs.num_joints = J;
    hs.joints = flat[h];

    // 1. Segmentation.
    t0 = Clock::now();
    report("segment", 0.0);
    FS_RETURN_IF_ERROR(stop("segment"));
    SegmentationOptions seg_options = *o.segmentation;
    if (!o.interaction_segmentation) seg_options.use_interactions = false;
    FS_ASSIGN_OR_RETURN(std::vector<Segment> segments,
                        WithContext(SegmentHand(input, h, model, seg_options),
                                    absl::StrCat(take.source, ": ", SideName(th.side), " hand")));
    times.segment += Seconds(t0);

    // 3. Candidates: kNN on the wrist-trajectory feature, exact re-ranking.
    const int L = static_cast<int>(segments.size());
    std::vector<std::vector<int>> layer(L);        // db segment ids
    std::vector<std::vector<double>> unary(L);
    std::vector<int> layer_class(L, -1);            // variant class used (-1: captured)
    hs.segments.resize(L);
    const int up = db.features.up_axis;
    DatabaseSearchResult found;
    for (int l = 0; l < L; ++l) {
      Segment& seg = segments[l];
      SegmentChoice& choice = hs.segments[l];
      t0 = Clock::now();
      int partition = db_->FindPartition(th.side, seg.interaction() ? SegmentKind::kInteraction
                                                                    : SegmentKind::kFree);
      if (partition < 0) {  // no segments of that kind for this side: use the other kind
        seg.collider = -1;
        partition = db_->FindPartition(th.side, SegmentKind::kFree);
        if (partition < 0) partition = db_->FindPartition(th.side, SegmentKind::kInteraction);
      }
      if (partition < 0) {
        return absl::FailedPreconditionError(absl::StrCat(
            db_->path(), ": no ", SideName(th.side), "-hand segments to synthesize from"));
      }
      const bool interaction_partition = db.partitions[partition].kind == SegmentKind::kInteraction;
      const WristTrajectory traj =
          SegmentWristTrajectory(input, h, interaction_partition ? seg.collider : -1, seg.begin,
                                 seg.end, up);
      const std::vector<float> raw = RawFeature(traj, db.features);
      FS_RETURN_IF_ERROR(db_->Search(partition, raw.data(), 1, db_->raw_dim(), o.search_k, &found));
      times.search += Seconds(t0);
      t0 = Clock::now();
      choice.input = seg;
      int cls = -1;
      if (seg.interaction()) {
        choice.collider_class = input.colliders[seg.collider].class_name;
        for (size_t k = 0; k < db.classes.size(); ++k) {
          if (db.classes[k].name == choice.collider_class) cls = static_cast<int>(k);
        }
        choice.class_has_variants = cls >= 0;
      }
      const bool variants = interaction_partition && o.use_variants && cls >= 0;
      layer_class[l] = variants ? cls : -1;
      std::vector<std::pair<double, int>> ranked;
      WristTrajectory cand;
      for (int64_t id : found.segments) {
        if (id < 0) continue;
        const DbSegment& s = db.segments[id];
        const int m = s.length();
        cand.positions.resize(m);
        cand.rotations.resize(m);
        for (int i = 0; i < m; ++i) {
          const size_t r = static_cast<size_t>(s.row_begin + i);
          cand.positions[i] = Vec3(dh.wrist_position[3 * r], dh.wrist_position[3 * r + 1],
                                   dh.wrist_position[3 * r + 2]);
          cand.rotations[i] = ReadQuat(&dh.wrist_rotation[4 * r]);
        }
        std::span<const float> change;
        if (variants) {
          change = std::span<const float>(&dh.variants[cls].change[s.variant_row], m);
        }
        ranked.emplace_back(SegmentCost(traj, cand, change, o.cost), static_cast<int>(id));
      }
      if (ranked.empty()) {
        return absl::InternalError(absl::StrCat(db_->path(), ": kNN returned no candidates"));
      }
      std::sort(ranked.begin(), ranked.end());
      // The geometry check below looks at the probe_k cheapest; the layer keeps keep_k of them.
      const int probe_k = o.penetration_weight > 0 ? std::max(o.keep_k, o.probe_k) : o.keep_k;
      if (static_cast<int>(ranked.size()) > probe_k) ranked.resize(probe_k);
      // A class without variants: the correction term measured at query time, by correcting the
      // warped candidates against the actual collider every query_correction_stride frames.
      if (interaction_partition && o.use_variants && cls < 0 && o.cost.correction > 0) {
        const int n = seg.length();
        std::vector<Quat> warped(static_cast<size_t>(n) * J);
        std::vector<Iso3> globals;
        for (auto& [cost, id] : ranked) {
          const Source src{&dh, &db.segments[id], -1};
          double sum = 0;
          int count = 0;
          for (int i = 0; i < n; i += o.query_correction_stride, ++count) {
            WarpFrame(src, n, i, J, warped.data() + static_cast<size_t>(i) * J);
            const int t = seg.begin + i;
            motion.GlobalTransforms(t, &globals);
            const std::vector<PlacedCollider> colliders = PlaceColliders(input, h, t);
            ForEachFinger(model, globals, &warped[static_cast<size_t>(i) * J], colliders,
                          *o.correction, [&](const FingerCorrection& fc) {
                            for (double c : fc.change) sum += c;
                          });
          }
          cost += o.cost.correction * sum / std::max(count, 1);
        }
        std::sort(ranked.begin(), ranked.end());
      }
      // Geometry check against the input's actual colliders at a few frames.
      if (o.penetration_weight > 0) {
        const int n = seg.length();
        const int probes = std::min(o.penetration_probes, n);
        std::vector<Quat> warped(static_cast<size_t>(n) * J);
        std::vector<Iso3> globals;
        CorrectionOptions measure = *o.correction;
        measure.tolerance_m = std::numeric_limits<double>::infinity();
        measure.capsule.approximate = true;  // screening: grid values suffice
        measure.capsule.refine_steps = 0;
        measure.capsule.samples = std::min(measure.capsule.samples, 3);
        std::vector<std::pair<std::vector<PlacedCollider>, std::vector<Iso3>>> frames;
        std::vector<int> at(probes);  // probed frames of the segment, evenly spaced
        for (int p = 0; p < probes; ++p) {
          at[p] = probes == 1 ? n / 2 : static_cast<int>(std::lround(p * (n - 1.0) / (probes - 1)));
          const int i = at[p];
          motion.GlobalTransforms(seg.begin + i, &globals);
          frames.emplace_back(PlaceColliders(input, h, seg.begin + i), globals);
        }
        bool any = false;
        for (const auto& f : frames) any = any || !f.first.empty();
        if (any) {
          for (auto& [cost, id] : ranked) {
            const Source src{&dh, &db.segments[id], layer_class[l]};
            double depth = 0;
            for (int p = 0; p < probes; ++p) {
              const int i = at[p];
              if (frames[p].first.empty()) continue;
              WarpFrame(src, n, i, J, warped.data() + static_cast<size_t>(i) * J);
              double d = 0;
              ForEachFinger(model, frames[p].second, &warped[static_cast<size_t>(i) * J],
                            frames[p].first, measure,
                            [&](const FingerCorrection& fc) { d = std::max(d, fc.depth_before); });
              depth += d;
            }
            cost += o.penetration_weight * depth / probes;
          }
          std::sort(ranked.begin(), ranked.end());
        }
      }
      if (static_cast<int>(ranked.size()) > o.keep_k) ranked.resize(o.keep_k);
      for (const auto& [cost, id] : ranked) {
        layer[l].push_back(id);
        unary[l].push_back(cost);
      }
      choice.candidates = static_cast<int>(ranked.size());
      choice.nearest_cost = ranked.front().first;
      times.cost += Seconds(t0);
      if (l % 16 == 0) {
        report("search", 0.4 * l / std::max(L, 1));
        FS_RETURN_IF_ERROR(stop("search"));
      }
    }

    // 4–5. Transitions and the shortest path.
    t0 = Clock::now();
    std::vector<int> choice(L, 0);
    std::vector<std::vector<double>> rank_cost = unary;  // ranks the candidates averaged in step 6
    if (o.use_motion_graph && L > 1) {
      std::vector<std::vector<JoinState>> starts(L), ends(L);
      for (int l = 0; l < L; ++l) {
        for (int id : layer[l]) {
          const Source src{&dh, &db.segments[id], layer_class[l]};
          starts[l].push_back(EndState(src, segments[l].length(), dt, true));
          ends[l].push_back(EndState(src, segments[l].length(), dt, false));
        }
      }
      auto transition = [&](int l, int i, int j) {
        const DbSegment& a = db.segments[layer[l - 1][i]];
        const bool consecutive = a.next == layer[l][j];
        return TransitionCost(ends[l - 1][i], starts[l][j], consecutive, o.transition);
      };
      FS_ASSIGN_OR_RETURN(GraphPath path, ShortestPath(unary, transition));
      choice = path.choice;
      if (o.average_by_path) rank_cost = std::move(path.through);
      hs.path_cost = path.cost;
      for (int l = 1; l < L; ++l) {
        hs.segments[l].transition_cost = transition(l, choice[l - 1], choice[l]);
      }
    } else {
      for (int l = 0; l < L; ++l) hs.path_cost += unary[l][0];
    }
    for (int l = 0; l < L; ++l) {
      hs.segments[l].db_segment = layer[l][choice[l]];
      hs.segments[l].segment_cost = unary[l][choice[l]];
    }
    times.graph += Seconds(t0);
    report("combine", 0.5);
    FS_RETURN_IF_ERROR(stop("graph"));

    // 6. Combination: time warp, then spread each join's jump over the blend window.
    t0 = Clock::now();
    Track track;
    track.frames = F;
    track.joints = J;
    track.q.resize(static_cast<size_t>(F) * J);
    std::vector<Quat> extra;
    for (int l = 0; l < L; ++l) {
      const int n = segments[l].length();
      Quat* out = track.Frame(segments[l].begin);
      const Source src{&dh, &db.segments[hs.segments[l].db_segment], layer_class[l]};
      WarpInto(src, n, J, out);
      // Averaging with the layer's next best candidates: ranked by their own segment cost, or with
      // average_by_path by the cheapest whole path through them (the graph's min-marginals).
      const std::vector<double>& rank = rank_cost[l];
      std::vector<int> others;
      for (int i = 0; i < static_cast<int>(layer[l].size()); ++i) {
        if (i != choice[l]) others.push_back(i);
      }
      std::stable_sort(others.begin(), others.end(), [&](int x, int y) { return rank[x] < rank[y]; });
      others.resize(std::min<size_t>(others.size(), std::max(0, o.average_candidates - 1)));
      if (others.empty()) continue;
      std::vector<Eigen::Vector4d> sum(static_cast<size_t>(n) * J);
      for (size_t k = 0; k < sum.size(); ++k) sum[k] = out[k].coeffs();
      extra.resize(static_cast<size_t>(n) * J);
      for (int i : others) {
        const Source other{&dh, &db.segments[layer[l][i]], layer_class[l]};
        WarpInto(other, n, J, extra.data());
        for (size_t k = 0; k < sum.size(); ++k) {
          sum[k] += SameHemisphere(extra[k], out[k]).coeffs();
        }
      }
      for (size_t k = 0; k < sum.size(); ++k) {
        out[k].coeffs() = sum[k].normalized();
      }
    }
    const int half = static_cast<int>(std::lround(0.5 * o.blend_s / dt));
    for (int l = 1; l < L && half > 0; ++l) {
      const int b = segments[l].begin;
      const int w = std::min({half, segments[l - 1].length() / 2, segments[l].length() / 2});
      if (w < 1) continue;
      for (int j = 0; j < J; ++j) {
        const Quat a = track.Frame(b - 1)[j];
        const Quat c = SameHemisphere(track.Frame(b)[j], a);
        const Quat mid = a.slerp(0.5, c);
        const Quat da = a.conjugate() * mid, dc = c.conjugate() * mid;
        for (int k = 0; k < w; ++k) {
          const double x = 1.0 - (k + 0.5) / w;
          const double s = x * x * (3 - 2 * x);  // smoothstep: 1 at the join, 0 at the window's end
          Quat& qa = track.Frame(b - 1 - k)[j];
          qa = (qa * Quat::Identity().slerp(s, da)).normalized();
          Quat& qc = track.Frame(b + k)[j];
          qc = (qc * Quat::Identity().slerp(s, dc)).normalized();
        }
      }
    }
    times.combine += Seconds(t0);

    // 7. Final correction, smoother, correction again until within max_penetration_m.
    report("correct", 0.6);
    FS_RETURN_IF_ERROR(stop("combine"));
    hs.depth_before.assign(F, 0);
    hs.depth_after.assign(F, 0);
    t0 = Clock::now();
    std::vector<bool> touched(F, false);
    const FrameGeometry geo = ComputeFrameGeometry(input, h, model, motion);
    const std::vector<char>& reachable = geo.reachable;
    CorrectionOptions final_options = *o.correction;
    final_options.tolerance_m = o.final_tolerance_m;
    final_options.capsule.refine_steps = o.final_refine_steps;
    // Fallbacks start a little inside the limit so that the loop's check has margin.
    const double accept = 0.5 * (o.final_tolerance_m + o.max_penetration_m);
    const int spread = static_cast<int>(std::lround(o.correction_spread_s / dt));
    if (o.final_correction) {
      CorrectionPass pass = CorrectTrack(model, geo, final_options, false, accept,
                                         mean_pose(th.side), o.shrink_steps, reachable, &track, &hs.depth_before,
                                         &hs.depth_after, cancelled);
      hs.fallbacks += pass.fallbacks;
      for (int t = 0; t < F; ++t) touched[t] = touched[t] || hs.depth_before[t] > final_options.tolerance_m;
      times.correct += Seconds(t0);
      for (int r = 0; r < o.max_rounds && o.smooth; ++r) {
        t0 = Clock::now();
        SmoothTrack(o.smoother, dt, &track);
        times.smooth += Seconds(t0);
        t0 = Clock::now();
        std::vector<double> before(F);
        const Track smoothed = track;
        pass = CorrectTrack(model, geo, final_options, false, accept,
                            mean_pose(th.side), o.shrink_steps, reachable, &track, &before, &hs.depth_after,
                            cancelled);
        hs.fallbacks += pass.fallbacks;
        for (int t = 0; t < F; ++t) touched[t] = touched[t] || before[t] > final_options.tolerance_m;
        if (pass.changed > 0 && spread > 0) {
          // Ramp the corrections in and out, then correct what the ramps left (rare). Only frames
          // within the ramps of a corrected frame changed, so only those are checked again.
          SpreadCorrections(smoothed, spread, &track);
          std::vector<char> near(F, 0);
          for (int t : pass.changed_frames) {
            for (int k = std::max(0, t - spread); k <= std::min(F - 1, t + spread); ++k) {
              near[k] = reachable[k];
            }
          }
          std::vector<double> after = hs.depth_after;
          const CorrectionPass verify =
              CorrectTrack(model, geo, final_options, false, accept, mean_pose(th.side),
                           o.shrink_steps, near, &track, nullptr, &after, cancelled);
          pass.max_after = 0;
          for (int t = 0; t < F; ++t) {
            if (near[t]) hs.depth_after[t] = after[t];
            pass.max_after = std::max(pass.max_after, hs.depth_after[t]);
          }
          pass.fallbacks = verify.fallbacks;
          hs.fallbacks += pass.fallbacks;
        }
        times.correct += Seconds(t0);
        ++hs.rounds;
        if (pass.max_after <= o.max_penetration_m) break;
        report("correct", 0.6 + 0.4 * (r + 1) / (o.max_rounds + 1));
        FS_RETURN_IF_ERROR(stop("correct"));
      }
    } else {
      if (o.smooth) {
        t0 = Clock::now();
        SmoothTrack(o.smoother, dt, &track);
        times.smooth += Seconds(t0);
      }
      t0 = Clock::now();
      CorrectTrack(model, geo, final_options, true, accept, mean_pose(th.side), o.shrink_steps, reachable, &track, &hs.depth_before,
                   &hs.depth_after, cancelled);
      times.correct += Seconds(t0);
    }
    FS_RETURN_IF_ERROR(stop("correct"));
    hs.frames_corrected = static_cast<int>(std::count(touched.begin(), touched.end(), true));

    t0 = Clock::now();
    WriteTrack(hs.joints, track, &result.motions[th.motion]);
    times.write += Seconds(t0);
    hs.rotations = std::move(track.q);
    result.hands.push_back(std::move(hs));
  }
  if (progress) progress("done", 1.0);
  times.total = Seconds(t_all);
  return result;
}

nlohmann::json SynthesisTimesJson(const SynthesisTimes& t) {
  return {{"prepare", t.prepare}, {"segment", t.segment}, {"search", t.search},
          {"cost", t.cost},       {"graph", t.graph},     {"combine", t.combine},
          {"correct", t.correct}, {"smooth", t.smooth},   {"write", t.write},
          {"total", t.total}};
}

std::string SynthesisResult::ReportJson(const Take& take, const Database& database) const {
  const DatabaseContents& db = database.contents();
  nlohmann::json j;
  j["take"] = take.name;
  j["source"] = take.source;
  j["database"] = database.path();
  j["build_id"] = db.build_id;
  j["frames"] = take.num_frames();
  j["fps"] = 1.0 / take.frame_time();
  nlohmann::json hands = nlohmann::json::array();
  for (const HandSynthesis& h : this->hands) {
    nlohmann::json hj;
    hj["side"] = SideName(h.side);
    hj["joints"] = h.num_joints;
    hj["path_cost"] = h.path_cost;
    hj["frames_corrected"] = h.frames_corrected;
    hj["rounds"] = h.rounds;
    hj["fallback_fingers"] = h.fallbacks;
    auto depth = [](const std::vector<double>& d) {
      nlohmann::json x;
      double mx = 0, sum = 0;
      int over = 0;
      for (double v : d) {
        mx = std::max(mx, v);
        sum += v;
        over += v > 0.001;
      }
      x["max_mm"] = mx * 1e3;
      x["mean_mm"] = d.empty() ? 0.0 : sum / d.size() * 1e3;
      x["frames_over_1mm"] = over;
      return x;
    };
    hj["penetration_before_correction"] = depth(h.depth_before);
    hj["penetration_after"] = depth(h.depth_after);
    nlohmann::json segs = nlohmann::json::array();
    for (const SegmentChoice& c : h.segments) {
      nlohmann::json sj;
      sj["frames"] = {c.input.begin, c.input.end};
      sj["kind"] = c.input.interaction() ? "interaction" : "free";
      if (c.input.interaction()) {
        sj["collider"] = take.colliders[c.input.collider].name;
        sj["class"] = c.collider_class;
        sj["class_has_variants"] = c.class_has_variants;
      }
      sj["candidates"] = c.candidates;
      sj["segment_cost"] = c.segment_cost;
      sj["nearest_cost"] = c.nearest_cost;
      sj["transition_cost"] = c.transition_cost;
      if (c.db_segment >= 0) {
        const DbSegment& s = db.segments[c.db_segment];
        sj["chosen"] = {{"segment", c.db_segment},
                        {"take", db.takes[s.take].name},
                        {"frames", {s.frame_begin, s.frame_end}},
                        {"kind", SegmentKindName(s.kind)},
                        {"class", s.class_id >= 0 ? db.classes[s.class_id].name : ""}};
      }
      segs.push_back(std::move(sj));
    }
    hj["segments"] = std::move(segs);
    hands.push_back(std::move(hj));
  }
  j["hands"] = std::move(hands);
  j["seconds"] = SynthesisTimesJson(times);
  j["realtime_factor"] =
      times.total > 0 ? take.num_frames() * take.frame_time() / times.total : 0.0;
  return j.dump(2);
}

absl::StatusOr<SynthesisResult> Synthesize(std::shared_ptr<const Database> db, const Take& take,
                                           const SynthesisOptions& options) {
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const Synthesizer> s, Synthesizer::Create(std::move(db), options));
  return s->Run(take);
}

}  // namespace fingersynth::synth
