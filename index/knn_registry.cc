#include "index/knn_registry.h"

#include <cstddef>
#include <iterator>

#include "absl/strings/str_cat.h"
#include "index/knn_exact.h"
#include "index/knn_flann.h"
#include "index/knn_hnsw.h"
#include "index/knn_nanoflann.h"

namespace fingersynth {
namespace {

// The one table of kNN backends. A new backend: its file pair and one line here (a new, never
// reused id; see knn_registry.h).
// clang-format off
constexpr KnnBackendInfo kBackends[] = {
    // name                 id  build              load
    {KnnParams::kExact,      0, &BuildExactKnn,    &LoadExactKnn},
    {KnnParams::kKdTree,     1, &BuildFlannKdTree, &LoadFlannKdTree},
    {KnnParams::kKMeansTree, 2, &BuildFlannKMeans, &LoadFlannKMeans},
    {KnnParams::kExactKdTree, 3, &BuildNanoflannKdTree, &LoadNanoflannKdTree},
    {KnnParams::kHnsw,       4, &BuildHnsw,        &LoadHnsw},
};
// clang-format on

constexpr bool ValidName(std::string_view name) {
  if (name.empty()) return false;
  for (char c : name) {
    if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_')) return false;
  }
  return true;
}

// Names valid and unique, ids unique and ascending (KnnBackends() is in id order), factories set.
constexpr bool TableIsConsistent() {
  for (size_t i = 0; i < std::size(kBackends); ++i) {
    const KnnBackendInfo& a = kBackends[i];
    if (a.name == nullptr || !ValidName(a.name) || a.build == nullptr || a.load == nullptr) {
      return false;
    }
    if (i > 0 && a.id <= kBackends[i - 1].id) return false;
    for (size_t j = 0; j < i; ++j) {
      if (std::string_view(kBackends[j].name) == a.name) return false;
    }
  }
  return true;
}
static_assert(TableIsConsistent(), "kBackends: bad name, duplicate name, ids not ascending");

}  // namespace

std::span<const KnnBackendInfo> KnnBackends() { return kBackends; }

std::string KnnBackendNames() {
  std::string out;
  for (const KnnBackendInfo& b : kBackends) absl::StrAppend(&out, out.empty() ? "" : ", ", b.name);
  return out;
}

absl::StatusOr<const KnnBackendInfo*> KnnBackendByName(std::string_view name) {
  for (const KnnBackendInfo& b : kBackends) {
    if (std::string_view(b.name) == name) return &b;
  }
  return absl::InvalidArgumentError(absl::StrCat("unknown kNN backend \"", std::string(name),
                                                 "\" (known: ", KnnBackendNames(), ")"));
}

absl::StatusOr<const KnnBackendInfo*> KnnBackendById(uint32_t id) {
  std::string known;
  for (const KnnBackendInfo& b : kBackends) {
    if (b.id == id) return &b;
    absl::StrAppend(&known, known.empty() ? "" : ", ", b.id, " ", b.name);
  }
  return absl::UnimplementedError(
      absl::StrCat("unknown kNN backend id ", id, " (this build knows ", known, ")"));
}

}  // namespace fingersynth
