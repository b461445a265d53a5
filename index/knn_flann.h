// The FLANN kNN backends (libflann 1.9.2, L2): "kdtree" (id 1, randomized kd-trees: KnnParams
// trees, checks) and "kmeans" (id 2, hierarchical k-means tree: branching, iterations, checks;
// random initial centres, cb_index 0.2). knn_flann.cc is the only file that includes FLANN.
//
// Why behind our interface: FLANN 1.9.2 throws on bad input, loads a mismatched blob silently,
// terminates the process when its loader rejects a blob past FLANN's own header (it throws from a
// destructor), and draws its random choices from the global std::rand() stream. KnnIndex validates
// data, queries, our header and the hashes before FLANN sees them; these backends also check
// FLANN's blob header (signature, index type, float32, rows x dim) before loadIndex, so a kd-tree
// blob under a k-means id is an error, not a crash. They catch every FLANN exception, take a
// process-wide mutex around construction (seeded with KnnParams::seed) and a per-index mutex
// around saveIndex (non-const in FLANN's API). knnSearch is const and allocates its scratch per
// call (no mutex on the query path; one core per call).
// The blob is FLANN's saveIndex output (without the data matrix); results within a row are sorted
// by (distance, id), so ties among the found neighbours are broken by id.
#pragma once

#include <memory>
#include <string_view>

#include "absl/status/statusor.h"
#include "index/knn_backend.h"
#include "index/knn_index.h"

namespace fingersynth {

// Registry factories (index/knn_registry.cc). Load: DataLoss for an empty blob, a blob FLANN
// rejects or one whose size disagrees with the matrix.
absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildFlannKdTree(const KnnMatrix& data,
                                                                   const KnnParams& params);
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadFlannKdTree(std::string_view blob,
                                                                  const KnnMatrix& data,
                                                                  KnnParams* params);
absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildFlannKMeans(const KnnMatrix& data,
                                                                   const KnnParams& params);
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadFlannKMeans(std::string_view blob,
                                                                  const KnnMatrix& data,
                                                                  KnnParams* params);

}  // namespace fingersynth
