// MeshGeometry: the ColliderGeometry (core/collider_geometry.h) of a triangle mesh: closest point,
// outward normal, signed distance, and the penetration of a capsule (a finger bone) into the mesh.
//
// This is fingersynth's only window onto CGAL: geometry.cc (and the CGAL part of mesh loading) are
// the only translation units that include CGAL headers. A MeshGeometry is built once (AABB tree
// over the triangles) and is then immutable: const queries are safe from any number of threads.
//
// Sign convention: signed distance is negative inside the solid, positive outside, in metres.
// - Closed meshes: the sign comes from an exact inside test (ray crossings on the AABB tree,
//   counted as a winding number when the faces are consistently oriented, so that overlapping
//   closed parts such as the pieces of a convex decomposition count as inside; by parity
//   otherwise).
// - Open meshes (e.g. cup1.obj, which has a small hole): there is no inside; the sign comes from
//   the angle-weighted pseudo-normal of the closest feature (face, edge or vertex), which is exact
//   for closed manifold meshes and, near an open mesh's surface, says which side of the surface the
//   point lies on. Points whose closest feature is an open boundary edge take the side of that
//   edge's face plane (a point exactly in that plane counts as outside), so e.g. for a box without
//   its lid the column above the opening, inside the walls' planes, reads as inside.
// - For closed meshes, points exactly on the surface count as inside. A closed mesh whose faces
//   are all oriented inward (negative signed volume) gets its normals flipped so that they point
//   out of the solid.
// - Non-finite query points give signed_distance = NaN and face = -1.
//
// Implementation notes: closest points use our own BVH (core/triangle_bvh.h: allocation-free,
// reports the closest feature for the pseudo-normal); CGAL's AABB tree answers the inside test.
#pragma once

#include <functional>
#include <memory>

#include "core/collider_geometry.h"
#include "core/distance_grid.h"
#include "core/math.h"
#include "core/mesh.h"
#include "core/status.h"

namespace fingersynth {

struct GeometryOptions {
  // Also build a signed-distance grid (core/distance_grid.h) that answers the far-field capsule
  // samples: a sample whose grid value is farther than the grid's error bound from the capsule's
  // surface (|sd − r| > h√3) takes the grid value, every other sample the exact tree query. Exact
  // near contact, ~20× cheaper away from it; for meshes that take many capsule queries (the
  // canonical meshes of ingest's corrected variants).
  bool distance_grid = false;
  DistanceGridOptions grid;
  // Polled while building (before and after the trees, and once per row of grid corners, well
  // under a millisecond of work apart): when it returns true, Build stops and returns Cancelled.
  // A server passes its call's deadline and cancellation here (issue 18: an abandoned call frees
  // its slot at once). Not part of what is built.
  std::function<bool()> cancelled;
};

class MeshGeometry final : public ColliderGeometry {
 public:
  // Builds the search structures. Fails on an empty or invalid mesh.
  static absl::StatusOr<std::shared_ptr<const MeshGeometry>> Build(
      TriangleMesh mesh, const GeometryOptions& options = {});
  ~MeshGeometry() override;

  std::string_view kind() const override { return "mesh"; }
  // The distance grid, when built (null otherwise).
  const DistanceGrid* grid() const override { return grid_.get(); }
  const TriangleMesh& mesh() const override { return mesh_; }
  bool closed() const override { return mesh_.closed(); }
  // The memory this geometry holds, approximately: the mesh (vertices, faces), the distance grid
  // (5 bytes per corner) and the two trees (kTreeBytesPerFace per face). For caches bounded in
  // bytes (the server's mesh cache).
  static constexpr size_t kTreeBytesPerFace = 192;
  size_t ApproxBytes() const;

  // All positions in the mesh's own frame.
  SurfacePoint Query(const Vec3& p) const override;
  double SignedDistance(const Vec3& p) const override { return Query(p).signed_distance; }
  // Inside test: exact for closed meshes, pseudo-normal sign for open ones.
  bool Inside(const Vec3& p) const override;

 protected:
  // Capsule(a, b, r, options) (ColliderGeometry's: NaN on bad input, culling with the bounding box,
  // then this) samples the axis (options.samples, both ends included) and refines around the
  // deepest sample by golden-section search (options.refine_steps); options out of range are
  // clamped (samples to [2, 1000], refine_steps to [0, 200]). With a distance grid, axis samples
  // far from contact are answered by the grid (see GeometryOptions); when the deepest sample came
  // from the grid and the capsule does not penetrate (or options.approximate), surface.face is -1
  // and surface.normal / closest come from the grid's gradient (DistanceGrid::Lookup); without
  // approximate, a penetrating result is always re-queried exactly.
  CapsulePenetration CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                 const CapsuleQueryOptions& options) const override;

 private:
  struct Impl;
  explicit MeshGeometry(TriangleMesh mesh);
  TriangleMesh mesh_;
  std::unique_ptr<Impl> impl_;
  std::unique_ptr<const DistanceGrid> grid_;
};

}  // namespace fingersynth
