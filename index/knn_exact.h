// The exact kNN backend ("exact", id 0): brute force over the data matrix.
//
// Why: it is the oracle the approximate backends are measured against (tests, ingest's recall
// figures) and the deterministic choice where results must be bit-identical across builds
// (tests/synth golden outputs): it has no build-time randomness and an empty serialized blob.
// Cost: O(rows * dim) per query, rows floats of scratch per Search call; no state beyond the
// matrix, so Search is a pure function of data and query (thread-safe).
// Distances are accumulated in float in column order; ties are broken by ascending id.
#pragma once

#include <cstdint>
#include <memory>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "index/knn_backend.h"
#include "index/knn_index.h"

namespace fingersynth {

// The k nearest rows of one query by brute force, sorted by (squared distance, id), into the
// first k entries of *scratch (resized to data.rows); 1 ≤ k ≤ data.rows. The exact backend's
// search, shared with the exact kd-tree's fallback (knn_nanoflann.h).
void ExactScan(const KnnMatrix& data, const float* query, int k,
               std::vector<std::pair<float, int64_t>>* scratch);
// A row's squared distance to a query as ExactScan computes it (float, column order).
float ExactSquaredDistance(const float* row, const float* query, int dim);

// Registry factories (index/knn_registry.cc). Load rejects a non-empty blob (DataLoss).
absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildExactKnn(const KnnMatrix& data,
                                                                const KnnParams& params);
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadExactKnn(std::string_view blob,
                                                               const KnnMatrix& data,
                                                               KnnParams* params);

}  // namespace fingersynth
