// Triangle meshes read from OBJ, OFF, STL and PLY files.
//
// Loading is strict about what would corrupt geometry and tolerant of what real exports contain:
// - rejected with an error naming file and line (OBJ/OFF) or element: NaN/Inf coordinates and
//   coordinates beyond MeshLoadOptions::max_coordinate_m, face indices out of range, junk where
//   numbers are expected, truncated files, a mesh with no faces left;
// - tolerated: a missing or unreadable .mtl file (materials are ignored), negative (relative) OBJ
//   indices, v/vt/vn face tokens, polygons (fan-triangulated), degenerate faces (dropped and
//   counted).
// Vertices are scaled to metres by MeshLoadOptions::unit_scale. After loading, the mesh reports
// whether it is closed (every edge shared by exactly two faces); cup1.obj of the ManipNet release
// is not.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/math.h"
#include "core/status.h"

namespace fingersynth {

struct MeshLoadOptions {
  // Metres per file unit (ManipNet meshes: 0.1, i.e. decimetres; YCB: 1.0). Must be finite and > 0.
  double unit_scale = 1.0;
  // Faces whose area is below this (m²) after scaling are dropped as degenerate. ≥ 0.
  double degenerate_area_m2 = 1e-14;
  // Upper bound on vertices and on faces; larger files are refused rather than exhausting memory.
  int max_vertices = 5'000'000;
  int max_faces = 10'000'000;
  // Files larger than this (bytes) are refused before being read (≥ 0). Added with the loaders: a
  // bound on vertices and faces alone does not stop a huge file of comments or normals from being
  // read into memory.
  std::int64_t max_file_bytes = std::int64_t{1} << 30;
  // Largest accepted |coordinate| of a vertex after scaling (metres, > 0). Farther vertices are
  // refused: finite but beyond ~1e154 m their squared distances overflow, and long before that a
  // "mesh" is no object a hand touches (fuzz_request found 1e293 m, which made every distance
  // query of the capsules infinite and one request take minutes).
  double max_coordinate_m = 1e6;

  absl::Status Validate() const;
};

struct TriangleMesh {
  std::vector<Vec3> vertices;          // metres, in the mesh's own frame
  std::vector<Eigen::Vector3i> faces;  // counter-clockwise seen from outside (as in the file)
  std::string source;                  // path or name, for messages

  // Filled by FinalizeMesh.
  int dropped_degenerate_faces = 0;
  int boundary_edges = 0;     // edges used by exactly one face
  int nonmanifold_edges = 0;  // edges used by three or more faces
  bool closed() const { return boundary_edges == 0 && nonmanifold_edges == 0; }

  Eigen::AlignedBox3d Bounds() const;
};

// Loads by file extension (.obj, .off, .stl, .ply; case-insensitive).
absl::StatusOr<TriangleMesh> LoadMesh(const std::string& path, const MeshLoadOptions& options = {});
// Parses OBJ text; `name` is used in messages.
absl::StatusOr<TriangleMesh> ParseObj(std::string_view text, const std::string& name,
                                      const MeshLoadOptions& options = {});
// Validates indices and finiteness, scales nothing, drops degenerate faces, computes edge
// statistics.
absl::Status FinalizeMesh(TriangleMesh* mesh, const MeshLoadOptions& options);

}  // namespace fingersynth
