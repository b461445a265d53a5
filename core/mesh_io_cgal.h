// Internal to core/: OFF, STL and PLY loading through CGAL's polygon-soup readers.
//
// mesh.cc dispatches to this for every extension other than .obj, so that CGAL headers stay in a
// single (slow to compile) translation unit, mesh_io_cgal.cc. Not part of the public API: include
// core/mesh.h.
//
// Before CGAL sees a file, a small pre-flight pass checks its header and structure (declared counts
// against MeshLoadOptions::max_vertices / max_faces and the file size; for ASCII OFF, each face
// line's declared vertex count against the numbers on the line; for PLY, a walk over every element)
// so that a malformed or hostile file is refused with a message naming the file (and line, where
// there is one) instead of making CGAL allocate what the header claims. Binary OFF is refused as
// unsupported. CGAL exceptions never escape. The soup is then fan-triangulated, scaled by
// unit_scale and passed through FinalizeMesh.
#pragma once

#include <string>

#include "core/mesh.h"
#include "core/status.h"

namespace fingersynth::internal {

// Reads a whole file (binary-safe), refusing files larger than options.max_file_bytes. Defined in
// mesh.cc; errors name the path.
absl::StatusOr<std::string> ReadMeshFile(const std::string& path, const MeshLoadOptions& options);

// `path` must end in .off, .stl or .ply (case-insensitive); anything else is InvalidArgument.
absl::StatusOr<TriangleMesh> ReadPolygonSoupWithCgal(const std::string& path,
                                                     const MeshLoadOptions& options);

}  // namespace fingersynth::internal
