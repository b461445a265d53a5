#include "synth/synthesize.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>

#include "core/graft.h"
#include "core/json_util.h"
#include "core/options_json.h"
#include "core/retarget.h"
#include "synth/candidate_source.h"
#include "synth/candidate_stage.h"
#include "synth/combine_stage.h"
#include "synth/contact_stage.h"
#include "synth/correct_stage.h"
#include "synth/frame_stage.h"
#include "synth/option_table.h"
#include "synth/path_stage.h"
#include "synth/segment_stage.h"
#include "synth/workspace.h"

namespace fingersynth::synth {

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

int SideIndex(Side s) { return s == Side::kLeft ? 0 : 1; }

// Finger chains of a hand model laid out as the database's joints (thumb … pinky, base → last).
std::vector<int> FlatJoints(const HandModel& model) {
  std::vector<int> joints;
  for (int f = 0; f < kNumFingers; ++f) {
    for (int j : model.joints(f)) joints.push_back(j);
  }
  return joints;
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

RetargetOptions RetargetOptionsOf(const SynthesisOptions& o) {
  RetargetOptions r;
  r.tip_weight = o.retarget_tip_weight;
  r.ik.max_restarts = o.retarget_ik_restarts;
  return r;
}

absl::Status CheckFinite(const Take& take) {
  for (const TakeMotion& m : take.motions) {
    const Motion::ChannelMatrix& ch = m.motion->channels();
    if (ch.allFinite()) continue;
    for (int t = 0; t < ch.rows(); ++t) {
      for (int c = 0; c < ch.cols(); ++c) {
        if (!std::isfinite(ch(t, c))) {
          return absl::InvalidArgumentError(
              absl::StrCat(m.path, ": frame ", t, ", channel ", c, " is not a finite number"));
        }
      }
    }
  }
  return absl::OkStatus();
}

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

namespace {

// Per partition, every segment's squared distance to its nearest segment of another take, sorted
// (searched among its kSelfK nearest; a segment with none of another take among them is skipped).
absl::StatusOr<std::vector<std::vector<float>>> SelfNearestDistances(const Database& db) {
  constexpr int kSelfK = 32;
  const DatabaseContents& c = db.contents();
  std::vector<std::vector<float>> out(c.partitions.size());
  std::vector<int64_t> ids;
  std::vector<float> d;
  for (size_t p = 0; p < c.partitions.size(); ++p) {
    const DbPartition& part = c.partitions[p];
    const int n = static_cast<int>(part.segments.size());
    if (n == 0 || part.index == nullptr) continue;
    const int dim = part.index->dim();
    const int k = std::min(kSelfK, n);
    FS_RETURN_IF_ERROR(part.index->Search(part.features.data(), n, dim, k, &ids, &d));
    for (int i = 0; i < n; ++i) {
      const int take = c.segments[part.segments[i]].take;
      for (int m = 0; m < k; ++m) {
        const int64_t row = ids[static_cast<size_t>(i) * k + m];
        if (row < 0 || c.segments[part.segments[row]].take == take) continue;
        out[p].push_back(d[static_cast<size_t>(i) * k + m]);
        break;
      }
    }
    std::sort(out[p].begin(), out[p].end());
  }
  return out;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const Synthesizer>> Synthesizer::Create(
    std::shared_ptr<const Database> db, const SynthesisOptions& options, const Synthesizer* share) {
  if (db == nullptr) return absl::InvalidArgumentError("Synthesizer: no database");
  FS_RETURN_IF_ERROR(options.Validate());
  std::shared_ptr<Synthesizer> s(new Synthesizer());
  s->db_ = db;
  s->options_ = options;
  s->frame_indexes_ = share != nullptr && share->db_ == db ? share->frame_indexes_
                                                           : std::make_shared<FrameIndexCache>();
  const DatabaseContents& c = db->contents();
  // The database's own parameters for whatever the caller left unset.
  FS_ASSIGN_OR_RETURN(nlohmann::json params,
                      ParseJson(c.build_params_json, db->path() + ": /build/params_json"));
  const std::string ctx = db->path() + ": build parameters";
  if (!s->options_.segmentation) {
    SegmentationOptions seg;
    if (params.contains("segmentation")) {
      FS_RETURN_IF_ERROR(
          SegmentationOptionsFromJson(params["segmentation"], ctx + ".segmentation", &seg));
    }
    s->options_.segmentation = seg;
  }
  if (!s->options_.correction) {
    CorrectionOptions cor;
    if (params.contains("correction")) {
      FS_RETURN_IF_ERROR(
          CorrectionOptionsFromJson(params["correction"], ctx + ".correction", &cor));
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
  FS_ASSIGN_OR_RETURN(s->method_, FindMethod(s->options_.method));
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
        const Quat q =
            SameHemisphere(ReadQuat(&h.rotations[(static_cast<size_t>(t) * J + j) * 4]), ref[j]);
        sum[j] += Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
      }
    }
    s->mean_pose_[side].resize(J);
    for (int j = 0; j < J; ++j) {
      const Eigen::Vector4d v = sum[j].normalized();
      s->mean_pose_[side][j] = Quat(v[0], v[1], v[2], v[3]);
    }
  }
  // Only confidence reads them (a search per database segment: not paid by every request).
  if (s->options_.confidence_lean > 0 || s->options_.confidence_frames > 0) {
    FS_ASSIGN_OR_RETURN(s->self_nn_, SelfNearestDistances(*db));
  }
  // Contact transfer's sensor evidence: the frames that saw a surface, indexed by their sensors.
  ContactSensorOptions sensors;
  if (params.contains("contact_sensors")) {
    FS_RETURN_IF_ERROR(ContactSensorOptionsFromJson(params["contact_sensors"],
                                                    ctx + ".contact_sensors", &sensors));
  }
  for (int side = 0; side < 2; ++side) {
    FS_ASSIGN_OR_RETURN(s->contact_frames_[side], BuildContactFrames(c.hands[side], sensors));
    if (c.hands[side].present) s->rigs_[side] = RigOf(c.hands[side]);
  }
  return std::shared_ptr<const Synthesizer>(std::move(s));
}

absl::Status Synthesizer::Prewarm() const {
  const bool frames = options_.frame_ensemble > 0 || options_.confidence_frames > 0 ||
                      method_->stages.retrieval == RetrievalChoice::kNearestFrames;
  return frames ? frame_indexes_->BuildAll(*db_) : absl::OkStatus();
}

absl::Status Synthesizer::CheckRig(const Take& take, int hand) const {
  const TakeHand& th = take.hands[hand];
  const DbHand& dh = db_->contents().hands[SideIndex(th.side)];
  const std::string who = absl::StrCat(take.source, ": ", SideName(th.side), " hand");
  if (!dh.present) {
    return absl::FailedPreconditionError(
        absl::StrCat(who, ": the database ", db_->path(), " has no ", SideName(th.side),
                     "-hand capture (mirroring is not supported yet)"));
  }
  const char* off =
      options_.retarget == "off" ? "; retarget is off (on carries the motion to this rig)" : "";
  std::array<int, kNumFingers> lengths;
  for (int f = 0; f < kNumFingers; ++f)
    lengths[f] = static_cast<int>(th.resolved.fingers[f].size());
  if (lengths != dh.chain_lengths) {
    auto list = [](const std::array<int, kNumFingers>& a) {
      return absl::StrCat(a[0], "/", a[1], "/", a[2], "/", a[3], "/", a[4]);
    };
    return absl::FailedPreconditionError(absl::StrCat(
        who, ": the rig differs from the database's: finger chains of ", list(lengths),
        " joints (thumb/index/middle/ring/pinky) against ", list(dh.chain_lengths), off));
  }
  const HandRig& rig = rigs_[SideIndex(th.side)];
  if (rig.mirrored != th.resolved.mirrored) {
    return absl::FailedPreconditionError(absl::StrCat(
        who, ": the rig is ", th.resolved.mirrored ? "" : "not ",
        "mirrored (its fingers curl to the other side of the palm) and the database's is ",
        rig.mirrored ? "" : "not", off));
  }
  const Skeleton& skel = take.motion_of(th).skeleton();
  // The hand's overall scale against the database's rig.
  double mine_sum = 0, ref_sum = 0;
  for (int f = 0, j = 0; f < kNumFingers; ++f) {
    for (int joint : th.resolved.fingers[f]) {
      mine_sum += skel.joint(joint).offset.norm();
      ref_sum += rig.rest_offsets[j++].norm();
    }
  }
  const double limit = options_.rig_scale_limit;
  const double scale = limit > 1 && ref_sum > 0 ? mine_sum / ref_sum : 1.0;
  if (!(scale <= limit && scale >= 1 / limit)) {
    return absl::FailedPreconditionError(absl::StrCat(
        who, ": the hand is ", scale, " times the database's (rig_scale_limit ", limit, ")", off));
  }
  for (int f = 0, j = 0; f < kNumFingers; ++f) {
    for (int joint : th.resolved.fingers[f]) {
      const double mine = skel.joint(joint).offset.norm();
      const double ref = scale * rig.rest_offsets[j].norm();
      const double diff = std::abs(mine - ref);
      if (diff > options_.rig_tolerance * ref && diff > options_.rig_tolerance_min_m) {
        return absl::FailedPreconditionError(absl::StrCat(
            who, ": the rig differs from the database's: bone to ", skel.joint(joint).name, " is ",
            mine * 1e3, " mm long against the database's ", ref * 1e3, " mm (", dh.joints[j],
            scale != 1 ? absl::StrCat(", scaled by the hand's overall ", scale) : "",
            "; tolerance ", options_.rig_tolerance * 100, " %)", off));
      }
      ++j;
    }
  }
  return absl::OkStatus();
}

namespace {

absl::StatusOr<PreparedInput> PrepareInput(const Take& take, const HandModelOptions& hand_model,
                                           const Synthesizer& engine) {
  PreparedInput p{take, {}, {}};
  std::vector<std::shared_ptr<Motion>> copies(take.motions.size());
  for (const TakeHand& th : take.hands) {
    FS_ASSIGN_OR_RETURN(
        HandModel model,
        WithContext(HandModel::Build(take.motion_of(th).skeleton(), th.resolved, hand_model),
                    absl::StrCat(take.source, ": ", SideName(th.side), " hand")));
    p.joints.push_back(FlatJoints(model));
    p.models.push_back(std::move(model));
    if (!copies[th.motion])
      copies[th.motion] = std::make_shared<Motion>(*take.motions[th.motion].motion);
    HoldPose(p.joints.back(), engine.mean_pose(th.side), copies[th.motion].get());
  }
  for (size_t m = 0; m < copies.size(); ++m) {
    if (copies[m]) p.take.motions[m].motion = copies[m];
  }
  return p;
}

}  // namespace

namespace {

// The take's fingers of the hands in `joints` at rest in a proxy motion: nothing reads them.
void RestFingers(const std::vector<int>& joints, Motion* motion) {
  HoldPose(joints, std::vector<Quat>(joints.size(), Quat::Identity()), motion);
}

}  // namespace

absl::StatusOr<PreparedInput> Synthesizer::Prepare(const Take& take) const {
  FS_RETURN_IF_ERROR(CheckTake(take));
  // Hands of another rig: the database's rig grafted onto their wrists in copies of their motions.
  Take proxy = take;
  std::vector<std::optional<RetargetedHand>> retargeted(take.hands.size());
  std::vector<std::shared_ptr<Motion>> grafted(take.motions.size());
  for (int h = 0; h < static_cast<int>(take.hands.size()); ++h) {
    const absl::Status rig = CheckRig(take, h);
    if (rig.ok()) continue;
    const TakeHand& th = take.hands[h];
    if (options_.retarget == "off" || !db_->contents().hands[SideIndex(th.side)].present)
      return rig;
    const std::string who = absl::StrCat(take.source, ": ", SideName(th.side), " hand");
    // The database's hand of the same geometry (a mirrored rig's is the other side's).
    int db_side = -1;
    for (int s = 0; s < 2; ++s) {
      const Side named = s == 0 ? Side::kLeft : Side::kRight;
      if (db_->contents().hands[s].present &&
          (rigs_[s].mirrored ? OtherSide(named) : named) == th.resolved.geometric_side())
        db_side = s;
    }
    if (db_side < 0) {
      return absl::FailedPreconditionError(
          absl::StrCat(who, ": the database ", db_->path(), " has no hand shaped as a ",
                       SideName(th.resolved.geometric_side()), " hand to retarget from"));
    }
    const HandRig& db_rig = rigs_[db_side];
    const Skeleton& own = take.motion_of(th).skeleton();
    FS_ASSIGN_OR_RETURN(const HandGeometry g,
                        WithContext(MeasureHand(own, th.resolved), who + ": retargeting"));
    GraftOptions go;
    go.hand_length_m = g.length_m;
    go.long_axis = g.long_axis;
    go.palm_normal = g.palm_normal;
    std::shared_ptr<Motion>& m = grafted[th.motion];
    if (!m) m = std::make_shared<Motion>(*take.motions[th.motion].motion);
    FS_ASSIGN_OR_RETURN(GraftResult gr,
                        WithContext(GraftHand(*m, own.joint(th.resolved.wrist).name, db_rig, go),
                                    who + ": retargeting"));
    *m = std::move(gr.motion);
    RetargetedHand rt{th, {}, {}, {}, {}};
    rt.report.on = true;
    rt.report.reason = std::string(rig.message());
    rt.report.graft = gr.note;
    // The proxy is the database's hand (its side, mirrored or not) under the take's wrist.
    TakeHand& ph = proxy.hands[h];
    ph.side = db_rig.side;
    ph.map = gr.map;
    FS_ASSIGN_OR_RETURN(ph.resolved, WithContext(ResolveHandMap(gr.map, m->skeleton()), who));
    retargeted[h] = std::move(rt);
  }
  for (size_t i = 0; i < grafted.size(); ++i) {
    if (!grafted[i]) continue;
    for (const std::optional<RetargetedHand>& rt : retargeted) {
      if (rt && rt->hand.motion == static_cast<int>(i))
        RestFingers(rt->hand.resolved.FingerJoints(), grafted[i].get());
    }
    proxy.motions[i].motion = grafted[i];
  }
  FS_ASSIGN_OR_RETURN(PreparedInput p, PrepareInput(proxy, *options_.hand_model, *this));
  // The take's own hands: their models, and the mean pose carried onto them (frame 0 of the proxy
  // holds it on the grafted rig).
  for (int h = 0; h < static_cast<int>(retargeted.size()); ++h) {
    if (!retargeted[h]) continue;
    RetargetedHand& rt = *retargeted[h];
    const Motion& own = take.motion_of(rt.hand);
    FS_ASSIGN_OR_RETURN(
        rt.model,
        WithContext(HandModel::Build(own.skeleton(), rt.hand.resolved, *options_.hand_model),
                    absl::StrCat(take.source, ": ", SideName(rt.hand.side), " hand")));
    rt.joints = FlatJoints(rt.model);
    FS_ASSIGN_OR_RETURN(const HandRetarget carry,
                        HandRetarget::Create(&p.models[h], &rt.model, RetargetOptionsOf(options_)));
    Motion one = own.Slice(0, 1);
    FS_RETURN_IF_ERROR(
        carry.Transfer(p.take.motion_of(p.take.hands[h]).Slice(0, 1), &one).status());
    for (int j : rt.joints) rt.mean_pose.push_back(one.LocalRotation(0, j));
  }
  p.retargeted = std::move(retargeted);
  return p;
}

HandContext Synthesizer::Context(const PreparedInput& input, int h, const StageChoices& stages,
                                 const RunControl& control, SynthesisTimes* times) const {
  const TakeHand& th = input.take.hands[h];
  const DbHand& dh = db_->contents().hands[SideIndex(th.side)];
  return HandContext{input.take,
                     h,
                     input.models[h],
                     input.take.motion_of(th),
                     *db_,
                     dh,
                     dh.num_joints(),
                     input.take.frame_time(),
                     mean_pose(th.side),
                     options_,
                     stages,
                     control,
                     static_cast<int>(input.take.hands.size()),
                     times,
                     &self_nn_,
                     contact_frames_[SideIndex(th.side)].sensors.count() == dh.num_contact_sensors
                         ? &contact_frames_[SideIndex(th.side)]
                         : nullptr,
                     frame_indexes_.get()};
}

namespace {

// Step 1, timed, with progress and cancellation.
absl::StatusOr<InputSegments> TimedSegmentation(const HandContext& ctx) {
  const Clock::time_point t0 = Clock::now();
  ctx.Report("segment", 0.0);
  FS_RETURN_IF_ERROR(ctx.Stop("segment"));
  FS_ASSIGN_OR_RETURN(InputSegments segments, SegmentInput(ctx));
  ctx.times->segment += Seconds(t0);
  return segments;
}

// Steps 1 and 3–6 for one hand: the combined motion, and what was chosen into hs.
absl::StatusOr<CombinedMotion> Retrieve(const HandContext& ctx, Workspace* ws, HandSynthesis* hs) {
  SynthesisTimes& times = *ctx.times;
  FS_ASSIGN_OR_RETURN(const InputSegments segments, TimedSegmentation(ctx));
  Clock::time_point t0;
  FS_ASSIGN_OR_RETURN(const CandidateLayers layers, FindCandidates(ctx, segments, ws));
  t0 = Clock::now();
  FS_ASSIGN_OR_RETURN(const Path path, ChoosePath(ctx, layers));
  hs->path_cost = path.cost;
  for (size_t l = 0; l < layers.layers.size(); ++l) {
    const CandidateLayer& layer = layers.layers[l];
    SegmentChoice c;
    c.input = layer.input;
    c.collider_class = layer.collider_class;
    c.class_has_variants = layer.class_has_variants;
    c.candidates = static_cast<int>(layer.ids.size());
    c.nearest_cost = layer.cost.front();
    c.db_segment = layer.ids[path.choice[l]];
    c.segment_cost = layer.cost[path.choice[l]];
    c.transition_cost = path.transition_cost[l];
    hs->segments.push_back(std::move(c));
  }
  times.graph += Seconds(t0);
  ctx.Report("combine", 0.5);
  FS_RETURN_IF_ERROR(ctx.Stop("graph"));
  t0 = Clock::now();
  CombinedMotion combined = CombineCandidates(ctx, layers, path, ws);
  times.combine += Seconds(t0);
  // The ensemble with frame retrieval (off unless frame_ensemble or confidence_frames).
  const std::vector<double> beta = ctx.stages.ensemble == EnsembleChoice::kFrames
                                       ? EnsembleAmounts(ctx, layers, combined.track.frames)
                                       : std::vector<double>();
  if (std::any_of(beta.begin(), beta.end(), [](double b) { return b > 0; })) {
    t0 = Clock::now();
    FS_ASSIGN_OR_RETURN(const CombinedMotion frames, NearestFrames(ctx, segments, ws));
    BlendTowardFrames(beta, frames.track, &combined.track);
    times.combine += Seconds(t0);
  }
  return combined;
}

// Steps 1 and 3–6 of the nearest_frame baseline: segmentation, then retrieval frame by frame.
absl::StatusOr<CombinedMotion> RetrieveFrames(const HandContext& ctx, Workspace* ws) {
  SynthesisTimes& times = *ctx.times;
  FS_ASSIGN_OR_RETURN(const InputSegments segments, TimedSegmentation(ctx));
  Clock::time_point t0;
  ctx.Report("search", 0.2);
  t0 = Clock::now();
  FS_ASSIGN_OR_RETURN(CombinedMotion combined, NearestFrames(ctx, segments, ws));
  times.search += Seconds(t0);
  return combined;
}

// Steps 3–6 as the method chooses them.
absl::StatusOr<CombinedMotion> RetrieveAndCombine(const HandContext& ctx, Workspace* ws,
                                                  HandSynthesis* hs) {
  switch (ctx.stages.retrieval) {
    case RetrievalChoice::kDatabase:
      return Retrieve(ctx, ws, hs);
    case RetrievalChoice::kMeanPose:
      return synth::HoldMeanPose(ctx);
    case RetrievalChoice::kNearestFrames:
      return RetrieveFrames(ctx, ws);
  }
  return absl::InternalError("unknown retrieval choice");
}

}  // namespace

absl::StatusOr<SynthesisResult> Synthesizer::Run(const Take& take, const RunControl& control,
                                                 Workspace* ws) const {
  return RunStages(take, *method_, control, ws);
}

absl::StatusOr<SynthesisResult> Synthesizer::HoldMeanPose(const Take& take) const {
  FS_ASSIGN_OR_RETURN(const MethodSpec* mean, FindMethod("mean_pose"));
  return RunStages(take, *mean, {}, nullptr);
}

absl::StatusOr<CorrectedMotion> Synthesizer::CarryToOwnRig(
    const Take& take, const PreparedInput& input, int h, const StageChoices& stages,
    const RunControl& control, CorrectedMotion corrected, Workspace* ws, SynthesisTimes* times,
    HandSynthesis* hs) const {
  const RetargetedHand& rt = *input.retargeted[h];
  const int J = static_cast<int>(rt.joints.size());
  const HandContext ctx{take,
                        h,
                        rt.model,
                        take.motion_of(rt.hand),
                        *db_,
                        db_->contents().hands[SideIndex(rt.hand.side)],
                        J,
                        take.frame_time(),
                        rt.mean_pose,
                        options_,
                        stages,
                        control,
                        static_cast<int>(take.hands.size()),
                        times,
                        &self_nn_,
                        nullptr};
  FS_RETURN_IF_ERROR(ctx.Stop("retarget"));
  const Clock::time_point t0 = Clock::now();
  // The result on the grafted rig, then carried frame by frame.
  Motion proxy = input.take.motion_of(input.take.hands[h]);
  const std::vector<int>& grafted = input.joints[h];
  if (corrected.held) {
    HoldPose(grafted,
             std::vector<Quat>(corrected.track.Frame(0),
                               corrected.track.Frame(0) + corrected.track.joints),
             &proxy);
  } else {
    WriteTrack(grafted, corrected.track, &proxy);
  }
  FS_ASSIGN_OR_RETURN(const HandRetarget carry, HandRetarget::Create(&input.models[h], &rt.model,
                                                                     RetargetOptionsOf(options_)));
  Motion own = take.motion_of(rt.hand);
  FS_ASSIGN_OR_RETURN(const RetargetStats rs, carry.Transfer(proxy, &own));
  CombinedMotion carried;
  carried.track.frames = own.num_frames();
  carried.track.joints = J;
  carried.track.q.reserve(static_cast<size_t>(own.num_frames()) * J);
  for (int t = 0; t < own.num_frames(); ++t) {
    for (int j : rt.joints) carried.track.q.push_back(own.LocalRotation(t, j));
  }
  times->retarget += Seconds(t0);
  // Step 7 again, with the take's own capsules.
  FS_ASSIGN_OR_RETURN(CorrectedMotion mine, CorrectMotion(ctx, std::move(carried), ws));
  hs->side = rt.hand.side;
  hs->joints = rt.joints;
  hs->num_joints = J;
  hs->retarget = rt.report;
  hs->retarget.tip_solves = rs.tip_solves;
  hs->retarget.tip_gap_mean_m = rs.mean_tip_gap_m;
  hs->retarget.tip_gap_max_m = rs.max_tip_gap_m;
  for (double d : mine.depth_before)
    hs->retarget.depth_after_transfer_max_m = std::max(hs->retarget.depth_after_transfer_max_m, d);
  hs->retarget.frames_corrected = mine.frames_corrected;
  // The report's "before step 7" stays the combined motion's; the rest is the grafted rig's pass
  // and, for the output, the take's own.
  mine.depth_before = std::move(corrected.depth_before);
  mine.frames_corrected = corrected.frames_corrected;
  mine.rounds = corrected.rounds;
  mine.fallbacks = corrected.fallbacks;
  mine.frames_multi_round = corrected.frames_multi_round;
  mine.max_rounds_reached = corrected.max_rounds_reached || mine.max_rounds_reached;
  return mine;
}

absl::StatusOr<SynthesisResult> Synthesizer::RunStages(const Take& take, const MethodSpec& method,
                                                       const RunControl& control,
                                                       Workspace* ws) const {
  const StageChoices& stages = method.stages;
  const Clock::time_point t_all = Clock::now();
  Workspace local;
  if (ws == nullptr) ws = &local;
  SynthesisResult result;
  SynthesisTimes& times = result.times;
  result.method = method.name;
  result.options = OptionsJson(options_);
  result.options["method"] = method.name;
  result.model = {{"hand_model", HandModelOptionsToJson(*options_.hand_model)},
                  {"correction", CorrectionOptionsToJson(*options_.correction)}};
  const int num_hands = static_cast<int>(take.hands.size());
  FS_ASSIGN_OR_RETURN(const PreparedInput input, Prepare(take));
  for (const TakeMotion& m : take.motions) result.motions.push_back(*m.motion);
  times.prepare = Seconds(t_all);
  for (int h = 0; h < num_hands; ++h) {
    const TakeHand& th = input.take.hands[h];
    const HandContext ctx = Context(input, h, stages, control, &times);
    const DbHand& dh = ctx.db_hand;
    HandSynthesis hs;
    hs.take_hand = h;
    hs.side = th.side;
    hs.num_joints = dh.num_joints();
    hs.joints = input.joints[h];
    FS_ASSIGN_OR_RETURN(CombinedMotion combined, RetrieveAndCombine(ctx, ws, &hs));
    const std::vector<float> votes = std::move(combined.contact_votes);
    FS_ASSIGN_OR_RETURN(CorrectedMotion corrected, CorrectMotion(ctx, std::move(combined), ws));
    if (stages.contact == ContactChoice::kTransfer) {
      FS_RETURN_IF_ERROR(ctx.Stop("contact"));
      const Clock::time_point tc = Clock::now();
      FS_ASSIGN_OR_RETURN(const ContactTransferStats cs,
                          TransferContact(ctx, votes, &corrected, ws));
      hs.contact_transfer = true;
      hs.contact = cs;
      times.contact += Seconds(tc);
    }
    if (input.retargeted[h]) {
      FS_ASSIGN_OR_RETURN(corrected, CarryToOwnRig(take, input, h, stages, control,
                                                   std::move(corrected), ws, &times, &hs));
    }
    hs.depth_before = std::move(corrected.depth_before);
    hs.depth_after = std::move(corrected.depth_after);
    hs.frames_corrected = corrected.frames_corrected;
    hs.rounds = corrected.rounds;
    hs.fallbacks = corrected.fallbacks;
    hs.frames_multi_round = corrected.frames_multi_round;
    hs.max_rounds_reached = corrected.max_rounds_reached;
    const Clock::time_point t0 = Clock::now();
    if (corrected.held) {
      HoldPose(
          hs.joints,
          std::vector<Quat>(corrected.track.Frame(0), corrected.track.Frame(0) + hs.num_joints),
          &result.motions[th.motion]);
    } else {
      WriteTrack(hs.joints, corrected.track, &result.motions[th.motion]);
    }
    times.write += Seconds(t0);
    hs.rotations = std::move(corrected.track.q);
    result.hands.push_back(std::move(hs));
  }
  if (control.progress) control.progress("done", 1.0);
  times.total = Seconds(t_all);
  return result;
}

nlohmann::json SynthesisTimesJson(const SynthesisTimes& t) {
  return {{"prepare", t.prepare}, {"segment", t.segment},   {"search", t.search},
          {"cost", t.cost},       {"graph", t.graph},       {"combine", t.combine},
          {"contact", t.contact}, {"retarget", t.retarget}, {"correct", t.correct},
          {"smooth", t.smooth},   {"write", t.write},       {"total", t.total}};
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
  j["method"] = method;
  j["options"] = options;
  j["model"] = model;
  nlohmann::json hands = nlohmann::json::array();
  for (const HandSynthesis& h : this->hands) {
    nlohmann::json hj;
    hj["side"] = SideName(h.side);
    hj["joints"] = h.num_joints;
    hj["path_cost"] = h.path_cost;
    hj["frames_corrected"] = h.frames_corrected;
    hj["rounds"] = h.rounds;
    hj["fallback_fingers"] = h.fallbacks;
    hj["frames_multi_round"] = h.frames_multi_round;
    if (h.contact_transfer) {
      hj["contact"] = {
          {"finger_frames", h.contact.finger_frames}, {"moved", h.contact.moved},
          {"touching", h.contact.touching},           {"resting", h.contact.resting},
          {"out_of_reach", h.contact.out_of_reach},   {"backed_off", h.contact.backed_off}};
    }
    hj["max_rounds_reached"] = h.max_rounds_reached;
    if (h.retarget.on) {
      const RetargetReport& r = h.retarget;
      hj["retarget"] = {{"reason", r.reason},
                        {"graft", r.graft},
                        {"tip_solves", r.tip_solves},
                        {"tip_gap_mean_mm", r.tip_gap_mean_m * 1e3},
                        {"tip_gap_max_mm", r.tip_gap_max_m * 1e3},
                        {"penetration_after_transfer_max_mm", r.depth_after_transfer_max_m * 1e3},
                        {"frames_corrected", r.frames_corrected}};
    }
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
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const Synthesizer> s,
                      Synthesizer::Create(std::move(db), options));
  return s->Run(take);
}

}  // namespace fingersynth::synth
