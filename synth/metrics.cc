#include "synth/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/contact.h"
#include "core/graft.h"
#include "core/stats.h"

namespace fingersynth::synth {

namespace {

// Fingertips in contact (bit f) at a frame: clearance (core/contact.h) within `distance`.
unsigned Contacts(const HandModel& model, const std::vector<Iso3>& globals,
                  const std::vector<PlacedCollider>& colliders, double distance) {
  unsigned bits = 0;
  // Capped just above the threshold: farther colliders are not queried.
  const std::array<double, kNumFingers> c =
      TipClearances(model, globals, colliders, distance + 1e-6);
  for (int f = 0; f < kNumFingers; ++f) {
    if (c[f] <= distance) bits |= 1u << f;
  }
  return bits;
}

// Mean angular speed of joint tracks (rad/s): the angle between consecutive frames' local
// rotations over the frame time, averaged over joints and steps.
double MeanSpeed(const Motion& m, const std::vector<int>& joints, long* samples) {
  const int F = m.num_frames();
  double sum = 0;
  long n = 0;
  for (int j : joints) {
    for (int t = 0; t + 1 < F; ++t, ++n)
      sum += GeodesicAngle(m.LocalRotation(t, j), m.LocalRotation(t + 1, j));
  }
  *samples = n;
  return n > 0 ? sum / n / m.frame_time() : 0;
}

// Mean angular jerk of joint tracks: third finite differences of the rotations as rotation vectors
// (the second difference of the per-step angular velocity log(q_t⁻¹ q_{t+1}) / dt, over dt²).
double MeanJerk(const Motion& m, const std::vector<int>& joints, long* samples) {
  const int F = m.num_frames();
  const double dt = m.frame_time();
  if (F < 4) {
    *samples = 0;
    return 0;
  }
  double sum = 0;
  long n = 0;
  for (int j : joints) {
    std::vector<Vec3> w(F - 1);
    Quat prev = m.LocalRotation(0, j);
    for (int t = 0; t + 1 < F; ++t) {
      const Quat next = m.LocalRotation(t + 1, j);
      w[t] = QuatLog(prev.conjugate() * next) / dt;
      prev = next;
    }
    for (int t = 0; t + 2 < F - 1; ++t) {
      sum += (w[t + 2] - 2 * w[t + 1] + w[t]).norm() / (dt * dt);
      ++n;
    }
  }
  *samples = n;
  return n > 0 ? sum / n : 0;
}

}  // namespace

absl::Status MetricOptions::Validate() const {
  if (!(contact_distance_m >= 0 && contact_distance_m < 1)) {
    return absl::InvalidArgumentError("contact_distance_m must be in [0, 1)");
  }
  if (!(penetration_report_m >= 0 && penetration_report_m < 1)) {
    return absl::InvalidArgumentError("penetration_report_m must be in [0, 1)");
  }
  if (!(contact_distance_m < contact_miss_bins_m[0] &&
        contact_miss_bins_m[0] < contact_miss_bins_m[1] && contact_miss_bins_m[1] < 1)) {
    return absl::InvalidArgumentError(
        "contact_miss_bins_m must increase from above contact_distance_m to below 1");
  }
  return counting.Validate();
}

absl::StatusOr<HandMetrics> CompareHand(const Take& capture, int hand, const HandModel& model,
                                        const Motion& output, const MetricOptions& options) {
  FS_RETURN_IF_ERROR(options.Validate());
  if (hand < 0 || hand >= static_cast<int>(capture.hands.size())) {
    return absl::InvalidArgumentError(absl::StrCat(capture.source, ": no hand ", hand));
  }
  const TakeHand& th = capture.hands[hand];
  const Motion& cap = capture.motion_of(th);
  if (output.num_frames() != cap.num_frames() ||
      output.skeleton().num_joints() != cap.skeleton().num_joints()) {
    return absl::InvalidArgumentError(
        absl::StrCat(capture.source, ": the output has ", output.num_frames(), " frames and ",
                     output.skeleton().num_joints(), " joints, the capture ", cap.num_frames(),
                     " and ", cap.skeleton().num_joints()));
  }
  std::vector<int> joints;
  for (int f = 0; f < kNumFingers; ++f) {
    for (int j : model.joints(f)) joints.push_back(j);
  }
  HandMetrics m;
  FS_ASSIGN_OR_RETURN(const HandGeometry geometry,
                      WithContext(MeasureHand(cap.skeleton(), th.resolved), capture.source));
  m.hand_length_m = geometry.length_m;
  m.frames = cap.num_frames();
  m.angle_error_deg.resize(m.frames);
  m.fingertip_error_mm.resize(m.frames);
  m.bone_direction_error_deg.resize(m.frames);
  std::vector<Vec3> pc, po;
  m.penetration_m.resize(m.frames);
  m.capture_penetration_m.resize(m.frames);
  std::vector<Iso3> gc, go;
  const int wrist = th.resolved.wrist;
  for (int t = 0; t < m.frames; ++t) {
    cap.GlobalTransforms(t, &gc);
    output.GlobalTransforms(t, &go);
    double angle = 0;
    for (int j : joints)
      angle += GeodesicAngle(cap.LocalRotation(t, j), output.LocalRotation(t, j));
    m.angle_error_deg[t] = angle / joints.size() * kRadToDeg;
    const std::array<Vec3, kNumFingers> tc = model.Fingertips(gc), to = model.Fingertips(go);
    const Iso3 wc = gc[wrist].inverse(), wo = go[wrist].inverse();
    double tip = 0;
    for (int f = 0; f < kNumFingers; ++f) tip += (wc * tc[f] - wo * to[f]).norm();
    m.fingertip_error_mm[t] = tip / kNumFingers * 1e3;
    double bone_angle = 0;
    int bones = 0;
    for (int f = 0; f < kNumFingers; ++f) {
      model.FingerPoints(gc, f, &pc);
      model.FingerPoints(go, f, &po);
      for (size_t i = 0; i + 1 < pc.size(); ++i) {
        const Vec3 a = wc.linear() * (pc[i + 1] - pc[i]), b = wo.linear() * (po[i + 1] - po[i]);
        if (!(a.norm() > 1e-12 && b.norm() > 1e-12)) continue;
        bone_angle += std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0));
        ++bones;
      }
    }
    m.bone_direction_error_deg[t] = bones > 0 ? bone_angle / bones * kRadToDeg : 0;
    const std::vector<PlacedCollider> colliders = PlaceColliders(capture, hand, t);
    m.penetration_m[t] = PosePenetration(model, go, colliders, options.counting);
    m.capture_penetration_m[t] = PosePenetration(model, gc, colliders, options.counting);
    const unsigned a = Contacts(model, gc, colliders, options.contact_distance_m);
    const unsigned b = Contacts(model, go, colliders, options.contact_distance_m);
    m.contact_tp += __builtin_popcount(a & b);
    m.contact_fp += __builtin_popcount(~a & b);
    m.contact_fn += __builtin_popcount(a & ~b);
    for (int f = 0; f < kNumFingers; ++f) {
      const unsigned bit = 1u << f;
      m.finger_tp[f] += (a & b & bit) != 0;
      m.finger_fp[f] += (~a & b & bit) != 0;
      m.finger_fn[f] += (a & ~b & bit) != 0;
    }
    if (a & ~b) {
      const std::array<double, kNumFingers> c =
          TipClearances(model, go, colliders, options.contact_miss_bins_m[1] + 1e-6);
      for (int f = 0; f < kNumFingers; ++f) {
        if (!(a & ~b & (1u << f))) continue;
        ++m.miss_bins[c[f] <= options.contact_miss_bins_m[0]   ? 0
                      : c[f] <= options.contact_miss_bins_m[1] ? 1
                                                               : 2];
      }
    }
  }
  long n = 0;
  m.jerk = MeanJerk(output, joints, &n);
  m.capture_jerk = MeanJerk(cap, joints, &n);
  m.jerk_samples = n;
  m.speed = MeanSpeed(output, joints, &n);
  m.capture_speed = MeanSpeed(cap, joints, &n);
  m.speed_samples = n;
  return m;
}

MetricSummary Summarize(const std::vector<const HandMetrics*>& hands,
                        const MetricOptions& options) {
  MetricSummary s;
  std::vector<double> pen, cap;
  double angle = 0, tip = 0, tip_pct = 0, bone = 0, jerk = 0, cjerk = 0;
  double speed = 0, cspeed = 0;
  long tp = 0, fp = 0, fn = 0, jn = 0, sn = 0;
  std::array<long, kNumFingers> ftp{}, ffp{}, ffn{};
  std::array<long, 3> miss{};
  for (const HandMetrics* h : hands) {
    s.frames += h->frames;
    for (double v : h->angle_error_deg) angle += v;
    for (double v : h->bone_direction_error_deg) bone += v;
    for (double v : h->fingertip_error_mm) {
      tip += v;
      if (h->hand_length_m > 0) tip_pct += v * 0.1 / h->hand_length_m;
    }
    pen.insert(pen.end(), h->penetration_m.begin(), h->penetration_m.end());
    cap.insert(cap.end(), h->capture_penetration_m.begin(), h->capture_penetration_m.end());
    tp += h->contact_tp;
    fp += h->contact_fp;
    fn += h->contact_fn;
    for (int f = 0; f < kNumFingers; ++f) {
      ftp[f] += h->finger_tp[f];
      ffp[f] += h->finger_fp[f];
      ffn[f] += h->finger_fn[f];
    }
    for (int b = 0; b < 3; ++b) miss[b] += h->miss_bins[b];
    jerk += h->jerk * h->jerk_samples;
    cjerk += h->capture_jerk * h->jerk_samples;
    jn += h->jerk_samples;
    speed += h->speed * h->speed_samples;
    cspeed += h->capture_speed * h->speed_samples;
    sn += h->speed_samples;
  }
  if (s.frames == 0) return s;
  s.angle_error_deg = angle / s.frames;
  s.fingertip_error_mm = tip / s.frames;
  s.fingertip_error_pct = tip_pct / s.frames;
  s.bone_direction_error_deg = bone / s.frames;
  const fingersynth::Summary p = fingersynth::Summarize(pen), c = fingersynth::Summarize(cap);
  s.penetration_mean_mm = p.mean * 1e3;
  s.penetration_p95_mm = p.p95 * 1e3;
  s.penetration_max_mm = p.max * 1e3;
  s.frames_over_pct = 100 * FractionAbove(pen, options.penetration_report_m);
  s.capture_penetration_mean_mm = c.mean * 1e3;
  s.capture_penetration_p95_mm = c.p95 * 1e3;
  s.capture_penetration_max_mm = c.max * 1e3;
  s.contact_precision = tp + fp > 0 ? static_cast<double>(tp) / (tp + fp) : 1.0;
  s.contact_recall = tp + fn > 0 ? static_cast<double>(tp) / (tp + fn) : 1.0;
  for (int f = 0; f < kNumFingers; ++f) {
    s.finger_precision[f] =
        ftp[f] + ffp[f] > 0 ? static_cast<double>(ftp[f]) / (ftp[f] + ffp[f]) : 1.0;
    s.finger_recall[f] =
        ftp[f] + ffn[f] > 0 ? static_cast<double>(ftp[f]) / (ftp[f] + ffn[f]) : 1.0;
  }
  for (int b = 0; b < 3; ++b) s.miss_fraction[b] = fn > 0 ? static_cast<double>(miss[b]) / fn : 0;
  if (jn > 0) {
    s.jerk = jerk / jn;
    s.capture_jerk = cjerk / jn;
    s.jerk_ratio = s.capture_jerk > 0 ? s.jerk / s.capture_jerk : 0;
  }
  if (sn > 0) {
    s.speed_deg_s = speed / sn * kRadToDeg;
    s.capture_speed_deg_s = cspeed / sn * kRadToDeg;
    s.speed_ratio = s.capture_speed_deg_s > 0 ? s.speed_deg_s / s.capture_speed_deg_s : 0;
  }
  return s;
}

}  // namespace fingersynth::synth
