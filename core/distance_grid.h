// A regular grid of signed distances over a mesh's bounding box (plus a margin), looked up by
// trilinear interpolation: the cheap far-field of capsule queries (DESIGN: "a signed-distance grid
// per collider ... with the tree as the exact reference").
//
// Error bound: signed distance to a closed surface is 1-Lipschitz, so the trilinear interpolant of
// exact corner values differs from the exact value by at most Σ w_i |c_i − p| ≤ h√3/2 (half the
// cell diagonal, reached at the cell centre; proof in distance_grid.cc) plus float rounding
// (error_bound()). Cells whose corners violate the Lipschitz condition (sign flips of an open
// mesh's pseudo-normal sign, numerical trouble) are marked unreliable and Lookup() refuses them, as
// it refuses points outside the grid; callers then fall back to the exact query.
//
// Built once per mesh (in parallel over slabs), immutable afterwards; Lookup is thread-safe.
#pragma once

#include <Eigen/Geometry>
#include <functional>
#include <memory>
#include <vector>

#include "core/math.h"
#include "core/status.h"

namespace fingersynth {

struct DistanceGridOptions {
  double cell_m = 0.002;   // finest cell size (metres), > 0
  double margin_m = 0.03;  // grid extends this far beyond the mesh's bounding box (metres), ≥ 0
  // Upper bound on grid corners; coarser cells are used for large meshes (a table) to stay
  // within it. ≥ 8.
  int max_points = 1 << 19;
  int threads = 0;  // build threads; 0 = hardware concurrency
  absl::Status Validate() const;
};

// What the grid tells its distance function about a corner while it builds (rows along x, one
// thread per z slab), so that an expensive exact query can start from what its neighbours found.
struct GridSample {
  // Opaque to the grid: whatever the function left here at the previous corner of the same row
  // (-1 at a row's start), e.g. the closest face, to test first.
  int hint = -1;
  // +1 / -1 when the sign of this corner is certain from a neighbour already computed (the previous
  // corner of the row, else the one below in the same slab): a 1-Lipschitz signed distance whose
  // value there is farther from zero than the corners' spacing cannot change sign in between. 0
  // when unknown. Only valid for functions that are 1-Lipschitz (a closed mesh's signed distance);
  // others ignore it.
  int known_sign = 0;
};

class DistanceGrid {
 public:
  // `signed_distance` must be thread-safe (it is called from `threads` threads).
  static std::unique_ptr<const DistanceGrid> Build(
      const std::function<double(const Vec3&)>& signed_distance, const Eigen::AlignedBox3d& bounds,
      const DistanceGridOptions& options);
  // The same, with what the neighbours found (GridSample); the corner values must not depend on it.
  // `cancelled`, when given, is polled once per row of corners; the build then stops and returns
  // null.
  static std::unique_ptr<const DistanceGrid> Build(
      const std::function<double(const Vec3&, GridSample*)>& signed_distance,
      const Eigen::AlignedBox3d& bounds, const DistanceGridOptions& options,
      const std::function<bool()>& cancelled = {});

  // Trilinear signed distance at p; false outside the grid or in an unreliable cell.
  bool Lookup(const Vec3& p, double* value) const;
  // The same value and the interpolant's gradient there (per-cell derivative of the trilinear
  // form; on a cell face, the cell Lookup picks). Near a surface the normalized gradient
  // approximates its outward normal (within the grid's error over a cell).
  bool Lookup(const Vec3& p, double* value, Vec3* gradient) const;
  double cell() const { return cell_; }
  double error_bound() const { return error_bound_; }
  const Eigen::AlignedBox3d& box() const { return box_; }
  long num_points() const { return static_cast<long>(values_.size()); }

 private:
  DistanceGrid() = default;
  Eigen::AlignedBox3d box_;
  double cell_ = 0, inv_cell_ = 0, error_bound_ = 0;
  Eigen::Vector3i n_ = Eigen::Vector3i::Zero();  // corners per axis
  std::vector<float> values_;                    // n.x × n.y × n.z, x fastest
  std::vector<uint8_t> reliable_;  // per cell (n−1 per axis), 1 = Lipschitz-consistent
};

}  // namespace fingersynth
