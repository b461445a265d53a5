#include "synth/candidate_source.h"

#include <algorithm>
#include <cmath>

namespace fingersynth::synth {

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

void WarpInto(const Source& src, int n, int num_joints, Quat* out) {
  for (int i = 0; i < n; ++i)
    WarpFrame(src, n, i, num_joints, out + static_cast<size_t>(i) * num_joints);
}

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

}  // namespace fingersynth::synth
