#include "synth/contact_stage.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "core/contact.h"
#include "core/correction.h"
#include "core/ik.h"
#include "index/knn_index.h"
#include "synth/correct_stage.h"
#include "synth/workspace.h"

namespace fingersynth::synth {

std::vector<double> ContactAmounts(const std::vector<float>& votes, double vote, int ramp_frames) {
  const int F = static_cast<int>(votes.size());
  // Distance (frames) to the nearest contact frame: two passes.
  constexpr int kFar = std::numeric_limits<int>::max() / 2;
  std::vector<int> d(F, kFar);
  for (int t = 0, last = -kFar; t < F; ++t) {
    if (votes[t] >= vote) last = t;
    d[t] = std::min(d[t], t - last);
  }
  for (int t = F - 1, next = 2 * kFar; t >= 0; --t) {
    if (votes[t] >= vote) next = t;
    d[t] = std::min(d[t], next - t);
  }
  std::vector<double> a(F, 0.0);
  for (int t = 0; t < F; ++t) {
    if (d[t] == 0) {
      a[t] = 1;
    } else if (d[t] <= ramp_frames) {
      const double x = 1.0 - static_cast<double>(d[t]) / (ramp_frames + 1);
      a[t] = x * x * (3 - 2 * x);  // smoothstep: 1 next to the phase, 0 a ramp away
    }
  }
  return a;
}

absl::StatusOr<ContactFrames> BuildContactFrames(const DbHand& hand,
                                                 const ContactSensorOptions& sensors) {
  ContactFrames out;
  out.sensors = sensors;
  const int q = hand.num_contact_sensors;
  if (!hand.present || q == 0 || q != sensors.count() || hand.tip_clearance.empty()) return out;
  std::vector<float> data;
  const float near = static_cast<float>(sensors.cap_m) * (1 - 1e-6f);
  for (int f = 0; f < hand.num_frames(); ++f) {
    const float* row = &hand.contact_sensors[static_cast<size_t>(f) * q];
    if (*std::min_element(row, row + q) >= near) continue;
    out.frames.push_back(f);
    data.insert(data.end(), row, row + q);
  }
  if (out.frames.empty()) return out;
  KnnParams exact;
  exact.backend = KnnParams::kExactKdTree;
  FS_ASSIGN_OR_RETURN(
      KnnIndex index,
      KnnIndex::Build(std::move(data), static_cast<int>(out.frames.size()), q, exact));
  out.index = std::make_shared<const KnnIndex>(std::move(index));
  return out;
}

namespace {

// Pass 3 halves a curl the exact check finds too deep at most this many times.
constexpr int kMaxHalvings = 4;

// Sensor evidence: per frame and finger, the fraction of the contact_sensor_k database frames
// nearest in contact sensors whose captured fingertip touched (clearance ≤ contact_distance_m).
// Frames whose sensors see no surface get 0.
absl::Status SensorVotes(const HandContext& ctx, Workspace* ws, std::vector<float>* votes) {
  const ContactFrames& cf = *ctx.contact_frames;
  const int F = ctx.motion.num_frames();
  votes->assign(static_cast<size_t>(F) * kNumFingers, 0.0f);
  if (!cf.index) return absl::OkStatus();
  const std::vector<Vec3> points =
      ContactSensorPoints(ctx.model, ctx.motion.skeleton(), cf.sensors);
  const int q = static_cast<int>(points.size());
  const float near = static_cast<float>(cf.sensors.cap_m) * (1 - 1e-6f);
  std::vector<float>& queries = ws->frame_queries;
  std::vector<int> at;
  queries.clear();
  std::vector<float> row(q);
  for (int t = 0; t < F; ++t) {
    PlaceColliders(ctx.input, ctx.hand, t, &ws->placed);
    if (ws->placed.empty()) continue;
    ctx.motion.GlobalTransforms(t, &ws->globals);
    MeasureContactSensors(points, ws->globals[ctx.model.hand().wrist], ws->placed, cf.sensors,
                          row.data());
    if (*std::min_element(row.begin(), row.end()) >= near) continue;
    at.push_back(t);
    queries.insert(queries.end(), row.begin(), row.end());
  }
  if (at.empty()) return absl::OkStatus();
  const int k = std::min<int>(ctx.options.contact_sensor_k, static_cast<int>(cf.frames.size()));
  FS_RETURN_IF_ERROR(cf.index->Search(queries.data(), static_cast<int>(at.size()), q, k,
                                      &ws->frame_ids, &ws->frame_dists));
  const std::vector<float>& clearance = ctx.db_hand.tip_clearance;
  const float d = static_cast<float>(ctx.options.contact_distance_m);
  for (size_t i = 0; i < at.size(); ++i) {
    float* v = &(*votes)[static_cast<size_t>(at[i]) * kNumFingers];
    for (int m = 0; m < k; ++m) {
      const int64_t id = ws->frame_ids[i * k + m];
      if (id < 0) continue;
      const float* c = &clearance[static_cast<size_t>(cf.frames[id]) * kNumFingers];
      for (int f = 0; f < kNumFingers; ++f) v[f] += c[f] <= d ? 1.0f / k : 0.0f;
    }
  }
  return absl::OkStatus();
}

// The chain offset of each finger in the track's joints.
std::array<int, kNumFingers> FingerOffsets(const HandModel& model) {
  std::array<int, kNumFingers> j0{};
  for (int f = 1; f < kNumFingers; ++f) {
    j0[f] = j0[f - 1] + static_cast<int>(model.joints(f - 1).size());
  }
  return j0;
}

}  // namespace

absl::StatusOr<ContactTransferStats> TransferContact(const HandContext& ctx,
                                                     const std::vector<float>& votes,
                                                     CorrectedMotion* motion, Workspace* ws) {
  ContactTransferStats stats;
  Track& track = motion->track;
  const int F = track.frames;
  if (motion->held) return stats;
  const SynthesisOptions& o = ctx.options;
  const std::string& evidence = o.contact_evidence;
  const bool use_votes = evidence.find("votes") != std::string::npos;
  const bool use_sensors = evidence.find("sensors") != std::string::npos;
  const bool use_proximity = evidence.find("proximity") != std::string::npos;
  const std::array<int, kNumFingers> j0 = FingerOffsets(ctx.model);
  // The frames a finger can reach a collider on, with their colliders and chain bases: step 7's
  // (CorrectMotion computed them for this hand just before, on this workspace, unless the method
  // skips step 7), else computed here.
  if (ctx.stages.correction == CorrectionChoice::kNone ||
      ws->frames.reachable.size() != static_cast<size_t>(F)) {
    ComputeFrameGeometry(ctx, ws);
  }
  const FrameGeometry& frames = ws->frames;
  // Evidence per (frame, finger): 1 where the finger is to be in contact.
  std::vector<float> on(static_cast<size_t>(F) * kNumFingers, 0.0f);
  if (use_votes && votes.size() == on.size()) {
    for (size_t k = 0; k < on.size(); ++k) on[k] = votes[k] >= o.contact_vote;
  }
  if (use_sensors && ctx.contact_frames != nullptr) {
    std::vector<float> sensed;
    FS_RETURN_IF_ERROR(SensorVotes(ctx, ws, &sensed));
    for (size_t k = 0; k < on.size(); ++k) on[k] = on[k] || sensed[k] >= o.contact_vote;
  }
  std::vector<Quat>& rot = ws->finger;
  std::vector<Vec3>& points = ws->spread_delta;
  if (use_proximity) {
    for (int t = 0; t < F; ++t) {
      if (!frames.reachable[t]) continue;
      const std::vector<PlacedCollider>& colliders = frames.colliders[t];
      const Quat* q = track.Frame(t);
      for (int f = 0; f < kNumFingers; ++f) {
        const int n = static_cast<int>(ctx.model.joints(f).size());
        rot.assign(q + j0[f], q + j0[f] + n);
        ChainPositions(ctx.model.chain(f), frames.bases[t][f], rot, &points);
        const double r = ctx.model.radius(f, ctx.model.num_bones(f) - 1);
        if (TipClearance(points.back(), r, colliders, o.contact_proximity_m + 1e-6, true) <=
            o.contact_proximity_m) {
          on[static_cast<size_t>(t) * kNumFingers + f] = 1;
        }
      }
    }
  }
  const int ramp = static_cast<int>(std::lround(o.contact_ramp_s / ctx.dt));
  std::array<std::vector<double>, kNumFingers> amount;
  std::vector<float> finger_on(F);
  bool any = false;
  for (int f = 0; f < kNumFingers; ++f) {
    for (int t = 0; t < F; ++t) finger_on[t] = on[static_cast<size_t>(t) * kNumFingers + f];
    amount[f] = ContactAmounts(finger_on, 0.5, ramp);
    for (double x : amount[f]) any = any || x > 0;
  }
  if (!any) return stats;
  ContactCloseOptions close;
  close.reach_m = o.contact_reach_m;
  close.target_m = o.contact_target_m;
  close.max_curl_rad = o.contact_max_curl_rad;
  // No deeper than step 7 leaves a finger, counted as step 7 counts it.
  close.max_depth_m = o.final_tolerance_m;
  close.palm_fraction = o.correction->palm_fraction_of_first_bone;
  close.capsule = o.correction->capsule;
  close.capsule.refine_steps = o.final_refine_steps;
  // The search screens with the distance grids (approximate capsule queries); pass 3 checks each
  // applied curl exactly and backs it off where the grid misjudged.
  ContactCloseOptions exact = close;
  close.capsule.approximate = true;
  const bool depths = motion->depth_after.size() == static_cast<size_t>(F);
  // Pass 1: per (frame, finger) the curl to first touch, times the amount: c = a·u*. Every curl
  // between 0 and u* is clear (u* is the path's first touch).
  std::array<std::vector<double>, kNumFingers> curl;
  for (auto& c : curl) c.assign(F, 0.0);
  std::vector<Quat>& closed = ws->finger_start;
  for (int t = 0; t < F; ++t) {
    bool needed = false;
    for (int f = 0; f < kNumFingers; ++f) needed = needed || amount[f][t] > 0;
    if (!needed) continue;
    if (!frames.reachable[t]) continue;
    const std::vector<PlacedCollider>& colliders = frames.colliders[t];
    const Quat* q = track.Frame(t);
    for (int f = 0; f < kNumFingers; ++f) {
      const double a = amount[f][t];
      if (!(a > 0)) continue;
      ++stats.finger_frames;
      const int n = static_cast<int>(ctx.model.joints(f).size());
      rot.assign(q + j0[f], q + j0[f] + n);
      const ContactCloseResult r =
          CloseToContact(ctx.model, f, frames.bases[t][f], rot, colliders, close, &closed);
      stats.touching += r.touching;
      stats.resting += r.resting;
      stats.out_of_reach += !r.in_reach;
      curl[f][t] = a * r.curl_rad;
    }
  }
  // Pass 2: per finger, the curls smoothed over contact_smoothing_s without leaving any frame's
  // clear interval [min(0, c), max(0, c)]: an erosion toward 0 (the window's value nearest 0 when
  // the window agrees in sign, else 0), then the window's mean of that. Each eroded value of a
  // window containing t lies in t's interval, so their mean does too.
  const int w = static_cast<int>(std::lround(0.5 * o.contact_smoothing_s / ctx.dt));
  std::vector<double> eroded(F);
  for (int f = 0; f < kNumFingers && w > 0; ++f) {
    std::vector<double>& c = curl[f];
    for (int t = 0; t < F; ++t) {
      double lo = c[t], hi = c[t];
      for (int k = std::max(0, t - w); k <= std::min(F - 1, t + w); ++k) {
        lo = std::min(lo, c[k]);
        hi = std::max(hi, c[k]);
      }
      eroded[t] = lo > 0 ? lo : (hi < 0 ? hi : 0.0);
    }
    for (int t = 0; t < F; ++t) {
      double sum = 0;
      int count = 0;
      for (int k = std::max(0, t - w); k <= std::min(F - 1, t + w); ++k, ++count) sum += eroded[k];
      c[t] = sum / count;
    }
  }
  // Pass 3: apply, and measure what the closed fingers penetrate (for the report's depths).
  for (int t = 0; t < F; ++t) {
    bool any_curl = false;
    for (int f = 0; f < kNumFingers; ++f) any_curl = any_curl || curl[f][t] != 0;
    if (!any_curl) continue;
    const std::vector<PlacedCollider>& colliders = frames.colliders[t];
    Quat* q = track.Frame(t);
    for (int f = 0; f < kNumFingers; ++f) {
      if (curl[f][t] == 0) continue;
      ++stats.moved;
      const int n = static_cast<int>(ctx.model.joints(f).size());
      rot.assign(q + j0[f], q + j0[f] + n);
      const Iso3& base = frames.bases[t][f];
      // The finger's own depth before the closing is the limit where it is deeper than max_depth_m
      // already (measured only then).
      double limit = -1, u = curl[f][t], depth = 0;
      for (int halving = 0;; ++halving) {
        CurlFinger(ctx.model, f, rot, u, &closed);
        depth = FingerPenetration(ctx.model, f, base, closed, colliders, exact);
        if (depth > exact.max_depth_m && limit < 0) {
          limit = std::max(exact.max_depth_m,
                           FingerPenetration(ctx.model, f, base, rot, colliders, exact));
        }
        if (depth <= std::max(exact.max_depth_m, limit) || halving == kMaxHalvings) break;
        u *= 0.5;
      }
      if (depth > std::max(exact.max_depth_m, limit)) {  // still too deep: leave the finger
        ++stats.backed_off;
        continue;
      }
      std::copy(closed.begin(), closed.end(), q + j0[f]);
      if (depths) motion->depth_after[t] = std::max(motion->depth_after[t], depth);
    }
  }
  return stats;
}

}  // namespace fingersynth::synth
