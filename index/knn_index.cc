#include "index/knn_index.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/hash.h"
#include "core/status.h"
#include "index/knn_backend.h"
#include "index/knn_registry.h"

namespace fingersynth {
namespace {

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

}  // namespace

absl::Status KnnParams::Validate() const {
  if (absl::Status s = KnnBackendByName(backend).status(); !s.ok()) {
    return WithContext(s, "KnnParams.backend");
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
  if (hnsw_m < 2 || hnsw_m > 200) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnParams.hnsw_m must be in [2, 200], got ", hnsw_m));
  }
  if (hnsw_ef_construction < 1 || hnsw_ef_construction > 10000) {
    return absl::InvalidArgumentError(absl::StrCat(
        "KnnParams.hnsw_ef_construction must be in [1, 10000], got ", hnsw_ef_construction));
  }
  if (hnsw_ef_search < 1 || hnsw_ef_search > 10000) {
    return absl::InvalidArgumentError(
        absl::StrCat("KnnParams.hnsw_ef_search must be in [1, 10000], got ", hnsw_ef_search));
  }
  return absl::OkStatus();
}

struct KnnIndex::Impl {
  std::vector<float> data;  // Declared before `backend`, which points into it.
  int rows = 0;
  int dim = 0;
  KnnParams params;
  const KnnBackendInfo* info = nullptr;
  uint64_t data_hash = 0;
  std::unique_ptr<const KnnBackend> backend;

  KnnMatrix Matrix() const { return KnnMatrix{data.data(), rows, dim}; }
};

absl::StatusOr<KnnIndex> KnnIndex::Build(std::vector<float> data_row_major, int rows, int dim,
                                         const KnnParams& params) {
  constexpr char kCtx[] = "KnnIndex::Build";
  FS_RETURN_IF_ERROR(WithContext(params.Validate(), kCtx));
  FS_RETURN_IF_ERROR(WithContext(ValidateData(data_row_major, rows, dim), kCtx));
  auto impl = std::make_shared<Impl>();
  FS_ASSIGN_OR_RETURN(impl->info, KnnBackendByName(params.backend));
  impl->data = std::move(data_row_major);
  impl->rows = rows;
  impl->dim = dim;
  impl->params = params;
  impl->data_hash = DataHash(impl->data, rows, dim);
  FS_ASSIGN_OR_RETURN(impl->backend, WithContext(impl->info->build(impl->Matrix(), params), kCtx));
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
  return WithContext(im.backend->Search(queries, n, k_eff, k, ids->data(), sq_dists->data()),
                     "KnnIndex::Search");
}

std::string KnnIndex::Serialize() const {
  const Impl& im = *impl_;
  absl::StatusOr<std::string> saved = im.backend->SaveBlob();
  const std::string blob = saved.ok() ? *std::move(saved) : std::string();
  std::string out(kHeaderSize, '\0');
  std::memcpy(out.data(), kMagic, sizeof(kMagic));
  Put<uint32_t>(&out, 8, kKnnFormatVersion);
  Put<uint32_t>(&out, 12, im.info->id);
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
  FS_ASSIGN_OR_RETURN(const KnnBackendInfo* info,
                      WithContext(KnnBackendById(Get<uint32_t>(bytes, 12)), kCtx));
  KnnParams params;
  params.backend = std::string(info->name);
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
  FS_RETURN_IF_ERROR(WithContext(ValidateData(data, rows, dim), kCtx));
  const uint64_t data_hash = DataHash(data, rows, dim);
  if (data_hash != Get<uint64_t>(bytes, 48)) {
    return absl::InvalidArgumentError(
        absl::StrCat(kCtx, ": data matrix does not match the one the index was built on"));
  }

  // Everything the backend will read has been verified; only now hand it the blob.
  auto impl = std::make_shared<Impl>();
  impl->data = std::move(data);
  impl->rows = rows;
  impl->dim = dim;
  impl->params = std::move(params);
  impl->info = info;
  impl->data_hash = data_hash;
  FS_ASSIGN_OR_RETURN(impl->backend, WithContext(info->load(blob, impl->Matrix(), &impl->params),
                                                 absl::StrCat(kCtx, ": ", info->name, " backend")));
  return KnnIndex(std::move(impl));
}

int KnnIndex::rows() const { return impl_->rows; }
int KnnIndex::dim() const { return impl_->dim; }
const KnnParams& KnnIndex::params() const { return impl_->params; }

}  // namespace fingersynth
