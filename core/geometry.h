// Geometry queries against a triangle mesh: closest point, outward normal, signed distance, and the
// penetration of a capsule (a finger bone) into the mesh.
//
// This is fingersynth's only window onto CGAL: geometry.cc (and the CGAL part of mesh loading) are
// the only translation units that include CGAL headers. A MeshGeometry is built once (AABB tree
// over the triangles) and is then immutable: const queries are safe from any number of threads.
//
// Sign convention: signed distance is negative inside the solid, positive outside, in metres.
// - Closed meshes: the sign comes from an exact inside test (ray crossings on the AABB tree,
// counted as
//   a winding number when the faces are consistently oriented, so that overlapping closed parts
//   such as the pieces of a convex decomposition count as inside; by parity otherwise).
// - Open meshes (e.g. cup1.obj, which has a small hole): there is no inside; the sign comes from
// the
//   angle-weighted pseudo-normal of the closest feature (face, edge or vertex), which is exact for
//   closed manifold meshes and, near an open mesh's surface, says which side of the surface the
//   point lies on. Points whose closest feature is an open boundary edge take the side of that
//   edge's face plane (a point exactly in that plane counts as outside), so e.g. for a box without
//   its lid the column above the opening, inside the walls' planes, reads as inside.
// - For closed meshes, points exactly on the surface count as inside. A closed mesh whose faces are
// all
//   oriented inward (negative signed volume) gets its normals flipped so that they point out of the
//   solid.
// - Non-finite query points give signed_distance = NaN and face = -1.
//
// Implementation notes: closest points use our own traversal traits over CGAL's AABB tree (closest
// child first, no hint KD-tree), which are allocation-free and report the closest feature for the
// pseudo-normal.
#pragma once

#include <memory>

#include "core/distance_grid.h"
#include "core/math.h"
#include "core/mesh.h"
#include "core/status.h"

namespace fingersynth {

struct SurfacePoint {
  double signed_distance = 0;   // metres, < 0 inside
  Vec3 closest = Vec3::Zero();  // closest point on the surface
  Vec3 normal = Vec3::UnitZ();  // unit outward normal there (pseudo-normal of the closest feature)
  int face = -1;                // closest triangle
};

struct CapsulePenetration {
  // Deepest penetration of the capsule into the solid, metres: max over the axis of (radius −
  // signed distance), clamped at 0. 0 means the capsule does not penetrate.
  double depth = 0;
  // Smallest signed distance of the capsule's surface to the mesh: min over the axis of (sd −
  // radius). Negative when penetrating (then depth == −clearance).
  double clearance = 0;
  double s = 0;                    // parameter in [0, 1] along a→b of the deepest axis point
  Vec3 axis_point = Vec3::Zero();  // that point
  SurfacePoint surface;            // the surface query there
};

struct CapsuleQueryOptions {
  // Axis points examined before refinement (≥ 2; includes both ends).
  int samples = 5;
  // Golden-section refinement steps around the best sample (≥ 0); each adds one distance query.
  int refine_steps = 8;
  // Skip capsules whose axis is farther than the radius from the mesh's bounding box (see
  // Capsule()). Added for tests and callers that want the sampled clearance even for far capsules.
  bool cull_with_bounds = true;
  // With a distance grid: answer every sample the grid covers from the grid (no exact query near
  // the surface, no exact re-query of penetrations); depth and clearance are then within the
  // grid's error bound and surface.face is -1. For cheap screening (synthesis' candidate geometry
  // check), never for correction.
  bool approximate = false;
  absl::Status Validate() const;
};

struct GeometryOptions {
  // Also build a signed-distance grid (core/distance_grid.h) that answers the far-field capsule
  // samples: a sample whose grid value is farther than the grid's error bound from the capsule's
  // surface (|sd − r| > h√3) takes the grid value, every other sample the exact tree query. Exact
  // near contact, ~20× cheaper away from it; for meshes that take many capsule queries (the
  // canonical meshes of ingest's corrected variants).
  bool distance_grid = false;
  DistanceGridOptions grid;
};

class MeshGeometry {
 public:
  // Builds the search structures. Fails on an empty or invalid mesh.
  static absl::StatusOr<std::shared_ptr<const MeshGeometry>> Build(
      TriangleMesh mesh, const GeometryOptions& options = {});
  // The distance grid, when built (null otherwise).
  const DistanceGrid* grid() const { return grid_.get(); }
  ~MeshGeometry();
  MeshGeometry(const MeshGeometry&) = delete;
  MeshGeometry& operator=(const MeshGeometry&) = delete;

  const TriangleMesh& mesh() const { return mesh_; }
  bool closed() const { return mesh_.closed(); }
  const Eigen::AlignedBox3d& bounds() const { return bounds_; }

  // All positions in the mesh's own frame.
  SurfacePoint Query(const Vec3& p) const;
  double SignedDistance(const Vec3& p) const { return Query(p).signed_distance; }
  // Inside test: exact for closed meshes, pseudo-normal sign for open ones.
  bool Inside(const Vec3& p) const;
  // Capsule with axis a→b and radius r. With a distance grid, axis samples far from contact are
  // answered by the grid (see GeometryOptions); when the deepest sample came from the grid and
  // the capsule does not penetrate, surface.face is -1 and surface.closest / normal are not
  // computed; a penetrating result is always re-queried exactly. Uses the bounding box to skip far capsules cheaply (then
  // depth = 0 and clearance is a lower bound: the distance to the box minus r; s and axis_point are
  // the axis point nearest the box and surface.face is -1). Options out of range are clamped
  // (samples to [2, 1000], refine_steps to [0, 200]). Non-finite a, b or r, or r < 0, give depth =
  // clearance = NaN.
  CapsulePenetration Capsule(const Vec3& a, const Vec3& b, double radius,
                             const CapsuleQueryOptions& options = {}) const;

 private:
  struct Impl;
  explicit MeshGeometry(TriangleMesh mesh);
  TriangleMesh mesh_;
  Eigen::AlignedBox3d bounds_;
  std::unique_ptr<Impl> impl_;
  std::unique_ptr<const DistanceGrid> grid_;
};

}  // namespace fingersynth
