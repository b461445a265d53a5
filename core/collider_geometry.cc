// The part of the capsule contract that every shape shares: input checks and culling with the
// bounding box (the segment-box distance is exact).
#include "core/collider_geometry.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

namespace fingersynth {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

inline double BoxSquaredDistance(const Vec3& p, const Eigen::AlignedBox3d& box) {
  return (p - p.cwiseMax(box.min()).cwiseMin(box.max())).squaredNorm();
}

// Distance from segment [a, b] to an axis-aligned box, exactly: the squared distance is a convex
// piecewise quadratic in the segment parameter, with breaks where a coordinate enters or leaves the
// box's slab. Infinite box extents are allowed (they add no break).
double SegmentBoxDistance(const Vec3& a, const Vec3& b, const Eigen::AlignedBox3d& box,
                          double* s_out) {
  const Vec3 dir = b - a;
  std::array<double, 8> breaks{};
  int n = 0;
  breaks[n++] = 0;
  breaks[n++] = 1;
  for (int i = 0; i < 3; ++i) {
    if (dir[i] == 0) continue;
    for (const double bound : {box.min()[i], box.max()[i]}) {
      const double t = (bound - a[i]) / dir[i];
      if (t > 0 && t < 1) breaks[n++] = t;
    }
  }
  for (int i = 1; i < n; ++i) {  // insertion sort (std::sort trips GCC 12's -Warray-bounds here)
    for (int j = i; j > 0 && breaks[j] < breaks[j - 1]; --j) std::swap(breaks[j], breaks[j - 1]);
  }
  double best_d2 = kInf, best_s = 0;
  auto consider = [&](double t) {
    const double d2 = BoxSquaredDistance(a + t * dir, box);
    if (d2 < best_d2) {
      best_d2 = d2;
      best_s = t;
    }
  };
  for (int k = 0; k + 1 < n; ++k) {
    const double t0 = breaks[k], t1 = breaks[k + 1];
    const Vec3 mid = a + (0.5 * (t0 + t1)) * dir;
    double num = 0, den = 0;
    for (int i = 0; i < 3; ++i) {
      double bound;
      if (mid[i] < box.min()[i]) {
        bound = box.min()[i];
      } else if (mid[i] > box.max()[i]) {
        bound = box.max()[i];
      } else {
        continue;
      }
      num -= (a[i] - bound) * dir[i];
      den += dir[i] * dir[i];
    }
    consider(t0);
    consider(t1);
    if (den > 0) consider(std::clamp(num / den, t0, t1));
  }
  if (n < 2) consider(0);
  *s_out = best_s;
  return std::sqrt(best_d2);
}

}  // namespace

ColliderGeometry::~ColliderGeometry() = default;

absl::Status CapsuleQueryOptions::Validate() const {
  if (samples < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("CapsuleQueryOptions.samples must be >= 2, got ", samples));
  }
  if (refine_steps < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("CapsuleQueryOptions.refine_steps must be >= 0, got ", refine_steps));
  }
  return absl::OkStatus();
}

CapsulePenetration ColliderGeometry::Capsule(const Vec3& a, const Vec3& b, double radius,
                                             const CapsuleQueryOptions& options) const {
  CapsulePenetration out;
  if (!a.allFinite() || !b.allFinite() || !std::isfinite(radius) || radius < 0) {
    out.depth = out.clearance = kNaN;
    out.surface.signed_distance = kNaN;
    return out;
  }
  if (options.cull_with_bounds) {
    const Vec3 axis = b - a;
    double s = 0;
    const double box_distance = SegmentBoxDistance(a, b, bounds_, &s);
    if (box_distance > radius) {
      out.depth = 0;
      out.clearance = box_distance - radius;
      out.s = s;
      out.axis_point = a + s * axis;
      out.surface.signed_distance = box_distance;
      out.culled = true;
      return out;
    }
  }
  return CapsuleNear(a, b, radius, options);
}

}  // namespace fingersynth
