// MeshGeometry: closest points on our own BVH, inside tests over a CGAL AABB tree. One of the two
// translation units that include CGAL.
//
// - Closest point: core/triangle_bvh.h (float boxes rounded outward, nearest child first, a hint
//   face tested first). Its closest-point-on-triangle test also says which feature (face, edge or
//   vertex) is closest, so that its angle-weighted pseudo-normal (Baerentzen & Aanaes 2005) can be
//   used. It replaced closest-child-first traversal traits over CGAL's tree (the same-run
//   comparison is in docs/performance.md).
// - Inside test (closed meshes): the crossings of a segment from the point to outside the bounding
//   box, with exact predicates (Epick orientation). They are counted as a winding number when every
//   edge is used once in each direction (so overlapping closed parts, as in a convex decomposition,
//   count as inside), else by parity. A segment through an edge or a vertex is detected exactly and
//   retried in another direction; after 8 degenerate tries the pseudo-normal decides.
#include "core/geometry.h"

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Intersections_3/Bbox_3_Segment_3.h>
#include <CGAL/Intersections_3/Segment_3_Triangle_3.h>

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <new>
#include <utility>
#include <vector>

#include "core/triangle_bvh.h"

namespace fingersynth {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Segment = Kernel::Segment_3;
using Triangle = Kernel::Triangle_3;
using TriangleIterator = std::vector<Triangle>::const_iterator;
using Primitive = CGAL::AABB_triangle_primitive<Kernel, TriangleIterator>;
using Traits = CGAL::AABB_traits<Kernel, Primitive>;
using Tree = CGAL::AABB_tree<Traits>;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// The box of the vertices the faces use.
Eigen::AlignedBox3d FaceBounds(const TriangleMesh& mesh) {
  Eigen::AlignedBox3d box;
  box.setEmpty();
  for (const Eigen::Vector3i& f : mesh.faces) {
    box.extend(mesh.vertices[f[0]]);
    box.extend(mesh.vertices[f[1]]);
    box.extend(mesh.vertices[f[2]]);
  }
  return box;
}

enum class Side { kOutside, kInside, kOnSurface, kUnknown };

}  // namespace

struct MeshGeometry::Impl {
  std::vector<Triangle> triangles;
  std::vector<Vec3> face_normals;    // unit (zero for a zero-area face)
  std::vector<Vec3> edge_normals;    // 3 per face, edge k from corner k to corner k+1
  std::vector<Vec3> vertex_normals;  // angle-weighted, unit
  Tree tree;                         // CGAL's, for the exact inside test (Parity)
  TriangleBvh bvh;                   // closest points
  Eigen::AlignedBox3d box;
  double diagonal = 0;
  bool closed = false;
  // Every edge of a closed mesh is used once in each direction: the winding number is meaningful.
  bool consistently_oriented = false;

  const Vec3& PseudoNormal(int face, int feature, const TriangleMesh& mesh) const {
    if (feature == kFace) return face_normals[face];
    if (feature <= kEdge2) return edge_normals[3 * face + (feature - kEdge0)];
    return vertex_normals[mesh.faces[face][feature - kCorner0]];
  }

  // Counts the crossings of segment [o, d] with the triangles, exactly; flags a segment through an
  // edge or a vertex (degenerate: retry) and an origin lying on a triangle.
  struct ParityTraits {
    Point o, d;
    int crossings = 0;
    int winding = 0;  // crossings counted with the sign of the face's orientation
    bool degenerate = false;
    bool on_surface = false;

    bool go_further() const { return !degenerate && !on_surface; }
    template <class Query>
    void intersection(const Query& segment, const Primitive& primitive) {
      const Triangle& t = *primitive.id();
      const Point &a = t[0], &b = t[1], &c = t[2];
      const CGAL::Orientation so = CGAL::orientation(a, b, c, o);
      const CGAL::Orientation sd = CGAL::orientation(a, b, c, d);
      if (so == sd && so != CGAL::COPLANAR) return;  // both ends on the same side of the plane
      if (so == CGAL::COPLANAR && sd == CGAL::COPLANAR) {
        // The segment lies in the triangle's plane (or the triangle has no area).
        if (!CGAL::collinear(a, b, c) && CGAL::do_intersect(segment, t)) degenerate = true;
        return;
      }
      const CGAL::Orientation e0 = CGAL::orientation(o, d, a, b);
      const CGAL::Orientation e1 = CGAL::orientation(o, d, b, c);
      const CGAL::Orientation e2 = CGAL::orientation(o, d, c, a);
      const bool any_positive =
          e0 == CGAL::POSITIVE || e1 == CGAL::POSITIVE || e2 == CGAL::POSITIVE;
      const bool any_negative =
          e0 == CGAL::NEGATIVE || e1 == CGAL::NEGATIVE || e2 == CGAL::NEGATIVE;
      if (any_positive && any_negative) return;  // the line misses the triangle
      // The line meets the closed triangle.
      if (so == CGAL::COPLANAR) {
        on_surface = true;  // ... at the origin
        return;
      }
      if (sd == CGAL::COPLANAR || e0 == CGAL::COPLANAR || e1 == CGAL::COPLANAR ||
          e2 == CGAL::COPLANAR) {
        degenerate = true;  // through an edge or a vertex
        return;
      }
      ++crossings;
      winding += so == CGAL::POSITIVE ? 1 : -1;
    }
    template <class Query, class Node>
    bool do_intersect(const Query& segment, const Node& node) const {
      return CGAL::do_intersect(segment, node.bbox());
    }
  };

  // `hint_face` (if ≥ 0) is tested first: a nearby face (e.g. the previous query's along a capsule
  // axis) makes the traversal prune from the start. The result does not depend on it.
  SurfacePoint Closest(const Vec3& p, const TriangleMesh& mesh, int hint_face) const {
    const ClosestFace c = bvh.Closest(p, hint_face);
    SurfacePoint out;
    out.face = c.face;
    out.closest = c.point;
    out.signed_distance = std::sqrt(c.squared_distance);
    if (c.face >= 0) out.normal = PseudoNormal(c.face, c.feature, mesh);
    return out;
  }

  // Closest point, pseudo-normal and sign (MeshGeometry::Query with an optional hint face).
  // `known_side` (kUnknown unless the caller knows it, e.g. from a distance-grid value farther from
  // zero than the grid's error bound) skips the exact inside test.
  SurfacePoint Query(const Vec3& p, const TriangleMesh& mesh, int hint_face,
                     Side known_side = Side::kUnknown) const;

  // The side of p that a distance-grid value v settles (kUnknown when it does not): on a closed
  // mesh the signed distance is 1-Lipschitz, so a value farther from zero than the grid's error
  // bound has the exact value's sign. An open mesh's sign comes from the nearest face's normal and
  // jumps across the shadow of its boundary (the grid refuses most cells across the jump, but the
  // bound is not proved there), so the grid never settles it.
  Side GridSettledSide(const DistanceGrid* grid, bool looked_up, double v) const {
    if (!closed || grid == nullptr || !looked_up || std::abs(v) <= grid->error_bound())
      return Side::kUnknown;
    return v < 0 ? Side::kInside : Side::kOutside;
  }

  // Exact inside test for a closed mesh: crossings of a segment to outside the box, counted as a
  // winding number (nonzero = inside) when the mesh is consistently oriented, else by parity.
  Side Parity(const Vec3& p) const {
    for (int i = 0; i < 3; ++i) {
      if (!(p[i] >= box.min()[i] && p[i] <= box.max()[i])) return Side::kOutside;
    }
    // Leave the box through its nearest faces first (short segments visit few nodes), tilted by
    // generic amounts so that the segment does not run along the mesh's edges.
    std::array<std::pair<double, int>, 6> exits;
    for (int i = 0; i < 3; ++i) {
      exits[2 * i] = {box.max()[i] - p[i], 2 * i};
      exits[2 * i + 1] = {p[i] - box.min()[i], 2 * i + 1};
    }
    std::sort(exits.begin(), exits.end());
    static constexpr std::array<std::array<double, 2>, 8> kTilt = {{{0.1234567, 0.0765432},
                                                                    {-0.0917263, 0.1382711},
                                                                    {0.1731205, -0.1119137},
                                                                    {-0.1543322, -0.0528814},
                                                                    {0.0613387, 0.2071139},
                                                                    {0.2250613, 0.1834201},
                                                                    {-0.2117931, 0.0981522},
                                                                    {0.0388147, -0.2313371}}};
    const double margin = 1e-3 * diagonal + 1e-9;
    try {
      for (int attempt = 0; attempt < 8; ++attempt) {
        const int exit = exits[attempt % 6].second;
        const int axis = exit / 2;
        Vec3 dir;
        dir[axis] = (exit % 2 == 0) ? 1.0 : -1.0;
        dir[(axis + 1) % 3] = kTilt[attempt][0];
        dir[(axis + 2) % 3] = kTilt[attempt][1];
        const double length = exits[attempt % 6].first + margin;
        const Vec3 end = p + length * dir;
        ParityTraits traits{Point(p.x(), p.y(), p.z()), Point(end.x(), end.y(), end.z())};
        const Segment segment(traits.o, traits.d);
        tree.traversal(segment, traits);
        if (traits.on_surface) return Side::kOnSurface;
        if (traits.degenerate) continue;
        const bool inside = consistently_oriented ? traits.winding != 0 : traits.crossings % 2 == 1;
        return inside ? Side::kInside : Side::kOutside;
      }
    } catch (const std::exception&) {
      // Fall through to the pseudo-normal sign.
    }
    return Side::kUnknown;
  }
};

MeshGeometry::MeshGeometry(TriangleMesh mesh)
    : ColliderGeometry(FaceBounds(mesh)), mesh_(std::move(mesh)), impl_(std::make_unique<Impl>()) {
  Impl& impl = *impl_;
  const std::vector<Vec3>& v = mesh_.vertices;
  const std::vector<Eigen::Vector3i>& faces = mesh_.faces;
  const size_t nf = faces.size();
  impl.closed = mesh_.closed();
  impl.triangles.reserve(nf);
  impl.face_normals.resize(nf);
  for (size_t f = 0; f < nf; ++f) {
    const Vec3 &a = v[faces[f][0]], &b = v[faces[f][1]], &c = v[faces[f][2]];
    impl.triangles.emplace_back(Point(a.x(), a.y(), a.z()), Point(b.x(), b.y(), b.z()),
                                Point(c.x(), c.y(), c.z()));
    const Vec3 n = (b - a).cross(c - a);
    const double len = n.norm();
    impl.face_normals[f] = len > 0 ? Vec3(n / len) : Vec3::Zero();
  }
  impl.box = bounds();
  impl.diagonal = bounds().diagonal().norm();

  // Edge pseudo-normals: the (equal-angle) sum of the incident faces' normals.
  std::vector<std::pair<std::uint64_t, std::uint32_t>> edges;
  edges.reserve(3 * nf);
  for (size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      const auto i = static_cast<std::uint32_t>(faces[f][k]);
      const auto j = static_cast<std::uint32_t>(faces[f][(k + 1) % 3]);
      edges.emplace_back((std::uint64_t{std::min(i, j)} << 32) | std::max(i, j),
                         static_cast<std::uint32_t>(3 * f + k));
    }
  }
  std::sort(edges.begin(), edges.end());
  impl.edge_normals.resize(3 * nf);
  impl.consistently_oriented = impl.closed;
  for (size_t i = 0; i < edges.size();) {
    if (impl.closed && i + 1 < edges.size()) {
      // The two uses of an edge of a closed mesh must run in opposite directions.
      auto forward = [&](size_t e) {
        const std::uint32_t f = edges[e].second / 3, k = edges[e].second % 3;
        return faces[f][k] < faces[f][(k + 1) % 3];
      };
      if (forward(i) == forward(i + 1)) impl.consistently_oriented = false;
    }
    size_t j = i;
    Vec3 sum = Vec3::Zero();
    while (j < edges.size() && edges[j].first == edges[i].first)
      sum += impl.face_normals[edges[j++].second / 3];
    const double len = sum.norm();
    for (size_t k = i; k < j; ++k) {
      impl.edge_normals[edges[k].second] =
          len > 1e-12 ? Vec3(sum / len) : impl.face_normals[edges[k].second / 3];
    }
    i = j;
  }
  // Vertex pseudo-normals: incident face normals weighted by the face's angle at the vertex.
  impl.vertex_normals.assign(v.size(), Vec3::Zero());
  for (size_t f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      const Vec3& p = v[faces[f][k]];
      const Vec3 e1 = v[faces[f][(k + 1) % 3]] - p, e2 = v[faces[f][(k + 2) % 3]] - p;
      const double angle = std::atan2(e1.cross(e2).norm(), e1.dot(e2));
      impl.vertex_normals[faces[f][k]] += angle * impl.face_normals[f];
    }
  }
  for (Vec3& n : impl.vertex_normals) {
    const double len = n.norm();
    n = len > 1e-300 ? Vec3(n / len) : Vec3::UnitZ();
  }
  // A closed mesh oriented inward (negative volume) gets outward normals.
  if (impl.closed) {
    const Vec3 o = bounds().center();
    double volume6 = 0;
    for (const Eigen::Vector3i& f : faces) {
      volume6 += (v[f[0]] - o).dot((v[f[1]] - o).cross(v[f[2]] - o));
    }
    if (volume6 < 0) {
      for (Vec3& n : impl.face_normals) n = -n;
      for (Vec3& n : impl.edge_normals) n = -n;
      for (Vec3& n : impl.vertex_normals) n = -n;
    }
  }
  impl.bvh = TriangleBvh(v, faces);
  impl.tree.insert(impl.triangles.cbegin(), impl.triangles.cend());
  impl.tree.build();
}

MeshGeometry::~MeshGeometry() = default;

absl::StatusOr<std::shared_ptr<const MeshGeometry>> MeshGeometry::Build(
    TriangleMesh mesh, const GeometryOptions& geometry_options) {
  const std::string name = mesh.source.empty() ? std::string("<mesh>") : mesh.source;
  if (mesh.faces.empty())
    return absl::InvalidArgumentError(absl::StrCat(name, ": mesh has no faces"));
  // Re-validate and recompute the edge statistics (the mesh may not come from a loader). Only
  // repeated indices are dropped here; the loader's degenerate-area threshold has already been
  // applied.
  MeshLoadOptions options;
  options.degenerate_area_m2 = 0;
  options.max_vertices = INT_MAX;
  options.max_faces = INT_MAX;
  const int dropped_before = mesh.dropped_degenerate_faces;
  FS_RETURN_IF_ERROR(FinalizeMesh(&mesh, options));
  mesh.dropped_degenerate_faces += dropped_before;
  if (geometry_options.distance_grid) {
    FS_RETURN_IF_ERROR(WithContext(geometry_options.grid.Validate(), name));
  }
  const std::function<bool()>& cancelled = geometry_options.cancelled;
  auto stopped = [&] {
    return absl::CancelledError(absl::StrCat(name, ": mesh preparation cancelled"));
  };
  if (cancelled && cancelled()) return stopped();
  try {
    std::unique_ptr<MeshGeometry> g(new MeshGeometry(std::move(mesh)));
    if (cancelled && cancelled()) return stopped();
    if (geometry_options.distance_grid) {
      const MeshGeometry* raw = g.get();
      // Each corner starts from the previous corner's closest face, and a closed mesh's corner
      // whose sign a neighbour settles skips the inside test (the values are the exact ones).
      g->grid_ = DistanceGrid::Build(
          [raw](const Vec3& p, GridSample* sample) {
            const Side side = !raw->impl_->closed || sample->known_sign == 0 ? Side::kUnknown
                              : sample->known_sign > 0                       ? Side::kOutside
                                                                             : Side::kInside;
            const SurfacePoint sp = raw->impl_->Query(p, raw->mesh_, sample->hint, side);
            sample->hint = sp.face;
            return sp.signed_distance;
          },
          g->bounds(), geometry_options.grid, cancelled);
      if (g->grid_ == nullptr) return stopped();
    }
    return std::shared_ptr<const MeshGeometry>(std::move(g));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        absl::StrCat(name, ": out of memory building the AABB tree"));
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(name, ": building the AABB tree failed: ", e.what()));
  }
}

size_t MeshGeometry::ApproxBytes() const {
  size_t bytes = mesh_.vertices.size() * sizeof(Vec3) +
                 mesh_.faces.size() * sizeof(Eigen::Vector3i) +
                 mesh_.faces.size() * kTreeBytesPerFace;
  if (grid_ != nullptr) bytes += static_cast<size_t>(grid_->num_points()) * 5;
  return bytes;
}

SurfacePoint MeshGeometry::Impl::Query(const Vec3& p, const TriangleMesh& mesh, int hint_face,
                                       Side known_side) const {
  if (!p.allFinite()) {
    SurfacePoint out;
    out.signed_distance = kNaN;
    out.closest = Vec3::Constant(kNaN);
    return out;
  }
  SurfacePoint out = Closest(p, mesh, hint_face);
  bool inside = false;
  Side side = known_side;
  if (closed && side == Side::kUnknown) side = Parity(p);
  if (side == Side::kUnknown) {
    inside = (p - out.closest).dot(out.normal) < 0;
  } else {
    inside = side != Side::kOutside;
  }
  if (inside) out.signed_distance = -out.signed_distance;
  return out;
}

SurfacePoint MeshGeometry::Query(const Vec3& p) const {
  // Where the grid settles the sign, the exact inside test is skipped.
  double v = 0;
  const bool looked_up = grid_ != nullptr && grid_->Lookup(p, &v);
  return impl_->Query(p, mesh_, -1, impl_->GridSettledSide(grid_.get(), looked_up, v));
}

bool MeshGeometry::Inside(const Vec3& p) const {
  if (!p.allFinite()) return false;
  if (impl_->closed) {
    const Side side = impl_->Parity(p);
    if (side != Side::kUnknown) return side != Side::kOutside;
  }
  return Query(p).signed_distance < 0;
}

// Valid input, not culled (ColliderGeometry::Capsule).
CapsulePenetration MeshGeometry::CapsuleNear(const Vec3& a, const Vec3& b, double radius,
                                             const CapsuleQueryOptions& options) const {
  CapsulePenetration out;
  const Vec3 axis = b - a;
  const bool point = axis.squaredNorm() == 0;
  const int samples = point ? 1 : std::clamp(options.samples, 2, 1000);
  const int refine_steps = point ? 0 : std::clamp(options.refine_steps, 0, 200);

  // Signed distance at an axis point: the grid far from the capsule's surface, else exact.
  const DistanceGrid* grid = grid_.get();
  const double band = grid != nullptr ? grid->error_bound() : 0.0;
  int hint = -1;
  auto sample = [&](const Vec3& p, SurfacePoint* sp) {
    double v = 0;
    const bool looked_up = grid != nullptr && grid->Lookup(p, &v);
    if (looked_up && (options.approximate || std::abs(v - radius) > band)) {
      sp->signed_distance = v;
      sp->face = -1;
      return;
    }
    *sp = impl_->Query(p, mesh_, hint, impl_->GridSettledSide(grid, looked_up, v));
    if (sp->face >= 0) hint = sp->face;
  };
  SurfacePoint best, trial;
  double best_s = 0, best_sd = kInf;
  int best_i = 0;
  for (int i = 0; i < samples; ++i) {
    const double s = samples == 1 ? 0.0 : static_cast<double>(i) / (samples - 1);
    sample(a + s * axis, &trial);
    if (trial.signed_distance < best_sd) {
      best_sd = trial.signed_distance;
      best = trial;
      best_s = s;
      best_i = i;
    }
  }
  // Golden-section refinement in the bracket [lo, hi] around the best sample (mid is always the
  // best point seen in the bracket): probe the larger side, keep the better point.
  constexpr double kGolden = 0.38196601125010515;  // 2 - φ
  const double step = samples > 1 ? 1.0 / (samples - 1) : 0.0;
  double lo = best_i > 0 ? best_s - step : best_s;
  double hi = best_i < samples - 1 ? best_s + step : best_s;
  double mid = best_s;
  for (int k = 0; k < refine_steps; ++k) {
    const double right = hi - mid, left = mid - lo;
    if (right <= 1e-12 && left <= 1e-12) break;
    const double x = right >= left ? mid + kGolden * right : mid - kGolden * left;
    sample(a + x * axis, &trial);
    if (trial.signed_distance < best_sd) {
      (x > mid ? lo : hi) = mid;
      mid = x;
      best_sd = trial.signed_distance;
      best = trial;
    } else {
      (x > mid ? hi : lo) = x;
    }
  }
  if (best.face < 0 && best_sd < radius && !options.approximate) {
    // A penetration found on the grid: the depth, closest point and normal come from the tree.
    double v = 0;
    const bool looked_up = grid != nullptr && grid->Lookup(a + mid * axis, &v);
    best = impl_->Query(a + mid * axis, mesh_, hint, impl_->GridSettledSide(grid, looked_up, v));
    best_sd = best.signed_distance;
  } else if (best.face < 0) {
    // Answered from the grid: the normal is the interpolant's normalized gradient and the closest
    // point lies that far back along it (both within the grid's error; UnitZ where it is flat).
    const Vec3 at = a + mid * axis;
    double v = 0;
    Vec3 g = Vec3::Zero();
    if (grid != nullptr && grid->Lookup(at, &v, &g) && g.squaredNorm() > 0) {
      best.normal = g.normalized();
      best.closest = at - best.signed_distance * best.normal;
    } else {
      best.closest = at;
      best.normal = Vec3::UnitZ();
    }
  }
  out.s = mid;
  out.axis_point = a + mid * axis;
  out.surface = best;
  out.clearance = best_sd - radius;
  out.depth = std::max(0.0, radius - best_sd);
  return out;
}

}  // namespace fingersynth
