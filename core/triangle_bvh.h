// A bounding-volume hierarchy over a triangle soup for exact closest-point queries: the hot query
// of MeshGeometry (capsule correction near contact, distance-grid construction). Independent of
// CGAL (MeshGeometry keeps CGAL's tree for the exact inside test only).
//
// Layout: 64-byte nodes in depth-first order, each holding its two children's boxes, stored as
// floats rounded outward (so a box distance is never larger than the exact one: pruning stays
// exact); triangles copied in leaf order, as doubles. Built by median splits of the
// centroids along the longest axis, at most kLeafSize triangles per leaf.
//
// Query: nearest child first with an explicit stack, pruning nodes whose box is no nearer than the
// best triangle so far; a hint face (e.g. the previous query's along a capsule axis or a grid row)
// is tested first so that pruning starts tight. The result is the minimum of ClosestOnTriangle
// over all faces, whatever the tree or the hint (ties between equally near faces may resolve to
// either).
//
// Immutable after Build; const queries are thread-safe.
#pragma once

#include <cstdint>
#include <vector>

#include "core/math.h"

namespace fingersynth {

// Closest feature of a triangle (a, b, c): its interior, an edge k (from corner k to corner k+1 mod
// 3), or a corner k.
enum TriangleFeature : int {
  kFace = 0,
  kEdge0 = 1,
  kEdge1 = 2,
  kEdge2 = 3,
  kCorner0 = 4,
  kCorner1 = 5,
  kCorner2 = 6
};

// Ericson, Real-Time Collision Detection, 5.1.5, with the Voronoi region reported. Degenerate
// triangles fall back to the closest of the three edges.
Vec3 ClosestOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, int* feature);

struct ClosestFace {
  int face = -1;  // index into the faces given to Build; -1 for an empty tree or a NaN query
  int feature = kFace;
  Vec3 point = Vec3::Zero();
  double squared_distance = 0;
};

class TriangleBvh {
 public:
  static constexpr int kLeafSize = 4;

  TriangleBvh() = default;
  // `faces` index `vertices`; every index must be valid (MeshGeometry's meshes are validated).
  TriangleBvh(const std::vector<Vec3>& vertices, const std::vector<Eigen::Vector3i>& faces);

  // Closest point of the triangles to p. `hint_face` (if in range) is tested first; the answer does
  // not depend on it.
  ClosestFace Closest(const Vec3& p, int hint_face = -1) const;

  int num_faces() const { return static_cast<int>(order_.size()); }
  int num_nodes() const { return static_cast<int>(nodes_.size()); }
  // Deepest leaf (root = 1); bounded by ~log2(faces / kLeafSize) + 1 for median splits.
  int depth() const { return depth_; }

 private:
  // An internal node holds both children's boxes (one cache line per visit): child i is a node
  // index when count[i] == 0, the first triangle slot of a leaf of count[i] triangles when > 0, and
  // absent when < 0 (a tree of one leaf).
  struct alignas(64) Node {
    float lo[2][3];
    float hi[2][3];
    std::int32_t child[2];
    std::int32_t count[2];
  };
  struct Tri {
    Vec3 a, b, c;
  };
  // Builds the subtree of ids[begin, end) into child slot `which` of node `parent`.
  void BuildChild(int parent, int which, std::vector<int>& ids, int begin, int end,
                  const std::vector<Vec3>& centroids, const std::vector<Vec3>& vertices,
                  const std::vector<Eigen::Vector3i>& faces, int level);
  void TestTriangle(int slot, const Vec3& p, ClosestFace* best) const;

  std::vector<Node> nodes_;
  std::vector<Tri> tris_;            // leaf order
  std::vector<std::int32_t> order_;  // leaf order → input face index
  std::vector<std::int32_t> slot_;   // input face index → leaf order
  int depth_ = 0;
};

}  // namespace fingersynth
