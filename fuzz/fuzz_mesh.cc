// Mesh files → the loaders of core/mesh.h. The first byte picks the format, the rest is the file:
// OBJ text goes straight to ParseObj; OFF, STL and PLY (CGAL's readers behind our pre-flight
// checks, core/mesh_io_cgal.h) only take a path, so the bytes are written to a per-process scratch
// file with that extension and read with LoadMesh, as a tool reading a mesh file does. A mesh that
// loads must hold what FinalizeMesh promises: finite vertices, faces indexing them.
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>

#include "core/mesh.h"
#include "fuzz/fuzz_util.h"

namespace fs = fingersynth;

namespace {

fs::MeshLoadOptions Limits() {
  fs::MeshLoadOptions o;
  o.max_vertices = 20000;
  o.max_faces = 40000;
  o.max_file_bytes = 1 << 20;
  return o;
}

void CheckMesh(const fs::TriangleMesh& mesh) {
  FS_FUZZ_CHECK(!mesh.faces.empty(), "a mesh without faces loaded");
  const int n = static_cast<int>(mesh.vertices.size());
  for (const fs::Vec3& v : mesh.vertices) {
    FS_FUZZ_CHECK(std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()),
                  "a vertex that is not finite");
  }
  for (const Eigen::Vector3i& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) {
      FS_FUZZ_CHECK(f[k] >= 0 && f[k] < n, "face index %d of %d vertices", f[k], n);
    }
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* const kExtensions[] = {".obj", ".off", ".stl", ".ply"};
  const int format = data[0] % 4;
  const fs::MeshLoadOptions limits = Limits();
  absl::StatusOr<fs::TriangleMesh> mesh;
  if (format == 0) {
    mesh = fs::ParseObj(std::string_view(reinterpret_cast<const char*>(data + 1), size - 1),
                        "fuzz.obj", limits);
  } else {
    // One scratch file per extension, removed at exit.
    static const fs::fuzz::ScratchFile off("mesh", kExtensions[1]);
    static const fs::fuzz::ScratchFile stl("mesh", kExtensions[2]);
    static const fs::fuzz::ScratchFile ply("mesh", kExtensions[3]);
    const fs::fuzz::ScratchFile& file = format == 1 ? off : format == 2 ? stl : ply;
    file.Write(data + 1, size - 1);
    mesh = fs::LoadMesh(file.path(), limits);
  }
  if (mesh.ok()) {
    CheckMesh(*mesh);
  } else {
    FS_FUZZ_CHECK(!mesh.status().message().empty(), "an error without a message");
  }
  return 0;
}
