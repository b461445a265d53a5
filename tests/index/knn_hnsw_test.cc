// The hnsw backend beyond the registry's contract tests (tests/index/knn_index_test.cc): recall at
// its default parameters against brute force, a deterministic build, its parameters carried by the
// blob, and a blob that passes the header's hashes but is malformed in every field the loader
// checks (the header hashes guard against corruption, not against a forged graph).
#include "index/knn_hnsw.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "index/knn_index.h"

namespace fingersynth {
namespace {

constexpr size_t kHeader = 80;  // KnnIndex's serialized header (index/knn_index.h)

std::vector<float> Clustered(int rows, int dim, int clusters, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  std::normal_distribution<float> g(0, 0.08f);
  std::vector<float> centres(static_cast<size_t>(clusters) * dim),
      out(static_cast<size_t>(rows) * dim);
  for (float& c : centres) c = u(rng);
  for (int r = 0; r < rows; ++r) {
    const int c = static_cast<int>(rng() % clusters);
    for (int d = 0; d < dim; ++d)
      out[static_cast<size_t>(r) * dim + d] = centres[c * dim + d] + g(rng);
  }
  return out;
}

KnnParams Hnsw() {
  KnnParams p;
  p.backend = KnnParams::kHnsw;
  return p;
}

// Brute-force ids of the k nearest rows, ties by id.
std::vector<int64_t> Truth(const std::vector<float>& data, int dim, const float* q, int k) {
  const int rows = static_cast<int>(data.size() / dim);
  std::vector<std::pair<float, int64_t>> all(rows);
  for (int r = 0; r < rows; ++r) {
    float s = 0;
    for (int d = 0; d < dim; ++d) {
      const float x = data[static_cast<size_t>(r) * dim + d] - q[d];
      s += x * x;
    }
    all[r] = {s, r};
  }
  std::partial_sort(all.begin(), all.begin() + k, all.end());
  std::vector<int64_t> ids;
  for (int j = 0; j < k; ++j) ids.push_back(all[j].second);
  return ids;
}

TEST(KnnHnsw, DefaultParametersReachTheRecallTheDocsQuote) {
  // 20k rows of 13 columns (as many as a large partition of segment features), one Gaussian
  // cloud: harder for a graph than clustered features (the bench's figures are on those).
  constexpr int kRows = 20000, kDim = 13, kQueries = 200, kK = 10;
  const std::vector<float> all = Clustered(kRows + kQueries, kDim, 1, 3);
  const std::vector<float> data(all.begin(), all.begin() + static_cast<size_t>(kRows) * kDim);
  const std::vector<float> q(all.begin() + static_cast<size_t>(kRows) * kDim, all.end());
  auto index = KnnIndex::Build(data, kRows, kDim, Hnsw());
  ASSERT_TRUE(index.ok()) << index.status();
  std::vector<int64_t> ids;
  std::vector<float> d;
  ASSERT_TRUE(index->Search(q.data(), kQueries, kDim, kK, &ids, &d).ok());
  int hits = 0;
  for (int i = 0; i < kQueries; ++i) {
    const auto want = Truth(data, kDim, q.data() + static_cast<size_t>(i) * kDim, kK);
    for (int j = 0; j < kK; ++j)
      hits += std::count(want.begin(), want.end(), ids[static_cast<size_t>(i) * kK + j]) > 0;
  }
  const double recall = static_cast<double>(hits) / (kQueries * kK);
  std::printf("hnsw recall@10 at 20k rows, defaults = %.4f\n", recall);
  EXPECT_GE(recall, 0.95);
}

TEST(KnnHnsw, TheBuildIsDeterministicAndTheBlobCarriesTheParameters) {
  constexpr int kRows = 2000, kDim = 8;
  const std::vector<float> data = Clustered(kRows, kDim, 10, 5);
  KnnParams p = Hnsw();
  p.hnsw_m = 7;
  p.hnsw_ef_construction = 50;
  p.hnsw_ef_search = 90;
  p.seed = 12;
  auto a = KnnIndex::Build(data, kRows, kDim, p);
  auto b = KnnIndex::Build(data, kRows, kDim, p);
  ASSERT_TRUE(a.ok() && b.ok());
  const std::string bytes = a->Serialize();
  EXPECT_TRUE(bytes == b->Serialize()) << "two builds of the same data differ";
  auto back = KnnIndex::Deserialize(bytes, data, kRows, kDim);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->params().hnsw_m, 7);
  EXPECT_EQ(back->params().hnsw_ef_construction, 50);
  EXPECT_EQ(back->params().hnsw_ef_search, 90);
  EXPECT_EQ(back->params().seed, 12u);
  EXPECT_TRUE(back->Serialize() == bytes);
  // Another seed draws other levels: another graph.
  p.seed = 13;
  auto c = KnnIndex::Build(data, kRows, kDim, p);
  ASSERT_TRUE(c.ok());
  EXPECT_FALSE(c->Serialize() == bytes);
}

class KnnHnswBlob : public ::testing::Test {
 protected:
  static constexpr int kRows = 300, kDim = 4;
  void SetUp() override {
    data_ = Clustered(kRows, kDim, 5, 9);
    KnnParams p = Hnsw();
    p.hnsw_m = 4;  // small lists: more rows reach upper levels
    auto index = KnnIndex::Build(data_, kRows, kDim, p);
    ASSERT_TRUE(index.ok());
    blob_ = index->Serialize().substr(kHeader);
  }
  absl::Status Load(const std::string& blob) const {
    KnnParams p = Hnsw();
    const KnnMatrix m{data_.data(), kRows, kDim};
    return LoadHnsw(blob, m, &p).status();
  }
  uint32_t U32(size_t at) const {
    uint32_t v;
    std::memcpy(&v, blob_.data() + at, 4);
    return v;
  }
  std::string WithU32(size_t at, uint32_t v) const {
    std::string b = blob_;
    std::memcpy(b.data() + at, &v, 4);
    return b;
  }
  // Offsets: magic 0, M 8, ef_construction 12, ef_search 16, seed 20, rows 24, max level 32,
  // entry 36, rows from 40.
  std::vector<float> data_;
  std::string blob_;
};

TEST_F(KnnHnswBlob, TheRecordedBlobLoads) { EXPECT_TRUE(Load(blob_).ok()) << Load(blob_); }

TEST_F(KnnHnswBlob, EveryTruncationIsDataLoss) {
  for (size_t n = 0; n < blob_.size(); n += (n < 64 ? 1 : 7)) {
    const absl::Status s = Load(blob_.substr(0, n));
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << n << ": " << s;
  }
  EXPECT_EQ(Load(blob_ + "x").code(), absl::StatusCode::kDataLoss);
}

TEST_F(KnnHnswBlob, EachHeaderFieldIsChecked) {
  std::string bad = blob_;
  bad[0] = 'X';
  EXPECT_NE(Load(bad).message().find("magic"), std::string::npos);
  EXPECT_NE(Load(WithU32(8, 1)).message().find("hnsw_m"), std::string::npos);
  EXPECT_NE(Load(WithU32(12, 0)).message().find("hnsw_ef_construction"), std::string::npos);
  EXPECT_NE(Load(WithU32(16, 20000)).message().find("hnsw_ef_search"), std::string::npos);
  EXPECT_NE(Load(WithU32(24, kRows + 1)).message().find("rows"), std::string::npos);
  EXPECT_NE(Load(WithU32(32, 65)).message().find("top level"), std::string::npos);
  EXPECT_NE(Load(WithU32(36, kRows)).message().find("entry point"), std::string::npos);
  // An entry point below the top level.
  const uint32_t entry = U32(36);
  for (uint32_t other = 0; other < kRows; ++other) {
    if (other == entry) continue;
    const absl::Status s = Load(WithU32(36, other));
    if (!s.ok()) {
      EXPECT_NE(s.message().find("entry point"), std::string::npos) << s;
      break;
    }
  }
}

TEST_F(KnnHnswBlob, ListsOutOfRangeAreDataLoss) {
  // Row 0: level at 40, level-0 count at 44, its first neighbour at 48.
  const uint32_t count0 = U32(44);
  ASSERT_GT(count0, 0u);
  EXPECT_NE(Load(WithU32(48, kRows)).message().find("links to row"), std::string::npos);
  EXPECT_NE(Load(WithU32(48, 0)).message().find("links to row 0"), std::string::npos);  // itself
  EXPECT_NE(Load(WithU32(44, 9)).message().find("at most 8"), std::string::npos);       // 2 M
  EXPECT_EQ(Load(WithU32(40, U32(32) + 1)).code(), absl::StatusCode::kDataLoss);        // level
}

TEST_F(KnnHnswBlob, AnUpperLinkToARowWithoutThatLevelIsDataLoss) {
  // Find a row with level ≥ 1 and point its first level-1 link at a level-0 row.
  size_t at = 40;
  std::vector<uint32_t> levels(kRows);
  std::vector<size_t> level1_first_link(kRows, 0);
  for (int r = 0; r < kRows; ++r) {
    levels[r] = U32(at);
    at += 4;
    for (uint32_t l = 0; l <= levels[r]; ++l) {
      const uint32_t count = U32(at);
      if (l == 1 && count > 0) level1_first_link[r] = at + 4;
      at += 4 + 4 * count;
    }
  }
  ASSERT_EQ(at, blob_.size());
  const auto low = std::find(levels.begin(), levels.end(), 0u) - levels.begin();
  for (int r = 0; r < kRows; ++r) {
    if (level1_first_link[r] == 0) continue;
    const absl::Status s = Load(WithU32(level1_first_link[r], static_cast<uint32_t>(low)));
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
    EXPECT_NE(s.message().find("has no level 1"), std::string::npos) << s;
    return;
  }
  FAIL() << "no row has a level-1 link";
}

}  // namespace
}  // namespace fingersynth
