#include "core/segmentation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>

namespace fingersynth {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct HandSample {
  Vec3 p;
  double radius;
};

void HandSamples(const HandModel& model, const std::vector<Iso3>& globals,
                 std::vector<HandSample>* out) {
  out->clear();
  thread_local std::vector<Vec3> pts;  // every frame of every take: reuse the buffer
  for (int f = 0; f < kNumFingers; ++f) {
    model.FingerPoints(globals, f, &pts);
    for (size_t i = 0; i + 1 < pts.size(); ++i) {
      const double r = model.radius(f, static_cast<int>(i));
      out->push_back({pts[i], r});
      out->push_back({0.5 * (pts[i] + pts[i + 1]), r});
    }
    out->push_back({pts.back(), model.radius(f, model.num_bones(f) - 1)});
  }
}

bool IgnoredForHand(const Take& take, const TakeHand& hand, const Collider& c) {
  if (c.pose.kind != ColliderPoseSource::Kind::kJoint || c.pose.motion != hand.motion) return false;
  const Skeleton& sk = take.motions[hand.motion].motion->skeleton();
  return sk.IsAncestor(hand.resolved.wrist, c.pose.joint);
}

}  // namespace

absl::Status ProximityOptions::Validate() const {
  if (!(cull_distance_m > 0 && std::isfinite(cull_distance_m))) {
    return absl::InvalidArgumentError("proximity.cull_distance_m must be finite and > 0");
  }
  return absl::OkStatus();
}

absl::Status HysteresisOptions::Validate() const {
  if (!std::isfinite(enter_m) || !std::isfinite(exit_m) || exit_m < enter_m) {
    return absl::InvalidArgumentError(
        "hysteresis: enter_m and exit_m must be finite with exit_m ≥ enter_m");
  }
  if (min_frames < 1 || merge_gap_frames < 0) {
    return absl::InvalidArgumentError("hysteresis: min_frames ≥ 1 and merge_gap_frames ≥ 0");
  }
  return absl::OkStatus();
}

absl::Status SegmentationOptions::Validate() const {
  FS_RETURN_IF_ERROR(proximity.Validate());
  FS_RETURN_IF_ERROR(hysteresis.Validate());
  if (proximity.cull_distance_m <= hysteresis.exit_m) {
    return absl::InvalidArgumentError("proximity.cull_distance_m must exceed hysteresis.exit_m");
  }
  for (double v :
       {min_interaction_s, merge_gap_s, min_segment_s, max_segment_s, speed_smoothing_s}) {
    if (!(v >= 0 && std::isfinite(v))) {
      return absl::InvalidArgumentError("segmentation durations must be finite and ≥ 0 seconds");
    }
  }
  if (!(min_segment_s > 0) || max_segment_s < 2 * min_segment_s) {
    return absl::InvalidArgumentError(
        "segmentation: need min_segment_s > 0 and max_segment_s ≥ 2 × min_segment_s");
  }
  return absl::OkStatus();
}

ProximitySignal ComputeProximity(const Take& take, int hand_index, const HandModel& model,
                                 const ProximityOptions& options,
                                 std::span<const double> decisions) {
  const TakeHand& hand = take.hands[hand_index];
  const Motion& motion = take.motion_of(hand);
  const int frames = motion.num_frames();
  const int nc = static_cast<int>(take.colliders.size());
  ProximitySignal sig;
  sig.per_collider = Eigen::MatrixXd::Constant(frames, nc, kInf);
  sig.distance.assign(frames, kInf);
  sig.nearest.assign(frames, -1);
  std::vector<bool> ignored(nc);
  for (int c = 0; c < nc; ++c) ignored[c] = IgnoredForHand(take, hand, take.colliders[c]);
  std::vector<Iso3> globals;
  std::vector<HandSample> samples;
  // Per collider of the frame: the samples in increasing order of their lower bound, and the
  // bounds of the collider's clearance (lb ≤ exact ≤ ub) with the grid's estimate between them.
  std::vector<std::vector<std::pair<double, int>>> order(nc);
  std::vector<double> lb(nc), ub(nc), estimate(nc);
  std::vector<char> culled(nc);
  std::vector<Iso3> to_local(nc);
  for (int t = 0; t < frames; ++t) {
    motion.GlobalTransforms(t, &globals);
    HandSamples(model, globals, &samples);
    double frame_lb = kInf, frame_ub = kInf;
    for (int c = 0; c < nc; ++c) {
      if (ignored[c]) continue;
      const ColliderGeometry& g = *take.colliders[c].geometry;
      to_local[c] = take.ColliderPose(c, t).inverse();
      double box_min = kInf;
      for (HandSample& s : samples) {
        const Vec3 local = to_local[c] * s.p;
        box_min = std::min(box_min, g.bounds().exteriorDistance(local) - s.radius);
      }
      culled[c] = box_min > options.cull_distance_m;
      lb[c] = box_min;
      ub[c] = estimate[c] = kInf;
      if (culled[c]) {
        frame_lb = std::min(frame_lb, box_min);
        continue;
      }
      // Lower bounds (the box distance outside the box, and with a distance grid its value minus
      // the error bound), upper bounds (the grid's value plus the error bound) and the grid's
      // estimate, per sample.
      const DistanceGrid* grid = g.grid();
      order[c].clear();
      for (size_t i = 0; i < samples.size(); ++i) {
        const Vec3 local = to_local[c] * samples[i].p;
        // Outside the box its distance bounds the signed distance from below; inside the box
        // (possibly inside the solid) only the grid does.
        const double box = g.bounds().exteriorDistance(local);
        double low = box > 0 ? box : -kInf;
        double v = 0;
        if (grid != nullptr && grid->Lookup(local, &v)) {
          low = std::max(low, v - grid->error_bound());
          ub[c] = std::min(ub[c], v + grid->error_bound() - samples[i].radius);
          estimate[c] = std::min(estimate[c], v - samples[i].radius);
        }
        order[c].emplace_back(low - samples[i].radius, static_cast<int>(i));
      }
      std::sort(order[c].begin(), order[c].end());
      lb[c] = order[c].front().first;
      estimate[c] = std::clamp(estimate[c], lb[c], ub[c]);
      frame_lb = std::min(frame_lb, lb[c]);
      frame_ub = std::min(frame_ub, ub[c]);
    }
    // With decision thresholds, the grid's bounds alone settle the frame when no threshold lies
    // within [frame_lb, frame_ub] and only one collider can be the nearest.
    bool settled = !decisions.empty() && std::isfinite(frame_ub);
    for (double threshold : decisions)
      settled = settled && !(threshold >= frame_lb && threshold <= frame_ub);
    int candidates = 0;
    for (int c = 0; c < nc && settled; ++c) candidates += !ignored[c] && lb[c] <= frame_ub;
    settled = settled && candidates == 1;
    for (int c = 0; c < nc; ++c) {
      if (ignored[c]) continue;
      double best;
      if (culled[c]) {
        best = lb[c];
      } else if (settled) {
        best = lb[c] <= frame_ub ? estimate[c] : lb[c];
      } else {
        // Exact queries in increasing order of bound until no sample can lower the minimum: the
        // value is exactly what querying every sample gives.
        const ColliderGeometry& g = *take.colliders[c].geometry;
        best = kInf;
        for (const auto& [low, i] : order[c]) {
          if (low > best) break;
          best = std::min(best, g.SignedDistance(to_local[c] * samples[i].p) - samples[i].radius);
        }
      }
      sig.per_collider(t, c) = best;
      if (best < sig.distance[t]) {
        sig.distance[t] = best;
        sig.nearest[t] = c;
      }
    }
  }
  return sig;
}

std::vector<Interval> HysteresisIntervals(const ProximitySignal& sig, const HysteresisOptions& o) {
  const int n = static_cast<int>(sig.distance.size());
  std::vector<Interval> raw;
  bool in = false;
  int start = 0;
  for (int t = 0; t < n; ++t) {
    const double d = sig.distance[t];
    if (!in && d < o.enter_m) {
      in = true;
      start = t;
    } else if (in && d > o.exit_m) {
      in = false;
      raw.push_back({start, t, -1});
    }
  }
  if (in) raw.push_back({start, n, -1});
  // The collider of an interval: the most frequent nearest collider inside it.
  auto assign = [&](Interval& iv) {
    std::map<int, int> votes;
    for (int t = iv.begin; t < iv.end; ++t) {
      if (sig.nearest[t] >= 0) ++votes[sig.nearest[t]];
    }
    int best = -1, count = -1;
    for (auto [c, v] : votes) {
      if (v > count) best = c, count = v;
    }
    iv.collider = best;
  };
  for (Interval& iv : raw) assign(iv);
  // Merge short gaps between intervals of the same collider, then drop short intervals.
  std::vector<Interval> merged;
  for (const Interval& iv : raw) {
    if (!merged.empty() && merged.back().collider == iv.collider &&
        iv.begin - merged.back().end < o.merge_gap_frames) {
      merged.back().end = iv.end;
    } else {
      merged.push_back(iv);
    }
  }
  std::vector<Interval> out;
  for (const Interval& iv : merged) {
    if (iv.length() >= o.min_frames && iv.collider >= 0) out.push_back(iv);
  }
  return out;
}

std::vector<double> WristSpeed(const Motion& motion, int wrist, int window) {
  const int n = motion.num_frames();
  std::vector<Vec3> p(n);
  for (int t = 0; t < n; ++t) p[t] = motion.GlobalTransform(t, wrist).translation();
  std::vector<double> v(n, 0.0);
  const double dt = motion.frame_time();
  for (int t = 0; t < n; ++t) {
    const int a = std::max(0, t - 1), b = std::min(n - 1, t + 1);
    v[t] = b > a ? (p[b] - p[a]).norm() / ((b - a) * dt) : 0.0;
  }
  if (window <= 1 || n < 2) return v;
  const int h = window / 2;
  std::vector<double> prefix(n + 1, 0.0);
  for (int t = 0; t < n; ++t) prefix[t + 1] = prefix[t] + v[t];
  std::vector<double> s(n);
  for (int t = 0; t < n; ++t) {
    const int a = std::max(0, t - h), b = std::min(n, t + h + 1);
    s[t] = (prefix[b] - prefix[a]) / (b - a);
  }
  return s;
}

std::vector<int> SplitAtSpeedMinima(std::span<const double> speed, int begin, int end, int min_len,
                                    int max_len) {
  std::vector<int> cuts;
  min_len = std::max(1, min_len);
  max_len = std::max(max_len, 2 * min_len);
  if (end - begin < 2 * min_len) return cuts;
  // Local minima, strongest (slowest) first; accept a cut if it keeps every piece ≥ min_len.
  std::vector<int> minima;
  for (int t = begin + min_len; t <= end - min_len; ++t) {
    const double l = speed[t - 1], c = speed[t],
                 r = t + 1 < static_cast<int>(speed.size()) ? speed[t + 1] : c;
    if (c <= l && c < r) minima.push_back(t);
  }
  std::stable_sort(minima.begin(), minima.end(), [&](int a, int b) { return speed[a] < speed[b]; });
  std::vector<int> accepted = {begin, end};
  for (int m : minima) {
    auto it = std::upper_bound(accepted.begin(), accepted.end(), m);
    const int hi = *it, lo = *(it - 1);
    if (m - lo >= min_len && hi - m >= min_len) accepted.insert(it, m);
  }
  // Pieces still longer than max_len: cut at the slowest admissible frame until they fit.
  for (size_t i = 0; i + 1 < accepted.size();) {
    const int lo = accepted[i], hi = accepted[i + 1];
    if (hi - lo <= max_len) {
      ++i;
      continue;
    }
    int best = -1;
    for (int t = lo + min_len; t <= hi - min_len; ++t) {
      // Prefer cuts that leave the left piece within max_len so the split converges.
      if (t - lo > max_len) break;
      if (best < 0 || speed[t] < speed[best]) best = t;
    }
    if (best < 0) best = lo + std::min(max_len, (hi - lo) / 2);
    accepted.insert(accepted.begin() + static_cast<long>(i) + 1, best);
  }
  cuts.assign(accepted.begin() + 1, accepted.end() - 1);
  return cuts;
}

absl::StatusOr<std::vector<Segment>> SegmentHand(const Take& take, int hand, const HandModel& model,
                                                 const SegmentationOptions& options) {
  FS_RETURN_IF_ERROR(options.Validate());
  if (hand < 0 || hand >= static_cast<int>(take.hands.size())) {
    return absl::InvalidArgumentError(absl::StrCat(take.source, ": no hand ", hand));
  }
  const Motion& motion = take.motion_of(take.hands[hand]);
  const int n = motion.num_frames();
  if (n == 0) return absl::InvalidArgumentError(absl::StrCat(take.source, ": empty take"));
  const double fps = motion.fps();
  auto frames = [&](double s) { return std::max(1, static_cast<int>(std::lround(s * fps))); };
  std::vector<Interval> intervals;
  if (options.use_interactions && !take.colliders.empty()) {
    HysteresisOptions h = options.hysteresis;
    h.min_frames = frames(options.min_interaction_s);
    h.merge_gap_frames = static_cast<int>(std::lround(options.merge_gap_s * fps));
    const double thresholds[2] = {h.enter_m, h.exit_m};
    intervals = HysteresisIntervals(
        ComputeProximity(take, hand, model, options.proximity,
                         options.proximity.exact_signal ? std::span<const double>() : thresholds),
        h);
  }
  // Fill the gaps with free intervals.
  std::vector<Interval> all;
  int cursor = 0;
  for (const Interval& iv : intervals) {
    if (iv.begin > cursor) all.push_back({cursor, iv.begin, -1});
    all.push_back(iv);
    cursor = iv.end;
  }
  if (cursor < n) all.push_back({cursor, n, -1});
  const std::vector<double> speed =
      WristSpeed(motion, take.hands[hand].resolved.wrist, frames(options.speed_smoothing_s) | 1);
  const int min_len = frames(options.min_segment_s), max_len = frames(options.max_segment_s);
  std::vector<Segment> segments;
  for (const Interval& iv : all) {
    int lo = iv.begin;
    for (int cut : SplitAtSpeedMinima(speed, iv.begin, iv.end, min_len, max_len)) {
      segments.push_back({lo, cut, iv.collider});
      lo = cut;
    }
    segments.push_back({lo, iv.end, iv.collider});
  }
  return segments;
}

}  // namespace fingersynth
