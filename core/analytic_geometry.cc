#include "core/analytic_geometry.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

namespace fingersynth {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

SurfacePoint NonFinite() {
  SurfacePoint out;
  out.signed_distance = kNaN;
  out.closest = Vec3::Constant(kNaN);
  return out;
}

// The capsule result at axis parameter s, the deepest point.
CapsulePenetration AtAxisPoint(const ColliderGeometry& g, const Vec3& a, const Vec3& b, double s,
                               double radius) {
  CapsulePenetration out;
  out.s = s;
  out.axis_point = a + s * (b - a);
  out.surface = g.Query(out.axis_point);
  out.clearance = out.surface.signed_distance - radius;
  out.depth = std::max(0.0, radius - out.surface.signed_distance);
  return out;
}

// Parameter s on [p1, q1] of the closest pair between segments [p1, q1] and [p2, q2] (Ericson,
// Real-Time Collision Detection, 5.1.9). Parallel or degenerate segments: one of the closest pairs.
double ClosestSegmentSegment(const Vec3& p1, const Vec3& q1, const Vec3& p2, const Vec3& q2) {
  const Vec3 d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
  const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
  if (a == 0) return 0.0;
  const double c = d1.dot(r);
  if (e == 0) return std::clamp(-c / a, 0.0, 1.0);
  const double b = d1.dot(d2);
  const double denom = a * e - b * b;  // ≥ 0; ~0 when parallel
  double s = denom > 1e-14 * a * e ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
  const double t = (b * s + f) / e;
  if (t < 0) {
    s = std::clamp(-c / a, 0.0, 1.0);
  } else if (t > 1) {
    s = std::clamp((b - c) / a, 0.0, 1.0);
  }
  return s;
}

void AddBox(const Vec3& lo, const Vec3& hi, TriangleMesh* m) {
  for (int i = 0; i < 8; ++i) {
    m->vertices.emplace_back(i & 1 ? hi.x() : lo.x(), i & 2 ? hi.y() : lo.y(),
                             i & 4 ? hi.z() : lo.z());
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    m->faces.emplace_back(q[0], q[1], q[2]);
    m->faces.emplace_back(q[0], q[2], q[3]);
  }
}

// Edge statistics (closed()); the meshes made here are valid by construction.
TriangleMesh Finalized(TriangleMesh m) {
  MeshLoadOptions options;
  options.degenerate_area_m2 = 0;
  FinalizeMesh(&m, options).IgnoreError();
  return m;
}

absl::Status CheckRadius(double radius, const char* what) {
  if (!std::isfinite(radius) || radius <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, " radius must be finite and > 0 (metres), got ", radius));
  }
  return absl::OkStatus();
}

}  // namespace

TriangleMesh TessellateCapsule(double radius, double length, int stacks, int slices) {
  stacks = std::max(2, stacks + (stacks & 1));
  slices = std::max(3, slices);
  const double h = 0.5 * length;
  const int half = stacks / 2;
  // Rings from the north pole down: (z, distance from the axis).
  std::vector<std::pair<double, double>> rings;
  for (int i = 1; i < half; ++i) {
    const double th = kPi * i / stacks;
    rings.emplace_back(h + radius * std::cos(th), radius * std::sin(th));
  }
  rings.emplace_back(h, radius);
  if (h > 0) rings.emplace_back(-h, radius);
  for (int i = half + 1; i < stacks; ++i) {
    const double th = kPi * i / stacks;
    rings.emplace_back(-h + radius * std::cos(th), radius * std::sin(th));
  }
  TriangleMesh m;
  m.source = length > 0 ? "capsule" : "sphere";
  m.vertices.emplace_back(0, 0, h + radius);
  for (const auto& [z, rho] : rings) {
    for (int j = 0; j < slices; ++j) {
      const double ph = 2 * kPi * j / slices;
      m.vertices.emplace_back(rho * std::cos(ph), rho * std::sin(ph), z);
    }
  }
  m.vertices.emplace_back(0, 0, -h - radius);
  const int n = static_cast<int>(rings.size());
  const int south = static_cast<int>(m.vertices.size()) - 1;
  auto at = [&](int i, int j) { return 1 + i * slices + (j % slices); };
  for (int j = 0; j < slices; ++j) m.faces.emplace_back(0, at(0, j), at(0, j + 1));
  for (int i = 0; i + 1 < n; ++i) {
    for (int j = 0; j < slices; ++j) {
      m.faces.emplace_back(at(i, j), at(i + 1, j), at(i + 1, j + 1));
      m.faces.emplace_back(at(i, j), at(i + 1, j + 1), at(i, j + 1));
    }
  }
  for (int j = 0; j < slices; ++j) m.faces.emplace_back(south, at(n - 1, j + 1), at(n - 1, j));
  return Finalized(std::move(m));
}

// Sphere.

absl::StatusOr<std::shared_ptr<const SphereGeometry>> SphereGeometry::Build(double radius) {
  FS_RETURN_IF_ERROR(CheckRadius(radius, "sphere"));
  return std::shared_ptr<const SphereGeometry>(new SphereGeometry(radius));
}

SphereGeometry::SphereGeometry(double radius)
    : ColliderGeometry(Eigen::AlignedBox3d(Vec3::Constant(-radius), Vec3::Constant(radius))),
      radius_(radius),
      mesh_(TessellateCapsule(radius, 0)) {}

SurfacePoint SphereGeometry::Query(const Vec3& p) const {
  if (!p.allFinite()) return NonFinite();
  SurfacePoint out;
  const double d = p.norm();
  out.normal = d > 0 ? Vec3(p / d) : Vec3::UnitZ();
  out.closest = radius_ * out.normal;
  out.signed_distance = d - radius_;
  return out;
}

double SphereGeometry::SignedDistance(const Vec3& p) const {
  return p.allFinite() ? p.norm() - radius_ : kNaN;
}

bool SphereGeometry::Inside(const Vec3& p) const { return SignedDistance(p) <= 0; }

CapsulePenetration SphereGeometry::CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                               const CapsuleQueryOptions&) const {
  const Vec3 axis = b - a;
  const double len2 = axis.squaredNorm();
  const double s = len2 > 0 ? std::clamp(-a.dot(axis) / len2, 0.0, 1.0) : 0.0;
  return AtAxisPoint(*this, a, b, s, radius);
}

// Capsule.

absl::StatusOr<std::shared_ptr<const CapsuleGeometry>> CapsuleGeometry::Build(double radius,
                                                                              double length) {
  FS_RETURN_IF_ERROR(CheckRadius(radius, "capsule"));
  if (!std::isfinite(length) || length < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("capsule length must be finite and >= 0 (metres), got ", length));
  }
  return std::shared_ptr<const CapsuleGeometry>(new CapsuleGeometry(radius, length));
}

CapsuleGeometry::CapsuleGeometry(double radius, double length)
    : ColliderGeometry(Eigen::AlignedBox3d(Vec3(-radius, -radius, -0.5 * length - radius),
                                           Vec3(radius, radius, 0.5 * length + radius))),
      radius_(radius),
      half_length_(0.5 * length),
      mesh_(TessellateCapsule(radius, length)) {}

SurfacePoint CapsuleGeometry::Query(const Vec3& p) const {
  if (!p.allFinite()) return NonFinite();
  SurfacePoint out;
  const Vec3 q(0, 0, std::clamp(p.z(), -half_length_, half_length_));
  const Vec3 d = p - q;
  const double n = d.norm();
  out.normal = n > 0 ? Vec3(d / n) : Vec3::UnitX();
  out.closest = q + radius_ * out.normal;
  out.signed_distance = n - radius_;
  return out;
}

double CapsuleGeometry::SignedDistance(const Vec3& p) const {
  if (!p.allFinite()) return kNaN;
  const Vec3 q(0, 0, std::clamp(p.z(), -half_length_, half_length_));
  return (p - q).norm() - radius_;
}

bool CapsuleGeometry::Inside(const Vec3& p) const { return SignedDistance(p) <= 0; }

CapsulePenetration CapsuleGeometry::CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                                const CapsuleQueryOptions&) const {
  const double s = ClosestSegmentSegment(a, b, Vec3(0, 0, -half_length_), Vec3(0, 0, half_length_));
  return AtAxisPoint(*this, a, b, s, radius);
}

// Half-space.

std::shared_ptr<const HalfSpaceGeometry> HalfSpaceGeometry::Build() {
  return std::shared_ptr<const HalfSpaceGeometry>(new HalfSpaceGeometry());
}

HalfSpaceGeometry::HalfSpaceGeometry()
    : ColliderGeometry(Eigen::AlignedBox3d(Vec3::Constant(-kInf), Vec3(kInf, kInf, 0))) {
  TriangleMesh m;
  m.source = "half_space";
  AddBox(Vec3(-1, -1, -1), Vec3(1, 1, 0), &m);
  mesh_ = Finalized(std::move(m));
}

SurfacePoint HalfSpaceGeometry::Query(const Vec3& p) const {
  if (!p.allFinite()) return NonFinite();
  SurfacePoint out;
  out.normal = Vec3::UnitZ();
  out.closest = Vec3(p.x(), p.y(), 0);
  out.signed_distance = p.z();
  return out;
}

double HalfSpaceGeometry::SignedDistance(const Vec3& p) const {
  return p.allFinite() ? p.z() : kNaN;
}

bool HalfSpaceGeometry::Inside(const Vec3& p) const { return SignedDistance(p) <= 0; }

CapsulePenetration HalfSpaceGeometry::CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                                  const CapsuleQueryOptions&) const {
  return AtAxisPoint(*this, a, b, b.z() < a.z() ? 1.0 : 0.0, radius);
}

}  // namespace fingersynth
