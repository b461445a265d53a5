#include "core/distance_grid.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>

namespace fingersynth {

absl::Status DistanceGridOptions::Validate() const {
  if (!(cell_m > 0) || !std::isfinite(cell_m)) {
    return absl::InvalidArgumentError("distance grid cell_m must be > 0");
  }
  if (!(margin_m >= 0) || !std::isfinite(margin_m)) {
    return absl::InvalidArgumentError("distance grid margin_m must be ≥ 0");
  }
  if (max_points < 8) return absl::InvalidArgumentError("distance grid max_points must be ≥ 8");
  if (threads < 0) return absl::InvalidArgumentError("distance grid threads must be ≥ 0");
  return absl::OkStatus();
}

std::unique_ptr<const DistanceGrid> DistanceGrid::Build(
    const std::function<double(const Vec3&)>& signed_distance, const Eigen::AlignedBox3d& bounds,
    const DistanceGridOptions& options) {
  return Build([&](const Vec3& p, GridSample*) { return signed_distance(p); }, bounds, options);
}

std::unique_ptr<const DistanceGrid> DistanceGrid::Build(
    const std::function<double(const Vec3&, GridSample*)>& signed_distance,
    const Eigen::AlignedBox3d& bounds, const DistanceGridOptions& options,
    const std::function<bool()>& cancelled) {
  std::unique_ptr<DistanceGrid> g(new DistanceGrid());
  const Vec3 lo = bounds.min() - Vec3::Constant(options.margin_m);
  const Vec3 extent = bounds.sizes() + Vec3::Constant(2 * options.margin_m);
  // The finest cell that keeps the corner count within max_points.
  double cell = options.cell_m;
  for (;;) {
    const Eigen::Vector3d n = (extent / cell).array().ceil() + 1;
    if (n.prod() <= options.max_points) break;
    cell *= 1.1;
  }
  g->cell_ = cell;
  g->inv_cell_ = 1.0 / cell;
  // Trilinear weights w_i sum to 1, so |Σ w_i f(c_i) − f(p)| ≤ Σ w_i |c_i − p| (f is 1-Lipschitz)
  // ≤ sqrt(Σ w_i |c_i − p|²) (Jensen) = h sqrt(Σ_d u_d (1 − u_d)) ≤ h √3 / 2, at the cell centre;
  // plus the float rounding of stored values.
  g->error_bound_ = cell * std::sqrt(3.0) / 2 + 1e-6;
  for (int d = 0; d < 3; ++d) g->n_[d] = static_cast<int>(std::ceil(extent[d] / cell)) + 1;
  g->box_ = Eigen::AlignedBox3d(lo, lo + (g->n_.cast<double>() - Vec3::Ones()) * cell);
  const int nx = g->n_.x(), ny = g->n_.y(), nz = g->n_.z();
  g->values_.resize(static_cast<size_t>(nx) * ny * nz);
  const int threads = std::max(
      1, std::min(nz, options.threads > 0 ? options.threads
                                          : static_cast<int>(std::thread::hardware_concurrency())));
  // A neighbour's value decides this corner's sign when it is farther from zero than the spacing
  // (with room for the float rounding of the stored value).
  const float sure = static_cast<float>(cell * (1 + 1e-6) + 1e-9);
  auto sign_from = [sure](float v) { return v > sure ? 1 : (v < -sure ? -1 : 0); };
  std::atomic<bool> stop{false};
  auto fill = [&](int t) {
    for (int z = t; z < nz; z += threads) {
      for (int y = 0; y < ny; ++y) {
        if (stop.load(std::memory_order_relaxed)) return;
        if (cancelled && cancelled()) {
          stop.store(true);
          return;
        }
        GridSample sample;
        float* row = &g->values_[(static_cast<size_t>(z) * ny + y) * nx];
        const float* below = y > 0 ? row - nx : nullptr;
        for (int x = 0; x < nx; ++x) {
          sample.known_sign = x > 0 ? sign_from(row[x - 1]) : 0;
          if (sample.known_sign == 0 && below != nullptr) sample.known_sign = sign_from(below[x]);
          const Vec3 p = lo + Vec3(x, y, z) * cell;
          row[x] = static_cast<float>(signed_distance(p, &sample));
        }
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(fill, t);
  fill(0);
  for (std::thread& t : pool) t.join();
  if (stop.load()) return nullptr;
  // Reliability per cell: corners pairwise Lipschitz (within the cell diagonal of each other) and
  // finite.
  const int cx = nx - 1, cy = ny - 1, cz = nz - 1;
  g->reliable_.assign(static_cast<size_t>(std::max(cx, 0)) * std::max(cy, 0) * std::max(cz, 0), 0);
  const double slack = cell * std::sqrt(3.0) * 1.0001 + 1e-7;  // the cell diagonal
  for (int z = 0; z < cz; ++z) {
    for (int y = 0; y < cy; ++y) {
      for (int x = 0; x < cx; ++x) {
        float mn = INFINITY, mx = -INFINITY;
        bool finite = true;
        for (int c = 0; c < 8; ++c) {
          const float v =
              g->values_[(static_cast<size_t>(z + (c >> 2)) * ny + y + ((c >> 1) & 1)) * nx + x +
                         (c & 1)];
          finite = finite && std::isfinite(v);
          mn = std::min(mn, v);
          mx = std::max(mx, v);
        }
        g->reliable_[(static_cast<size_t>(z) * cy + y) * cx + x] = finite && (mx - mn) <= slack;
      }
    }
  }
  return g;
}

bool DistanceGrid::Lookup(const Vec3& p, double* value) const { return Lookup(p, value, nullptr); }

bool DistanceGrid::Lookup(const Vec3& p, double* value, Vec3* gradient) const {
  const Vec3 u = (p - box_.min()) * inv_cell_;
  const int nx = n_.x(), ny = n_.y();
  int i[3];
  double f[3];
  for (int d = 0; d < 3; ++d) {
    if (!(u[d] >= 0) || u[d] > n_[d] - 1) return false;  // also rejects NaN
    i[d] = std::min(static_cast<int>(u[d]), n_[d] - 2);
    f[d] = u[d] - i[d];
  }
  const int cx = nx - 1, cy = ny - 1;
  if (!reliable_[(static_cast<size_t>(i[2]) * cy + i[1]) * cx + i[0]]) return false;
  const size_t base = (static_cast<size_t>(i[2]) * ny + i[1]) * nx + i[0];
  const size_t sy = nx, sz = static_cast<size_t>(nx) * ny;
  const double v000 = values_[base], v100 = values_[base + 1];
  const double v010 = values_[base + sy], v110 = values_[base + sy + 1];
  const double v001 = values_[base + sz], v101 = values_[base + sz + 1];
  const double v011 = values_[base + sy + sz], v111 = values_[base + sy + sz + 1];
  const double c00 = v000 + f[0] * (v100 - v000);
  const double c10 = v010 + f[0] * (v110 - v010);
  const double c01 = v001 + f[0] * (v101 - v001);
  const double c11 = v011 + f[0] * (v111 - v011);
  const double c0 = c00 + f[1] * (c10 - c00);
  const double c1 = c01 + f[1] * (c11 - c01);
  *value = c0 + f[2] * (c1 - c0);
  if (gradient != nullptr) {
    // d/df0 of the bilinear blends, then the same y/z blends; d/df1 and d/df2 likewise.
    const double d00 = v100 - v000, d10 = v110 - v010, d01 = v101 - v001, d11 = v111 - v011;
    const double d0 = d00 + f[1] * (d10 - d00), d1 = d01 + f[1] * (d11 - d01);
    const double gx = d0 + f[2] * (d1 - d0);
    const double gy = (c10 - c00) + f[2] * ((c11 - c01) - (c10 - c00));
    const double gz = c1 - c0;
    *gradient = Vec3(gx, gy, gz) * inv_cell_;
  }
  return true;
}

}  // namespace fingersynth
