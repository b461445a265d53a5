#include "index/knn_hnsw.h"

#include <hnswlib/hnswlib.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <exception>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/status.h"
#include "index/knn_exact.h"

namespace fingersynth {
namespace {

constexpr char kMagic[8] = {'F', 'S', 'H', 'N', 'S', 'W', '0', '1'};
// Levels are drawn as floor(-ln(u) / ln(M)); above this the blob is corrupt, not unlucky.
constexpr int kMaxLevel = 64;

using Graph = hnswlib::HierarchicalNSW<float>;

void PutU32(std::string* out, uint32_t v) { out->append(reinterpret_cast<const char*>(&v), 4); }
void PutU64(std::string* out, uint64_t v) { out->append(reinterpret_cast<const char*>(&v), 8); }

// A bounds-checked little-endian reader over the blob.
class Reader {
 public:
  explicit Reader(std::string_view bytes) : bytes_(bytes) {}
  bool U32(uint32_t* v) { return Get(v, 4); }
  bool U64(uint64_t* v) { return Get(v, 8); }
  bool Bytes(char* out, size_t n) { return Get(out, n); }
  size_t left() const { return bytes_.size() - at_; }

 private:
  bool Get(void* out, size_t n) {
    if (left() < n) return false;
    std::memcpy(out, bytes_.data() + at_, n);
    at_ += n;
    return true;
  }
  std::string_view bytes_;
  size_t at_ = 0;
};

class HnswKnn final : public KnnBackend {
 public:
  HnswKnn(const KnnMatrix& data, const KnnParams& params)
      : data_(data),
        params_(params),
        space_(static_cast<size_t>(data.dim)),
        graph_(&space_, static_cast<size_t>(data.rows), static_cast<size_t>(params.hnsw_m),
               static_cast<size_t>(params.hnsw_ef_construction), params.seed) {
    graph_.setEf(static_cast<size_t>(params.hnsw_ef_search));
  }

  // Grows the graph one row at a time, in row order (deterministic).
  void Build() {
    for (int r = 0; r < data_.rows; ++r) graph_.addPoint(data_.row(r), static_cast<size_t>(r));
  }

  // Fills the graph from a blob's lists (already read and checked by Parse).
  absl::Status Restore(Reader* in, int max_level, uint32_t entry) {
    const size_t rows = static_cast<size_t>(data_.rows);
    const uint32_t cap0 = static_cast<uint32_t>(graph_.maxM0_);
    const uint32_t cap = static_cast<uint32_t>(graph_.maxM_);
    std::vector<uint32_t> ids;
    // Rows restored so far own their upper-level lists (the graph's destructor frees those of the
    // first cur_element_count rows), so an error part-way leaves nothing to leak.
    graph_.cur_element_count = 0;
    for (size_t r = 0; r < rows; ++r) {
      uint32_t level = 0;
      if (!in->U32(&level)) return Truncated(r);
      if (level > static_cast<uint32_t>(max_level)) {
        return absl::DataLossError(absl::StrCat("hnsw blob: row ", r, " has level ", level,
                                                " above the graph's ", max_level));
      }
      char* element = graph_.data_level0_memory_ + r * graph_.size_data_per_element_;
      std::memset(element, 0, graph_.size_data_per_element_);
      std::memcpy(element + graph_.offsetData_, data_.row(static_cast<int>(r)),
                  static_cast<size_t>(data_.dim) * sizeof(float));
      const hnswlib::labeltype label = r;
      std::memcpy(element + graph_.label_offset_, &label, sizeof(label));
      graph_.element_levels_[r] = static_cast<int>(level);
      graph_.linkLists_[r] = nullptr;
      if (level > 0) {
        graph_.linkLists_[r] =
            static_cast<char*>(std::calloc(level, graph_.size_links_per_element_));
        if (graph_.linkLists_[r] == nullptr) {
          graph_.element_levels_[r] = 0;
          return absl::ResourceExhaustedError("hnsw blob: out of memory for the link lists");
        }
      }
      graph_.cur_element_count = r + 1;
      graph_.label_lookup_[label] = static_cast<hnswlib::tableint>(r);
      for (uint32_t l = 0; l <= level; ++l) {
        uint32_t count = 0;
        if (!in->U32(&count)) return Truncated(r);
        const uint32_t limit = l == 0 ? cap0 : cap;
        if (count > limit) {
          return absl::DataLossError(absl::StrCat("hnsw blob: row ", r, " level ", l, " has ",
                                                  count, " links, at most ", limit, " fit"));
        }
        ids.resize(count);
        if (!in->Bytes(reinterpret_cast<char*>(ids.data()), count * sizeof(uint32_t)))
          return Truncated(r);
        for (uint32_t id : ids) {
          if (id >= rows || id == r) {
            return absl::DataLossError(absl::StrCat("hnsw blob: row ", r, " level ", l,
                                                    " links to row ", id, " (rows: ", rows, ")"));
          }
        }
        hnswlib::linklistsizeint* list =
            l == 0 ? graph_.get_linklist0(static_cast<hnswlib::tableint>(r))
                   : graph_.get_linklist(static_cast<hnswlib::tableint>(r), static_cast<int>(l));
        graph_.setListCount(list, static_cast<unsigned short>(count));
        std::memcpy(list + 1, ids.data(), count * sizeof(uint32_t));
      }
    }
    if (in->left() != 0) {
      return absl::DataLossError(
          absl::StrCat("hnsw blob: ", in->left(), " bytes after the last row"));
    }
    if (entry >= rows || graph_.element_levels_[entry] != max_level) {
      return absl::DataLossError(absl::StrCat("hnsw blob: entry point ", entry,
                                              " is not a row of the top level ", max_level));
    }
    // Links point at rows, and every row of a level above 0 was checked against the graph's
    // levels only for its own list; a link into a level its target lacks would be read out of
    // bounds by the search, so check the upper levels' targets too.
    for (size_t r = 0; r < rows; ++r) {
      for (int l = 1; l <= graph_.element_levels_[r]; ++l) {
        hnswlib::linklistsizeint* list = graph_.get_linklist(static_cast<hnswlib::tableint>(r), l);
        const auto* targets = reinterpret_cast<const hnswlib::tableint*>(list + 1);
        for (unsigned short j = 0; j < graph_.getListCount(list); ++j) {
          if (graph_.element_levels_[targets[j]] < l) {
            return absl::DataLossError(absl::StrCat("hnsw blob: row ", r, " level ", l,
                                                    " links to row ", targets[j],
                                                    ", which has no level ", l));
          }
        }
      }
    }
    graph_.maxlevel_ = max_level;
    graph_.enterpoint_node_ = entry;
    return absl::OkStatus();
  }

  absl::Status Search(const float* queries, int n, int k, int stride, int64_t* ids,
                      float* sq_dists) const override {
    std::vector<std::pair<float, int64_t>> row;
    for (int i = 0; i < n; ++i) {
      const float* q = queries + static_cast<size_t>(i) * data_.dim;
      auto top = graph_.searchKnn(q, static_cast<size_t>(k));
      row.clear();
      while (!top.empty()) {
        const int64_t id = static_cast<int64_t>(top.top().second);
        top.pop();
        if (id < 0 || id >= data_.rows) continue;
        row.emplace_back(ExactSquaredDistance(data_.row(static_cast<int>(id)), q, data_.dim), id);
      }
      std::sort(row.begin(), row.end());
      for (size_t j = 0; j < row.size() && j < static_cast<size_t>(k); ++j) {
        sq_dists[static_cast<size_t>(i) * stride + j] = row[j].first;
        ids[static_cast<size_t>(i) * stride + j] = row[j].second;
      }
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::string> SaveBlob() const override {
    std::string out(kMagic, sizeof(kMagic));
    PutU32(&out, static_cast<uint32_t>(params_.hnsw_m));
    PutU32(&out, static_cast<uint32_t>(params_.hnsw_ef_construction));
    PutU32(&out, static_cast<uint32_t>(params_.hnsw_ef_search));
    PutU32(&out, params_.seed);
    PutU64(&out, static_cast<uint64_t>(data_.rows));
    PutU32(&out, static_cast<uint32_t>(graph_.maxlevel_));
    PutU32(&out, static_cast<uint32_t>(graph_.enterpoint_node_));
    for (size_t r = 0; r < graph_.cur_element_count; ++r) {
      const int level = graph_.element_levels_[r];
      PutU32(&out, static_cast<uint32_t>(level));
      for (int l = 0; l <= level; ++l) {
        hnswlib::linklistsizeint* list =
            l == 0 ? graph_.get_linklist0(static_cast<hnswlib::tableint>(r))
                   : graph_.get_linklist(static_cast<hnswlib::tableint>(r), l);
        const unsigned short count = graph_.getListCount(list);
        PutU32(&out, count);
        out.append(reinterpret_cast<const char*>(list + 1), count * sizeof(hnswlib::tableint));
      }
    }
    return out;
  }

 private:
  static absl::Status Truncated(size_t row) {
    return absl::DataLossError(absl::StrCat("hnsw blob: truncated at row ", row));
  }

  KnnMatrix data_;
  KnnParams params_;
  hnswlib::L2Space space_;  // before graph_, which keeps a pointer to it
  Graph graph_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildHnsw(const KnnMatrix& data,
                                                            const KnnParams& params) {
  try {
    auto index = std::make_unique<HnswKnn>(data, params);
    index->Build();
    return std::unique_ptr<const KnnBackend>(std::move(index));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError("hnsw build: out of memory");
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("hnsw build failed: ", e.what()));
  }
}

absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadHnsw(std::string_view blob,
                                                           const KnnMatrix& data,
                                                           KnnParams* params) {
  Reader in(blob);
  char magic[sizeof(kMagic)];
  uint32_t m = 0, ef_construction = 0, ef_search = 0, seed = 0, max_level = 0, entry = 0;
  uint64_t rows = 0;
  if (!in.Bytes(magic, sizeof(magic)) || std::memcmp(magic, kMagic, sizeof(kMagic)) != 0) {
    return absl::DataLossError("hnsw blob: bad magic (not an FSHNSW01 graph)");
  }
  if (!in.U32(&m) || !in.U32(&ef_construction) || !in.U32(&ef_search) || !in.U32(&seed) ||
      !in.U64(&rows) || !in.U32(&max_level) || !in.U32(&entry)) {
    return absl::DataLossError("hnsw blob: truncated header");
  }
  KnnParams p = *params;
  p.hnsw_m = static_cast<int>(std::min<uint32_t>(m, 1u << 30));
  p.hnsw_ef_construction = static_cast<int>(std::min<uint32_t>(ef_construction, 1u << 30));
  p.hnsw_ef_search = static_cast<int>(std::min<uint32_t>(ef_search, 1u << 30));
  p.seed = seed;
  if (absl::Status s = p.Validate(); !s.ok()) {
    return absl::DataLossError(absl::StrCat("hnsw blob: ", s.message()));
  }
  if (rows != static_cast<uint64_t>(data.rows)) {
    return absl::DataLossError(
        absl::StrCat("hnsw blob: graph of ", rows, " rows for a matrix of ", data.rows));
  }
  if (max_level > static_cast<uint32_t>(kMaxLevel)) {
    return absl::DataLossError(
        absl::StrCat("hnsw blob: top level ", max_level, " (at most ", kMaxLevel, ")"));
  }
  // Each row needs at least its level and one count: a cheap bound before allocating the graph.
  if (in.left() / 8 < rows) return absl::DataLossError("hnsw blob: truncated (too few bytes)");
  try {
    auto index = std::make_unique<HnswKnn>(data, p);
    FS_RETURN_IF_ERROR(index->Restore(&in, static_cast<int>(max_level), entry));
    *params = p;
    return std::unique_ptr<const KnnBackend>(std::move(index));
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError("hnsw load: out of memory");
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat("hnsw load failed: ", e.what()));
  }
}

}  // namespace fingersynth
