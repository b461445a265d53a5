#include "core/collider.h"

namespace fingersynth {

absl::StatusOr<std::shared_ptr<const MeshGeometry>> MeshCache::Get(
    const std::string& path, const MeshLoadOptions& options, const GeometryOptions& geometry) {
  const Key key{path,
                options.unit_scale,
                geometry.distance_grid,
                geometry.distance_grid ? geometry.grid.cell_m : 0.0,
                geometry.distance_grid ? geometry.grid.margin_m : 0.0,
                geometry.distance_grid ? geometry.grid.max_points : 0};
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = meshes_.find(key);
    if (it != meshes_.end()) return it->second;
  }
  // Load outside the lock: two threads may load the same mesh once each; the first insert wins.
  FS_ASSIGN_OR_RETURN(TriangleMesh mesh, LoadMesh(path, options));
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const MeshGeometry> built,
                      MeshGeometry::Build(std::move(mesh), geometry));
  std::lock_guard<std::mutex> lock(mu_);
  auto [it, inserted] = meshes_.emplace(key, built);
  return it->second;
}

size_t MeshCache::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return meshes_.size();
}

}  // namespace fingersynth
