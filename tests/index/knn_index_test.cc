// The kNN contract (index/knn_index.h) for every backend of the registry (index/knn_registry.h):
// the parameterized suites below iterate the table, so a new backend is tested without editing
// this file. Independent truth: brute force computed here.
#include "index/knn_index.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "index/knn_registry.h"

namespace fingersynth {
namespace {

// Clustered points like real features: `clusters` centres in [-1, 1]^dim, Gaussian spread.
std::vector<float> Clustered(int rows, int dim, int clusters, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::normal_distribution<float> g(0.0f, 0.15f);
  std::vector<float> centres(static_cast<size_t>(clusters) * dim);
  for (float& c : centres) c = u(rng);
  std::vector<float> out(static_cast<size_t>(rows) * dim);
  std::uniform_int_distribution<int> pick(0, clusters - 1);
  for (int r = 0; r < rows; ++r) {
    const int c = pick(rng);
    for (int j = 0; j < dim; ++j)
      out[static_cast<size_t>(r) * dim + j] = centres[c * dim + j] + g(rng);
  }
  return out;
}

KnnParams WithBackend(const std::string& name) {
  KnnParams p;
  p.backend = name;
  return p;
}

std::vector<std::string> RegisteredBackends() {
  std::vector<std::string> out;
  for (const KnnBackendInfo& b : KnnBackends()) out.emplace_back(b.name);
  return out;
}

// Brute force (the oracle): k nearest of each query, sorted by (squared distance, id), padded.
void BruteForce(const std::vector<float>& data, int rows, int dim, const float* q, int n, int k,
                std::vector<int64_t>* ids, std::vector<float>* d) {
  ids->assign(static_cast<size_t>(n) * k, -1);
  d->assign(static_cast<size_t>(n) * k, std::numeric_limits<float>::infinity());
  std::vector<std::pair<float, int64_t>> all(rows);
  for (int i = 0; i < n; ++i) {
    for (int r = 0; r < rows; ++r) {
      float s = 0;
      for (int j = 0; j < dim; ++j) {
        const float diff = data[static_cast<size_t>(r) * dim + j] - q[i * dim + j];
        s += diff * diff;
      }
      all[r] = {s, r};
    }
    std::sort(all.begin(), all.end());
    for (int j = 0; j < std::min(k, rows); ++j) {
      (*d)[static_cast<size_t>(i) * k + j] = all[j].first;
      (*ids)[static_cast<size_t>(i) * k + j] = all[j].second;
    }
  }
}

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double Recall(const std::vector<int64_t>& truth, const std::vector<int64_t>& got, int n, int k) {
  size_t hits = 0;
  for (int i = 0; i < n; ++i) {
    std::set<int64_t> t(truth.begin() + i * k, truth.begin() + (i + 1) * k);
    for (int j = 0; j < k; ++j) hits += t.count(got[i * k + j]);
  }
  return static_cast<double>(hits) / (static_cast<double>(n) * k);
}

void ExpectSortedRows(const std::vector<int64_t>& ids, const std::vector<float>& d, int n, int k) {
  for (int i = 0; i < n; ++i) {
    for (int j = 1; j < k; ++j) {
      const size_t a = static_cast<size_t>(i) * k + j - 1, b = a + 1;
      ASSERT_TRUE(d[a] < d[b] || (d[a] == d[b] && (ids[b] == -1 || ids[a] < ids[b])))
          << "query " << i << " slot " << j;
    }
  }
}

TEST(KnnParamsTest, ValidateNamesField) {
  KnnParams p;
  EXPECT_TRUE(p.Validate().ok());
  p.trees = 0;
  EXPECT_NE(p.Validate().message().find("trees"), std::string::npos);
  p = KnnParams();
  p.checks = 0;
  EXPECT_NE(p.Validate().message().find("checks"), std::string::npos);
}

TEST(KnnIndexTest, KdTreeRecallAgainstBruteForce) {
  constexpr int kRows = 20000, kDim = 24, kQueries = 1000, kK = 10;
  const std::vector<float> data = Clustered(kRows, kDim, 64, 42);
  // Queries near data points (like real lookups), plus unrelated far queries below.
  const std::vector<float> queries = Clustered(kQueries, kDim, 64, 43);
  std::vector<float> q(static_cast<size_t>(kQueries) * kDim);
  {
    std::mt19937 rng(5);
    std::normal_distribution<float> g(0.0f, 0.05f);
    for (int i = 0; i < kQueries; ++i) {
      const int src = (i * 7919) % kRows;
      for (int j = 0; j < kDim; ++j) q[i * kDim + j] = data[src * kDim + j] + g(rng);
    }
  }
  auto exact = KnnIndex::Build(data, kRows, kDim, WithBackend(KnnParams::kExact));
  ASSERT_TRUE(exact.ok()) << exact.status();
  auto kd = KnnIndex::Build(data, kRows, kDim, KnnParams());
  ASSERT_TRUE(kd.ok()) << kd.status();

  std::vector<int64_t> ids_e, ids_k;
  std::vector<float> d_e, d_k;
  auto t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(exact->Search(q.data(), kQueries, kDim, kK, &ids_e, &d_e).ok());
  const double t_exact = Seconds(t0);
  t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(kd->Search(q.data(), kQueries, kDim, kK, &ids_k, &d_k).ok());
  const double t_kd = Seconds(t0);
  const double recall = Recall(ids_e, ids_k, kQueries, kK);
  std::printf("kd-tree recall@10 = %.4f, exact %.3f s, kd-tree %.3f s, speed-up %.1fx\n", recall,
              t_exact, t_kd, t_exact / t_kd);
  EXPECT_GE(recall, 0.95);
  ExpectSortedRows(ids_e, d_e, kQueries, kK);
  ExpectSortedRows(ids_k, d_k, kQueries, kK);

  // Also on out-of-sample queries from other clusters (printed only).
  std::vector<int64_t> ids_e2, ids_k2;
  ASSERT_TRUE(exact->Search(queries.data(), kQueries, kDim, kK, &ids_e2, &d_e).ok());
  ASSERT_TRUE(kd->Search(queries.data(), kQueries, kDim, kK, &ids_k2, &d_k).ok());
  std::printf("kd-tree recall@10 on far queries = %.4f\n", Recall(ids_e2, ids_k2, kQueries, kK));

  auto km = KnnIndex::Build(data, kRows, kDim, WithBackend(KnnParams::kKMeansTree));
  ASSERT_TRUE(km.ok()) << km.status();
  std::vector<int64_t> ids_m;
  std::vector<float> d_m;
  t0 = std::chrono::steady_clock::now();
  ASSERT_TRUE(km->Search(q.data(), kQueries, kDim, kK, &ids_m, &d_m).ok());
  std::printf("k-means-tree recall@10 = %.4f, %.3f s\n", Recall(ids_e, ids_m, kQueries, kK),
              Seconds(t0));
  EXPECT_GE(Recall(ids_e, ids_m, kQueries, kK), 0.8);
}

TEST(KnnIndexTest, ExactBackendIsBruteForce) {
  constexpr int kRows = 2000, kDim = 12, kK = 7;
  const std::vector<float> data = Clustered(kRows, kDim, 8, 17);
  const std::vector<float> q = Clustered(200, kDim, 8, 18);
  auto index = KnnIndex::Build(data, kRows, kDim, WithBackend(KnnParams::kExact));
  ASSERT_TRUE(index.ok()) << index.status();
  std::vector<int64_t> ids, want_ids;
  std::vector<float> d, want_d;
  ASSERT_TRUE(index->Search(q.data(), 200, kDim, kK, &ids, &d).ok());
  BruteForce(data, kRows, kDim, q.data(), 200, kK, &want_ids, &want_d);
  EXPECT_EQ(ids, want_ids);
  EXPECT_EQ(d, want_d);
}

// The exact kd-tree gives the scan's answer bit for bit: clustered data (no ties), and data on a
// coarse integer grid with duplicate rows, where ties at the k-th place are common and the
// fallback to the scan decides them.
TEST(KnnIndexTest, ExactKdTreeIsTheExactScan) {
  constexpr int kDim = 12;
  std::vector<float> grid(static_cast<size_t>(3000) * kDim);
  std::mt19937 rng(23);
  std::uniform_int_distribution<int> small(-2, 2);
  for (float& v : grid) v = static_cast<float>(small(rng));
  for (int r = 0; r < 300; ++r) {  // 300 duplicates of earlier rows
    std::copy_n(grid.begin() + r * kDim, kDim, grid.begin() + (2700 + r) * kDim);
  }
  const std::vector<float> clustered = Clustered(3000, kDim, 8, 19);
  int fallbacks_possible = 0;
  for (const std::vector<float>* data :
       {&clustered, static_cast<const std::vector<float>*>(&grid)}) {
    const int rows = static_cast<int>(data->size()) / kDim;
    std::vector<float> q = Clustered(150, kDim, 8, 20);
    for (int i = 0; i < 50; ++i)  // queries on data rows and on the grid
      std::copy_n(data->begin() + (i * 37 % rows) * kDim, kDim, q.begin() + i * kDim);
    const int n = static_cast<int>(q.size()) / kDim;
    auto tree = KnnIndex::Build(*data, rows, kDim, WithBackend(KnnParams::kExactKdTree));
    auto scan = KnnIndex::Build(*data, rows, kDim, WithBackend(KnnParams::kExact));
    ASSERT_TRUE(tree.ok()) << tree.status();
    ASSERT_TRUE(scan.ok()) << scan.status();
    for (int k : {1, 7, 32, rows - 1, rows, rows + 3}) {
      SCOPED_TRACE(testing::Message() << "k " << k << (data == &grid ? " grid" : " clustered"));
      std::vector<int64_t> ids, want_ids;
      std::vector<float> d, want_d;
      ASSERT_TRUE(tree->Search(q.data(), n, kDim, k, &ids, &d).ok());
      ASSERT_TRUE(scan->Search(q.data(), n, kDim, k, &want_ids, &want_d).ok());
      EXPECT_EQ(ids, want_ids);
      EXPECT_EQ(d, want_d);
      if (data == &grid && k < rows) {
        for (int i = 0; i < n; ++i) {
          std::vector<int64_t> all_ids;
          std::vector<float> all_d;
          ASSERT_TRUE(scan->Search(q.data() + i * kDim, 1, kDim, k + 1, &all_ids, &all_d).ok());
          fallbacks_possible += all_d[k - 1] == all_d[k];
        }
      }
    }
  }
  EXPECT_GT(fallbacks_possible, 100) << "the grid data should tie at the k-th place often";
}

TEST(KnnIndexTest, UnknownBackendListsTheKnownOnes) {
  KnnParams p;
  p.backend = "annoy";
  const absl::Status s = p.Validate();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("KnnParams.backend"), std::string::npos) << s;
  EXPECT_NE(s.message().find("\"annoy\""), std::string::npos) << s;
  for (const KnnBackendInfo& b : KnnBackends()) {
    EXPECT_NE(s.message().find(b.name), std::string::npos) << b.name << ": " << s;
  }
  EXPECT_EQ(KnnIndex::Build({0, 1}, 1, 2, p).status().code(), absl::StatusCode::kInvalidArgument);
  p.backend = "";
  EXPECT_FALSE(p.Validate().ok());
  p.backend = "KDTREE";  // names are case-sensitive
  EXPECT_FALSE(p.Validate().ok());
}

// The contract, once per registered backend.
class KnnBackendTest : public ::testing::TestWithParam<std::string> {};

TEST_P(KnnBackendTest, RecallAgainstBruteForce) {
  constexpr int kRows = 3000, kDim = 16, kQueries = 300, kK = 10;
  const std::vector<float> data = Clustered(kRows, kDim, 16, 51);
  std::vector<float> q(static_cast<size_t>(kQueries) * kDim);
  std::mt19937 rng(52);
  std::normal_distribution<float> g(0.0f, 0.05f);
  for (int i = 0; i < kQueries; ++i) {
    const int src = (i * 7919) % kRows;
    for (int j = 0; j < kDim; ++j) q[i * kDim + j] = data[src * kDim + j] + g(rng);
  }
  auto index = KnnIndex::Build(data, kRows, kDim, WithBackend(GetParam()));
  ASSERT_TRUE(index.ok()) << index.status();
  EXPECT_EQ(index->params().backend, GetParam());
  EXPECT_EQ(index->rows(), kRows);
  EXPECT_EQ(index->dim(), kDim);
  std::vector<int64_t> ids, want;
  std::vector<float> d, want_d;
  ASSERT_TRUE(index->Search(q.data(), kQueries, kDim, kK, &ids, &d).ok());
  BruteForce(data, kRows, kDim, q.data(), kQueries, kK, &want, &want_d);
  const double recall = Recall(want, ids, kQueries, kK);
  std::printf("%s recall@10 = %.4f\n", GetParam().c_str(), recall);
  EXPECT_GE(recall, 0.8);
  ExpectSortedRows(ids, d, kQueries, kK);
  // Reported distances are the true squared distances of the reported ids.
  for (size_t i = 0; i < ids.size(); ++i) {
    ASSERT_GE(ids[i], 0);
    const size_t query = i / kK;
    float s = 0;
    for (int j = 0; j < kDim; ++j) {
      const float diff = data[static_cast<size_t>(ids[i]) * kDim + j] - q[query * kDim + j];
      s += diff * diff;
    }
    EXPECT_NEAR(d[i], s, 1e-5f * (1 + s)) << "slot " << i;
  }
}

TEST_P(KnnBackendTest, SelfQueryReturnsPointFirst) {
  constexpr int kRows = 3000, kDim = 24;
  const std::vector<float> data = Clustered(kRows, kDim, 16, 3);
  auto index = KnnIndex::Build(data, kRows, kDim, WithBackend(GetParam()));
  ASSERT_TRUE(index.ok()) << index.status();
  std::vector<int64_t> ids;
  std::vector<float> d;
  ASSERT_TRUE(index->Search(data.data(), kRows, kDim, 3, &ids, &d).ok());
  int misses = 0;
  for (int i = 0; i < kRows; ++i) {
    misses += ids[i * 3] != i;
    if (ids[i * 3] == i) {
      EXPECT_EQ(d[i * 3], 0.0f);
    }
  }
  EXPECT_EQ(misses, 0);
}

TEST_P(KnnBackendTest, PadsWhenFewerThanKPoints) {
  const std::vector<float> data = {0, 0, 1, 0, 0, 2, 5, 5, 1, 1};  // 5 points in 2-D
  auto index = KnnIndex::Build(data, 5, 2, WithBackend(GetParam()));
  ASSERT_TRUE(index.ok()) << index.status();
  const float q[4] = {0, 0, 5, 5};
  std::vector<int64_t> ids;
  std::vector<float> d;
  ASSERT_TRUE(index->Search(q, 2, 2, 8, &ids, &d).ok());
  ASSERT_EQ(ids.size(), 16u);
  ASSERT_EQ(d.size(), 16u);
  const std::vector<int64_t> want0 = {0, 1, 4, 2, 3, -1, -1, -1};  // 1 and 4: d=1 vs 2
  for (int j = 0; j < 8; ++j) EXPECT_EQ(ids[j], want0[j]) << "slot " << j;
  EXPECT_EQ(ids[8], 3);
  for (int i = 0; i < 2; ++i) {
    for (int j = 5; j < 8; ++j) {
      EXPECT_EQ(ids[i * 8 + j], -1);
      EXPECT_EQ(d[i * 8 + j], std::numeric_limits<float>::infinity());
    }
  }
  ExpectSortedRows(ids, d, 2, 8);
}

TEST_P(KnnBackendTest, TiesBrokenById) {
  // Four points at the same distance from the origin query.
  const std::vector<float> data = {1, 0, 0, 1, -1, 0, 0, -1, 3, 3};
  auto index = KnnIndex::Build(data, 5, 2, WithBackend(GetParam()));
  ASSERT_TRUE(index.ok());
  const float q[2] = {0, 0};
  std::vector<int64_t> ids;
  std::vector<float> d;
  ASSERT_TRUE(index->Search(q, 1, 2, 5, &ids, &d).ok());
  EXPECT_EQ(ids, (std::vector<int64_t>{0, 1, 2, 3, 4}));
}

TEST_P(KnnBackendTest, RejectsBadInput) {
  const std::vector<float> data = Clustered(100, 4, 4, 1);
  const KnnParams params = WithBackend(GetParam());
  EXPECT_EQ(KnnIndex::Build({}, 0, 4, params).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(KnnIndex::Build(data, 100, 0, params).ok());
  EXPECT_FALSE(KnnIndex::Build(data, 99, 4, params).ok());
  std::vector<float> bad = data;
  bad[37] = std::nanf("");
  auto s = KnnIndex::Build(bad, 100, 4, params).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("row 9 column 1"), std::string::npos) << s;
  bad[37] = std::numeric_limits<float>::infinity();
  EXPECT_FALSE(KnnIndex::Build(bad, 100, 4, params).ok());

  auto index = KnnIndex::Build(data, 100, 4, params);
  ASSERT_TRUE(index.ok());
  std::vector<int64_t> ids;
  std::vector<float> d;
  const float q5[5] = {0, 0, 0, 0, 0};
  EXPECT_NE(index->Search(q5, 1, 5, 3, &ids, &d).message().find("dim 5"), std::string::npos);
  float q4[8] = {0, 0, 0, 0, 0, 0, std::nanf(""), 0};
  auto st = index->Search(q4, 2, 4, 3, &ids, &d);
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("query 1 column 2"), std::string::npos) << st;
  q4[6] = -std::numeric_limits<float>::infinity();
  EXPECT_FALSE(index->Search(q4, 2, 4, 3, &ids, &d).ok());
  EXPECT_FALSE(index->Search(q4, 1, 4, 0, &ids, &d).ok());
  EXPECT_FALSE(index->Search(q4, -1, 4, 1, &ids, &d).ok());
  EXPECT_FALSE(index->Search(q4, 1, 4, 1, nullptr, &d).ok());
  ASSERT_TRUE(index->Search(nullptr, 0, 4, 3, &ids, &d).ok());
  EXPECT_TRUE(ids.empty());
}

TEST_P(KnnBackendTest, ConcurrentQueriesMatchSerial) {
  constexpr int kRows = 5000, kDim = 24, kK = 5;
  const std::vector<float> data = Clustered(kRows, kDim, 16, 11);
  auto index = KnnIndex::Build(data, kRows, kDim, WithBackend(GetParam()));
  ASSERT_TRUE(index.ok());
  std::vector<int64_t> want;
  std::vector<float> d;
  ASSERT_TRUE(index->Search(data.data(), kRows, kDim, kK, &want, &d).ok());
  std::vector<std::vector<int64_t>> got(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      std::vector<float> dd;
      (void)index->Search(data.data(), kRows, kDim, kK, &got[t], &dd);
    });
  }
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t) EXPECT_TRUE(got[t] == want) << "thread " << t;
}

TEST_P(KnnBackendTest, RoundTripGivesIdenticalResults) {
  constexpr int kRows = 4000, kDim = 24, kK = 10;
  const std::vector<float> data = Clustered(kRows, kDim, 16, 21);
  const std::vector<float> q = Clustered(300, kDim, 16, 21);
  KnnParams params = WithBackend(GetParam());
  params.trees = 3;
  params.checks = 100;
  params.seed = 9;
  params.branching = 16;
  params.iterations = 7;
  auto index = KnnIndex::Build(data, kRows, kDim, params);
  ASSERT_TRUE(index.ok());
  const std::string bytes = index->Serialize();
  auto loaded = KnnIndex::Deserialize(bytes, data, kRows, kDim);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->params().backend, GetParam());
  const KnnParams& back = loaded->params();
  EXPECT_EQ(back.trees, params.trees);
  EXPECT_EQ(back.checks, params.checks);
  EXPECT_EQ(back.seed, params.seed);
  EXPECT_EQ(back.branching, params.branching);
  EXPECT_EQ(back.iterations, params.iterations);
  EXPECT_TRUE(loaded->Serialize() == bytes) << "re-serialized bytes differ";
  std::vector<int64_t> a, b;
  std::vector<float> da, db;
  ASSERT_TRUE(index->Search(q.data(), 300, kDim, kK, &a, &da).ok());
  ASSERT_TRUE(loaded->Search(q.data(), 300, kDim, kK, &b, &db).ok());
  EXPECT_EQ(a, b);
  EXPECT_EQ(da, db);
  // Note: a rebuild is NOT byte-identical for the FLANN backends even with the same seed, because
  // FLANN 1.9.2 shuffles with std::random_device (see KnnParams::seed); the serialized index is the
  // reproducible artefact.
}

// The header (index/knn_index.h): the registry id at offset 12, the parameters after it.
TEST_P(KnnBackendTest, HeaderCarriesTheRegistryId) {
  const std::vector<float> data = Clustered(200, 3, 4, 5);
  auto index = KnnIndex::Build(data, 200, 3, WithBackend(GetParam()));
  ASSERT_TRUE(index.ok());
  const std::string bytes = index->Serialize();
  ASSERT_GE(bytes.size(), 80u);
  uint32_t version = 0, id = 0, dim = 0;
  uint64_t rows = 0, blob = 0;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&id, bytes.data() + 12, 4);
  std::memcpy(&rows, bytes.data() + 16, 8);
  std::memcpy(&dim, bytes.data() + 24, 4);
  std::memcpy(&blob, bytes.data() + 64, 8);
  EXPECT_EQ(version, kKnnFormatVersion);
  auto info = KnnBackendByName(GetParam());
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(id, (*info)->id);
  EXPECT_EQ(rows, 200u);
  EXPECT_EQ(dim, 3u);
  EXPECT_EQ(blob, bytes.size() - 80);
}

// All corruption cases run in this process: a std::terminate inside a backend would kill the test.
TEST_P(KnnBackendTest, CorruptionIsRejectedNeverCrashes) {
  constexpr int kRows = 2000, kDim = 8;
  const std::vector<float> data = Clustered(kRows, kDim, 8, 31);
  auto index = KnnIndex::Build(data, kRows, kDim, WithBackend(GetParam()));
  ASSERT_TRUE(index.ok());
  const std::string bytes = index->Serialize();
  constexpr size_t kHeader = 80;
  ASSERT_GE(bytes.size(), kHeader);

  // Flipped bytes: every header byte, and spread over the blob.
  std::vector<size_t> positions;
  for (size_t i = 0; i < kHeader; ++i) positions.push_back(i);
  for (size_t i = kHeader; i < bytes.size();
       i += std::max<size_t>(1, (bytes.size() - kHeader) / 200))
    positions.push_back(i);
  if (bytes.size() > kHeader) positions.push_back(bytes.size() - 1);
  for (size_t pos : positions) {
    std::string bad = bytes;
    bad[pos] = static_cast<char>(bad[pos] ^ 0x5a);
    auto r = KnnIndex::Deserialize(bad, data, kRows, kDim);
    ASSERT_FALSE(r.ok()) << "flip at " << pos;
    EXPECT_FALSE(r.status().message().empty());
  }

  // Truncation at many lengths, and trailing garbage.
  for (size_t len = 0; len < bytes.size(); len += (len < kHeader + 64 ? 1 : 97)) {
    auto r = KnnIndex::Deserialize(std::string_view(bytes).substr(0, len), data, kRows, kDim);
    ASSERT_FALSE(r.ok()) << "truncated to " << len;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kDataLoss) << r.status();
  }
  EXPECT_FALSE(KnnIndex::Deserialize(bytes + "x", data, kRows, kDim).ok());

  // Wrong data for the blob: one value changed, other data, other shape.
  std::vector<float> other = data;
  other[123] += 0.5f;
  auto r = KnnIndex::Deserialize(bytes, other, kRows, kDim);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("does not match"), std::string::npos) << r.status();
  EXPECT_FALSE(KnnIndex::Deserialize(bytes, Clustered(kRows, kDim, 8, 32), kRows, kDim).ok());
  std::vector<float> fewer(data.begin(), data.end() - kDim);
  EXPECT_FALSE(KnnIndex::Deserialize(bytes, fewer, kRows - 1, kDim).ok());
  EXPECT_FALSE(KnnIndex::Deserialize(bytes, data, kRows * 2, kDim / 2).ok());

  // Consistent headers (hash recomputed) that this build must refuse: a newer format version, a
  // backend id nobody registered, and every other backend's id over this blob.
  auto with = [&](size_t offset, uint32_t value) {
    std::string out = bytes;
    std::memcpy(out.data() + offset, &value, sizeof(value));
    uint64_t h = 14695981039346656037ull;
    for (size_t i = 0; i < 72; ++i) h = (h ^ static_cast<unsigned char>(out[i])) * 1099511628211ull;
    std::memcpy(out.data() + 72, &h, sizeof(h));
    return out;
  };
  EXPECT_EQ(
      KnnIndex::Deserialize(with(8, kKnnFormatVersion + 1), data, kRows, kDim).status().code(),
      absl::StatusCode::kUnimplemented);
  const absl::Status unknown_id = KnnIndex::Deserialize(with(12, 9999), data, kRows, kDim).status();
  EXPECT_EQ(unknown_id.code(), absl::StatusCode::kUnimplemented) << unknown_id;
  EXPECT_NE(unknown_id.message().find("9999"), std::string::npos) << unknown_id;
  for (const KnnBackendInfo& b : KnnBackends()) {
    if (b.name == GetParam()) continue;
    // Either rejected, or (same blob format, e.g. no blob) a working index that still finds each
    // point itself; never a crash.
    auto other_backend = KnnIndex::Deserialize(with(12, b.id), data, kRows, kDim);
    if (other_backend.ok()) {
      std::vector<int64_t> ids;
      std::vector<float> d;
      ASSERT_TRUE(other_backend->Search(data.data(), 10, kDim, 1, &ids, &d).ok());
    }
  }
  EXPECT_TRUE(KnnIndex::Deserialize(bytes, data, kRows, kDim).ok());
}

std::string BackendTestName(const ::testing::TestParamInfo<std::string>& info) {
  std::string out = info.param;
  for (char& c : out) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return out;
}

INSTANTIATE_TEST_SUITE_P(Registry, KnnBackendTest, ::testing::ValuesIn(RegisteredBackends()),
                         BackendTestName);

}  // namespace
}  // namespace fingersynth
