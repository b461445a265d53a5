// The exact kNN backend ("exact", id 0): brute force over the data matrix.
//
// Why: it is the oracle the approximate backends are measured against (tests, ingest's recall
// figures) and the deterministic choice where results must be bit-identical across builds
// (tests/synth golden outputs): it has no build-time randomness and an empty serialized blob.
// Cost: O(rows * dim) per query, rows floats of scratch per Search call; no state beyond the
// matrix, so Search is a pure function of data and query (thread-safe).
// Distances are accumulated in float in column order; ties are broken by ascending id.
#pragma once

#include <memory>
#include <string_view>

#include "absl/status/statusor.h"
#include "index/knn_backend.h"
#include "index/knn_index.h"

namespace fingersynth {

// Registry factories (index/knn_registry.cc). Load rejects a non-empty blob (DataLoss).
absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildExactKnn(const KnnMatrix& data,
                                                                const KnnParams& params);
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadExactKnn(std::string_view blob,
                                                               const KnnMatrix& data,
                                                               const KnnParams& params);

}  // namespace fingersynth
