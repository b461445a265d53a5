// The HNSW kNN backend ("hnsw", id 4): hnswlib's hierarchical navigable small-world graph
// (libhnswlib-dev 0.6.2, header-only; knn_hnsw.cc is the only file that includes it: its headers
// define non-inline functions, so a second file including them breaks the link). Approximate.
//
// Why: at 1e5 rows and more it reaches a recall@10 of 0.99 at a fraction of the cost of FLANN's
// kd-tree forest (docs/performance.md, "kNN against its peers"); the build is deterministic (the
// graph is grown one row at a time in row order, levels drawn from a generator seeded with
// KnnParams::seed), so the same data gives the same graph and the same answers.
//
// Parameters (KnnParams): hnsw_m (links per node and level; 2·hnsw_m at level 0),
// hnsw_ef_construction (candidate list while building), hnsw_ef_search (candidate list per query,
// at least k). They are not in the version-1 header's parameter slots, so the blob carries them and
// Load fills them in.
//
// Results: the graph's candidates with their distances recomputed as the exact scan does (float,
// column order), sorted by (distance, id); a query can return fewer than k rows only if the graph
// reaches fewer (never for a connected graph with rows >= k).
//
// Blob (little-endian; our own layout, not hnswlib's file, so that Load can check every field
// before hnswlib sees it and need not store the vectors, which KnnIndex already holds):
//   "FSHNSW01", u32 M, u32 ef_construction, u32 ef_search, u32 seed, u64 rows, i32 max_level,
//   u32 entry point, then per row: u32 level, and for each level 0..level: u32 count, count × u32
//   neighbour rows.
// Load rejects (DataLoss) a wrong magic, parameters out of range, a row count other than the
// data's, counts above the level's capacity, neighbours out of range or the row itself, levels
// above max_level, an entry point whose level is not max_level, and trailing or missing bytes.
#pragma once

#include <memory>
#include <string_view>

#include "absl/status/statusor.h"
#include "index/knn_backend.h"
#include "index/knn_index.h"

namespace fingersynth {

// Registry factories (index/knn_registry.cc). Load fills params' hnsw fields from the blob.
absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildHnsw(const KnnMatrix& data,
                                                            const KnnParams& params);
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadHnsw(std::string_view blob,
                                                           const KnnMatrix& data,
                                                           KnnParams* params);

}  // namespace fingersynth
