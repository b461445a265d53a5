// kNN against its peers at scale (issue 16, item 2): our exact scan, nanoflann's exact kd-tree,
// FLANN's randomized kd-tree forest, k-means tree and autotuned index, and hnswlib's HNSW graph
// (through our backend: hnswlib 0.6.2 defines functions in its headers, so one binary can include
// it from one file only), on 1e4 … 1e6 rows of the features ingest computes, one thread.
//
// Data: one partition's segment features of a real database (PCA-projected wrist trajectories,
// `/index/<partition>/features`), grown to N rows by resampling its rows with Gaussian noise of
// `--noise` × each column's standard deviation (a cloud around the real segments, as more capture
// of the same kind would give). Queries: other resampled rows with the same noise (seeded
// separately). Truth: the exact scan. Per configuration: build seconds, index memory (bytes beyond
// the data matrix, as each library reports it or from its layout), recall@k against the truth (ties
// at the k-th distance count as hits), single-query latency (one query per call) and batched
// latency (all queries in one call), per query. The exact scan's effective memory bandwidth (matrix
// bytes ÷ scan time per query) is the physical reference.
//
//   build/bench/fingersynth-knn-bench --db build/test_out/democap.h5 --partition right_free
//       --sizes 10000,100000,1000000 --queries 1000 --json out/bench/knn.json

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <flann/flann.hpp>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/version.h"
#include "index/h5_file.h"
#include "index/knn_index.h"

namespace fingersynth {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

struct Result {
  std::string name;
  std::string params;
  long rows = 0;
  double build_s = 0;
  double memory_bytes = 0;
  double recall = 0;
  double single_us = 0;
  double batched_us = 0;
};

// Rows resampled from `base` with noise × column std, seeded.
std::vector<float> Grow(const std::vector<float>& base, int base_rows, int dim, long n,
                        double noise, unsigned seed) {
  std::vector<double> mean(dim, 0), sd(dim, 0);
  for (int r = 0; r < base_rows; ++r)
    for (int d = 0; d < dim; ++d) mean[d] += base[static_cast<size_t>(r) * dim + d] / base_rows;
  for (int r = 0; r < base_rows; ++r)
    for (int d = 0; d < dim; ++d) {
      const double x = base[static_cast<size_t>(r) * dim + d] - mean[d];
      sd[d] += x * x / base_rows;
    }
  for (double& s : sd) s = std::sqrt(s);
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> pick(0, base_rows - 1);
  std::normal_distribution<double> g(0, 1);
  std::vector<float> out(static_cast<size_t>(n) * dim);
  for (long i = 0; i < n; ++i) {
    const int r = pick(rng);
    for (int d = 0; d < dim; ++d)
      out[static_cast<size_t>(i) * dim + d] =
          static_cast<float>(base[static_cast<size_t>(r) * dim + d] + noise * sd[d] * g(rng));
  }
  return out;
}

// Recall@k of `ids` (n × k) against the truth, a hit being any returned row whose exact distance
// is within the true k-th distance (so ties count).
double Recall(const std::vector<float>& data, int dim, const std::vector<float>& queries, int n,
              int k, const std::vector<int64_t>& ids, const std::vector<float>& truth_d) {
  long hits = 0;
  for (int i = 0; i < n; ++i) {
    const float kth = truth_d[static_cast<size_t>(i) * k + k - 1];
    for (int j = 0; j < k; ++j) {
      const int64_t id = ids[static_cast<size_t>(i) * k + j];
      if (id < 0) continue;
      float d2 = 0;
      for (int c = 0; c < dim; ++c) {
        const float x =
            data[static_cast<size_t>(id) * dim + c] - queries[static_cast<size_t>(i) * dim + c];
        d2 += x * x;
      }
      if (d2 <= kth * (1 + 1e-6f)) ++hits;
    }
  }
  return static_cast<double>(hits) / (static_cast<double>(n) * k);
}

// Times `search(first, count, ids, dists)` one query per call and all at once.
template <class Search>
void Time(const Search& search, int n, int k, Result* r, std::vector<int64_t>* ids,
          std::vector<float>* dists) {
  ids->assign(static_cast<size_t>(n) * k, -1);
  dists->assign(static_cast<size_t>(n) * k, INFINITY);
  const auto t0 = Clock::now();
  search(0, n, ids->data(), dists->data());
  const auto t1 = Clock::now();
  r->batched_us = Seconds(t0, t1) / n * 1e6;
  std::vector<int64_t> one_id(k);
  std::vector<float> one_d(k);
  const int singles = std::min(n, 300);
  const auto t2 = Clock::now();
  for (int i = 0; i < singles; ++i) search(i, 1, one_id.data(), one_d.data());
  const auto t3 = Clock::now();
  r->single_us = Seconds(t2, t3) / singles * 1e6;
}

void Print(const Result& r) {
  std::printf("%-14s %-28s %8ld %9.2f %10.1f %7.4f %10.2f %10.2f\n", r.name.c_str(),
              r.params.c_str(), r.rows, r.build_s, r.memory_bytes / 1e6, r.recall, r.single_us,
              r.batched_us);
  std::fflush(stdout);
}

int Run(int argc, char** argv) {
  CLI::App app{"kNN backends against their peers at 1e4-1e6 rows (issue 16)"};
  app.set_version_flag("--version", fingersynth::VersionLine("fingersynth-knn-bench"));
  std::string db, partition = "right_free", json_out;
  std::vector<long> sizes = {10000, 100000, 1000000};
  int queries = 1000, k = 10;
  double noise = 0.15;
  bool skip_autotune = false;
  app.add_option("--db", db, "Database whose partition's features seed the data")->required();
  app.add_option("--partition", partition, "Partition under /index (e.g. right_free)");
  app.add_option("--sizes", sizes, "Rows of each database")->delimiter(',');
  app.add_option("--queries", queries, "Queries per database")->check(CLI::Range(10, 100000));
  app.add_option("--k", k, "Neighbours per query")->check(CLI::Range(1, 100));
  app.add_option("--noise", noise, "Resampling noise, × each column's standard deviation");
  app.add_flag("--skip-autotune", skip_autotune,
               "Leave out FLANN's autotuned index (slow to build)");
  app.add_option("--json", json_out, "Also write the table as JSON (atomically)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return fingersynth::UsageExit(app.exit(e));
  }

  auto reader = h5::H5Reader::Open(db);
  if (!reader.ok()) {
    std::cerr << reader.status() << "\n";
    return 1;
  }
  auto features = reader->ReadDataset<float>("/index/" + partition + "/features");
  if (!features.ok() || features->dims.size() != 2 || features->dims[0] < 2) {
    std::cerr << db << ": /index/" << partition << "/features: "
              << (features.ok() ? "not a matrix of at least 2 rows" : features.status().ToString())
              << "\n";
    return 1;
  }
  const int base_rows = static_cast<int>(features->dims[0]);
  const int dim = static_cast<int>(features->dims[1]);
  std::printf("# %s %s: %d rows x %d columns; noise %.3g x column sd; %d queries, k = %d\n",
              db.c_str(), partition.c_str(), base_rows, dim, noise, queries, k);
  std::printf("%-14s %-28s %8s %9s %10s %7s %10s %10s\n", "backend", "params", "rows", "build_s",
              "memory_MB", "recall", "single_us", "batch_us");
  nlohmann::json out = nlohmann::json::array();
  auto record = [&](const Result& r, double bandwidth) {
    Print(r);
    out.push_back({{"backend", r.name},
                   {"params", r.params},
                   {"rows", r.rows},
                   {"dim", dim},
                   {"build_s", r.build_s},
                   {"memory_bytes", r.memory_bytes},
                   {"recall_at_k", r.recall},
                   {"k", k},
                   {"single_query_us", r.single_us},
                   {"batched_query_us", r.batched_us},
                   {"scan_bandwidth_gb_s", bandwidth}});
  };

  for (const long n : sizes) {
    const std::vector<float> data = Grow(features->data, base_rows, dim, n, noise, 1);
    const std::vector<float> q = Grow(features->data, base_rows, dim, queries, noise, 2);
    const double matrix_bytes = static_cast<double>(data.size()) * sizeof(float);
    std::vector<int64_t> ids, truth_ids;
    std::vector<float> dists, truth_d;

    // Our backends through KnnIndex (the interface synthesis uses).
    auto ours = [&](const std::string& name, const KnnParams& params, const std::string& label) {
      Result r{name, label, n};
      const auto t0 = Clock::now();
      auto index = KnnIndex::Build(data, static_cast<int>(n), dim, params);
      r.build_s = Seconds(t0, Clock::now());
      if (!index.ok()) {
        std::cerr << name << ": " << index.status() << "\n";
        return false;
      }
      r.memory_bytes = static_cast<double>(index->Serialize().size());
      std::vector<int64_t> i1;
      std::vector<float> d1;
      Time(
          [&](int first, int count, int64_t* out_ids, float* out_d) {
            if (!index->Search(q.data() + static_cast<size_t>(first) * dim, count, dim, k, &i1, &d1)
                     .ok())
              std::abort();
            std::copy(i1.begin(), i1.end(), out_ids);
            std::copy(d1.begin(), d1.end(), out_d);
          },
          queries, k, &r, &ids, &dists);
      if (name == KnnParams::kExact) {
        truth_ids = ids;
        truth_d = dists;
        r.memory_bytes = 0;  // the scan keeps nothing beyond the matrix
      }
      r.recall = Recall(data, dim, q, queries, k, ids, truth_d);
      record(r, name == KnnParams::kExact ? matrix_bytes / (r.batched_us * 1e-6) / 1e9 : 0);
      return true;
    };
    KnnParams exact;
    exact.backend = KnnParams::kExact;
    if (!ours(KnnParams::kExact, exact, "")) return 1;
    KnnParams exact_kd;
    exact_kd.backend = KnnParams::kExactKdTree;
    ours(KnnParams::kExactKdTree, exact_kd, "leaf 16");
    for (int checks : {32, 64, 128, 256, 512}) {
      KnnParams p;
      p.backend = KnnParams::kKdTree;
      p.trees = 4;
      p.checks = checks;
      ours(KnnParams::kKdTree, p, "trees 4, checks " + std::to_string(checks));
    }
    for (int checks : {32, 64, 128, 256}) {
      KnnParams p;
      p.backend = KnnParams::kKMeansTree;
      p.checks = checks;
      ours(KnnParams::kKMeansTree, p, "branching 32, checks " + std::to_string(checks));
    }

    // FLANN's autotuned index (target precision 0.95), directly.
    if (!skip_autotune) {
      Result r{"flann_autotune", "target precision 0.95", n};
      flann::Matrix<float> m(const_cast<float*>(data.data()), n, dim);
      const auto t0 = Clock::now();
      flann::Index<flann::L2<float>> index(m, flann::AutotunedIndexParams(0.95, 0.01, 0, 0.1));
      index.buildIndex();
      r.build_s = Seconds(t0, Clock::now());
      r.memory_bytes = static_cast<double>(index.usedMemory());
      const flann::IndexParams chosen = index.getParameters();
      const auto algo = chosen.find("algorithm");
      if (algo != chosen.end())
        r.params = "chose algorithm " +
                   std::to_string(static_cast<int>(algo->second.cast<flann::flann_algorithm_t>()));
      flann::SearchParams sp(flann::FLANN_CHECKS_AUTOTUNED);
      Time(
          [&](int first, int count, int64_t* out_ids, float* out_d) {
            std::vector<size_t> i1(static_cast<size_t>(count) * k);
            flann::Matrix<float> qm(const_cast<float*>(q.data()) + static_cast<size_t>(first) * dim,
                                    count, dim);
            flann::Matrix<size_t> im(i1.data(), count, k);
            flann::Matrix<float> dm(out_d, count, k);
            index.knnSearch(qm, im, dm, k, sp);
            for (size_t j = 0; j < i1.size(); ++j) out_ids[j] = static_cast<int64_t>(i1[j]);
          },
          queries, k, &r, &ids, &dists);
      r.recall = Recall(data, dim, q, queries, k, ids, truth_d);
      record(r, 0);
    }

    // hnswlib behind our interface (index/knn_hnsw.h): built once at M 16, ef_construction 200;
    // the search's ef is a field of the backend's blob, so each ef is the same graph loaded with
    // that field patched (and the header's hashes recomputed, as Serialize() would write them).
    {
      KnnParams p;
      p.backend = KnnParams::kHnsw;
      const auto t0 = Clock::now();
      auto built = KnnIndex::Build(data, static_cast<int>(n), dim, p);
      const double build_s = Seconds(t0, Clock::now());
      if (!built.ok()) {
        std::cerr << "hnsw: " << built.status() << "\n";
        return 1;
      }
      const std::string bytes = built->Serialize();
      // The graph's memory: level-0 lists of 2M links and the upper lists (the blob holds each
      // link once, so its size is a close lower bound) plus hnswlib's own copy of the vectors.
      const double memory = static_cast<double>(bytes.size()) + matrix_bytes;
      for (int ef : {10, 20, 32, 40, 80, 160}) {
        std::string patched = bytes;
        const uint32_t ef32 = static_cast<uint32_t>(ef);
        std::memcpy(patched.data() + 80 + 16, &ef32, 4);  // blob: magic, M, efC, ef_search
        const uint64_t blob_hash = Fnv1a(patched.data() + 80, patched.size() - 80);
        std::memcpy(patched.data() + 56, &blob_hash, 8);
        const uint64_t header_hash = Fnv1a(patched.data(), 72);
        std::memcpy(patched.data() + 72, &header_hash, 8);
        auto index = KnnIndex::Deserialize(patched, data, static_cast<int>(n), dim);
        if (!index.ok()) {
          std::cerr << "hnsw: " << index.status() << "\n";
          return 1;
        }
        Result r{KnnParams::kHnsw, "M 16, efC 200, ef " + std::to_string(ef), n};
        r.build_s = build_s;
        r.memory_bytes = memory;
        std::vector<int64_t> i1;
        std::vector<float> d1;
        Time(
            [&](int first, int count, int64_t* out_ids, float* out_d) {
              if (!index
                       ->Search(q.data() + static_cast<size_t>(first) * dim, count, dim, k, &i1,
                                &d1)
                       .ok())
                std::abort();
              std::copy(i1.begin(), i1.end(), out_ids);
              std::copy(d1.begin(), d1.end(), out_d);
            },
            queries, k, &r, &ids, &dists);
        r.recall = Recall(data, dim, q, queries, k, ids, truth_d);
        record(r, 0);
      }
    }
  }
  if (!json_out.empty()) {
    const absl::Status s = WriteFileAtomically(json_out, out.dump(1) + "\n");
    if (!s.ok()) {
      std::cerr << s << "\n";
      return 1;
    }
  }
  return 0;
}

}  // namespace
}  // namespace fingersynth

int main(int argc, char** argv) { return fingersynth::Run(argc, argv); }
