// The interface one kNN algorithm implements behind KnnIndex (index/knn_index.h).
//
// Why: KnnIndex owns everything the backends share (the data matrix, the checks of data, params
// and queries, the search contract's padding, the serialized header and its hashes), so a backend
// is only the algorithm: build over a matrix, search, save and load its own blob. Each backend
// lives in its own file pair (knn_exact.*, knn_flann.*) and is listed once in the registry table
// (index/knn_registry.cc) with its name, its serialized id and its two factory functions.
//
// What KnnIndex guarantees a backend, and what a backend guarantees KnnIndex:
// - Factories get a validated matrix (rows >= 1, dim >= 1, finite values) that stays alive and
//   unchanged for the backend's lifetime, and validated params (KnnParams::Validate()).
// - Load factories get a blob whose length and FNV-1a hash matched the header and a matrix whose
//   hash matched the one the blob was built on; they must still reject a blob of the wrong shape
//   (DataLoss), and never crash on one.
// - Search gets n >= 1 finite queries of dim() columns and 1 <= k <= rows. It writes row i to
//   ids[i * stride, i * stride + k) and sq_dists likewise (stride >= k), sorted by ascending
//   squared distance, ties by ascending id. The caller pre-fills every slot with id -1 and distance
//   +inf; slots an approximate backend cannot fill keep those values and must come last in the row.
// - Search and SaveBlob are const and thread-safe (any mutex is the backend's own).
// Errors are absl::Status without the "KnnIndex::..." prefix, which the caller adds.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace fingersynth {

// A row-major float matrix the backend does not own (ids are row numbers).
struct KnnMatrix {
  const float* values = nullptr;
  int rows = 0;
  int dim = 0;

  const float* row(int r) const { return values + static_cast<size_t>(r) * dim; }
};

class KnnBackend {
 public:
  virtual ~KnnBackend() = default;

  // The k nearest of each query, as described above.
  virtual absl::Status Search(const float* queries, int n, int k, int stride, int64_t* ids,
                              float* sq_dists) const = 0;

  // The blob stored after the serialized header (may be empty), for the backend's load factory.
  virtual absl::StatusOr<std::string> SaveBlob() const = 0;
};

}  // namespace fingersynth
