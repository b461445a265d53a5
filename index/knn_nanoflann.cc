#include "index/knn_nanoflann.h"

#include <algorithm>
#include <cstdint>
#include <exception>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "index/knn_exact.h"
#include "nanoflann.hpp"

namespace fingersynth {
namespace {

// nanoflann's dataset adaptor over our matrix.
struct MatrixSource {
  KnnMatrix m;
  size_t kdtree_get_point_count() const { return static_cast<size_t>(m.rows); }
  float kdtree_get_pt(size_t idx, size_t d) const { return m.row(static_cast<int>(idx))[d]; }
  template <class Box>
  bool kdtree_get_bbox(Box& /*box*/) const {
    return false;  // nanoflann computes it
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, MatrixSource>,
                                                 MatrixSource, -1, uint32_t>;

class NanoflannKdTree final : public KnnBackend {
 public:
  explicit NanoflannKdTree(const KnnMatrix& data)
      : source_{data},
        tree_(data.dim, source_, nanoflann::KDTreeSingleIndexAdaptorParams(kNanoflannLeafSize)) {}

  absl::Status Search(const float* queries, int n, int k, int stride, int64_t* ids,
                      float* sq_dists) const override {
    const KnnMatrix& m = source_.m;
    const int k1 = std::min(k + 1, m.rows);
    std::vector<uint32_t> found(k1);
    std::vector<float> found_d(k1);
    std::vector<std::pair<float, int64_t>> best;
    std::vector<std::pair<float, int64_t>> scan;
    for (int i = 0; i < n; ++i) {
      const float* q = queries + static_cast<size_t>(i) * m.dim;
      nanoflann::KNNResultSet<float, uint32_t> result(static_cast<size_t>(k1));
      result.init(found.data(), found_d.data());
      tree_.findNeighbors(result, q, nanoflann::SearchParams(0, 0.0f));
      const int got = static_cast<int>(result.size());
      best.clear();
      for (int r = 0; r < got; ++r)
        best.emplace_back(ExactSquaredDistance(m.row(static_cast<int>(found[r])), q, m.dim),
                          found[r]);
      std::sort(best.begin(), best.end());
      // Complete (every row returned), or the k-th strictly nearer than anything not returned.
      bool exact = got == m.rows;
      if (!exact && got == k1) {
        const float kth = best[k - 1].first;
        const float next = *std::max_element(found_d.begin(), found_d.begin() + got);
        exact = kth < next * (1 - kNanoflannRoundingMargin);
      }
      if (!exact) {  // a tie at the k-th place: the scan decides
        ExactScan(m, q, k, &scan);
        best.assign(scan.begin(), scan.begin() + k);
      }
      for (int j = 0; j < k; ++j) {
        sq_dists[static_cast<size_t>(i) * stride + j] = best[j].first;
        ids[static_cast<size_t>(i) * stride + j] = best[j].second;
      }
    }
    return absl::OkStatus();
  }

  absl::StatusOr<std::string> SaveBlob() const override { return std::string(); }

 private:
  MatrixSource source_;
  Tree tree_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<const KnnBackend>> BuildNanoflannKdTree(
    const KnnMatrix& data, const KnnParams& /*params*/) {
  try {
    return std::make_unique<const NanoflannKdTree>(data);
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("nanoflann kd-tree build failed: ", e.what()));
  }
}

absl::StatusOr<std::unique_ptr<const KnnBackend>> LoadNanoflannKdTree(std::string_view blob,
                                                                      const KnnMatrix& data,
                                                                      KnnParams* params) {
  if (!blob.empty()) {
    return absl::DataLossError(absl::StrCat("exact_kdtree backend stores no blob, but ",
                                            blob.size(), " bytes follow the header"));
  }
  return BuildNanoflannKdTree(data, *params);
}

}  // namespace fingersynth
