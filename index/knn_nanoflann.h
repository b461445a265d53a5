// The exact kd-tree kNN backend ("exact_kdtree", id 3): nanoflann's single kd-tree (libnanoflann
// 1.4.3, header-only; knn_nanoflann.cc is the only file that includes it), with results identical
// to the "exact" scan's — the same float distances (accumulated in column order) and ties by
// ascending id.
//
// Why: the frame retrieval and the contact sensors search a few thousand to a few hundred thousand
// low-dimensional rows many times per call and need the exact answer (outputs must not depend on a
// randomized build); a kd-tree visits a small part of the rows where the scan visits all of them.
// How exactness is kept: each query asks the tree for k + 1 neighbours (nanoflann's kNN is exact
// with eps 0), recomputes their distances as the scan does and sorts them by (distance, id). The
// k-th is then provably the scan's k-th when it is strictly nearer than the (k + 1)-th the tree
// returned, by more than kNanoflannRoundingMargin relative (every point the tree did not return is
// at least as far as that one). Otherwise (a tie or a near tie at the k-th place) that query falls
// back to the scan. The build is deterministic (no randomness), so the blob is empty and Load
// rebuilds the tree from the data matrix. Search is const and thread-safe (scratch per call).
#pragma once

#include <memory>
#include <string_view>

#include "absl/status/statusor.h"
#include "index/knn_backend.h"
#include "index/knn_index.h"

namespace fingersynth {

// Largest number of rows in a kd-tree leaf: speed only, never results.
inline constexpr int kNanoflannLeafSize = 16;
// The relative margin between the k-th and the (k+1)-th distance under which a query falls back to
// the exact scan.
inline constexpr float kNanoflannRoundingMargin = 1e-5f;

// Registry factories (index/knn_registry.cc). Load rejects a non-empty blob (DataLoss).
absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildNanoflannKdTree(const KnnMatrix& data,
                                                                       const KnnParams& params);
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadNanoflannKdTree(std::string_view blob,
                                                                      const KnnMatrix& data,
                                                                      KnnParams* params);

}  // namespace fingersynth
