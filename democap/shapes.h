// Procedural collider meshes for the demo capture generator: boxes, cans, cups, bottles, mugs,
// spheres and ellipsoids, built deterministically from a few sizes.
//
// Why: the demo capture (a synthetic, reproducible stand-in for a real capture) needs objects with
// known geometry, so that contacts and penetrations can be checked against analytic truth. Every
// mesh is a CLOSED, manifold surface (every edge shared by exactly two triangles) with all faces
// counter-clockwise seen from outside (positive SignedVolume), so MeshGeometry's inside test is
// exact and its signed distance is negative inside the solid.
//
// Units and frames: all sizes are metres. Each mesh lives in its own local frame:
// - objects that stand on a table (Box, Cylinder, Cup, Bottle, Mug) have their origin at the CENTRE
// OF
//   THE BOTTOM FACE, +z up, so the object occupies z in [0, height] and a pose "standing on the
//   table at point p" is just the translation p;
// - Sphere and Ellipsoid have their origin at the centre (they are used for a head and a palm
// slab);
// - solids of revolution (Lathe and everything built on it) have +z as the axis; ring vertices
// start at
//   angle 0 on +x and go counter-clockwise seen from +z, i.e. vertices lie ON the nominal circle
//   and the faceted surface is the inscribed polygon (a little inside the nominal surface).
//
// Parameters are validated: non-finite or non-positive sizes, walls as thick as the radius, fewer
// than 3 segments, and so on give InvalidArgumentError naming the shape and the parameter.
// Tessellation is bounded (at most kMaxSegments around, kMaxSubdivisions for spheres, 5 000 000
// vertices in all).
#pragma once

#include <span>

#include "core/math.h"
#include "core/mesh.h"
#include "core/status.h"

namespace fingersynth::democap {

inline constexpr int kMaxSegments = 16384;
inline constexpr int kMaxSubdivisions = 8;
// Gap left between a Mug's body and its handle's end caps, metres (see Mug).
inline constexpr double kMugHandleGap = 0.0005;

// Surface of revolution about +z of the polyline `profile_rz` (points (r, z): radius ≥ 0, height).
// The profile must start and end ON the axis (r == 0 exactly; these become the two poles, single
// vertices) and every other point must have r > 0. It must run counter-clockwise in the (r, z)
// half-plane, i.e. with the solid on its left — for example from the bottom pole outwards, up the
// outside, and back to the axis at the top — and together with the axis it must bound a simple
// polygon (no self-intersections, no repeated consecutive points). `segments` (≥ 3) vertices per
// ring; the seam shares its vertices (no duplicates). Result: a closed genus-0 mesh with 2 + (P −
// 2)·segments vertices for a profile of P points.
absl::StatusOr<TriangleMesh> Lathe(std::span<const Eigen::Vector2d> profile_rz, int segments);

// Axis-aligned box of the given edge lengths (all > 0): x in [−sx/2, sx/2], y in [−sy/2, sy/2],
// z in [0, sz]. 8 vertices, 12 triangles.
absl::StatusOr<TriangleMesh> Box(const Vec3& size);

// A can: solid cylinder of `radius` and `height` about +z, z in [0, height]. Lathe of
// (0,0) (r,0) (r,h) (0,h).
absl::StatusOr<TriangleMesh> Cylinder(double radius, double height, int segments);

// A hollow, open-top vessel as ONE closed surface (outer wall, bottom, rim, inner wall, inner
// bottom): the outer wall is a frustum from `bottom_radius` at z = 0 to `top_radius` at z =
// `height`; the inner wall is the outer wall offset inwards by `wall` measured perpendicular to the
// wall, so its radius at height z is r_out(z) − wall·L/height with L the slant length sqrt(height²
// + (top_radius − bottom_radius)²); the bottom is `wall` thick (inner bottom at z = wall) and the
// rim is the flat annulus at z = height. Lathe profile:
//   (0,0) (rb,0) (rt,h) (rt − wL/h, h) (rb + (rt − rb)·w/h − wL/h, w) (0, w).
// Requires all sizes > 0, wall < height, wall < both radii, and both inner radii > 0 (which a cup
// narrowing strongly towards the top can fail even then).
// The cavity is outside the solid: a point in it has positive signed distance.
absl::StatusOr<TriangleMesh> Cup(double bottom_radius, double top_radius, double height,
                                 double wall, int segments);

// A bottle: a cylindrical body of `body_radius`, a conical shoulder, a cylindrical neck of
// `neck_radius`, and a cap, total height `height`. Exactly (Lathe profile, with sh the shoulder
// height min(body_radius − neck_radius, (height − neck_height)/2), ch = 0.3·neck_height the cap
// height and rc = 1.15·neck_radius the cap radius):
//   (0,0) (R,0) (R, h − nh − sh) (rn, h − nh) (rn, h − ch) (rc, h − ch) (rc, h) (0, h).
// So the neck (with its cap) is the top `neck_height`, and the shoulder is at 45° unless that would
// leave less than half of the rest for the body. Requires all sizes > 0,
// neck_radius < body_radius and neck_height < height.
absl::StatusOr<TriangleMesh> Bottle(double body_radius, double height, double neck_radius,
                                    double neck_height, int segments);

// Icosphere of `radius` centred at the ORIGIN: the icosahedron with each triangle split into four
// `subdivisions` times (0..kMaxSubdivisions), vertices on the sphere. 20·4^s triangles.
absl::StatusOr<TriangleMesh> Sphere(double radius, int subdivisions);

// Ellipsoid with semi-axes `radii` (x, y, z; all > 0) centred at the ORIGIN: the unit icosphere
// scaled per axis (a head, a palm slab).
absl::StatusOr<TriangleMesh> Ellipsoid(const Vec3& radii, int subdivisions);

// A mug: Cup(radius, radius, height, wall, segments) plus a C-shaped handle on the +x side. The
// handle is a closed tube of radius `handle_tube_radius` swept along a half circle of (centre-line)
// radius `handle_radius` in the xz-plane, centred at (radius + kMugHandleGap, 0, height/2) and
// bulging towards +x, with flat circular end caps in the plane x = radius + kMugHandleGap facing
// the cup. Its cross-section has max(8, segments/4) sides, the arc max(8, segments/4) steps
// (rounded up to even, so there is a ring at z = height/2). The whole handle lies in x ≥ radius +
// kMugHandleGap, so the caps sit 0.5 mm outside the cup's outer wall.
//
// Why two DISJOINT closed components rather than a handle pushed into the wall: overlapping closed
// surfaces are not the surface of their union. Parity inside tests would count the overlap as
// outside (two crossings), and distances measured there would be to surface pieces buried in the
// other solid. Disjoint components keep the inside test (parity or winding) and the signed distance
// exact; a 0.5 mm gap is far narrower than any finger capsule, so for contact it behaves as
// attached. Requires the Cup's conditions (with top = bottom = radius), handle_tube_radius <
// handle_radius and handle_radius + handle_tube_radius ≤ height/2 (the handle fits within the mug's
// height).
absl::StatusOr<TriangleMesh> Mug(double radius, double height, double wall, double handle_radius,
                                 double handle_tube_radius, int segments);

// Volume enclosed by a closed mesh by the divergence theorem: Σ a·(b × c) / 6 over the triangles.
// Positive when faces are counter-clockwise from outside; only meaningful for closed meshes.
double SignedVolume(const TriangleMesh& mesh);

}  // namespace fingersynth::democap
