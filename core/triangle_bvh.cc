#include "core/triangle_bvh.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace fingersynth {
namespace {

// Closest point to p on segment [a, b].
inline Vec3 ClosestOnSegment(const Vec3& p, const Vec3& a, const Vec3& b) {
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return a + t * ab;
}

// Float bounds that contain the double value (rounded outward).
inline float Down(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) > x) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}
inline float Up(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}

constexpr double kInfinity = std::numeric_limits<double>::infinity();

inline double Gap(double x, float lo, float hi) {
  const double l = lo, h = hi;
  return x < l ? l - x : (x > h ? x - h : 0.0);
}

}  // namespace

Vec3 ClosestOnTriangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c, int* feature) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) {
    *feature = kCorner0;
    return a;
  }
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) {
    *feature = kCorner1;
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0 && d1 - d3 > 0) {
    *feature = kEdge0;
    return a + (d1 / (d1 - d3)) * ab;
  }
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) {
    *feature = kCorner2;
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0 && d2 - d6 > 0) {
    *feature = kEdge2;
    return a + (d2 / (d2 - d6)) * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0 && (d4 - d3) + (d5 - d6) > 0) {
    *feature = kEdge1;
    return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b);
  }
  const double sum = va + vb + vc;
  if (sum > 0 && std::isfinite(sum)) {
    *feature = kFace;
    return a + ab * (vb / sum) + ac * (vc / sum);
  }
  // Degenerate (collinear) triangle: closest of the edges.
  Vec3 best = ClosestOnSegment(p, a, b);
  double best_d2 = (p - best).squaredNorm();
  *feature = kEdge0;
  const Vec3 q1 = ClosestOnSegment(p, b, c);
  if ((p - q1).squaredNorm() < best_d2) {
    best = q1;
    best_d2 = (p - q1).squaredNorm();
    *feature = kEdge1;
  }
  const Vec3 q2 = ClosestOnSegment(p, c, a);
  if ((p - q2).squaredNorm() < best_d2) {
    best = q2;
    *feature = kEdge2;
  }
  return best;
}

TriangleBvh::TriangleBvh(const std::vector<Vec3>& vertices,
                         const std::vector<Eigen::Vector3i>& faces) {
  const int n = static_cast<int>(faces.size());
  if (n == 0) return;
  std::vector<Vec3> centroids(n);
  std::vector<int> ids(n);
  for (int f = 0; f < n; ++f) {
    centroids[f] = (vertices[faces[f][0]] + vertices[faces[f][1]] + vertices[faces[f][2]]) / 3.0;
    ids[f] = f;
  }
  nodes_.reserve(n / kLeafSize + 2);
  tris_.reserve(n);
  order_.reserve(n);
  // The root node's child 0 is the whole set (a node or, for few triangles, a leaf); child 1 is
  // absent.
  nodes_.emplace_back();
  nodes_[0].count[1] = -1;
  nodes_[0].child[1] = -1;
  for (int d = 0; d < 3; ++d) nodes_[0].lo[1][d] = nodes_[0].hi[1][d] = 0;
  BuildChild(0, 0, ids, 0, n, centroids, vertices, faces, 1);
  slot_.assign(n, -1);
  for (int s = 0; s < n; ++s) slot_[order_[s]] = s;
}

void TriangleBvh::BuildChild(int parent, int which, std::vector<int>& ids, int begin, int end,
                             const std::vector<Vec3>& centroids, const std::vector<Vec3>& vertices,
                             const std::vector<Eigen::Vector3i>& faces, int level) {
  depth_ = std::max(depth_, level);
  Eigen::AlignedBox3d box, cbox;
  box.setEmpty();
  cbox.setEmpty();
  for (int i = begin; i < end; ++i) {
    const Eigen::Vector3i& f = faces[ids[i]];
    for (int k = 0; k < 3; ++k) box.extend(vertices[f[k]]);
    cbox.extend(centroids[ids[i]]);
  }
  for (int d = 0; d < 3; ++d) {
    nodes_[parent].lo[which][d] = Down(box.min()[d]);
    nodes_[parent].hi[which][d] = Up(box.max()[d]);
  }
  const Vec3 extent = cbox.sizes();
  int axis = 0;
  if (extent[1] > extent[axis]) axis = 1;
  if (extent[2] > extent[axis]) axis = 2;
  // A leaf when small enough, or when every centroid coincides (no split separates them; they
  // still all get tested).
  if (end - begin <= kLeafSize || !(extent[axis] > 0)) {
    nodes_[parent].child[which] = static_cast<std::int32_t>(tris_.size());
    nodes_[parent].count[which] = end - begin;
    for (int i = begin; i < end; ++i) {
      const Eigen::Vector3i& f = faces[ids[i]];
      tris_.push_back({vertices[f[0]], vertices[f[1]], vertices[f[2]]});
      order_.push_back(ids[i]);
    }
    return;
  }
  const int index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  nodes_[parent].child[which] = index;
  nodes_[parent].count[which] = 0;
  const int mid = begin + (end - begin) / 2;
  std::nth_element(ids.begin() + begin, ids.begin() + mid, ids.begin() + end, [&](int x, int y) {
    const double cx = centroids[x][axis], cy = centroids[y][axis];
    return cx < cy || (cx == cy && x < y);
  });
  BuildChild(index, 0, ids, begin, mid, centroids, vertices, faces, level + 1);
  BuildChild(index, 1, ids, mid, end, centroids, vertices, faces, level + 1);
}

inline void TriangleBvh::TestTriangle(int slot, const Vec3& p, ClosestFace* best) const {
  const Tri& t = tris_[slot];
  int feature = kFace;
  const Vec3 q = ClosestOnTriangle(p, t.a, t.b, t.c, &feature);
  const double d2 = (p - q).squaredNorm();
  if (d2 < best->squared_distance) {
    best->squared_distance = d2;
    best->face = order_[slot];
    best->feature = feature;
    best->point = q;
  }
}

ClosestFace TriangleBvh::Closest(const Vec3& p, int hint_face) const {
  ClosestFace best;
  best.squared_distance = std::numeric_limits<double>::infinity();
  if (nodes_.empty() || !p.allFinite()) {
    best.squared_distance = std::numeric_limits<double>::quiet_NaN();
    best.point = Vec3::Constant(std::numeric_limits<double>::quiet_NaN());
    return best;
  }
  int hint_slot = -1;
  if (hint_face >= 0 && hint_face < num_faces()) {
    hint_slot = slot_[hint_face];
    TestTriangle(hint_slot, p, &best);
  }
  auto box_d2 = [&p](const Node& node, int i) {
    const double dx = Gap(p.x(), node.lo[i][0], node.hi[i][0]);
    const double dy = Gap(p.y(), node.lo[i][1], node.hi[i][1]);
    const double dz = Gap(p.z(), node.lo[i][2], node.hi[i][2]);
    return dx * dx + dy * dy + dz * dz;
  };
  auto test_leaf = [&](int first, int count) {
    for (int s = first; s < first + count; ++s) {
      if (s != hint_slot) TestTriangle(s, p, &best);
    }
  };
  // Depth-first, nearest child first. Median splits bound the depth by ~log2(n) + 1 and the stack
  // holds at most one entry per level, so it cannot overflow for any mesh that fits in memory.
  constexpr int kStack = 96;
  struct Entry {
    std::int32_t node;
    double d2;
  };
  Entry stack[kStack];
  int top = 0;
  stack[top++] = {0, 0.0};
  while (top > 0) {
    const Entry e = stack[--top];
    if (!(e.d2 < best.squared_distance)) continue;
    const Node& node = nodes_[e.node];
    const double d0 = node.count[0] >= 0 ? box_d2(node, 0) : kInfinity;
    const double d1 = node.count[1] >= 0 ? box_d2(node, 1) : kInfinity;
    const int near = d0 <= d1 ? 0 : 1, far = 1 - near;
    const double dn = near == 0 ? d0 : d1, df = near == 0 ? d1 : d0;
    // Leaves now, nearest first; inner children onto the stack, the nearer on top.
    if (node.count[near] > 0 && dn < best.squared_distance)
      test_leaf(node.child[near], node.count[near]);
    if (node.count[far] > 0 && df < best.squared_distance)
      test_leaf(node.child[far], node.count[far]);
    if (node.count[far] == 0 && df < best.squared_distance) stack[top++] = {node.child[far], df};
    if (node.count[near] == 0 && dn < best.squared_distance) stack[top++] = {node.child[near], dn};
  }
  return best;
}

}  // namespace fingersynth
