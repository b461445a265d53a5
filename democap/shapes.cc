#include "democap/shapes.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <utility>
#include <vector>

namespace fingersynth::democap {
namespace {

constexpr std::int64_t kMaxVertices = 5'000'000;

absl::Status Invalid(const char* shape, const std::string& message) {
  return absl::InvalidArgumentError(absl::StrCat(shape, ": ", message));
}

// A size parameter: finite and > 0 (NaN fails too).
absl::Status CheckPositive(const char* shape, const char* name, double value) {
  if (!std::isfinite(value) || !(value > 0)) {
    return Invalid(shape, absl::StrCat(name, " must be finite and > 0 (metres), got ", value));
  }
  return absl::OkStatus();
}

absl::Status CheckSegments(const char* shape, const char* name, int segments) {
  if (segments < 3 || segments > kMaxSegments) {
    return Invalid(shape,
                   absl::StrCat(name, " must be in [3, ", kMaxSegments, "], got ", segments));
  }
  return absl::OkStatus();
}

// Fills the edge statistics and checks the contract: closed and no degenerate faces (which only a
// shape far too small for its tessellation could produce).
absl::StatusOr<TriangleMesh> Finish(TriangleMesh mesh, const char* shape) {
  mesh.source = absl::StrCat("democap:", shape);
  FS_RETURN_IF_ERROR(FinalizeMesh(&mesh, MeshLoadOptions{}));
  if (mesh.dropped_degenerate_faces > 0 || !mesh.closed()) {
    return Invalid(shape,
                   absl::StrCat("too small for its tessellation (", mesh.dropped_degenerate_faces,
                                " degenerate faces, ", mesh.boundary_edges, " boundary edges)"));
  }
  return mesh;
}

double Cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Sign of the orientation of (a, b, c): +1 counter-clockwise, −1 clockwise, 0 collinear.
int Orientation(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
  const double d = Cross2(b - a, c - a);
  return (d > 0) - (d < 0);
}

// Whether p (collinear with a, b) lies on the closed segment [a, b].
bool OnSegment(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& p) {
  return std::min(a.x(), b.x()) <= p.x() && p.x() <= std::max(a.x(), b.x()) &&
         std::min(a.y(), b.y()) <= p.y() && p.y() <= std::max(a.y(), b.y());
}

// Whether the closed segments [a, b] and [c, d] share a point.
bool SegmentsTouch(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                   const Eigen::Vector2d& d) {
  const int o1 = Orientation(a, b, c), o2 = Orientation(a, b, d);
  const int o3 = Orientation(c, d, a), o4 = Orientation(c, d, b);
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;  // proper crossing
  return (o1 == 0 && OnSegment(a, b, c)) || (o2 == 0 && OnSegment(a, b, d)) ||
         (o3 == 0 && OnSegment(c, d, a)) || (o4 == 0 && OnSegment(c, d, b));
}

absl::Status ValidateProfile(std::span<const Eigen::Vector2d> p, int segments) {
  constexpr const char* kShape = "Lathe";
  FS_RETURN_IF_ERROR(CheckSegments(kShape, "segments", segments));
  const auto n = static_cast<std::int64_t>(p.size());
  if (n < 3) {
    return Invalid(kShape,
                   absl::StrCat("the profile needs at least 3 points (axis, ring, axis), got ", n));
  }
  if ((n - 2) * segments + 2 > kMaxVertices) {
    return Invalid(kShape, absl::StrCat("too many vertices: ", n - 2, " rings of ", segments,
                                        " exceed ", kMaxVertices));
  }
  for (std::int64_t i = 0; i < n; ++i) {
    if (!p[i].allFinite()) {
      return Invalid(kShape, absl::StrCat("profile point ", i, " is not finite"));
    }
    const bool end = i == 0 || i == n - 1;
    if (end && p[i].x() != 0) {
      return Invalid(kShape,
                     absl::StrCat("the profile must start and end on the axis (r = 0); point ", i,
                                  " has r = ", p[i].x()));
    }
    if (!end && !(p[i].x() > 0)) {
      return Invalid(kShape, absl::StrCat("profile point ", i,
                                          " must have r > 0 (only the two ends "
                                          "lie on the axis), got r = ",
                                          p[i].x()));
    }
    if (i > 0 && p[i] == p[i - 1]) {
      return Invalid(kShape, absl::StrCat("profile points ", i - 1, " and ", i, " coincide"));
    }
  }
  if (p[0].y() == p[n - 1].y()) {
    return Invalid(kShape, "the two ends of the profile (the poles) coincide");
  }
  // A simple polygon (with the closing axis segment, which only the end segments can touch, at the
  // poles): adjacent segments must not fold back, other pairs must not touch.
  for (std::int64_t i = 0; i + 2 < n; ++i) {
    const Eigen::Vector2d u = p[i + 1] - p[i], v = p[i + 2] - p[i + 1];
    if (Cross2(u, v) == 0 && u.dot(v) < 0) {
      return Invalid(kShape, absl::StrCat("the profile folds back on itself at point ", i + 1));
    }
  }
  for (std::int64_t i = 0; i + 1 < n; ++i) {
    for (std::int64_t k = i + 2; k + 1 < n; ++k) {
      if (SegmentsTouch(p[i], p[i + 1], p[k], p[k + 1])) {
        return Invalid(kShape, absl::StrCat("the profile intersects itself (segments ", i, "-",
                                            i + 1, " and ", k, "-", k + 1, ")"));
      }
    }
  }
  double twice_area = 0;  // shoelace over the closed polygon; the axis segment adds r = 0 terms
  for (std::int64_t i = 0; i + 1 < n; ++i) twice_area += Cross2(p[i], p[i + 1]);
  if (!(twice_area > 0)) {
    return Invalid(kShape,
                   "the profile must run counter-clockwise in the (r, z) plane (solid on its left: "
                   "from the bottom pole outwards and up to the top pole)");
  }
  return absl::OkStatus();
}

// The icosphere of radius 1 (see Sphere).
std::pair<std::vector<Vec3>, std::vector<Eigen::Vector3i>> UnitIcosphere(int subdivisions) {
  const double t = (1 + std::sqrt(5.0)) / 2;
  std::vector<Vec3> v = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                         {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  for (Vec3& q : v) q.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                    {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                    {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                    {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoints;
    auto mid = [&](int a, int b) {
      const std::pair<int, int> key(std::min(a, b), std::max(a, b));
      if (const auto it = midpoints.find(key); it != midpoints.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      return midpoints[key] = static_cast<int>(v.size()) - 1;
    };
    std::vector<Eigen::Vector3i> next;
    next.reserve(f.size() * 4);
    for (const Eigen::Vector3i& tri : f) {
      const int ab = mid(tri[0], tri[1]), bc = mid(tri[1], tri[2]), ca = mid(tri[2], tri[0]);
      next.emplace_back(tri[0], ab, ca);
      next.emplace_back(tri[1], bc, ab);
      next.emplace_back(tri[2], ca, bc);
      next.emplace_back(ab, bc, ca);
    }
    f = std::move(next);
  }
  return {std::move(v), std::move(f)};
}

// Cup without the final checks, for Mug.
absl::Status ValidateCup(const char* shape, double bottom_radius, double top_radius, double height,
                         double wall, int segments, double* inner_bottom, double* inner_top) {
  FS_RETURN_IF_ERROR(CheckPositive(shape, "bottom_radius", bottom_radius));
  FS_RETURN_IF_ERROR(CheckPositive(shape, "top_radius", top_radius));
  FS_RETURN_IF_ERROR(CheckPositive(shape, "height", height));
  FS_RETURN_IF_ERROR(CheckPositive(shape, "wall", wall));
  FS_RETURN_IF_ERROR(CheckSegments(shape, "segments", segments));
  if (!(wall < height)) {
    return Invalid(shape, absl::StrCat("wall (", wall,
                                       " m, also the bottom's thickness) must be "
                                       "less than height (",
                                       height, " m)"));
  }
  if (!(wall < bottom_radius) || !(wall < top_radius)) {
    return Invalid(shape, absl::StrCat("wall (", wall, " m) must be less than bottom_radius (",
                                       bottom_radius, " m) and top_radius (", top_radius, " m)"));
  }
  const double slant = std::hypot(height, top_radius - bottom_radius);
  const double inset = wall * slant / height;  // horizontal wall thickness
  *inner_top = top_radius - inset;
  *inner_bottom = bottom_radius + (top_radius - bottom_radius) * wall / height - inset;
  if (!(*inner_top > 0) || !(*inner_bottom > 0)) {
    return Invalid(shape, absl::StrCat("wall (", wall, " m) is too thick for the radii (bottom ",
                                       bottom_radius, " m, top ", top_radius,
                                       " m): the cavity's radius would be ",
                                       std::min(*inner_top, *inner_bottom), " m"));
  }
  return absl::OkStatus();
}

// Vertices and faces of a lathe whose profile has been validated.
TriangleMesh LatheUnchecked(std::span<const Eigen::Vector2d> p, int segments) {
  const int n = segments;
  const int rings = static_cast<int>(p.size()) - 2;
  std::vector<double> cos_a(n), sin_a(n);
  for (int j = 0; j < n; ++j) {
    const double a = 2 * kPi * j / n;
    cos_a[j] = j == 0 ? 1.0 : std::cos(a);
    sin_a[j] = j == 0 ? 0.0 : std::sin(a);
  }
  TriangleMesh mesh;
  mesh.vertices.reserve(static_cast<size_t>(rings) * n + 2);
  mesh.vertices.emplace_back(0, 0, p.front().y());
  for (int k = 1; k <= rings; ++k) {
    for (int j = 0; j < n; ++j) {
      mesh.vertices.emplace_back(p[k].x() * cos_a[j], p[k].x() * sin_a[j], p[k].y());
    }
  }
  mesh.vertices.emplace_back(0, 0, p.back().y());
  const int top = static_cast<int>(mesh.vertices.size()) - 1;
  auto ring = [n](int k, int j) { return 1 + (k - 1) * n + (j % n); };
  mesh.faces.reserve(static_cast<size_t>(2) * n * rings);
  for (int j = 0; j < n; ++j) mesh.faces.emplace_back(0, ring(1, j + 1), ring(1, j));
  for (int k = 1; k < rings; ++k) {
    for (int j = 0; j < n; ++j) {
      const int a = ring(k, j), b = ring(k, j + 1), c = ring(k + 1, j + 1), d = ring(k + 1, j);
      mesh.faces.emplace_back(a, b, c);
      mesh.faces.emplace_back(a, c, d);
    }
  }
  for (int j = 0; j < n; ++j) mesh.faces.emplace_back(ring(rings, j), ring(rings, j + 1), top);
  return mesh;
}

}  // namespace

absl::StatusOr<TriangleMesh> Lathe(std::span<const Eigen::Vector2d> profile_rz, int segments) {
  FS_RETURN_IF_ERROR(ValidateProfile(profile_rz, segments));
  return Finish(LatheUnchecked(profile_rz, segments), "lathe");
}

absl::StatusOr<TriangleMesh> Box(const Vec3& size) {
  FS_RETURN_IF_ERROR(CheckPositive("Box", "size.x", size.x()));
  FS_RETURN_IF_ERROR(CheckPositive("Box", "size.y", size.y()));
  FS_RETURN_IF_ERROR(CheckPositive("Box", "size.z", size.z()));
  const Vec3 lo(-size.x() / 2, -size.y() / 2, 0), hi(size.x() / 2, size.y() / 2, size.z());
  TriangleMesh mesh;
  for (int i = 0; i < 8; ++i) {
    mesh.vertices.emplace_back((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(),
                               (i & 4) ? hi.z() : lo.z());
  }
  // Sides −x, +x, −y, +y, −z, +z as quads, counter-clockwise from outside.
  constexpr int kQuads[6][4] = {{0, 4, 6, 2}, {1, 3, 7, 5}, {0, 1, 5, 4},
                                {2, 6, 7, 3}, {0, 2, 3, 1}, {4, 5, 7, 6}};
  for (const auto& q : kQuads) {
    mesh.faces.emplace_back(q[0], q[1], q[2]);
    mesh.faces.emplace_back(q[0], q[2], q[3]);
  }
  return Finish(std::move(mesh), "box");
}

absl::StatusOr<TriangleMesh> Cylinder(double radius, double height, int segments) {
  FS_RETURN_IF_ERROR(CheckPositive("Cylinder", "radius", radius));
  FS_RETURN_IF_ERROR(CheckPositive("Cylinder", "height", height));
  FS_RETURN_IF_ERROR(CheckSegments("Cylinder", "segments", segments));
  const std::array<Eigen::Vector2d, 4> profile = {Eigen::Vector2d(0, 0), Eigen::Vector2d(radius, 0),
                                                  Eigen::Vector2d(radius, height),
                                                  Eigen::Vector2d(0, height)};
  return Finish(LatheUnchecked(profile, segments), "cylinder");
}

absl::StatusOr<TriangleMesh> Cup(double bottom_radius, double top_radius, double height,
                                 double wall, int segments) {
  double inner_bottom = 0, inner_top = 0;
  FS_RETURN_IF_ERROR(ValidateCup("Cup", bottom_radius, top_radius, height, wall, segments,
                                 &inner_bottom, &inner_top));
  const std::array<Eigen::Vector2d, 6> profile = {Eigen::Vector2d(0, 0),
                                                  Eigen::Vector2d(bottom_radius, 0),
                                                  Eigen::Vector2d(top_radius, height),
                                                  Eigen::Vector2d(inner_top, height),
                                                  Eigen::Vector2d(inner_bottom, wall),
                                                  Eigen::Vector2d(0, wall)};
  // The validated sizes make this a simple counter-clockwise profile; checked anyway (cheap).
  FS_RETURN_IF_ERROR(WithContext(ValidateProfile(profile, segments), "Cup"));
  return Finish(LatheUnchecked(profile, segments), "cup");
}

absl::StatusOr<TriangleMesh> Bottle(double body_radius, double height, double neck_radius,
                                    double neck_height, int segments) {
  constexpr const char* kShape = "Bottle";
  FS_RETURN_IF_ERROR(CheckPositive(kShape, "body_radius", body_radius));
  FS_RETURN_IF_ERROR(CheckPositive(kShape, "height", height));
  FS_RETURN_IF_ERROR(CheckPositive(kShape, "neck_radius", neck_radius));
  FS_RETURN_IF_ERROR(CheckPositive(kShape, "neck_height", neck_height));
  FS_RETURN_IF_ERROR(CheckSegments(kShape, "segments", segments));
  if (!(neck_radius < body_radius)) {
    return Invalid(kShape, absl::StrCat("neck_radius (", neck_radius,
                                        " m) must be less than body_radius (", body_radius, " m)"));
  }
  if (!(neck_height < height)) {
    return Invalid(kShape, absl::StrCat("neck_height (", neck_height,
                                        " m) must be less than height (", height, " m)"));
  }
  const double shoulder = std::min(body_radius - neck_radius, (height - neck_height) / 2);
  const double cap_height = 0.3 * neck_height;
  const double cap_radius = 1.15 * neck_radius;
  const double neck_z = height - neck_height;
  const std::array<Eigen::Vector2d, 8> profile = {Eigen::Vector2d(0, 0),
                                                  Eigen::Vector2d(body_radius, 0),
                                                  Eigen::Vector2d(body_radius, neck_z - shoulder),
                                                  Eigen::Vector2d(neck_radius, neck_z),
                                                  Eigen::Vector2d(neck_radius, height - cap_height),
                                                  Eigen::Vector2d(cap_radius, height - cap_height),
                                                  Eigen::Vector2d(cap_radius, height),
                                                  Eigen::Vector2d(0, height)};
  FS_RETURN_IF_ERROR(WithContext(ValidateProfile(profile, segments), kShape));
  return Finish(LatheUnchecked(profile, segments), "bottle");
}

absl::StatusOr<TriangleMesh> Sphere(double radius, int subdivisions) {
  FS_RETURN_IF_ERROR(CheckPositive("Sphere", "radius", radius));
  if (subdivisions < 0 || subdivisions > kMaxSubdivisions) {
    return Invalid("Sphere", absl::StrCat("subdivisions must be in [0, ", kMaxSubdivisions,
                                          "], got ", subdivisions));
  }
  auto [v, f] = UnitIcosphere(subdivisions);
  TriangleMesh mesh;
  mesh.vertices.reserve(v.size());
  for (const Vec3& q : v) mesh.vertices.push_back(radius * q);
  mesh.faces = std::move(f);
  return Finish(std::move(mesh), "sphere");
}

absl::StatusOr<TriangleMesh> Ellipsoid(const Vec3& radii, int subdivisions) {
  FS_RETURN_IF_ERROR(CheckPositive("Ellipsoid", "radii.x", radii.x()));
  FS_RETURN_IF_ERROR(CheckPositive("Ellipsoid", "radii.y", radii.y()));
  FS_RETURN_IF_ERROR(CheckPositive("Ellipsoid", "radii.z", radii.z()));
  if (subdivisions < 0 || subdivisions > kMaxSubdivisions) {
    return Invalid("Ellipsoid", absl::StrCat("subdivisions must be in [0, ", kMaxSubdivisions,
                                             "], got ", subdivisions));
  }
  auto [v, f] = UnitIcosphere(subdivisions);
  TriangleMesh mesh;
  mesh.vertices.reserve(v.size());
  for (const Vec3& q : v) mesh.vertices.push_back(q.cwiseProduct(radii));
  mesh.faces = std::move(f);
  return Finish(std::move(mesh), "ellipsoid");
}

absl::StatusOr<TriangleMesh> Mug(double radius, double height, double wall, double handle_radius,
                                 double handle_tube_radius, int segments) {
  constexpr const char* kShape = "Mug";
  double inner_bottom = 0, inner_top = 0;
  FS_RETURN_IF_ERROR(
      ValidateCup(kShape, radius, radius, height, wall, segments, &inner_bottom, &inner_top));
  FS_RETURN_IF_ERROR(CheckPositive(kShape, "handle_radius", handle_radius));
  FS_RETURN_IF_ERROR(CheckPositive(kShape, "handle_tube_radius", handle_tube_radius));
  if (!(handle_tube_radius < handle_radius)) {
    return Invalid(kShape,
                   absl::StrCat("handle_tube_radius (", handle_tube_radius,
                                " m) must be less than handle_radius (", handle_radius, " m)"));
  }
  if (!(handle_radius + handle_tube_radius <= height / 2)) {
    return Invalid(kShape,
                   absl::StrCat("the handle (handle_radius + handle_tube_radius = ",
                                handle_radius + handle_tube_radius,
                                " m) must fit within half the height (", height / 2, " m)"));
  }
  const std::array<Eigen::Vector2d, 6> profile = {Eigen::Vector2d(0, 0),
                                                  Eigen::Vector2d(radius, 0),
                                                  Eigen::Vector2d(radius, height),
                                                  Eigen::Vector2d(inner_top, height),
                                                  Eigen::Vector2d(inner_bottom, wall),
                                                  Eigen::Vector2d(0, wall)};
  FS_RETURN_IF_ERROR(WithContext(ValidateProfile(profile, segments), kShape));
  TriangleMesh mesh = LatheUnchecked(profile, segments);

  // Handle: rings i = 0..m along p(t) = c + a (cos t, 0, sin t), t from −π/2 to π/2, each ring
  // p(t) + tube (cos φ N + sin φ B) with N = (cos t, 0, sin t), B = +y. (N, B, T) is right-handed
  // with T the direction of travel, so the faces follow Lathe's pattern (rings along +z there).
  const int sides = std::max(8, segments / 4);
  int steps = std::max(8, segments / 4);
  steps += steps % 2;
  const Vec3 centre(radius + kMugHandleGap, 0, height / 2);
  const double a = handle_radius, tube = handle_tube_radius;
  const int base = static_cast<int>(mesh.vertices.size());
  auto arc = [&](int i, double* c, double* s) {
    if (2 * i == steps) {
      *c = 1, *s = 0;
    } else if (i == 0 || i == steps) {
      *c = 0, *s = i == 0 ? -1 : 1;
    } else {
      const double t = -kPi / 2 + kPi * i / steps;
      *c = std::cos(t), *s = std::sin(t);
    }
  };
  double c0 = 0, s0 = 0;
  arc(0, &c0, &s0);
  mesh.vertices.push_back(centre + a * Vec3(c0, 0, s0));  // start cap centre
  for (int i = 0; i <= steps; ++i) {
    double ct = 0, st = 0;
    arc(i, &ct, &st);
    const Vec3 p = centre + a * Vec3(ct, 0, st), normal(ct, 0, st);
    for (int j = 0; j < sides; ++j) {
      const double phi = 2 * kPi * j / sides;
      const double cp = j == 0 ? 1.0 : std::cos(phi), sp = j == 0 ? 0.0 : std::sin(phi);
      mesh.vertices.push_back(p + tube * (cp * normal + sp * Vec3::UnitY()));
    }
  }
  double c1 = 0, s1 = 0;
  arc(steps, &c1, &s1);
  mesh.vertices.push_back(centre + a * Vec3(c1, 0, s1));  // end cap centre
  const int start = base, end = static_cast<int>(mesh.vertices.size()) - 1;
  auto ring = [&](int i, int j) { return base + 1 + i * sides + (j % sides); };
  for (int j = 0; j < sides; ++j) mesh.faces.emplace_back(start, ring(0, j + 1), ring(0, j));
  for (int i = 0; i < steps; ++i) {
    for (int j = 0; j < sides; ++j) {
      const int q0 = ring(i, j), q1 = ring(i, j + 1), q2 = ring(i + 1, j + 1), q3 = ring(i + 1, j);
      mesh.faces.emplace_back(q0, q1, q2);
      mesh.faces.emplace_back(q0, q2, q3);
    }
  }
  for (int j = 0; j < sides; ++j) mesh.faces.emplace_back(ring(steps, j), ring(steps, j + 1), end);
  return Finish(std::move(mesh), "mug");
}

double SignedVolume(const TriangleMesh& mesh) {
  double six_v = 0;
  for (const Eigen::Vector3i& f : mesh.faces) {
    six_v += mesh.vertices[f[0]].dot(mesh.vertices[f[1]].cross(mesh.vertices[f[2]]));
  }
  return six_v / 6;
}

}  // namespace fingersynth::democap
