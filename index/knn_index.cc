#include "index/knn_index.h"

#include "core/hash.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <flann/flann.hpp>
#include <limits>
#include <mutex>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/status.h"

namespace fingersynth {
namespace {

using FlannDistance = flann::L2<float>;
using FlannIndex = flann::NNIndex<FlannDistance>;

constexpr char kMagic[8] = {'F', 'S', 'K', 'N', 'N', '\0', '\0', '\0'};
constexpr size_t kHeaderHashOffset = 72;
constexpr size_t kHeaderSize = 80;

uint64_t DataHash(const std::vector<float>& data, int rows, int dim) {
  return HashFloatMatrix(data, rows, dim);
}

template <typename T>
void Put(std::string* out, size_t offset, T value) {
  std::memcpy(out->data() + offset, &value, sizeof(T));
}

template <typename T>
T Get(std::string_view in, size_t offset) {
  T value;
  std::memcpy(&value, in.data() + offset, sizeof(T));
  return value;
}

absl::Status ValidateData(const std::vector<float>& data, int rows, int dim) {
  if (rows <= 0) return absl::InvalidArgumentError(absl::StrCat("rows must be > 0, got ", rows));
  if (dim <= 0) return absl::InvalidArgumentError(absl::StrCat("dim must be > 0, got ", dim));
  const uint64_t expected = static_cast<uint64_t>(rows) * static_cast<uint64_t>(dim);
  if (data.size() != expected) {
    return absl::InvalidArgumentError(absl::StrCat("data has ", data.size(),
                                                   " floats, expected rows (", rows, ") * dim (",
                                                   dim, ") = ", expected));
  }
  for (size_t i = 0; i < data.size(); ++i) {
    if (!std::isfinite(data[i])) {
      return absl::InvalidArgumentError(absl::StrCat("data row ", i / dim, " column ", i % dim,
                                                     " is not finite (", data[i], ")"));
    }
  }
  return absl::OkStatus();
}

flann::IndexParams FlannParams(const KnnParams& p) {
  if (p.backend == KnnParams::kKMeansTree) {
    return flann::KMeansIndexParams(p.branching, p.iterations, flann::FLANN_CENTERS_RANDOM, 0.2f);
  }
  return flann::KDTreeIndexParams(p.trees);
}

std::mutex& BuildMutex() {
  static std::mutex* mu = new std::mutex;
  return *mu;
}

}  // namespace

absl::Status KnnParams::Validate() const {
  if (backend != kExact && backend != kKdTree && backend != kKMeansTree) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnParams.backend: unknown value ", static_cast<uint32_t>(backend)));
  }
  if (trees < 1 || trees > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnParams.trees must be in [1, 64], got ", trees));
  }
  if (checks < 1 || checks > (1 << 30)) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnParams.checks must be in [1, 2^30], got ", checks));
  }
  if (branching < 2 || branching > 1024) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnParams.branching must be in [2, 1024], got ", branching));
  }
  if (iterations < 1 || iterations > 1000) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnParams.iterations must be in [1, 1000], got ", iterations));
  }
  return absl::OkStatus();
}

struct KnnIndex::Impl {
  std::vector<float> data;
  int rows = 0;
  int dim = 0;
  KnnParams params;
  uint64_t data_hash = 0;
  std::unique_ptr<FlannIndex> flann;  // Null for kExact. Points into `data`.
  mutable std::mutex save_mu;

  flann::Matrix<float> Dataset() const {
    return flann::Matrix<float>(const_cast<float*>(data.data()), static_cast<size_t>(rows),
                                static_cast<size_t>(dim));
  }

  // Creates the (unbuilt) FLANN index over `data`.
  absl::Status CreateFlann() {
    try {
      flann = std::unique_ptr<FlannIndex>(flann::create_index_by_type<FlannDistance>(
          params.backend == KnnParams::kKMeansTree ? flann::FLANN_INDEX_KMEANS
                                                   : flann::FLANN_INDEX_KDTREE,
          Dataset(), FlannParams(params), FlannDistance()));
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("FLANN index creation failed: ", e.what()));
    }
    return absl::OkStatus();
  }

  void SearchExact(const float* q, int k_eff, int64_t* ids, float* dists,
                   std::vector<std::pair<float, int64_t>>* scratch) const {
    scratch->resize(static_cast<size_t>(rows));
    for (int r = 0; r < rows; ++r) {
      const float* p = data.data() + static_cast<size_t>(r) * dim;
      float s = 0.0f;
      for (int j = 0; j < dim; ++j) {
        const float diff = p[j] - q[j];
        s += diff * diff;
      }
      (*scratch)[r] = {s, r};
    }
    std::partial_sort(scratch->begin(), scratch->begin() + k_eff, scratch->end());
    for (int j = 0; j < k_eff; ++j) {
      dists[j] = (*scratch)[j].first;
      ids[j] = (*scratch)[j].second;
    }
  }
};

absl::StatusOr<KnnIndex> KnnIndex::Build(std::vector<float> data_row_major, int rows, int dim,
                                         const KnnParams& params) {
  FS_RETURN_IF_ERROR(WithContext(params.Validate(), "KnnIndex::Build"));
  FS_RETURN_IF_ERROR(WithContext(ValidateData(data_row_major, rows, dim), "KnnIndex::Build"));
  auto impl = std::make_shared<Impl>();
  impl->data = std::move(data_row_major);
  impl->rows = rows;
  impl->dim = dim;
  impl->params = params;
  impl->data_hash = DataHash(impl->data, rows, dim);
  if (params.backend != KnnParams::kExact) {
    FS_RETURN_IF_ERROR(impl->CreateFlann());
    std::lock_guard<std::mutex> lock(BuildMutex());
    try {
      flann::seed_random(params.seed);
      impl->flann->buildIndex();
    } catch (const std::exception& e) {
      return absl::InternalError(absl::StrCat("KnnIndex::Build: FLANN build failed: ", e.what()));
    }
  }
  return KnnIndex(std::move(impl));
}

absl::Status KnnIndex::Search(const float* queries, int n, int dim, int k,
                              std::vector<int64_t>* ids, std::vector<float>* sq_dists) const {
  const Impl& im = *impl_;
  if (ids == nullptr || sq_dists == nullptr) {
    return absl::InvalidArgumentError("KnnIndex::Search: null output vector");
  }
  if (dim != im.dim) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnIndex::Search: query dim ", dim, " != index dim ", im.dim));
  }
  if (n < 0) return absl::InvalidArgumentError(absl::StrCat("KnnIndex::Search: n = ", n, " < 0"));
  if (k <= 0) return absl::InvalidArgumentError(absl::StrCat("KnnIndex::Search: k = ", k, " <= 0"));
  if (n > 0 && queries == nullptr) {
    return absl::InvalidArgumentError("KnnIndex::Search: null queries with n > 0");
  }
  const size_t total = static_cast<size_t>(n) * static_cast<size_t>(dim);
  for (size_t i = 0; i < total; ++i) {
    if (!std::isfinite(queries[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("KnnIndex::Search: query ", i / dim, " column ", i % dim, " is not finite"));
    }
  }
  const size_t out_size = static_cast<size_t>(n) * static_cast<size_t>(k);
  ids->assign(out_size, -1);
  sq_dists->assign(out_size, std::numeric_limits<float>::infinity());
  if (n == 0) return absl::OkStatus();
  const int k_eff = std::min(k, im.rows);

  if (im.flann == nullptr) {
    std::vector<std::pair<float, int64_t>> scratch;
    for (int i = 0; i < n; ++i) {
      im.SearchExact(queries + static_cast<size_t>(i) * dim, k_eff,
                     ids->data() + static_cast<size_t>(i) * k,
                     sq_dists->data() + static_cast<size_t>(i) * k, &scratch);
    }
    return absl::OkStatus();
  }

  std::vector<size_t> idx(static_cast<size_t>(n) * k_eff, static_cast<size_t>(-1));
  std::vector<float> dst(static_cast<size_t>(n) * k_eff, std::numeric_limits<float>::infinity());
  flann::Matrix<float> q(const_cast<float*>(queries), static_cast<size_t>(n),
                         static_cast<size_t>(dim));
  flann::Matrix<size_t> mi(idx.data(), static_cast<size_t>(n), static_cast<size_t>(k_eff));
  flann::Matrix<float> md(dst.data(), static_cast<size_t>(n), static_cast<size_t>(k_eff));
  flann::SearchParams sp(im.params.checks);
  sp.cores = 1;
  sp.sorted = true;
  try {
    im.flann->knnSearch(q, mi, md, static_cast<size_t>(k_eff), sp);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("KnnIndex::Search: FLANN failed: ", e.what()));
  }
  std::vector<std::pair<float, int64_t>> row;
  for (int i = 0; i < n; ++i) {
    row.clear();
    for (int j = 0; j < k_eff; ++j) {
      const size_t id = idx[static_cast<size_t>(i) * k_eff + j];
      if (id >= static_cast<size_t>(im.rows)) continue;  // Not filled by FLANN.
      row.emplace_back(dst[static_cast<size_t>(i) * k_eff + j], static_cast<int64_t>(id));
    }
    std::sort(row.begin(), row.end());
    for (size_t j = 0; j < row.size(); ++j) {
      (*sq_dists)[static_cast<size_t>(i) * k + j] = row[j].first;
      (*ids)[static_cast<size_t>(i) * k + j] = row[j].second;
    }
  }
  return absl::OkStatus();
}

std::string KnnIndex::Serialize() const {
  const Impl& im = *impl_;
  std::string blob;
  if (im.flann != nullptr) {
    std::lock_guard<std::mutex> lock(im.save_mu);
    char* buf = nullptr;
    size_t size = 0;
    FILE* f = open_memstream(&buf, &size);
    if (f != nullptr) {
      bool saved = true;
      try {
        // saveIndex only reads the index; it is non-const in FLANN's API.
        im.flann->saveIndex(f);
      } catch (const std::exception&) {
        saved = false;  // Leaves the blob empty, which Deserialize() rejects.
      }
      std::fclose(f);
      if (saved) blob.assign(buf, size);
    }
    std::free(buf);
  }
  std::string out(kHeaderSize, '\0');
  std::memcpy(out.data(), kMagic, sizeof(kMagic));
  Put<uint32_t>(&out, 8, kKnnFormatVersion);
  Put<uint32_t>(&out, 12, static_cast<uint32_t>(im.params.backend));
  Put<uint64_t>(&out, 16, static_cast<uint64_t>(im.rows));
  Put<uint32_t>(&out, 24, static_cast<uint32_t>(im.dim));
  Put<int32_t>(&out, 28, im.params.trees);
  Put<int32_t>(&out, 32, im.params.checks);
  Put<uint32_t>(&out, 36, im.params.seed);
  Put<int32_t>(&out, 40, im.params.branching);
  Put<int32_t>(&out, 44, im.params.iterations);
  Put<uint64_t>(&out, 48, im.data_hash);
  Put<uint64_t>(&out, 56, Fnv1a(blob.data(), blob.size()));
  Put<uint64_t>(&out, 64, static_cast<uint64_t>(blob.size()));
  Put<uint64_t>(&out, kHeaderHashOffset, Fnv1a(out.data(), kHeaderHashOffset));
  out += blob;
  return out;
}

absl::StatusOr<KnnIndex> KnnIndex::Deserialize(std::string_view bytes, std::vector<float> data,
                                               int rows, int dim) {
  constexpr char kCtx[] = "KnnIndex::Deserialize";
  if (bytes.size() < kHeaderSize) {
    return absl::DataLossError(absl::StrCat(kCtx, ": truncated header (", bytes.size(),
                                            " bytes, need ", kHeaderSize, ")"));
  }
  if (std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0) {
    return absl::DataLossError(absl::StrCat(kCtx, ": bad magic, not an FSKNN index"));
  }
  const uint64_t header_hash = Get<uint64_t>(bytes, kHeaderHashOffset);
  if (header_hash != Fnv1a(bytes.data(), kHeaderHashOffset)) {
    return absl::DataLossError(absl::StrCat(kCtx, ": header hash mismatch (corrupt header)"));
  }
  const uint32_t version = Get<uint32_t>(bytes, 8);
  if (version == 0 || version > kKnnFormatVersion) {
    return absl::UnimplementedError(absl::StrCat(kCtx, ": unsupported format version ", version,
                                                 " (this build reads 1..", kKnnFormatVersion, ")"));
  }
  KnnParams params;
  const uint32_t backend = Get<uint32_t>(bytes, 12);
  params.backend = static_cast<KnnParams::Backend>(backend);
  params.trees = Get<int32_t>(bytes, 28);
  params.checks = Get<int32_t>(bytes, 32);
  params.seed = Get<uint32_t>(bytes, 36);
  params.branching = Get<int32_t>(bytes, 40);
  params.iterations = Get<int32_t>(bytes, 44);
  FS_RETURN_IF_ERROR(WithContext(params.Validate(), absl::StrCat(kCtx, ": header params")));
  const uint64_t stored_rows = Get<uint64_t>(bytes, 16);
  const uint32_t stored_dim = Get<uint32_t>(bytes, 24);
  if (stored_rows != static_cast<uint64_t>(rows) || stored_dim != static_cast<uint32_t>(dim)) {
    return absl::InvalidArgumentError(absl::StrCat(kCtx, ": index was built on ", stored_rows,
                                                   " x ", stored_dim, " data, got ", rows, " x ",
                                                   dim));
  }
  const uint64_t blob_len = Get<uint64_t>(bytes, 64);
  if (blob_len != bytes.size() - kHeaderSize) {
    return absl::DataLossError(absl::StrCat(kCtx, ": blob length ", blob_len, " but ",
                                            bytes.size() - kHeaderSize,
                                            " bytes follow the header (truncated or padded)"));
  }
  const std::string_view blob = bytes.substr(kHeaderSize);
  if (Get<uint64_t>(bytes, 56) != Fnv1a(blob.data(), blob.size())) {
    return absl::DataLossError(absl::StrCat(kCtx, ": blob hash mismatch (corrupt index blob)"));
  }
  if ((params.backend == KnnParams::kExact) != blob.empty()) {
    return absl::DataLossError(absl::StrCat(kCtx, ": blob presence does not match backend"));
  }
  FS_RETURN_IF_ERROR(WithContext(ValidateData(data, rows, dim), kCtx));
  const uint64_t data_hash = DataHash(data, rows, dim);
  if (data_hash != Get<uint64_t>(bytes, 48)) {
    return absl::InvalidArgumentError(
        absl::StrCat(kCtx, ": data matrix does not match the one the index was built on"));
  }

  // Everything FLANN will read has been verified; only now hand it the blob.
  auto impl = std::make_shared<Impl>();
  impl->data = std::move(data);
  impl->rows = rows;
  impl->dim = dim;
  impl->params = params;
  impl->data_hash = data_hash;
  if (params.backend != KnnParams::kExact) {
    FS_RETURN_IF_ERROR(impl->CreateFlann());
    FILE* f = fmemopen(const_cast<char*>(blob.data()), blob.size(), "rb");
    if (f == nullptr) return absl::InternalError(absl::StrCat(kCtx, ": fmemopen failed"));
    try {
      impl->flann->loadIndex(f);
    } catch (const std::exception& e) {
      std::fclose(f);
      return absl::DataLossError(absl::StrCat(kCtx, ": FLANN load failed: ", e.what()));
    }
    std::fclose(f);
    if (impl->flann->size() != static_cast<size_t>(rows) ||
        impl->flann->veclen() != static_cast<size_t>(dim)) {
      return absl::DataLossError(absl::StrCat(kCtx, ": FLANN blob size disagrees with header"));
    }
  }
  return KnnIndex(std::move(impl));
}

int KnnIndex::rows() const { return impl_->rows; }
int KnnIndex::dim() const { return impl_->dim; }
const KnnParams& KnnIndex::params() const { return impl_->params; }

}  // namespace fingersynth
