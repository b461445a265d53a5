// Small math vocabulary on Eigen: vectors, quaternions, rigid transforms and Euler angles in
// any order.
//
// Conventions (used everywhere in fingersynth):
// - Units: metres and radians inside; BVH channel values stay in degrees (their file unit).
// - Rotations act on column vectors. An Euler sequence "Y X Z" means
//     R = Ry(a0) * Rx(a1) * Rz(a2),
//   the BVH reading: the product of the channel rotations in the listed order.
// - Quaternions are unit Eigen::Quaterniond; q and -q are the same rotation. GeodesicAngle
//   handles that.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <span>

namespace fingersynth {

using Vec3 = Eigen::Vector3d;
using Quat = Eigen::Quaterniond;
using Iso3 = Eigen::Isometry3d;

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kDegToRad = kPi / 180.0;
inline constexpr double kRadToDeg = 180.0 / kPi;

// Axis of a rotation channel: 0 = X, 1 = Y, 2 = Z.
using Axis = int;

inline Vec3 UnitAxis(Axis a) { return Vec3::Unit(a); }

// The rotation
//   R = R_{axes[0]}(angles[0]) * R_{axes[1]}(angles[1]) * ...  (radians)
// of any number of axes, repeats allowed.
Quat EulerToQuat(std::span<const Axis> axes, std::span<const double> angles_rad);

// Inverse of EulerToQuat for 1, 2 or 3 distinct axes. For three axes the exact Tait-Bryan angles
// are returned; of the two equivalent solutions (and their 2π shifts), the one closest to
// `hint_rad` is chosen, so that decomposing a slowly varying rotation gives continuous channel
// curves. For fewer axes the result is the closest representable rotation in the swing-twist sense
// (documented approximation).
void QuatToEuler(const Quat& q, std::span<const Axis> axes, std::span<const double> hint_rad,
                 std::span<double> out_angles_rad);

// Angle of the relative rotation between a and b in [0, π] (radians).
double GeodesicAngle(const Quat& a, const Quat& b);

// Rotation vector (axis * angle, |angle| ≤ π) and its inverse.
Vec3 QuatLog(const Quat& q);
Quat QuatExp(const Vec3& rotation_vector);

// Returns q or -q, whichever is on the same hemisphere as `reference` (for averaging and
// filtering).
inline Quat SameHemisphere(const Quat& q, const Quat& reference) {
  return q.dot(reference) < 0 ? Quat(-q.w(), -q.x(), -q.y(), -q.z()) : q;
}

// Wraps an angle in radians into (-π, π].
double WrapAngle(double a);

// Slerp from unit a to unit b by t ∈ [0, 1] along the shorter arc, as Eigen's slerp, but for
// nearby rotations (|a·b| ≥ kNlerpAbove, i.e. less than 3.6° apart) the normalized linear
// interpolation, which differs from the slerp there by less than 1e-4° (tested) and needs no
// acos/sin: the time warps interpolate adjacent captured frames, which are that close.
inline constexpr double kNlerpAbove = 0.9995;
Quat SlerpNear(const Quat& a, const Quat& b, double t);

inline bool AllFinite(const Vec3& v) { return v.allFinite(); }

}  // namespace fingersynth
