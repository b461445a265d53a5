#include "index/knn_exact.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace fingersynth {
namespace {

class ExactKnn final : public KnnBackend {
 public:
  explicit ExactKnn(const KnnMatrix& data) : data_(data) {}

  absl::Status Search(const float* queries, int n, int k, int stride, int64_t* ids,
                      float* sq_dists) const override {
    std::vector<std::pair<float, int64_t>> scratch(static_cast<size_t>(data_.rows));
    for (int i = 0; i < n; ++i) {
      const float* q = queries + static_cast<size_t>(i) * data_.dim;
      for (int r = 0; r < data_.rows; ++r) {
        const float* p = data_.row(r);
        float s = 0.0f;
        for (int j = 0; j < data_.dim; ++j) {
          const float diff = p[j] - q[j];
          s += diff * diff;
        }
        scratch[r] = {s, r};
      }
      std::partial_sort(scratch.begin(), scratch.begin() + k, scratch.end());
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
                                                               const KnnParams& params) {
  if (!blob.empty()) {
    return absl::DataLossError(absl::StrCat("exact backend stores no blob, but ", blob.size(),
                                            " bytes follow the header"));
  }
  return BuildExactKnn(data, params);
}

}  // namespace fingersynth
