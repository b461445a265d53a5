// k-nearest-neighbour index over fixed-length float feature vectors (squared Euclidean distance).
//
// This is fingersynth's only kNN interface. KnnIndex is the handle callers use; the algorithm is a
// backend (index/knn_backend.h) chosen by name from the one registry table (index/knn_registry.h):
// "exact" (brute force, index/knn_exact.cc), FLANN's "kdtree" and "kmeans" (index/knn_flann.cc, the
// only file that sees FLANN's headers; libflann 1.9.2) and nanoflann's "exact_kdtree"
// (index/knn_nanoflann.cc: the exact scan's results from a kd-tree) and hnswlib's "hnsw"
// (index/knn_hnsw.cc: an HNSW graph, approximate, for 1e5+ rows), so a backend can change or be
// added without touching callers. KnnIndex owns what every backend shares: the data matrix, the
// input checks, the search contract's padding and the serialized format with its header and hashes.
//
// Lifecycle: offline ingest calls Build() and Serialize(); the server calls Deserialize() with the
// same data matrix (stored separately, e.g. in the HDF5 database) and then only queries. A KnnIndex
// is immutable after Build/Deserialize; copies share the same immutable state.
//
// Thread safety: all const methods may be called concurrently from any number of threads. The exact
// backend is a pure function of the data; FLANN's kd-tree and k-means-tree knnSearch are const and
// allocate all scratch (branch heap, visited bitset, result set) per call, so no mutex is taken on
// the query path. Serialize() takes a mutex inside the FLANN backends (FLANN's save API is
// non-const). Build() takes a process-wide mutex around FLANN's construction because FLANN seeds
// and draws from the global std::rand() stream (KnnParams::seed).
//
// Search contract (like FAISS): queries are row-major n x dim floats, k is explicit, and outputs
// are row-major n x k. Row i holds the neighbours of query i sorted by ascending squared distance,
// ties broken by ascending id (an id is the row number in the data matrix). When fewer than k
// points exist, the missing entries are id -1 with distance +infinity. Dimension mismatches and
// non-finite query values are rejected before the backend sees any query.
//
// Serialized format (version 1, native little-endian, see kKnnFormatVersion):
//   offset size field
//   0      8    magic "FSKNN\0\0\0"
//   8      4    format version (uint32, only grows)
//   12     4    backend id (uint32, KnnBackendInfo::id: 0 exact, 1 kdtree, 2 kmeans,
//                3 exact_kdtree, 4 hnsw)
//   16     8    rows (uint64)
//   24     4    dim (uint32)
//   28     4    trees (int32)
//   32     4    checks (int32)
//   36     4    seed (uint32)
//   40     4    branching (int32)
//   44     4    iterations (int32)
//   48     8    FNV-1a 64 of the data matrix (rows, dim, then the float bytes)
//   56     8    FNV-1a 64 of the backend blob
//   64     8    blob length in bytes (uint64)
//   72     8    FNV-1a 64 of bytes [0, 72) (the header itself)
//   80     ...  backend blob (KnnBackend::SaveBlob(): FLANN saveIndex output for kdtree and kmeans,
//               empty for exact and exact_kdtree, the graph and its parameters for hnsw,
//               index/knn_hnsw.h). The blob does not contain the data
//               matrix, which Deserialize() takes as an argument.
// All parameters are written whatever the backend. Deserialize() checks magic, version, header
// hash, a known backend id, the parameters, sizes, the blob hash and the data hash before the
// backend reads a single byte: FLANN 1.9.2 loads mismatched data silently and can std::terminate
// on a truncated blob. The hashes guard against corruption and mix-ups, not against forged files.
// tests/data/golden/ holds a version-1 blob of every built-in backend that must keep reading.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace fingersynth {

// Current (newest) serialized format version. Only grows; older versions stay readable.
inline constexpr uint32_t kKnnFormatVersion = 1;

// Options for KnnIndex::Build. Fields not used by the chosen backend are ignored (but validated).
struct KnnParams {
  // Names of the built-in backends, for code that picks one. The registry (knn_registry.cc) maps
  // names to implementations and serialized ids; a new backend needs no constant here.
  static constexpr char kExact[] = "exact";        // Brute force: exact, O(rows * dim) per query.
  static constexpr char kKdTree[] = "kdtree";      // FLANN randomized kd-trees: approximate, fast
                                                   // for dim up to ~30.
  static constexpr char kKMeansTree[] = "kmeans";  // FLANN hierarchical k-means tree: approximate.
  static constexpr char kExactKdTree[] = "exact_kdtree";  // nanoflann kd-tree: the exact scan's
                                                          // results, fast for low dim.
  static constexpr char kHnsw[] = "hnsw";  // hnswlib HNSW graph: approximate, fastest at 1e5+ rows.

  // Registry name of the backend (KnnBackendNames() lists them). Default exact_kdtree: exact and
  // deterministic, the fastest exact backend, and at the databases' sizes (partitions of 10^2–10^4
  // segments) faster than FLANN's approximate kd-tree; at 10^5 rows 7–9× the scan, at 10^6 ~10×
  // (docs/performance.md, "kNN against its peers"), where `hnsw` is the fast approximate choice.
  // Until 2026-12-20 the default was FLANN's `kdtree`, whose builds are not reproducible; the
  // quality figures are the same with either at two decimals (docs/quality.md).
  std::string backend = kExactKdTree;
  // kd-tree: number of randomized trees, in [1, 64]. More trees: better recall, more memory.
  int trees = 4;
  // kd-tree / k-means tree: maximum number of leaf points examined per query, in [1, 1<<30]; higher
  // is more accurate and slower. The search still continues until k candidates are found.
  // Default 256: recall@10 ~0.99 on 20k clustered 24-D points with 4 trees (128 gives ~0.89).
  int checks = 256;
  // Seed for FLANN's std::rand()-based choices (kd-tree split dimension, k-means centres).
  // Builds are NOT reproducible anyway: Debian's FLANN 1.9.2 also shuffles with std::random_device
  // (kd-tree point order, k-means UniqueRandom). Serialize() the index to get a fixed artefact.
  uint32_t seed = 1;
  // k-means tree: branching factor, in [2, 1024].
  int branching = 32;
  // k-means tree: maximum k-means iterations per node, in [1, 1000].
  int iterations = 11;
  // hnsw: links per node and level (2 × at level 0), in [2, 200]. More: better recall, more memory
  // and build time. 16 (hnswlib's usual value): recall@10 0.99 at 1e5 rows with ef_search 20.
  int hnsw_m = 16;
  // hnsw: candidate list while building, in [1, 10000] (raised to hnsw_m if lower).
  int hnsw_ef_construction = 200;
  // hnsw: candidate list per query, in [1, 10000] (at least k is used). Default 32: recall@10
  // 0.996 at 1e5 and 0.97 at 1e6 rows of segment features (docs/performance.md).
  int hnsw_ef_search = 32;

  // OK, or InvalidArgument naming the offending field (an unknown backend: with the known names).
  absl::Status Validate() const;
};

class KnnIndex {
 public:
  // Builds an index over `data_row_major` (rows x dim floats, row-major; ids are row numbers).
  // InvalidArgument for rows <= 0, dim <= 0, a size other than rows * dim, a non-finite value
  // (the message names row and column) or invalid params. Internal if the backend throws.
  static absl::StatusOr<KnnIndex> Build(std::vector<float> data_row_major, int rows, int dim,
                                        const KnnParams& params);

  // Restores an index written by Serialize(); `data` must be the same matrix that was indexed.
  // DataLoss for bad magic, a corrupt header, a truncated or corrupt blob; InvalidArgument for a
  // data matrix that does not match the one the index was built on; Unimplemented for an unknown
  // (newer) format version or a backend id this build does not know.
  static absl::StatusOr<KnnIndex> Deserialize(std::string_view bytes, std::vector<float> data,
                                              int rows, int dim);

  // k nearest neighbours of each of the n queries (see the contract above). `queries` holds
  // n x dim floats. `ids` and `sq_dists` are resized to n x k. InvalidArgument for dim != dim(),
  // k <= 0, n < 0, null pointers (queries may be null when n == 0) or a non-finite query value.
  absl::Status Search(const float* queries, int n, int dim, int k, std::vector<int64_t>* ids,
                      std::vector<float>* sq_dists) const;

  // Header + backend blob, see the format above. A backend that fails to save writes an empty
  // blob, which Deserialize() of a backend that needs one rejects.
  std::string Serialize() const;

  int rows() const;
  int dim() const;
  const KnnParams& params() const;

 private:
  struct Impl;
  explicit KnnIndex(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

}  // namespace fingersynth
