// Analytic collider shapes: a sphere, a capsule and a half-space, as ColliderGeometry
// (core/collider_geometry.h) subclasses with exact closed-form queries and no CGAL.
//
// Each shape sits in its own frame (a Collider's pose places it), metres:
// - SphereGeometry(radius R): centred at the origin;
// - CapsuleGeometry(radius R, length L): the points within R of the segment from (0, 0, −L/2) to
//   (0, 0, L/2) (hpp-fcl's convention: the axis is z, L is the distance between the centres of
//   the end spheres; L = 0 is a sphere);
// - HalfSpaceGeometry: the solid z ≤ 0, outward normal +z (a table top, a floor). Its bounds are
//   unbounded (x, y ∈ (−∞, ∞), z ∈ (−∞, 0]), so bounds().center() is not finite.
//
// Queries (sign convention of ColliderGeometry: sd < 0 inside, points on the surface count as
// inside):
// - Query/SignedDistance/Inside: closed form. face is always -1. Where the closest point is not
//   unique (the sphere's centre, the capsule's axis) the normal is +z for the sphere and +x for
//   the capsule.
// - Capsule(a, b, r): the exact deepest axis point, where the mesh version samples the axis and
//   refines (CapsuleQueryOptions::samples / refine_steps are ignored, and so is `approximate`:
//   every answer is exact). Sphere: the closest point of the axis to the centre; capsule: the
//   closest pair of the two segments (Ericson, Real-Time Collision Detection 5.1.9); half-space:
//   the lower end (a on a tie). The shared contract (NaN on bad input, culling with bounds) is
//   ColliderGeometry::Capsule's.
// - mesh(): a tessellation made at construction (TessellateCapsule below; the half-space: a closed
//   2 m × 2 m × 1 m block under its plane), for writers, viewers and the wire; no query uses it.
//
// Thread-safety: immutable after Build; const queries are safe from any number of threads.
#pragma once

#include <memory>

#include "core/collider_geometry.h"

namespace fingersynth {

class SphereGeometry final : public ColliderGeometry {
 public:
  // Fails unless the radius is finite and > 0 (metres).
  static absl::StatusOr<std::shared_ptr<const SphereGeometry>> Build(double radius);

  double radius() const { return radius_; }
  std::string_view kind() const override { return "sphere"; }
  bool closed() const override { return true; }
  SurfacePoint Query(const Vec3& p) const override;
  double SignedDistance(const Vec3& p) const override;
  bool Inside(const Vec3& p) const override;
  const TriangleMesh& mesh() const override { return mesh_; }

 protected:
  CapsulePenetration CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                 const CapsuleQueryOptions& options) const override;

 private:
  explicit SphereGeometry(double radius);
  double radius_;
  TriangleMesh mesh_;
};

class CapsuleGeometry final : public ColliderGeometry {
 public:
  // Fails unless the radius is finite and > 0 and the length finite and ≥ 0 (metres).
  static absl::StatusOr<std::shared_ptr<const CapsuleGeometry>> Build(double radius, double length);

  double radius() const { return radius_; }
  double length() const { return 2 * half_length_; }
  std::string_view kind() const override { return "capsule"; }
  bool closed() const override { return true; }
  SurfacePoint Query(const Vec3& p) const override;
  double SignedDistance(const Vec3& p) const override;
  bool Inside(const Vec3& p) const override;
  const TriangleMesh& mesh() const override { return mesh_; }

 protected:
  CapsulePenetration CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                 const CapsuleQueryOptions& options) const override;

 private:
  CapsuleGeometry(double radius, double length);
  double radius_, half_length_;
  TriangleMesh mesh_;
};

class HalfSpaceGeometry final : public ColliderGeometry {
 public:
  static std::shared_ptr<const HalfSpaceGeometry> Build();

  std::string_view kind() const override { return "half_space"; }
  bool closed() const override { return true; }
  SurfacePoint Query(const Vec3& p) const override;
  double SignedDistance(const Vec3& p) const override;
  bool Inside(const Vec3& p) const override;
  const TriangleMesh& mesh() const override { return mesh_; }

 protected:
  CapsulePenetration CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                 const CapsuleQueryOptions& options) const override;

 private:
  HalfSpaceGeometry();
  TriangleMesh mesh_;
};

// A closed, convex "UV" tessellation of the capsule of radius r and length L ≥ 0 (L = 0: a sphere)
// in CapsuleGeometry's frame: `stacks` (even, ≥ 2) latitude steps over the two hemispheres,
// `slices` (≥ 3) longitude steps, every vertex on the surface, faces counter-clockwise seen from
// outside. Being inscribed, it lies inside the shape, and every face plane is at least
// r cos(π / (2 stacks)) cos(π / slices) from the axis, so it contains the capsule of radius r − e,
// e = r (1 − cos(π / (2 stacks)) cos(π / slices)): its signed distance is within e of the shape's
// (signed distance is monotone under inclusion).
TriangleMesh TessellateCapsule(double radius, double length, int stacks = 24, int slices = 48);

}  // namespace fingersynth
