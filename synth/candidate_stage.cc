#include "synth/candidate_stage.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "core/contact.h"
#include "core/correction.h"
#include "index/features.h"
#include "synth/candidate_source.h"
#include "synth/workspace.h"

namespace fingersynth::synth {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

using Ranked = std::vector<std::pair<double, int>>;  // (cost, segment id), sorted when ranked

// CorrectFinger on each finger of one frame's J rotations (thumb … pinky), given the hand's global
// transforms; visit(result) per finger (the result lives in the workspace until the next finger).
template <class Visit>
void ForEachFingerCorrection(const HandModel& model, const std::vector<Iso3>& globals,
                             const Quat* q, std::span<const PlacedCollider> colliders,
                             const CorrectionOptions& options, Workspace* ws, Visit visit) {
  int j0 = 0;
  for (int f = 0; f < kNumFingers; ++f) {
    const int n = static_cast<int>(model.joints(f).size());
    ws->finger.assign(q + j0, q + j0 + n);
    CorrectFinger(model, f, model.ChainBase(globals, f), ws->finger, colliders, options,
                  &ws->finger_fc);
    visit(ws->finger_fc);
    j0 += n;
  }
}

// The kNN partition for a segment: its hand side and kind, else the other kind (the segment then
// becomes a free one when no interaction segments exist). -1 when the side has no segments.
int PickPartition(const HandContext& ctx, Segment* seg) {
  const Database& db = ctx.database;
  const Side side = ctx.side();
  int partition =
      db.FindPartition(side, seg->interaction() ? SegmentKind::kInteraction : SegmentKind::kFree);
  if (partition < 0) {
    seg->collider = -1;
    partition = db.FindPartition(side, SegmentKind::kFree);
    if (partition < 0) partition = db.FindPartition(side, SegmentKind::kInteraction);
  }
  return partition;
}

// The input class's index in the database catalog (-1: none, or a free segment).
int ClassIndex(const HandContext& ctx, const Segment& seg, CandidateLayer* layer) {
  if (!seg.interaction()) return -1;
  const DatabaseContents& db = ctx.database.contents();
  layer->collider_class = ctx.input.colliders[seg.collider].class_name;
  int cls = -1;
  for (size_t k = 0; k < db.classes.size(); ++k) {
    if (db.classes[k].name == layer->collider_class) cls = static_cast<int>(k);
  }
  layer->class_has_variants = cls >= 0;
  return cls;
}

// `count` evenly spaced frames of an n-frame segment (both ends included; the middle for one).
void EvenlySpaced(int n, int count, std::vector<int>* at) {
  at->resize(count);
  for (int p = 0; p < count; ++p)
    (*at)[p] = count == 1 ? n / 2 : static_cast<int>(std::lround(p * (n - 1.0) / (count - 1)));
}

// The input's contact sensors at geometry_samples evenly spaced frames of the segment into
// ws->sensor_at / ws->input_sensors (for the geometry term). False when the term is off or the
// database has no sensors like these.
bool MeasureInputSensors(const HandContext& ctx, const Segment& seg,
                         std::span<const Vec3> sensor_points, Workspace* ws) {
  const SynthesisOptions& o = ctx.options;
  const int q = static_cast<int>(sensor_points.size());
  if (o.cost.geometry <= 0 || q == 0 || ctx.contact_frames == nullptr ||
      ctx.db_hand.num_contact_sensors != q || ctx.db_hand.contact_sensors.empty()) {
    return false;
  }
  const int n = seg.length();
  const int samples = std::min(o.geometry_samples, n);
  EvenlySpaced(n, samples, &ws->sensor_at);
  ws->input_sensors.resize(static_cast<size_t>(samples) * q);
  for (int p = 0; p < samples; ++p) {
    const int i = ws->sensor_at[p];
    ctx.motion.GlobalTransforms(seg.begin + i, &ws->globals);
    PlaceColliders(ctx.input, ctx.hand, seg.begin + i, &ws->placed);
    MeasureContactSensors(sensor_points, ws->globals[ctx.model.hand().wrist], ws->placed,
                          ctx.contact_frames->sensors,
                          &ws->input_sensors[static_cast<size_t>(p) * q]);
  }
  return true;
}

// The exact segment cost of every kNN result against the input trajectory (with `geometry`, plus
// w_g × the sensor difference against ws->input_sensors).
void RankBySegmentCost(const HandContext& ctx, const WristTrajectory& traj, int variant_class,
                       bool geometry, Workspace* ws, Ranked* ranked) {
  const DatabaseContents& db = ctx.database.contents();
  const DbHand& dh = ctx.db_hand;
  const int q = dh.num_contact_sensors;
  WristTrajectory& cand = ws->candidate_trajectory;
  ranked->clear();
  for (int64_t id : ws->found.segments) {
    if (id < 0) continue;
    const DbSegment& s = db.segments[id];
    const int m = s.length();
    cand.positions.resize(m);
    cand.rotations.resize(m);
    for (int i = 0; i < m; ++i) {
      const size_t r = static_cast<size_t>(s.row_begin + i);
      FS_DCHECK(3 * r + 2 < dh.wrist_position.size() && 4 * r + 3 < dh.wrist_rotation.size());
      cand.positions[i] = Vec3(dh.wrist_position[3 * r], dh.wrist_position[3 * r + 1],
                               dh.wrist_position[3 * r + 2]);
      cand.rotations[i] = ReadQuat(&dh.wrist_rotation[4 * r]);
    }
    std::span<const float> change;
    if (variant_class >= 0) {
      FS_DCHECK(s.variant_row + m <=
                static_cast<int64_t>(dh.variants[variant_class].change.size()));
      change = std::span<const float>(&dh.variants[variant_class].change[s.variant_row], m);
    }
    double cost = SegmentCost(traj, cand, change, ctx.options.cost);
    if (geometry) {
      const size_t row = static_cast<size_t>(s.row_begin) * q;
      FS_DCHECK(row + static_cast<size_t>(m) * q <= dh.contact_sensors.size());
      cost += ctx.options.cost.geometry *
              SensorDifference(ws->input_sensors, ws->sensor_at, traj.size(),
                               std::span<const float>(&dh.contact_sensors[row], m * q), m, q);
    }
    ranked->emplace_back(cost, static_cast<int>(id));
  }
  std::sort(ranked->begin(), ranked->end());
}

// The input's side of a set of a segment's frames (hand transforms, placed colliders): the same
// for every candidate. Returns whether any frame has a collider.
bool PlaceFrames(const HandContext& ctx, const Segment& seg, const std::vector<int>& at,
                 std::vector<std::pair<std::vector<PlacedCollider>, std::vector<Iso3>>>* frames) {
  frames->resize(at.size());
  bool any = false;
  for (size_t p = 0; p < at.size(); ++p) {
    ctx.motion.GlobalTransforms(seg.begin + at[p], &(*frames)[p].second);
    PlaceColliders(ctx.input, ctx.hand, seg.begin + at[p], &(*frames)[p].first);
    any = any || !(*frames)[p].first.empty();
  }
  return any;
}

// The extra costs of step 3's re-ranking, each ≥ 0 and added to the segment cost:
// - a class without variants: w_c × the correction the warped candidate needs against the actual
//   collider, measured every query_correction_stride frames (from the distance grids unless
//   query_correction_exact; at most query_correction_passes push-outs per finger, screening
//   capsule queries);
// - penetration_weight × the mean over penetration_probes evenly spaced frames of the candidate's
//   deepest finger-capsule penetration into the input's colliders (grid-screened).
class ExtraCosts {
 public:
  ExtraCosts(const HandContext& ctx, const Segment& seg, bool query_correction, int variant_class,
             Workspace* ws)
      : ctx_(ctx), seg_(seg), variant_class_(variant_class), ws_(ws) {
    const SynthesisOptions& o = ctx.options;
    const int n = seg.length();
    ws->warped.resize(static_cast<size_t>(n) * ctx.num_joints);
    if (query_correction) {
      estimate_ = *o.correction;
      estimate_.capsule.approximate = !o.query_correction_exact;
      estimate_.capsule.samples = o.screening_capsule_samples;
      estimate_.capsule.refine_steps = o.screening_refine_steps;
      estimate_.max_passes_per_finger = o.query_correction_passes;
      if (!o.query_correction_opening) estimate_.opening_steps = 0;
      ws->correction_at.clear();
      for (int i = 0; i < n; i += o.query_correction_stride) ws->correction_at.push_back(i);
      correct_ = PlaceFrames(ctx, seg, ws->correction_at, &ws->correction_frames);
    }
    if (o.penetration_weight > 0) {
      measure_ = *o.correction;
      measure_.tolerance_m = std::numeric_limits<double>::infinity();
      measure_.capsule.approximate = true;  // screening: grid values suffice
      measure_.capsule.samples = o.screening_capsule_samples;
      measure_.capsule.refine_steps = o.screening_refine_steps;
      EvenlySpaced(n, std::min(o.penetration_probes, n), &ws->probe_at);
      probe_ = PlaceFrames(ctx, seg, ws->probe_at, &ws->probe_frames);
    }
  }
  bool any() const { return correct_ || probe_; }

  // base + the query-time correction term of database segment `id` + penetration, summed in that
  // order. The frames' terms are ≥ 0, so the partial total only grows: once it exceeds `limit`
  // the measurement stops and returns that partial total (> limit).
  double Total(double base, int id, double penetration, double limit) {
    if (!correct_) return base + penetration;
    const int J = ctx_.num_joints;
    const int n = seg_.length();
    const Source src{&ctx_.db_hand, &ctx_.database.contents().segments[id], -1};
    const std::vector<int>& at = ws_->correction_at;
    const double w = ctx_.options.cost.correction;
    const double count = static_cast<double>(at.size());
    double sum = 0;
    for (size_t p = 0; p < at.size(); ++p) {
      const auto& [placed, globals] = ws_->correction_frames[p];
      if (placed.empty()) continue;
      Quat* q = ws_->warped.data() + static_cast<size_t>(at[p]) * J;
      WarpFrame(src, n, at[p], J, q);
      ForEachFingerCorrection(ctx_.model, globals, q, placed, estimate_, ws_,
                              [&](const FingerCorrection& fc) {
                                for (double c : fc.change) sum += c;
                              });
      const double partial = base + w * sum / count + penetration;
      if (partial > limit) return partial;
    }
    return base + w * sum / count + penetration;
  }

  // The penetration term of database segment `id` (0 without it).
  double Penetration(int id) {
    if (!probe_) return 0;
    const int J = ctx_.num_joints;
    const int n = seg_.length();
    const Source src{&ctx_.db_hand, &ctx_.database.contents().segments[id], variant_class_};
    const std::vector<int>& at = ws_->probe_at;
    double depth = 0;
    for (size_t p = 0; p < at.size(); ++p) {
      const auto& [placed, globals] = ws_->probe_frames[p];
      if (placed.empty()) continue;
      Quat* q = ws_->warped.data() + static_cast<size_t>(at[p]) * J;
      WarpFrame(src, n, at[p], J, q);
      double d = 0;
      ForEachFingerCorrection(
          ctx_.model, globals, q, placed, measure_, ws_,
          [&](const FingerCorrection& fc) { d = std::max(d, fc.depth_before); });
      depth += d;
    }
    return ctx_.options.penetration_weight * depth / static_cast<double>(at.size());
  }

 private:
  const HandContext& ctx_;
  const Segment& seg_;
  const int variant_class_;
  Workspace* ws_;
  CorrectionOptions estimate_, measure_;
  bool correct_ = false, probe_ = false;
};

// Adds the extra costs to the candidates (sorted by segment cost) and keeps the keep_k cheapest,
// sorted. Every candidate gets its penetration term first (cheap: a few grid-screened frames); the
// costly correction term is then measured in the order of segment cost + penetration, a lower bound
// of the total since the term is ≥ 0 (and rounding is monotonic): once a candidate's bound exceeds
// the keep_k-th cheapest total found so far, neither it nor any later one can be kept, and the loop
// stops; a candidate whose partial total passes it stops being measured (ExtraCosts::Total). The
// result is the one of measuring every candidate, ties included.
void AddExtraCostsAndKeep(ExtraCosts& extra, int keep_k, Ranked* ranked) {
  struct Candidate {
    double bound, base, penetration;
    int id;
  };
  std::vector<Candidate> order;
  order.reserve(ranked->size());
  for (const auto& [base, id] : *ranked) {
    const double pen = extra.Penetration(id);
    order.push_back({base + pen, base, pen, id});
  }
  std::sort(order.begin(), order.end(), [](const Candidate& a, const Candidate& b) {
    return a.bound < b.bound || (a.bound == b.bound && a.id < b.id);
  });
  Ranked kept;  // a max-heap by (cost, id) of at most keep_k
  for (const Candidate& c : order) {
    if (static_cast<int>(kept.size()) == keep_k && c.bound > kept.front().first) break;
    const bool full = static_cast<int>(kept.size()) == keep_k;
    const double limit = full ? kept.front().first : std::numeric_limits<double>::infinity();
    const std::pair<double, int> t(extra.Total(c.base, c.id, c.penetration, limit), c.id);
    if (static_cast<int>(kept.size()) < keep_k) {
      kept.push_back(t);
      std::push_heap(kept.begin(), kept.end());
    } else if (t < kept.front()) {
      std::pop_heap(kept.begin(), kept.end());
      kept.back() = t;
      std::push_heap(kept.begin(), kept.end());
    }
  }
  std::sort(kept.begin(), kept.end());
  *ranked = std::move(kept);
}

// One input segment's layer.
absl::Status FindLayer(const HandContext& ctx, const Segment& input_segment,
                       std::span<const Vec3> sensor_points, Workspace* ws, CandidateLayer* layer) {
  const SynthesisOptions& o = ctx.options;
  const Database& database = ctx.database;
  const DatabaseContents& db = database.contents();
  Clock::time_point t0 = Clock::now();
  Segment seg = input_segment;
  const int partition = PickPartition(ctx, &seg);
  if (partition < 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        database.path(), ": no ", SideName(ctx.side()), "-hand segments to synthesize from"));
  }
  const bool interaction_partition = db.partitions[partition].kind == SegmentKind::kInteraction;
  const WristTrajectory traj =
      SegmentWristTrajectory(ctx.input, ctx.hand, interaction_partition ? seg.collider : -1,
                             seg.begin, seg.end, db.features.up_axis);
  const std::vector<float> raw = RawFeature(traj, db.features);
  FS_RETURN_IF_ERROR(
      database.Search(partition, raw.data(), 1, database.raw_dim(), o.search_k, &ws->found));
  ctx.times->search += Seconds(t0);
  t0 = Clock::now();
  layer->input = seg;
  layer->partition = partition;
  layer->nearest_sq_distance = ws->found.sq_dists.empty() ? 0 : ws->found.sq_dists[0];
  layer->distance_quantile = 0;
  if (ctx.self_nn != nullptr && partition < static_cast<int>(ctx.self_nn->size())) {
    const std::vector<float>& dist = (*ctx.self_nn)[partition];
    if (!dist.empty()) {
      const auto above = std::upper_bound(dist.begin(), dist.end(), layer->nearest_sq_distance);
      layer->distance_quantile = static_cast<double>(above - dist.begin()) / dist.size();
    }
  }
  const int cls = ClassIndex(ctx, seg, layer);
  const bool use_variants = ctx.stages.rotations == RotationChoice::kVariants;
  layer->variant_class = interaction_partition && use_variants && cls >= 0 ? cls : -1;
  Ranked& ranked = ws->ranked;
  const bool geometry = interaction_partition && MeasureInputSensors(ctx, seg, sensor_points, ws);
  RankBySegmentCost(ctx, traj, layer->variant_class, geometry, ws, &ranked);
  if (ranked.empty())
    return absl::InternalError(absl::StrCat(database.path(), ": kNN returned no candidates"));
  // The geometry check below looks at the probe_k cheapest; the layer keeps keep_k of them.
  const int probe_k = o.penetration_weight > 0 ? std::max(o.keep_k, o.probe_k) : o.keep_k;
  if (static_cast<int>(ranked.size()) > probe_k) ranked.resize(probe_k);
  const bool query_correction =
      interaction_partition && use_variants && cls < 0 && o.cost.correction > 0;
  ExtraCosts extra(ctx, seg, query_correction, layer->variant_class, ws);
  if (extra.any()) {
    AddExtraCostsAndKeep(extra, o.keep_k, &ranked);
  } else if (static_cast<int>(ranked.size()) > o.keep_k) {
    ranked.resize(o.keep_k);
  }
  layer->ids.clear();
  layer->cost.clear();
  for (const auto& [cost, id] : ranked) {
    layer->ids.push_back(id);
    layer->cost.push_back(cost);
  }
  ctx.times->cost += Seconds(t0);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<CandidateLayers> FindCandidates(const HandContext& ctx, const InputSegments& input,
                                               Workspace* ws) {
  const int L = static_cast<int>(input.segments.size());
  CandidateLayers out;
  out.layers.resize(L);
  std::vector<Vec3> sensor_points;  // the geometry term's, in the wrist frame
  if (ctx.options.cost.geometry > 0 && ctx.contact_frames != nullptr) {
    sensor_points =
        ContactSensorPoints(ctx.model, ctx.motion.skeleton(), ctx.contact_frames->sensors);
  }
  for (int l = 0; l < L; ++l) {
    FS_RETURN_IF_ERROR(FindLayer(ctx, input.segments[l], sensor_points, ws, &out.layers[l]));
    if (l % 16 == 0) {
      ctx.Report("search", 0.4 * l / std::max(L, 1));
      FS_RETURN_IF_ERROR(ctx.Stop("search"));
    }
  }
  return out;
}

}  // namespace fingersynth::synth
