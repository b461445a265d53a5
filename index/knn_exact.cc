#include "index/knn_exact.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace fingersynth {

float ExactSquaredDistance(const float* row, const float* query, int dim) {
  float s = 0.0f;
  for (int j = 0; j < dim; ++j) {
    const float diff = row[j] - query[j];
    s += diff * diff;
  }
  return s;
}

void ExactScan(const KnnMatrix& data, const float* query, int k,
               std::vector<std::pair<float, int64_t>>* scratch) {
  scratch->resize(static_cast<size_t>(data.rows));
  for (int r = 0; r < data.rows; ++r)
    (*scratch)[r] = {ExactSquaredDistance(data.row(r), query, data.dim), r};
  std::partial_sort(scratch->begin(), scratch->begin() + k, scratch->end());
}

namespace {

class ExactKnn final : public KnnBackend {
 public:
  explicit ExactKnn(const KnnMatrix& data) : data_(data) {}

  absl::Status Search(const float* queries, int n, int k, int stride, int64_t* ids,
                      float* sq_dists) const override {
    std::vector<std::pair<float, int64_t>> scratch;
    for (int i = 0; i < n; ++i) {
      ExactScan(data_, queries + static_cast<size_t>(i) * data_.dim, k, &scratch);
      for (int j = 0; j < k; ++j) {
        sq_dists[static_cast<size_t>(i) * stride + j] = scratch[j].first;
        ids[static_cast<size_t>(i) * stride + j] = scratch[j].second;
      }
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::string> SaveBlob() const override { return std::string(); }

 private:
  KnnMatrix data_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildExactKnn(const KnnMatrix& data,
                                                                const KnnParams& /*params*/) {
  return std::make_unique<const ExactKnn>(data);
}

absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadExactKnn(std::string_view blob,
                                                               const KnnMatrix& data,
                                                               KnnParams* params) {
  if (!blob.empty()) {
    return absl::DataLossError(absl::StrCat("exact backend stores no blob, but ", blob.size(),
                                            " bytes follow the header"));
  }
  return BuildExactKnn(data, *params);
}

}  // namespace fingersynth
