#include "core/math.h"

#include <algorithm>
#include <limits>

namespace fingersynth {

Quat EulerToQuat(std::span<const Axis> axes, std::span<const double> angles_rad) {
  Quat q = Quat::Identity();
  for (size_t i = 0; i < axes.size(); ++i) {
    q = q * Quat(Eigen::AngleAxisd(angles_rad[i], UnitAxis(axes[i])));
  }
  return q.normalized();
}

double WrapAngle(double a) {
  a = std::fmod(a + kPi, 2 * kPi);
  if (a <= 0) a += 2 * kPi;
  return a - kPi;
}

namespace {

// Shift `a` by multiples of 2π to be as close as possible to `hint`.
double NearestBranch(double a, double hint) {
  return a + 2 * kPi * std::round((hint - a) / (2 * kPi));
}

// Tait-Bryan decomposition R = R_i(a) R_j(b) R_k(c) with i, j, k distinct. At gimbal lock only a ±
// c is defined: c is kept at `hint_c` and a solved for.
void TaitBryan(const Eigen::Matrix3d& m, int i, int j, int k, double hint_c, double out[3]) {
  // Parity of the permutation (i, j, k): +1 for cyclic (XYZ, YZX, ZXY), -1 otherwise.
  const double sign = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0;
  // For R = Ri(a) Rj(b) Rk(c):  m(i,k) = sign * sin(b).
  const double sb = std::clamp(sign * m(i, k), -1.0, 1.0);
  // |cos b| from the other two entries of row i: exact near ±90°, where acos/asin lose half the
  // digits.
  const double cb = std::hypot(m(i, i), m(i, j));
  const double b = std::atan2(sb, cb);
  double a, c;
  if (cb > 1e-7) {
    a = std::atan2(-sign * m(j, k), m(k, k));
    c = std::atan2(-sign * m(i, j), m(i, i));
  } else {
    c = hint_c;
    const Eigen::Matrix3d mc =
        m * Eigen::AngleAxisd(-c, UnitAxis(k)).toRotationMatrix();  // R_i(a) R_j(b)
    a = std::atan2(sign * mc(k, j), mc(j, j));
  }
  out[0] = a;
  out[1] = b;
  out[2] = c;
}

}  // namespace

void QuatToEuler(const Quat& q, std::span<const Axis> axes, std::span<const double> hint_rad,
                 std::span<double> out) {
  const size_t n = axes.size();
  if (n == 0) return;
  const Quat qn = q.normalized();
  if (n == 1) {
    // Twist about the single axis.
    const Vec3 axis = UnitAxis(axes[0]);
    const double s = qn.vec().dot(axis);
    double a = 2.0 * std::atan2(s, qn.w());
    out[0] = NearestBranch(WrapAngle(a), hint_rad.empty() ? 0.0 : hint_rad[0]);
    return;
  }
  int i = axes[0], j = axes[1];
  int k = 3 - i - j;
  if (n == 3) k = axes[2];
  double sol[3];
  TaitBryan(qn.toRotationMatrix(), i, j, k, n == 3 && hint_rad.size() >= 3 ? hint_rad[2] : 0.0,
            sol);
  // The second solution: (a + π, π - b, c + π).
  double alt[3] = {sol[0] + kPi, kPi - sol[1], sol[2] + kPi};
  auto fit = [&](double s[3]) {
    double cost = 0;
    for (size_t t = 0; t < n; ++t) {
      const double h = t < hint_rad.size() ? hint_rad[t] : 0.0;
      s[t] = NearestBranch(s[t], h);
      cost += (s[t] - h) * (s[t] - h);
    }
    return cost;
  };
  const double c1 = fit(sol);
  const double c2 = fit(alt);
  const double* best = c2 < c1 ? alt : sol;
  for (size_t t = 0; t < n; ++t) out[t] = best[t];
}

double GeodesicAngle(const Quat& a, const Quat& b) {
  // atan2 form: accurate for small angles, where acos(|a·b|) loses half the digits.
  const Quat r = a.normalized().conjugate() * b.normalized();
  return 2.0 * std::atan2(r.vec().norm(), std::abs(r.w()));
}

Vec3 QuatLog(const Quat& q_in) {
  Quat q = q_in.normalized();
  if (q.w() < 0) q = Quat(-q.w(), -q.x(), -q.y(), -q.z());
  const double s = q.vec().norm();
  if (s < 1e-12) return 2.0 * q.vec();
  const double angle = 2.0 * std::atan2(s, q.w());
  return q.vec() * (angle / s);
}

Quat QuatExp(const Vec3& v) {
  const double angle = v.norm();
  if (angle < 1e-12) return Quat(1.0, 0.5 * v.x(), 0.5 * v.y(), 0.5 * v.z()).normalized();
  return Quat(Eigen::AngleAxisd(angle, v / angle));
}

Quat SlerpNear(const Quat& a, const Quat& b, double t) {
  const double d = a.dot(b);
  if (std::abs(d) < kNlerpAbove) return a.slerp(t, b);
  const double sb = d < 0 ? -t : t;
  Quat q(Eigen::Vector4d((1 - t) * a.coeffs() + sb * b.coeffs()));
  q.normalize();
  return q;
}

}  // namespace fingersynth
