#include "core/smoothing.h"

#include <cmath>

namespace fingersynth {

absl::Status RtsOptions::Validate() const {
  if (!(measurement_noise_deg > 0 && std::isfinite(measurement_noise_deg))) {
    return absl::InvalidArgumentError("rts.measurement_noise_deg must be finite and > 0");
  }
  if (!(process_noise_deg_s2 > 0 && std::isfinite(process_noise_deg_s2))) {
    return absl::InvalidArgumentError("rts.process_noise_deg_s2 must be finite and > 0");
  }
  return absl::OkStatus();
}

void RtsSmoothScalar(std::span<double> x, double dt, const RtsOptions& options) {
  const size_t n = x.size();
  if (n < 2) return;
  const double r = std::pow(options.measurement_noise_deg * kDegToRad, 2);
  const double q = options.process_noise_deg_s2 * kDegToRad;
  // Constant-velocity model: state (p, v), F = [1 dt; 0 1], Q = q [dt³/3 dt²/2; dt²/2 dt].
  const Eigen::Matrix2d F = (Eigen::Matrix2d() << 1, dt, 0, 1).finished();
  const double qq = q * q;
  const Eigen::Matrix2d Q =
      qq * (Eigen::Matrix2d() << dt * dt * dt / 3, dt * dt / 2, dt * dt / 2, dt).finished();
  std::vector<Eigen::Vector2d> xf(n), xp(n);
  std::vector<Eigen::Matrix2d> Pf(n), Pp(n);
  Eigen::Vector2d state(x[0], 0.0);
  Eigen::Matrix2d P = (Eigen::Matrix2d() << r, 0, 0, 1e2).finished();
  for (size_t t = 0; t < n; ++t) {
    if (t > 0) {
      state = F * state;
      P = F * P * F.transpose() + Q;
    }
    xp[t] = state;
    Pp[t] = P;
    // Update with measurement x[t] (H = [1 0]).
    const double s = P(0, 0) + r;
    const Eigen::Vector2d k = P.col(0) / s;
    state += k * (x[t] - state[0]);
    P -= k * P.row(0);
    xf[t] = state;
    Pf[t] = P;
  }
  // RTS backward pass.
  Eigen::Vector2d xs = xf[n - 1];
  x[n - 1] = xs[0];
  for (size_t t = n - 1; t-- > 0;) {
    const Eigen::Matrix2d C = Pf[t] * F.transpose() * Pp[t + 1].inverse();
    xs = xf[t] + C * (xs - xp[t + 1]);
    x[t] = xs[0];
  }
}

std::vector<Quat> SmoothRotationTrack(std::span<const Quat> track, double dt,
                                      const RtsOptions& options) {
  std::vector<Quat> out(track.begin(), track.end());
  const size_t n = track.size();
  if (n < 2) return out;
  // Hemisphere-align consecutive samples, then take the normalised mean as the chart's centre.
  std::vector<Quat> aligned(n);
  aligned[0] = track[0].normalized();
  Eigen::Vector4d sum = aligned[0].coeffs();
  for (size_t t = 1; t < n; ++t) {
    aligned[t] = SameHemisphere(track[t].normalized(), aligned[t - 1]);
    sum += aligned[t].coeffs();
  }
  Quat centre;
  centre.coeffs() = sum.normalized();
  const Quat inv = centre.conjugate();
  std::vector<double> comp[3];
  for (auto& c : comp) c.resize(n);
  for (size_t t = 0; t < n; ++t) {
    const Vec3 v = QuatLog(inv * aligned[t]);
    for (int k = 0; k < 3; ++k) comp[k][t] = v[k];
  }
  for (auto& c : comp) RtsSmoothScalar(c, dt, options);
  for (size_t t = 0; t < n; ++t)
    out[t] = (centre * QuatExp(Vec3(comp[0][t], comp[1][t], comp[2][t]))).normalized();
  return out;
}

}  // namespace fingersynth
