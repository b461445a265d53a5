#include "index/knn_flann.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <flann/flann.hpp>
#include <limits>
#include <mutex>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "core/status.h"

namespace fingersynth {
namespace {

using FlannDistance = flann::L2<float>;
using FlannIndex = flann::NNIndex<FlannDistance>;

enum class FlannKind { kKdTree, kKMeans };

flann::IndexParams FlannParams(FlannKind kind, const KnnParams& p) {
  if (kind == FlannKind::kKMeans) {
    return flann::KMeansIndexParams(p.branching, p.iterations, flann::FLANN_CENTERS_RANDOM, 0.2f);
  }
  return flann::KDTreeIndexParams(p.trees);
}

// FLANN's own header, stored uncompressed at the start of its blob. FLANN's loader throws from
// LoadArchive's destructor (std::terminate) when it rejects a blob after the header, e.g. one of
// the other FLANN index type, so what it would check is checked here first.
absl::Status CheckFlannHeader(FlannKind kind, std::string_view blob, const KnnMatrix& data) {
  flann::IndexHeaderStruct h;
  if (blob.size() < sizeof(h)) {
    return absl::DataLossError(
        absl::StrCat("FLANN blob of ", blob.size(), " bytes is shorter than FLANN's header"));
  }
  std::memcpy(&h, blob.data(), sizeof(h));
  constexpr char kSignature[] = "FLANN_INDEX_v1.1";
  if (std::memcmp(h.signature, kSignature, sizeof(kSignature)) != 0) {
    return absl::DataLossError("FLANN blob: not a FLANN_INDEX_v1.1 index");
  }
  const flann::flann_algorithm_t type =
      kind == FlannKind::kKMeans ? flann::FLANN_INDEX_KMEANS : flann::FLANN_INDEX_KDTREE;
  if (h.index_type != type || h.data_type != flann::FLANN_FLOAT32) {
    return absl::DataLossError(absl::StrCat(
        "FLANN blob holds index type ", static_cast<int>(h.index_type), " of data type ",
        static_cast<int>(h.data_type), ", expected ", static_cast<int>(type), " of float32"));
  }
  if (h.rows != static_cast<size_t>(data.rows) || h.cols != static_cast<size_t>(data.dim)) {
    return absl::DataLossError(absl::StrCat("FLANN blob indexes ", h.rows, " x ", h.cols,
                                            " data, not ", data.rows, " x ", data.dim));
  }
  if (h.compression != 1 || h.first_block_size > blob.size() - sizeof(h)) {
    return absl::DataLossError("FLANN blob: bad compression header");
  }
  return absl::OkStatus();
}

std::mutex& BuildMutex() {
  static std::mutex* mu = new std::mutex;
  return *mu;
}

class FlannKnn final : public KnnBackend {
 public:
  FlannKnn(const KnnMatrix& data, const KnnParams& params) : data_(data), checks_(params.checks) {}

  // Creates the (unbuilt) FLANN index over the matrix.
  absl::Status Create(FlannKind kind, const KnnParams& params) {
    try {
      flann_ = std::unique_ptr<FlannIndex>(flann::create_index_by_type<FlannDistance>(
          kind == FlannKind::kKMeans ? flann::FLANN_INDEX_KMEANS : flann::FLANN_INDEX_KDTREE,
          Dataset(), FlannParams(kind, params), FlannDistance()));
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("FLANN index creation failed: ", e.what()));
    }
    return absl::OkStatus();
  }

  absl::Status Build(uint32_t seed) {
    std::lock_guard<std::mutex> lock(BuildMutex());
    try {
      flann::seed_random(seed);
      flann_->buildIndex();
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("FLANN build failed: ", e.what()));
    }
    return absl::OkStatus();
  }

  // `blob` (not empty) has been verified against the header's length and hash.
  absl::Status Load(FlannKind kind, std::string_view blob) {
    FS_RETURN_IF_ERROR(CheckFlannHeader(kind, blob, data_));
    FILE* f = fmemopen(const_cast<char*>(blob.data()), blob.size(), "rb");
    if (f == nullptr) return absl::InternalError("fmemopen failed");
    try {
      flann_->loadIndex(f);
    } catch (const std::exception& e) {
      std::fclose(f);
      return absl::DataLossError(absl::StrCat("FLANN load failed: ", e.what()));
    }
    std::fclose(f);
    if (flann_->size() != static_cast<size_t>(data_.rows) ||
        flann_->veclen() != static_cast<size_t>(data_.dim)) {
      return absl::DataLossError("FLANN blob size disagrees with header");
    }
    return absl::OkStatus();
  }

  absl::Status Search(const float* queries, int n, int k, int stride, int64_t* ids,
                      float* sq_dists) const override {
    std::vector<size_t> idx(static_cast<size_t>(n) * k, static_cast<size_t>(-1));
    std::vector<float> dst(static_cast<size_t>(n) * k, std::numeric_limits<float>::infinity());
    flann::Matrix<float> q(const_cast<float*>(queries), static_cast<size_t>(n),
                           static_cast<size_t>(data_.dim));
    flann::Matrix<size_t> mi(idx.data(), static_cast<size_t>(n), static_cast<size_t>(k));
    flann::Matrix<float> md(dst.data(), static_cast<size_t>(n), static_cast<size_t>(k));
    flann::SearchParams sp(checks_);
    sp.cores = 1;
    sp.sorted = true;
    try {
      flann_->knnSearch(q, mi, md, static_cast<size_t>(k), sp);
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("FLANN failed: ", e.what()));
    }
    std::vector<std::pair<float, int64_t>> row;
    for (int i = 0; i < n; ++i) {
      row.clear();
      for (int j = 0; j < k; ++j) {
        const size_t id = idx[static_cast<size_t>(i) * k + j];
        if (id >= static_cast<size_t>(data_.rows)) continue;  // Not filled by FLANN.
        row.emplace_back(dst[static_cast<size_t>(i) * k + j], static_cast<int64_t>(id));
      }
      std::sort(row.begin(), row.end());
      for (size_t j = 0; j < row.size(); ++j) {
        sq_dists[static_cast<size_t>(i) * stride + j] = row[j].first;
        ids[static_cast<size_t>(i) * stride + j] = row[j].second;
      }
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::string> SaveBlob() const override {
    std::lock_guard<std::mutex> lock(save_mu_);
    char* buf = nullptr;
    size_t size = 0;
    FILE* f = open_memstream(&buf, &size);
    if (f == nullptr) return absl::InternalError("open_memstream failed");
    bool saved = true;
    std::string error;
    try {
      // saveIndex only reads the index; it is non-const in FLANN's API.
      flann_->saveIndex(f);
    } catch (const std::exception& e) {
      saved = false;
      error = e.what();
    }
    std::fclose(f);
    std::string blob;
    if (saved) blob.assign(buf, size);
    std::free(buf);
    if (!saved) return absl::InternalError(absl::StrCat("FLANN save failed: ", error));
    return blob;
  }

 private:
  flann::Matrix<float> Dataset() const {
    return flann::Matrix<float>(const_cast<float*>(data_.values), static_cast<size_t>(data_.rows),
                                static_cast<size_t>(data_.dim));
  }

  KnnMatrix data_;
  int checks_;
  std::unique_ptr<FlannIndex> flann_;  // Points into the matrix.
  mutable std::mutex save_mu_;
};

absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildFlann(FlannKind kind, const KnnMatrix& data,
                                                             const KnnParams& params) {
  auto index = std::make_unique<FlannKnn>(data, params);
  if (absl::Status s = index->Create(kind, params); !s.ok()) return s;
  if (absl::Status s = index->Build(params.seed); !s.ok()) return s;
  return std::unique_ptr<const KnnBackend>(std::move(index));
}

absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadFlann(FlannKind kind, std::string_view blob,
                                                            const KnnMatrix& data,
                                                            const KnnParams& params) {
  if (blob.empty()) return absl::DataLossError("FLANN backend has an empty blob");
  auto index = std::make_unique<FlannKnn>(data, params);
  if (absl::Status s = index->Create(kind, params); !s.ok()) return s;
  if (absl::Status s = index->Load(kind, blob); !s.ok()) return s;
  return std::unique_ptr<const KnnBackend>(std::move(index));
}

}  // namespace

absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildFlannKdTree(const KnnMatrix& data,
                                                                   const KnnParams& params) {
  return BuildFlann(FlannKind::kKdTree, data, params);
}
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadFlannKdTree(std::string_view blob,
                                                                  const KnnMatrix& data,
                                                                  KnnParams* params) {
  return LoadFlann(FlannKind::kKdTree, blob, data, *params);
}
absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildFlannKMeans(const KnnMatrix& data,
                                                                   const KnnParams& params) {
  return BuildFlann(FlannKind::kKMeans, data, params);
}
absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadFlannKMeans(std::string_view blob,
                                                                  const KnnMatrix& data,
                                                                  KnnParams* params) {
  return LoadFlann(FlannKind::kKMeans, blob, data, *params);
}

}  // namespace fingersynth
