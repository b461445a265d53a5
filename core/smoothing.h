// Rauch–Tung–Striebel (Kalman) smoothing of rotation tracks.
//
// Each track is mapped to rotation vectors around its (hemisphere-aligned) mean rotation, each of
// the three components is smoothed by a constant-velocity Kalman filter run forward and an RTS pass
// backward, and the result is mapped back. This is exact for tracks within ±180° of their mean
// (finger joints are). Noise model: white measurement noise of measurement_noise_deg (standard
// deviation) and white acceleration of process_noise_deg_s2 (spectral density: larger follows the
// data more closely).
#pragma once

#include <span>
#include <vector>

#include "core/math.h"
#include "core/status.h"

namespace fingersynth {

struct RtsOptions {
  double measurement_noise_deg = 1.5;  // σ of the measured angle, degrees; > 0
  double process_noise_deg_s2 = 1000;  // acceleration noise density, degrees/s² (per √Hz); > 0;
                                       // with the default σ this passes motion below about 4 Hz
  absl::Status Validate() const;
};

// Smooths x (n samples at spacing dt seconds) in place; one scalar track.
void RtsSmoothScalar(std::span<double> x, double dt, const RtsOptions& options);

// Smooths a rotation track; returns n rotations. An empty or one-sample track is returned
// unchanged.
std::vector<Quat> SmoothRotationTrack(std::span<const Quat> track, double dt,
                                      const RtsOptions& options);

}  // namespace fingersynth
