// Wavefront OBJ output for triangle meshes: the writer matching ParseObj / LoadMesh in core/mesh.h.
//
// Why: generated collider meshes (the procedural demo capture) are saved as OBJ files that the
// loader reads back, so the file must reproduce the mesh the generator made, bit for bit where
// possible.
//
// Format: optional comment lines ("# ..."), a comment stating the unit, then one "v x y z" line per
// vertex and one "f i j k" line per triangle (1-based indices, in the mesh's own order, so the
// counter-clockwise-from-outside winding is kept). No normals, texture coordinates or materials.
//
// Units: `unit_scale` is metres per file unit, exactly as MeshLoadOptions::unit_scale (1.0: metres,
// 0.01: centimetres, 0.1: decimetres as in ManipNet). A vertex v (metres) is written as a file
// value x chosen so that the loader's x * unit_scale gives v back exactly. Of the doubles next to
// v / unit_scale the writer takes one that round-trips exactly (preferring the shortest text);
// with unit_scale = 1 that is always v itself. For other scales some doubles cannot be reached by
// any file value, because the product x * unit_scale skips them; those are written as the file
// value whose product is nearest to v (at most 1 ulp off). Numbers are printed with std::to_chars
// (shortest text that parses back to the same double, independent of the C locale).
#pragma once

#include <string>

#include "core/mesh.h"
#include "core/status.h"

namespace fingersynth {

// OBJ text for `mesh`. `comment` (may span several lines) is written first, each line prefixed
// "# ". Preconditions (checked by WriteObj, not here): finite vertices, face indices in range,
// unit_scale finite and > 0.
std::string FormatObj(const TriangleMesh& mesh, double unit_scale = 1.0,
                      const std::string& comment = "");

// Validates the mesh and unit_scale, then writes FormatObj's text to `path` with
// WriteFileAtomically (core/file_io.h): the file appears complete or not at all. Errors name the
// path.
absl::Status WriteObj(const TriangleMesh& mesh, const std::string& path, double unit_scale = 1.0,
                      const std::string& comment = "");

}  // namespace fingersynth
