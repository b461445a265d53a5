// The full 135-take demo database (built by the ctest fixture ingest_demo_db, see
// tests/CMakeLists.txt; path in FINGERSYNTH_DEMO_DB): self-queries and recall of the shipped
// index against brute force, with the default parameters.
#include <gtest/gtest.h>

#include <cstdlib>
#include <random>

#include "index/database.h"

namespace fingersynth {
namespace {

std::shared_ptr<const Database> OpenDemo() {
  const char* path = std::getenv("FINGERSYNTH_DEMO_DB");
  EXPECT_NE(path, nullptr) << "FINGERSYNTH_DEMO_DB is not set (run through ctest)";
  if (path == nullptr) return nullptr;
  auto db = Database::Open(path);
  EXPECT_TRUE(db.ok()) << db.status();
  return db.ok() ? *db : nullptr;
}

TEST(DemoDatabase, HasTheWholeSessionWithDefaults) {
  auto db = OpenDemo();
  ASSERT_NE(db, nullptr);
  const DatabaseContents& c = db->contents();
  EXPECT_EQ(c.takes.size(), 135u);
  EXPECT_EQ(c.partitions.size(), 4u);
  EXPECT_EQ(c.knn.backend, KnnParams().backend);
  EXPECT_EQ(c.knn.checks, KnnParams().checks);
  EXPECT_EQ(c.features.ToJson(), FeatureSpec().ToJson());
  int interaction = 0;
  for (const DbSegment& s : c.segments) interaction += s.interaction();
  EXPECT_GT(interaction, 300);
}

TEST(DemoDatabase, SelfQueriesReturnTheSegmentFirst) {
  auto db = OpenDemo();
  ASSERT_NE(db, nullptr);
  const DatabaseContents& c = db->contents();
  const int raw = db->raw_dim();
  int total = 0, first = 0;
  for (size_t p = 0; p < c.partitions.size(); ++p) {
    const DbPartition& part = c.partitions[p];
    std::vector<float> q;
    for (int32_t id : part.segments) {
      q.insert(q.end(), c.raw_features.begin() + static_cast<size_t>(id) * raw,
               c.raw_features.begin() + static_cast<size_t>(id + 1) * raw);
    }
    DatabaseSearchResult r;
    const int n = static_cast<int>(part.segments.size());
    ASSERT_TRUE(db->Search(static_cast<int>(p), q.data(), n, raw, 1, &r).ok());
    for (int i = 0; i < n; ++i) {
      ++total;
      first += r.segments[i] == part.segments[i];
    }
  }
  const double frac = static_cast<double>(first) / total;
  EXPECT_GE(frac, 0.99) << first << " of " << total;
  RecordProperty("self_query_first", std::to_string(frac));
}

// Recall@10 of the shipped (approximate) index against brute force over the same projected
// features, for queries that are database segments perturbed by noise at the scale of the
// neighbour distances (self-queries alone would make the first hit trivial).
TEST(DemoDatabase, RecallAt10AgainstBruteForce) {
  auto db = OpenDemo();
  ASSERT_NE(db, nullptr);
  const DatabaseContents& c = db->contents();
  constexpr int k = 10;
  std::mt19937 rng(11);
  long hits = 0, wanted = 0;
  for (const DbPartition& part : c.partitions) {
    const int n = static_cast<int>(part.segments.size()), d = part.projection.dim;
    if (n <= k) continue;
    KnnParams exact;
    exact.backend = KnnParams::kExact;
    auto oracle = KnnIndex::Build(part.features, n, d, exact);
    ASSERT_TRUE(oracle.ok());
    // Noise: the median distance to the nearest other segment, per dimension.
    std::vector<int64_t> ids;
    std::vector<float> dist;
    ASSERT_TRUE(oracle->Search(part.features.data(), n, d, 2, &ids, &dist).ok());
    std::vector<float> nn;
    for (int i = 0; i < n; ++i) nn.push_back(std::sqrt(dist[2 * i + 1]));
    std::nth_element(nn.begin(), nn.begin() + n / 2, nn.end());
    std::normal_distribution<float> noise(0.0f, nn[n / 2] / std::sqrt(static_cast<float>(d)));
    std::vector<float> q = part.features;
    for (float& x : q) x += noise(rng);
    std::vector<int64_t> approx_ids, exact_ids;
    std::vector<float> approx_d, exact_d;
    ASSERT_TRUE(part.index->Search(q.data(), n, d, k, &approx_ids, &approx_d).ok());
    ASSERT_TRUE(oracle->Search(q.data(), n, d, k, &exact_ids, &exact_d).ok());
    long part_hits = 0;
    for (int i = 0; i < n; ++i) {
      for (int a = 0; a < k; ++a) {
        for (int b = 0; b < k; ++b) {
          if (approx_ids[i * k + a] == exact_ids[i * k + b]) {
            ++part_hits;
            break;
          }
        }
      }
    }
    hits += part_hits;
    wanted += static_cast<long>(n) * k;
    RecordProperty(part.name() + "_recall10",
                   std::to_string(static_cast<double>(part_hits) / (static_cast<double>(n) * k)));
  }
  ASSERT_GT(wanted, 0);
  const double recall = static_cast<double>(hits) / wanted;
  EXPECT_GE(recall, 0.95);
  RecordProperty("recall10", std::to_string(recall));
  std::printf("recall@10 = %.4f over %ld neighbours\n", recall, wanted);
}

}  // namespace
}  // namespace fingersynth
