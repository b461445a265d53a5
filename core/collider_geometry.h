// Collider geometry: the queries that collision correction, segmentation and synthesis ask of a
// shape a hand can touch, behind one small interface (as hpp-fcl's CollisionGeometry), with one
// subclass per kind of shape:
// - MeshGeometry (core/geometry.h): a triangle mesh over a CGAL AABB tree (+ optional distance
//   grid);
// - SphereGeometry, CapsuleGeometry, HalfSpaceGeometry (core/analytic_geometry.h): closed form.
// Callers that only query (Collider, PlacedCollider, correction, segmentation, synthesis) hold a
// ColliderGeometry; only code that builds meshes names MeshGeometry.
//
// Units and frames: metres, everything in the shape's own frame (a Collider's pose places it in the
// world). Sign convention: signed distance is negative inside the solid, positive outside; points
// exactly on the surface of a closed solid count as inside. Non-finite query points give
// signed_distance = NaN and face = -1.
//
// Thread-safety: a geometry is immutable after construction; const queries are safe from any
// number of threads.
//
// Adding a shape: one subclass (a file pair, or a class in analytic_geometry.{h,cc}) implementing
// kind(), closed(), Query(), Inside(), mesh() and CapsuleNear(), passing its bounds to the
// constructor; to name it in take files, a branch of ParseShape in core/take.cc and the schema.
#pragma once

#include <string_view>

#include "core/distance_grid.h"
#include "core/math.h"
#include "core/mesh.h"
#include "core/status.h"

namespace fingersynth {

struct SurfacePoint {
  double signed_distance = 0;   // metres, < 0 inside
  Vec3 closest = Vec3::Zero();  // closest point on the surface
  Vec3 normal = Vec3::UnitZ();  // unit outward normal there (meshes: pseudo-normal of the feature)
  int face = -1;                // closest triangle; -1 where there is none (analytic shapes, grid)
};

struct CapsulePenetration {
  // Deepest penetration of the capsule into the solid, metres: max over the axis of
  // (radius − signed distance), clamped at 0. 0 means the capsule does not penetrate.
  double depth = 0;
  // Smallest signed distance of the capsule's surface to the solid: min over the axis of
  // (sd − radius). Negative when penetrating (then depth == −clearance).
  double clearance = 0;
  double s = 0;                    // parameter in [0, 1] along a→b of the deepest axis point
  Vec3 axis_point = Vec3::Zero();  // that point
  SurfacePoint surface;            // the surface query there
  // True when the bounds test skipped the shape (see Capsule()): clearance is then only a lower
  // bound and surface.closest / normal are not computed.
  bool culled = false;
};

struct CapsuleQueryOptions {
  // Meshes: axis points examined before refinement (≥ 2; includes both ends). Analytic shapes find
  // the deepest axis point in closed form and ignore it.
  int samples = 5;
  // Meshes: golden-section refinement steps around the best sample (≥ 0); each adds one distance
  // query. Ignored by analytic shapes.
  int refine_steps = 8;
  // Skip capsules whose axis is farther than the radius from the shape's bounding box (see
  // ColliderGeometry::Capsule()). Added for tests and callers that want the clearance even for far
  // capsules.
  bool cull_with_bounds = true;
  // Meshes with a distance grid: answer every sample the grid covers from the grid (no exact query
  // near the surface, no exact re-query of penetrations); depth and clearance are then within the
  // grid's error bound, surface.face is -1 and the normal is the grid's gradient direction. For
  // cheap screening and estimates (synthesis' candidate geometry check, the query-time correction
  // cost of classes without variants), never for the output's correction. Analytic shapes are
  // always exact.
  bool approximate = false;
  absl::Status Validate() const;
};

class ColliderGeometry {
 public:
  virtual ~ColliderGeometry();
  ColliderGeometry(const ColliderGeometry&) = delete;
  ColliderGeometry& operator=(const ColliderGeometry&) = delete;

  // The kind of shape ("mesh", "sphere", "capsule", "half_space"), for messages and reports.
  virtual std::string_view kind() const = 0;
  // Axis-aligned bounds of the solid in its frame; never empty, but may be unbounded (the
  // half-space: infinite extents, so its center() is not finite).
  const Eigen::AlignedBox3d& bounds() const { return bounds_; }
  // A solid with an inside everywhere: meshes without boundary or non-manifold edges; analytic
  // shapes always.
  virtual bool closed() const = 0;

  // Closest surface point, outward normal and signed distance of p.
  virtual SurfacePoint Query(const Vec3& p) const = 0;
  virtual double SignedDistance(const Vec3& p) const { return Query(p).signed_distance; }
  // Inside test: exact for closed meshes and analytic shapes, pseudo-normal sign for open meshes;
  // false for non-finite p.
  virtual bool Inside(const Vec3& p) const = 0;

  // Penetration of the capsule with axis a→b and radius r (a finger bone). The contract shared by
  // every shape, applied here before the shape is asked (CapsuleNear):
  // - non-finite a, b or r, or r < 0, give depth = clearance = surface.signed_distance = NaN;
  // - with options.cull_with_bounds, a capsule whose axis is farther than r from bounds() is
  //   skipped cheaply: depth = 0, clearance is a lower bound (the distance to the box minus r), s
  //   and axis_point are the axis point nearest the box, surface.signed_distance is that distance
  //   and surface.face is -1.
  // Otherwise depth = max(0, r − min sd), clearance = min sd − r over the axis, found by the shape
  // (meshes by sampling and refinement, see MeshGeometry; analytic shapes exactly).
  CapsulePenetration Capsule(const Vec3& a, const Vec3& b, double radius,
                             const CapsuleQueryOptions& options = {}) const;

  // The triangles of the shape, for writers, viewers and the wire (proto's TakeToProto): for a mesh
  // the mesh itself; for an analytic shape a tessellation made at construction (kind() != "mesh";
  // see core/analytic_geometry.h), which no query uses.
  virtual const TriangleMesh& mesh() const = 0;
  // A signed-distance grid that bounds the signed distance cheaply (segmentation's lower bounds),
  // when the shape has one (meshes built with GeometryOptions::distance_grid); null otherwise.
  virtual const DistanceGrid* grid() const { return nullptr; }

 protected:
  explicit ColliderGeometry(const Eigen::AlignedBox3d& bounds) : bounds_(bounds) {}
  // Capsule() once the input is valid and the capsule is not culled: fills every field of the
  // result (depth, clearance, s, axis_point, surface) by the rules above.
  virtual CapsulePenetration CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                         const CapsuleQueryOptions& options) const = 0;

 private:
  Eigen::AlignedBox3d bounds_;
};

}  // namespace fingersynth
