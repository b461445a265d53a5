#include "synth/correct_stage.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "core/correction.h"
#include "core/smoothing.h"
#include "synth/workspace.h"

namespace fingersynth::synth {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

struct CorrectionPass {
  int changed = 0;
  std::vector<int> changed_frames;
  double max_after = 0;
  int fallbacks = 0;  // fingers replaced by a fallback pose
};

// What one pass of CorrectTrack does.
struct PassSettings {
  const CorrectionOptions* options;
  bool measure_only;
  double accept_m;                // fallbacks start for fingers left deeper than this
  const std::vector<char>* mask;  // frames examined (a subset of FrameGeometry::reachable)
};

// Shrinking toward the mean pose: the smallest step along slerp(R, mean, s) that clears the
// surface (bisection), when the mean pose itself is clear. It ends at the surface (contact kept)
// and moves toward the database's most typical pose rather than wherever the push-out leads.
// Returns false (and leaves fc alone) when the mean pose is not clear.
bool ShrinkTowardMean(const HandContext& ctx, int f, int j0, const Iso3& base,
                      std::span<const PlacedCollider> colliders, const CorrectionOptions& opt,
                      const std::vector<Quat>& rot, Workspace* ws, FingerCorrection* fc,
                      double* depth) {
  const int n = static_cast<int>(rot.size());
  CorrectionOptions measure = opt;
  measure.tolerance_m = std::numeric_limits<double>::infinity();
  std::vector<Quat>& start = ws->finger_start;
  auto blend = [&](double u) {
    start.resize(n);
    for (int j = 0; j < n; ++j)
      start[j] = rot[j].slerp(u, SameHemisphere(ctx.mean_pose[j0 + j], rot[j]));
  };
  auto clear = [&]() {
    CorrectFinger(ctx.model, f, base, start, colliders, measure, &ws->finger_alt_fc);
    return ws->finger_alt_fc.depth_before;
  };
  blend(1.0);
  if (clear() > opt.tolerance_m) return false;
  double lo = 0, hi = 1;
  for (int k = 0; k < ctx.options.shrink_steps; ++k) {
    const double mid = 0.5 * (lo + hi);
    blend(mid);
    (clear() <= opt.tolerance_m ? hi : lo) = mid;
  }
  blend(hi);
  fc->rotations = start;
  *depth = clear();
  return true;
}

// A finger the correction left deeper than accept_m restarts from fallback poses, in order: the
// same finger in the previous output frame (continuity), the mean pose, the rest pose (flat), each
// corrected; the first within accept_m wins, else the shallowest. Returns the fallbacks taken.
int TryFallbacks(const HandContext& ctx, int t, int f, int j0, const Iso3& base,
                 std::span<const PlacedCollider> colliders, const PassSettings& s,
                 const Track& track, Workspace* ws, FingerCorrection* fc, double* depth,
                 bool* replace) {
  const int n = static_cast<int>(ctx.model.joints(f).size());
  std::vector<Quat>& start = ws->finger_start;
  int taken = 0;
  for (int alt = 0; alt < 3 && *depth > s.accept_m; ++alt) {
    if (alt == 0) {
      if (t == 0) continue;
      const Quat* prev = track.Frame(t - 1) + j0;
      start.assign(prev, prev + n);
    } else if (alt == 1) {
      start.assign(ctx.mean_pose.begin() + j0, ctx.mean_pose.begin() + j0 + n);
    } else {
      start.assign(n, Quat::Identity());
    }
    FingerCorrection& alt_fc = ws->finger_alt_fc;
    CorrectFinger(ctx.model, f, base, start, colliders, *s.options, &alt_fc);
    const double alt_depth = alt_fc.passes > 0 ? alt_fc.depth_after : alt_fc.depth_before;
    if (alt_depth < *depth) {
      std::swap(*fc, alt_fc);
      *depth = alt_depth;
      *replace = true;
      ++taken;
    }
  }
  return taken;
}

// Corrects (or, with measure_only, just measures) every masked frame of the track; per-frame
// deepest penetration before/after into the given vectors (when non-null; unmasked frames get 0).
CorrectionPass CorrectTrack(const HandContext& ctx, const PassSettings& s, Workspace* ws,
                            Track* track, std::vector<double>* before, std::vector<double>* after) {
  CorrectionPass pass;
  CorrectionOptions opt = *s.options;
  if (s.measure_only) opt.tolerance_m = std::numeric_limits<double>::infinity();
  const PassSettings settings{&opt, s.measure_only, s.accept_m, s.mask};
  const FrameGeometry& geo = ws->frames;
  std::vector<Quat>& rot = ws->finger;
  for (int t = 0; t < track->frames; ++t) {
    // Cancellation (a deadline, a client gone) is looked at every 64 frames; the caller then
    // returns CANCELLED without using the partial pass.
    if (ctx.control.cancelled && t % 64 == 0 && ctx.control.cancelled()) break;
    if (!(*s.mask)[t]) {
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
      const int n = static_cast<int>(ctx.model.joints(f).size());
      const Iso3& base = geo.bases[t][f];
      rot.assign(q + j0, q + j0 + n);
      FingerCorrection& fc = ws->finger_fc;
      CorrectFinger(ctx.model, f, base, rot, colliders, opt, &fc);
      d_before = std::max(d_before, fc.depth_before);
      double depth = fc.passes > 0 ? fc.depth_after : fc.depth_before;
      bool replace = fc.passes > 0;
      if (!s.measure_only && ctx.options.shrink_steps > 0 && fc.passes > 0) {
        ShrinkTowardMean(ctx, f, j0, base, colliders, opt, rot, ws, &fc, &depth);
      }
      if (!s.measure_only && depth > s.accept_m) {
        pass.fallbacks += TryFallbacks(ctx, t, f, j0, base, colliders, settings, *track, ws, &fc,
                                       &depth, &replace);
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
void SpreadCorrections(const Track& before, int w, Workspace* ws, Track* after) {
  if (w < 1) return;
  const int F = after->frames, J = after->joints;
  std::vector<Vec3>& d = ws->spread_delta;
  std::vector<Vec3>& out = ws->spread_out;
  d.resize(F);
  out.resize(F);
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

void SmoothTrack(const HandContext& ctx, Workspace* ws, Track* track) {
  const Clock::time_point t0 = Clock::now();
  std::vector<Quat>& one = ws->joint_track;
  one.resize(track->frames);
  for (int j = 0; j < track->joints; ++j) {
    for (int t = 0; t < track->frames; ++t)
      one[t] = track->q[static_cast<size_t>(t) * track->joints + j];
    const std::vector<Quat> s = SmoothRotationTrack(one, ctx.dt, ctx.options.smoother);
    for (int t = 0; t < track->frames; ++t)
      track->q[static_cast<size_t>(t) * track->joints + j] = s[t];
  }
  ctx.times->smooth += Seconds(t0);
}

// One smoother + correction round after the first correction; false once the output is within
// max_penetration_m.
bool CorrectionRound(const HandContext& ctx, const PassSettings& pass_settings, int spread,
                     double tolerance, Workspace* ws, CorrectedMotion* out,
                     std::vector<bool>* touched, std::vector<bool>* again) {
  Track& track = out->track;
  const int F = track.frames;
  SmoothTrack(ctx, ws, &track);
  const Clock::time_point t0 = Clock::now();
  std::vector<double>& before = ws->depth_scratch;
  before.assign(F, 0.0);
  Track& smoothed = ws->smoothed;
  smoothed = track;
  CorrectionPass pass = CorrectTrack(ctx, pass_settings, ws, &track, &before, &out->depth_after);
  out->fallbacks += pass.fallbacks;
  for (int t = 0; t < F; ++t) (*touched)[t] = (*touched)[t] || before[t] > tolerance;
  for (int t : pass.changed_frames) (*again)[t] = true;
  if (pass.changed > 0 && spread > 0) {
    // Ramp the corrections in and out, then correct what the ramps left (rare). Only frames within
    // the ramps of a corrected frame changed, so only those are checked again.
    SpreadCorrections(smoothed, spread, ws, &track);
    std::vector<char>& near = ws->near;
    near.assign(F, 0);
    const std::vector<char>& reachable = ws->frames.reachable;
    for (int t : pass.changed_frames) {
      for (int k = std::max(0, t - spread); k <= std::min(F - 1, t + spread); ++k)
        near[k] = reachable[k];
    }
    std::vector<double>& after = ws->depth_verify;
    after = out->depth_after;
    const PassSettings verify_settings{pass_settings.options, false, pass_settings.accept_m, &near};
    const CorrectionPass verify = CorrectTrack(ctx, verify_settings, ws, &track, nullptr, &after);
    pass.max_after = 0;
    for (int t = 0; t < F; ++t) {
      if (near[t]) out->depth_after[t] = after[t];
      pass.max_after = std::max(pass.max_after, out->depth_after[t]);
    }
    out->fallbacks += verify.fallbacks;
  }
  ctx.times->correct += Seconds(t0);
  ++out->rounds;
  return pass.max_after > ctx.options.max_penetration_m;
}

}  // namespace

// Fills ws->frames: per frame, can any finger reach a collider at all? A finger's capsules lie
// within its reach sphere (centred on its first joint, which the finger's own rotations do not
// move; radius the chain's bone lengths plus the fingertip plus its thickest capsule). For
// reachable frames: the placed colliders and each finger's chain base.
void ComputeFrameGeometry(const HandContext& ctx, Workspace* ws) {
  FrameGeometry* g = &ws->frames;
  std::vector<Iso3>* globals = &ws->globals;
  const HandModel& model = ctx.model;
  std::array<double, kNumFingers> reach{};
  for (int f = 0; f < kNumFingers; ++f) {
    const FingerChainModel& c = model.chain(f);
    double r = c.tip_offset.norm();
    for (int i = 1; i < c.size(); ++i) r += c.offsets[i].norm();
    double thick = 0;
    for (int b = 0; b < model.num_bones(f); ++b) thick = std::max(thick, model.radius(f, b));
    reach[f] = r + thick + 1e-3;
  }
  const int F = ctx.motion.num_frames();
  g->reachable.assign(F, 0);
  g->colliders.resize(F);
  for (auto& c : g->colliders) c.clear();
  g->bases.resize(F);
  std::vector<PlacedCollider>& colliders = ws->placed;
  for (int t = 0; t < F; ++t) {
    PlaceColliders(ctx.input, ctx.hand, t, &colliders);
    if (colliders.empty()) continue;
    ctx.motion.GlobalTransforms(t, globals);
    for (int f = 0; f < kNumFingers; ++f) g->bases[t][f] = model.ChainBase(*globals, f);
    for (int f = 0; f < kNumFingers && !g->reachable[t]; ++f) {
      const Vec3 first = g->bases[t][f] * model.chain(f).offsets[0];
      for (const PlacedCollider& c : colliders) {
        if (c.geometry->bounds().exteriorDistance(c.inverse * first) <= reach[f]) {
          g->reachable[t] = 1;
          break;
        }
      }
    }
    if (g->reachable[t]) g->colliders[t].assign(colliders.begin(), colliders.end());
  }
}

absl::StatusOr<CorrectedMotion> CorrectMotion(const HandContext& ctx, CombinedMotion combined,
                                              Workspace* ws) {
  const SynthesisOptions& o = ctx.options;
  CorrectedMotion out;
  out.track = std::move(combined.track);
  out.held = combined.held;
  if (ctx.stages.correction == CorrectionChoice::kNone) return out;
  ctx.Report("correct", 0.6);
  FS_RETURN_IF_ERROR(ctx.Stop("combine"));
  const int F = out.track.frames;
  out.depth_before.assign(F, 0);
  out.depth_after.assign(F, 0);
  out.held = false;
  Clock::time_point t0 = Clock::now();
  std::vector<bool> touched(F, false);
  ComputeFrameGeometry(ctx, ws);
  CorrectionOptions final_options = *o.correction;
  final_options.tolerance_m = o.final_tolerance_m;
  final_options.capsule.refine_steps = o.final_refine_steps;
  final_options.solver = o.final_solver == "least_change" ? CorrectionSolver::kLeastChange
                                                          : CorrectionSolver::kPushOut;
  // Fallbacks start a little inside the limit so that the loop's check has margin.
  const double accept = 0.5 * (o.final_tolerance_m + o.max_penetration_m);
  const int spread = static_cast<int>(std::lround(o.correction_spread_s / ctx.dt));
  const std::vector<char>& reachable = ws->frames.reachable;
  if (ctx.stages.correction == CorrectionChoice::kMeasureOnly) {
    if (o.smooth) SmoothTrack(ctx, ws, &out.track);
    t0 = Clock::now();
    CorrectTrack(ctx, {&final_options, true, accept, &reachable}, ws, &out.track, &out.depth_before,
                 &out.depth_after);
    ctx.times->correct += Seconds(t0);
    FS_RETURN_IF_ERROR(ctx.Stop("correct"));
    return out;
  }
  const PassSettings settings{&final_options, false, accept, &reachable};
  const CorrectionPass pass =
      CorrectTrack(ctx, settings, ws, &out.track, &out.depth_before, &out.depth_after);
  out.fallbacks += pass.fallbacks;
  for (int t = 0; t < F; ++t)
    touched[t] = touched[t] || out.depth_before[t] > final_options.tolerance_m;
  ctx.times->correct += Seconds(t0);
  std::vector<bool> again(F, false);
  bool over = pass.max_after > o.max_penetration_m;
  for (int r = 0; r < o.max_rounds && o.smooth; ++r) {
    over = CorrectionRound(ctx, settings, spread, final_options.tolerance_m, ws, &out, &touched,
                           &again);
    if (!over) break;
    ctx.Report("correct", 0.6 + 0.4 * (r + 1) / (o.max_rounds + 1));
    FS_RETURN_IF_ERROR(ctx.Stop("correct"));
  }
  FS_RETURN_IF_ERROR(ctx.Stop("correct"));
  out.frames_corrected = static_cast<int>(std::count(touched.begin(), touched.end(), true));
  out.frames_multi_round = static_cast<int>(std::count(again.begin(), again.end(), true));
  out.max_rounds_reached = over && o.smooth && o.max_rounds > 0;
  return out;
}

}  // namespace fingersynth::synth
