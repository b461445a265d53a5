#include "synth/combine_stage.h"

#include <algorithm>
#include <cmath>

#include "core/check.h"
#include "synth/candidate_source.h"
#include "synth/workspace.h"

namespace fingersynth::synth {
namespace {

// The output track (it leaves the engine with the result, so it is not workspace memory).
void StartTrack(const HandContext& ctx, CombinedMotion* out) {
  out->track.frames = ctx.input.num_frames();
  out->track.joints = ctx.num_joints;
  out->track.q.resize(static_cast<size_t>(out->track.frames) * out->track.joints);
}

// Adds `weight` to the contact votes of frames [begin, begin + n) for each fingertip of database
// segment `seg` (time-warped like its rotations: nearest source frame) that touched its object.
void AddVotes(const HandContext& ctx, const DbSegment& seg, int begin, int n, float weight,
              std::vector<float>* votes) {
  const std::vector<float>& c = ctx.db_hand.tip_clearance;
  const int m = seg.length();
  const double d = ctx.options.contact_distance_m;
  for (int i = 0; i < n; ++i) {
    const int k =
        n > 1 ? static_cast<int>(std::lround(static_cast<double>(i) * (m - 1) / (n - 1))) : 0;
    const float* row = &c[static_cast<size_t>(seg.row_begin + k) * kNumFingers];
    float* v = &(*votes)[static_cast<size_t>(begin + i) * kNumFingers];
    for (int f = 0; f < kNumFingers; ++f) {
      if (row[f] <= d) v[f] += weight;
    }
  }
}

// The chosen candidate of layer l warped onto its segment, averaged with the layer's next best;
// their contact votes into out->contact_votes when it is sized.
void WarpLayer(const HandContext& ctx, const CandidateLayer& layer, const Path& path, int l,
               Workspace* ws, CombinedMotion* combined) {
  Track* track = &combined->track;
  std::vector<float>* votes = combined->contact_votes.empty() ? nullptr : &combined->contact_votes;
  const std::vector<DbSegment>& segments = ctx.database.contents().segments;
  const int J = ctx.num_joints;
  const int n = layer.input.length();
  const int chosen = path.choice[l];
  Quat* out = track->Frame(layer.input.begin);
  WarpInto(Source{&ctx.db_hand, &segments[layer.ids[chosen]], layer.variant_class}, n, J, out);
  if (ctx.stages.combination != CombinationChoice::kAverage) {
    if (votes) AddVotes(ctx, segments[layer.ids[chosen]], layer.input.begin, n, 1.0f, votes);
    return;
  }
  const std::vector<double>& rank = path.rank[l];
  std::vector<int>& others = ws->others;
  others.clear();
  for (int i = 0; i < static_cast<int>(layer.ids.size()); ++i) {
    if (i != chosen) others.push_back(i);
  }
  std::stable_sort(others.begin(), others.end(), [&](int x, int y) { return rank[x] < rank[y]; });
  others.resize(std::min<size_t>(others.size(), std::max(0, ctx.options.average_candidates - 1)));
  if (votes) {
    const float w = 1.0f / static_cast<float>(others.size() + 1);
    AddVotes(ctx, segments[layer.ids[chosen]], layer.input.begin, n, w, votes);
    for (int i : others) AddVotes(ctx, segments[layer.ids[i]], layer.input.begin, n, w, votes);
  }
  if (others.empty()) return;
  std::vector<Eigen::Vector4d>& sum = ws->quat_sum;
  sum.resize(static_cast<size_t>(n) * J);
  for (size_t k = 0; k < sum.size(); ++k) sum[k] = out[k].coeffs();
  std::vector<Quat>& extra = ws->warped;
  extra.resize(static_cast<size_t>(n) * J);
  for (int i : others) {
    WarpInto(Source{&ctx.db_hand, &segments[layer.ids[i]], layer.variant_class}, n, J,
             extra.data());
    for (size_t k = 0; k < sum.size(); ++k) sum[k] += SameHemisphere(extra[k], out[k]).coeffs();
  }
  for (size_t k = 0; k < sum.size(); ++k) out[k].coeffs() = sum[k].normalized();
}

// Spreads each join's jump over a window of up to blend_s / 2 on either side.
void BlendJoins(const HandContext& ctx, const CandidateLayers& layers, Track* track) {
  const std::vector<CandidateLayer>& ls = layers.layers;
  const int half = static_cast<int>(std::lround(0.5 * ctx.options.blend_s / ctx.dt));
  for (size_t l = 1; l < ls.size() && half > 0; ++l) {
    const int b = ls[l].input.begin;
    const int w = std::min({half, ls[l - 1].input.length() / 2, ls[l].input.length() / 2});
    if (w < 1) continue;
    for (int j = 0; j < track->joints; ++j) {
      const Quat a = track->Frame(b - 1)[j];
      const Quat c = SameHemisphere(track->Frame(b)[j], a);
      const Quat mid = a.slerp(0.5, c);
      const Quat da = a.conjugate() * mid, dc = c.conjugate() * mid;
      for (int k = 0; k < w; ++k) {
        const double x = 1.0 - (k + 0.5) / w;
        const double s = x * x * (3 - 2 * x);  // smoothstep: 1 at the join, 0 at the window's end
        Quat& qa = track->Frame(b - 1 - k)[j];
        qa = (qa * Quat::Identity().slerp(s, da)).normalized();
        Quat& qc = track->Frame(b + k)[j];
        qc = (qc * Quat::Identity().slerp(s, dc)).normalized();
      }
    }
  }
}

}  // namespace

void LeanTowardMean(const HandContext& ctx, double amount, Track* track) {
  if (!(amount > 0)) return;
  LeanTowardMean(ctx, std::vector<double>(track->frames, amount), track);
}

namespace {

// The moving average over blend_s (centred), in place.
void RampJoins(const HandContext& ctx, std::vector<double>* values) {
  std::vector<double>& u = *values;
  const int frames = static_cast<int>(u.size());
  const int half = static_cast<int>(std::lround(0.5 * ctx.options.blend_s / ctx.dt));
  if (half <= 0 || frames == 0) return;
  std::vector<double> prefix(frames + 1, 0);
  for (int t = 0; t < frames; ++t) prefix[t + 1] = prefix[t] + u[t];
  for (int t = 0; t < frames; ++t) {
    const int lo = std::max(0, t - half), hi = std::min(frames, t + half + 1);
    u[t] = (prefix[hi] - prefix[lo]) / (hi - lo);
  }
}

// Per layer: its confidence value (q − q0) / (1 − q0) clamped to [0, 1].
double LayerConfidence(const SynthesisOptions& o, const CandidateLayer& l) {
  const double q0 = o.confidence_quantile;
  return std::clamp((l.distance_quantile - q0) / (1 - q0), 0.0, 1.0);
}

}  // namespace

std::vector<double> ConfidenceRamp(const HandContext& ctx, const CandidateLayers& layers,
                                   int frames) {
  std::vector<double> u(frames, 0.0);
  for (const CandidateLayer& l : layers.layers) {
    const double v = LayerConfidence(ctx.options, l);
    for (int t = std::max(0, l.input.begin); t < l.input.end && t < frames; ++t) u[t] = v;
  }
  RampJoins(ctx, &u);
  return u;
}

std::vector<double> LeanAmounts(const HandContext& ctx, const CandidateLayers& layers, int frames) {
  const SynthesisOptions& o = ctx.options;
  std::vector<double> a(frames, o.lean_to_mean);
  if (o.confidence_lean > 0) {
    const std::vector<double> u = ConfidenceRamp(ctx, layers, frames);
    for (int t = 0; t < frames; ++t) a[t] += o.confidence_lean * u[t];
  }
  for (double& x : a) x = std::clamp(x, 0.0, 1.0);
  return a;
}

std::vector<double> EnsembleAmounts(const HandContext& ctx, const CandidateLayers& layers,
                                    int frames) {
  const SynthesisOptions& o = ctx.options;
  std::vector<double> a(frames, 0.0);
  if (!(o.frame_ensemble > 0 || o.confidence_frames > 0)) return a;
  for (const CandidateLayer& l : layers.layers) {
    if (!l.input.interaction() && !o.frame_ensemble_free) continue;
    const double v = o.frame_ensemble + o.confidence_frames * LayerConfidence(o, l);
    for (int t = std::max(0, l.input.begin); t < l.input.end && t < frames; ++t) a[t] = v;
  }
  RampJoins(ctx, &a);
  for (double& x : a) x = std::clamp(x, 0.0, 1.0);
  return a;
}

void BlendTowardFrames(const std::vector<double>& amounts, const Track& frames, Track* track) {
  const bool same =
      frames.q.size() == track->q.size() && amounts.size() == static_cast<size_t>(track->frames);
  FS_DCHECK(same);
  if (!same) return;
  for (int t = 0; t < track->frames; ++t) {
    const double b = amounts[t];
    if (!(b > 0)) continue;
    Quat* q = track->Frame(t);
    const Quat* f = frames.Frame(t);
    for (int j = 0; j < track->joints; ++j) q[j] = q[j].slerp(b, SameHemisphere(f[j], q[j]));
  }
}

void LeanTowardMean(const HandContext& ctx, const std::vector<double>& amounts, Track* track) {
  const int F = track->frames, J = track->joints;
  bool any = false;
  for (double x : amounts) any = any || x > 0;
  if (!any || static_cast<int>(amounts.size()) != F) return;
  const int half = static_cast<int>(std::lround(0.5 * ctx.options.lean_window_s / ctx.dt));
  // Per joint: prefix sums of the rotations (hemisphere-aligned to the mean pose) for the windowed
  // means m_t; then q_t ← slerp(m_t, mean, amount) · (m_t⁻¹ q_t).
  std::vector<Eigen::Vector4d> prefix(F + 1);
  std::vector<Quat> out(F);
  for (int j = 0; j < J; ++j) {
    const Quat& mean = ctx.mean_pose[j];
    prefix[0].setZero();
    for (int t = 0; t < F; ++t)
      prefix[t + 1] = prefix[t] + SameHemisphere(track->Frame(t)[j], mean).coeffs();
    for (int t = 0; t < F; ++t) {
      const int a = std::max(0, t - half), b = std::min(F, t + half + 1);
      Quat m;
      m.coeffs() = (prefix[b] - prefix[a]).normalized();
      const Quat q = SameHemisphere(track->Frame(t)[j], m);
      out[t] = (m.slerp(amounts[t], SameHemisphere(mean, m)) * (m.conjugate() * q)).normalized();
    }
    for (int t = 0; t < F; ++t) track->Frame(t)[j] = out[t];
  }
}

CombinedMotion CombineCandidates(const HandContext& ctx, const CandidateLayers& layers,
                                 const Path& path, Workspace* ws) {
  CombinedMotion out;
  StartTrack(ctx, &out);
  if (ctx.stages.contact == ContactChoice::kTransfer && !ctx.db_hand.tip_clearance.empty()) {
    out.contact_votes.assign(static_cast<size_t>(out.track.frames) * kNumFingers, 0.0f);
  }
  for (size_t l = 0; l < layers.layers.size(); ++l) {
    WarpLayer(ctx, layers.layers[l], path, static_cast<int>(l), ws, &out);
  }
  BlendJoins(ctx, layers, &out.track);
  LeanTowardMean(ctx, LeanAmounts(ctx, layers, out.track.frames), &out.track);
  return out;
}

CombinedMotion HoldMeanPose(const HandContext& ctx) {
  CombinedMotion out;
  StartTrack(ctx, &out);
  for (int t = 0; t < out.track.frames; ++t) {
    std::copy(ctx.mean_pose.begin(), ctx.mean_pose.end(), out.track.Frame(t));
  }
  out.held = true;
  return out;
}

}  // namespace fingersynth::synth
