// RPC benchmark (docs/performance.md): a real fingersynth-server on a loopback port, started here.
//
//   fingersynth-rpc-bench --db DB --take TAKE.json [--clients 1,4,16] [--queries 2000]
//                         [--repeats 5] [--concurrency 1,2,4,8] [--calls 4]
//
// 1. QueryNearestSegments: for each client count N, N threads (one channel each) issue --queries
//    calls in all (one trajectory of a segment of the take each); latency p50 / p99 and QPS, beside
//    the in-process Database::Search of the same queries (the baseline, same run).
// 2. Synthesize: the take in process (Synthesizer::Run, meshes loaded once as the server caches
//    them) and over RPC (unary Synthesize, warm server; the client's conversions included), median
//    of --repeats each, alternating; the RPC overhead is their ratio − 1.
// 3. Concurrent Synthesize: for each level C of --concurrency, C clients (one channel each) issue
//    --calls unary calls each at once; calls/s, real-time seconds synthesized per wall second,
//    latency p50 / max, and the server's resident memory (VmRSS of /proc/PID/status sampled every
//    10 ms): idle before the level, peak during it, and (peak − idle) / C per call in flight.
// Every loop is bounded by its counts; the server is stopped with SIGTERM at the end. --server-arg
// passes flags to the server (e.g. its allocator settings, to compare them with glibc's defaults).
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/client.h"
#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/version.h"
#include "index/database.h"
#include "index/features.h"
#include "proto/convert.h"
#include "synth/synthesize.h"

namespace fs = fingersynth;
namespace pb = ::fingersynth::v1;
using Clock = std::chrono::steady_clock;

namespace {

double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

double Median(std::vector<double> v) { return Percentile(std::move(v), 0.5); }

// Resident set of a process (kB, VmRSS of /proc/PID/status); 0 when unreadable.
long RssKb(pid_t pid) {
  FILE* f = std::fopen(("/proc/" + std::to_string(pid) + "/status").c_str(), "r");
  if (f == nullptr) return 0;
  char line[256];
  long kb = 0;
  while (std::fgets(line, sizeof line, f) != nullptr) {
    if (std::sscanf(line, "VmRSS: %ld kB", &kb) == 1) break;
  }
  std::fclose(f);
  return kb;
}

// Starts the server; returns its pid and port (0 on failure).
pid_t StartServer(const std::string& bin, const std::string& db,
                  const std::vector<std::string>& extra, int* port) {
  std::vector<std::string> args = {bin, "--db", db, "--listen", "127.0.0.1:0"};
  args.insert(args.end(), extra.begin(), extra.end());
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int out[2];
  if (pipe(out) != 0) return -1;
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(out[1], 1);
    close(out[0]);
    const int null = open("/dev/null", O_WRONLY);  // the server's per-request log
    dup2(null, 2);
    execv(bin.c_str(), argv.data());
    _exit(127);
  }
  close(out[1]);
  FILE* f = fdopen(out[0], "r");
  char line[256];
  *port = 0;
  while (fgets(line, sizeof line, f) != nullptr) {
    const std::string s(line);
    if (s.rfind("listening on ", 0) == 0) {
      *port = std::stoi(s.substr(s.rfind(':') + 1));
      break;
    }
  }
  fclose(f);
  return pid;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"fingersynth RPC benchmark (loopback)"};
  app.set_version_flag("--version", fingersynth::VersionLine("fingersynth-rpc-bench"));
  std::string db_path, take_path, json_out, server_bin = FINGERSYNTH_SERVER_BIN;
  std::vector<int> clients = {1, 4, 16};
  std::vector<int> concurrency = {1, 2, 4, 8};
  int queries = 2000, repeats = 9, calls = 4;
  app.add_option("--db", db_path, "Database")->required();
  app.add_option("--take", take_path, "Take JSON (synthesized; its segments give the queries)")
      ->required();
  app.add_option("--clients", clients, "Concurrent client counts")->delimiter(',');
  app.add_option("--queries", queries, "QueryNearestSegments calls per client count")
      ->check(CLI::Range(10, 1000000));
  app.add_option("--repeats", repeats, "Synthesis runs each way (median)")
      ->check(CLI::Range(1, 50));
  app.add_option("--concurrency", concurrency, "Concurrent Synthesize call counts (empty: skip)")
      ->delimiter(',');
  app.add_option("--calls", calls, "Synthesize calls per client at each concurrency level")
      ->check(CLI::Range(1, 100));
  app.add_option("--server-bin", server_bin, "fingersynth-server binary");
  std::vector<std::string> server_args;
  app.add_option("--server-arg", server_args,
                 "Extra server flag (repeat), e.g. --server-arg=--malloc-arenas=0")
      ->allow_extra_args(false);
  app.add_option("--json", json_out, "Also write the figures here");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return fingersynth::UsageExit(app.exit(e));
  }
  auto fail = [](const std::string& what) {
    std::fprintf(stderr, "fingersynth-rpc-bench: %s\n", what.c_str());
    return 1;
  };

  auto db = fs::Database::Open(db_path);
  if (!db.ok()) return fail(std::string(db.status().message()));
  fs::TakeLoadOptions load;
  load.geometry.distance_grid = true;
  load.geometry.grid.cell_m = 0.002;
  auto take = fs::LoadTake(take_path, load);
  if (!take.ok()) return fail(std::string(take.status().message()));
  int port = 0;
  const pid_t pid = StartServer(server_bin, db_path, server_args, &port);
  if (pid <= 0 || port == 0) return fail("cannot start " + server_bin);
  const std::string addr = "127.0.0.1:" + std::to_string(port);
  fs::client::Client probe(addr);
  if (!probe.WaitUntilServing(120)) return fail("server not SERVING");
  nlohmann::json out;

  // 1. Queries: trajectories of 1 s windows of the take's first hand (free frames).
  const fs::FeatureSpec& spec = (*db)->feature_spec();
  const int part = (*db)->FindPartition(take->hands[0].side, fs::SegmentKind::kFree);
  std::vector<pb::QueryNearestSegmentsRequest> requests;
  std::vector<std::vector<float>> raws;
  const int window = std::max(2, static_cast<int>(1.0 / take->frame_time()));
  for (int b = 0; b + window <= take->num_frames() && requests.size() < 256; b += window / 4) {
    const fs::WristTrajectory t =
        fs::SegmentWristTrajectory(*take, 0, -1, b, b + window, spec.up_axis);
    pb::QueryNearestSegmentsRequest r;
    r.set_side(fs::SideName(take->hands[0].side));
    r.set_kind("free");
    r.set_k(12);
    fs::proto::TrajectoryToProto(t, r.add_queries());
    requests.push_back(r);
    auto back = fs::proto::TrajectoryFromProto(r.queries(0), "q", 1 << 20);
    raws.push_back(fs::RawFeature(*back, spec));
  }
  if (requests.empty() || part < 0) return fail("the take gives no free-segment queries");
  {  // In-process baseline: the same queries, one thread.
    std::vector<double> lat;
    fs::DatabaseSearchResult res;
    for (int i = 0; i < queries; ++i) {
      const auto t0 = Clock::now();
      (void)(*db)->Search(part, raws[i % raws.size()].data(), 1, (*db)->raw_dim(), 12, &res);
      lat.push_back(Seconds(t0));
    }
    out["query_in_process"] = {{"p50_us", Percentile(lat, 0.5) * 1e6},
                               {"p99_us", Percentile(lat, 0.99) * 1e6}};
    std::printf("query in process     p50 %8.1f µs  p99 %8.1f µs\n", Percentile(lat, 0.5) * 1e6,
                Percentile(lat, 0.99) * 1e6);
  }
  out["query_rpc"] = nlohmann::json::array();
  for (int n : clients) {
    std::vector<std::vector<double>> lat(n);
    std::atomic<int> next{0}, errors{0};
    const auto t0 = Clock::now();
    std::vector<std::thread> threads;
    for (int c = 0; c < n; ++c) {
      threads.emplace_back([&, c] {
        fs::client::Client cl(addr);
        for (int i = next++; i < queries; i = next++) {
          pb::QueryNearestSegmentsResponse resp;
          const auto s0 = Clock::now();
          if (!cl.Query(requests[i % requests.size()], &resp).ok()) ++errors;
          lat[c].push_back(Seconds(s0));
        }
      });
    }
    for (std::thread& t : threads) t.join();
    const double wall = Seconds(t0);
    std::vector<double> all;
    for (auto& v : lat) all.insert(all.end(), v.begin(), v.end());
    const double p50 = Percentile(all, 0.5), p99 = Percentile(all, 0.99);
    std::printf("query rpc %2d clients  p50 %8.1f µs  p99 %8.1f µs  %8.0f QPS  (%d errors)\n", n,
                p50 * 1e6, p99 * 1e6, queries / wall, errors.load());
    out["query_rpc"].push_back({{"clients", n},
                                {"p50_us", p50 * 1e6},
                                {"p99_us", p99 * 1e6},
                                {"qps", queries / wall},
                                {"errors", errors.load()}});
  }

  // 2. Synthesis: in process vs over RPC (warm: the first RPC call builds the server's mesh cache).
  auto engine = fs::synth::Synthesizer::Create(*db);
  if (!engine.ok()) return fail(std::string(engine.status().message()));
  auto plain = fs::LoadTake(take_path);
  pb::SynthesizeRequest request;
  fs::proto::TakeToProto(*plain, request.mutable_take());
  {
    pb::SynthesizeResponse warm;
    grpc::Status s = probe.SynthesizeStream(request, &warm);
    if (!s.ok()) return fail("warm-up call: " + s.error_message());
  }
  std::vector<double> local, remote, within,
      server_engine;                   // within: call / the engine's own time in it − 1
  for (int r = 0; r < repeats; ++r) {  // alternate, so that machine noise hits both alike
    auto t0 = Clock::now();
    auto result = (*engine)->Run(*take);
    if (!result.ok()) return fail(std::string(result.status().message()));
    local.push_back(Seconds(t0));
    t0 = Clock::now();
    pb::SynthesizeResponse resp;
    // The client's whole job: the take to a message, the call, the channels back into motions.
    pb::SynthesizeRequest req;
    fs::proto::TakeToProto(*plain, req.mutable_take());
    req.set_skip_tracks(true);  // as `fingersynth synthesize --server` asks
    grpc::Status s = probe.Synthesize(req, &resp);
    if (!s.ok()) return fail(s.error_message());
    auto motions = fs::client::OutputMotions(*plain, resp);
    if (!motions.ok()) return fail(std::string(motions.status().message()));
    remote.push_back(Seconds(t0));
    // The same call's engine time, from its report: what the RPC adds around the engine, measured
    // inside one call (immune to this machine's slow phases, which hit both alike).
    const nlohmann::json report = nlohmann::json::parse(resp.report_json());
    const double engine_s = report["seconds"]["total"].get<double>();
    within.push_back(remote.back() / engine_s - 1);
    server_engine.push_back(engine_s);
  }
  {
    pb::SynthesizeResponse resp;
    (void)probe.Synthesize(request, &resp);
    std::printf(
        "request %.1f MB, response %.1f MB (tracks %.1f MB, report %.2f MB)\n",
        request.ByteSizeLong() / 1e6, resp.ByteSizeLong() / 1e6,
        [&] {
          size_t b = 0;
          for (auto& t : resp.tracks()) b += t.ByteSizeLong();
          return b / 1e6;
        }(),
        resp.report_json().size() / 1e6);
    out["request_bytes"] = request.ByteSizeLong();
    out["response_bytes"] = resp.ByteSizeLong();
  }
  const double l = Median(local), rm = Median(remote);
  // Pairs run back to back, so their ratio cancels most of this machine's slow phases.
  std::vector<double> ratios;
  for (size_t i = 0; i < local.size(); ++i) ratios.push_back(remote[i] / local[i]);
  const double paired = Median(ratios);
  const double clip = take->num_frames() * take->frame_time();
  const double added = Median(within);
  // This VM has slow phases (every stage ~30 % slower for seconds at a time) that hit single runs:
  // the fastest run of each kind is the one they spared.
  const double best = *std::min_element(remote.begin(), remote.end()) /
                      *std::min_element(local.begin(), local.end());
  std::printf(
      "synthesize %s (%d frames): in process %.3f s (%.1f× real time), RPC %.3f s (%.1f×): "
      "overhead %+.1f %% (median of paired ratios %+.1f %%; best of each %+.1f %%; around the "
      "engine within each "
      "call %+.1f %%)\n",
      take->name.c_str(), take->num_frames(), l, clip / l, rm, clip / rm, (rm / l - 1) * 100,
      (paired - 1) * 100, (best - 1) * 100, added * 100);
  out["synthesize"] = {
      {"take", take->name},
      {"frames", take->num_frames()},
      {"in_process_s", l},
      {"rpc_s", rm},
      {"overhead", rm / l - 1},
      {"paired_overhead", paired - 1},
      {"best_overhead", best - 1},
      {"overhead_within_call", added},
      {"runs", repeats},
      {"per_run",
       {{"in_process_s", local}, {"rpc_s", remote}, {"server_engine_s", server_engine}}}};

  // 3. Concurrent synthesis: C clients at once, --calls each; the server's memory sampled.
  out["synthesize_concurrent"] = nlohmann::json::array();
  for (int c : concurrency) {
    if (c < 1 || c > 64) return fail("--concurrency levels must be in [1, 64]");
    pb::SynthesizeRequest req;
    fs::proto::TakeToProto(*plain, req.mutable_take());
    req.set_skip_tracks(true);
    const long idle_kb = RssKb(pid);
    std::atomic<bool> running{true};
    std::atomic<long> peak_kb{idle_kb};
    std::thread sampler([&] {
      while (running.load()) {
        const long kb = RssKb(pid);
        if (kb > peak_kb.load()) peak_kb.store(kb);
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    });
    std::vector<std::vector<double>> lat(c);
    std::atomic<int> errors{0};
    const auto t0 = Clock::now();
    std::vector<std::thread> threads;
    for (int k = 0; k < c; ++k) {
      threads.emplace_back([&, k] {
        fs::client::Client cl(addr);
        for (int i = 0; i < calls; ++i) {
          pb::SynthesizeResponse resp;
          const auto s0 = Clock::now();
          if (!cl.Synthesize(req, &resp).ok()) ++errors;
          lat[k].push_back(Seconds(s0));
        }
      });
    }
    for (std::thread& t : threads) t.join();
    const double wall = Seconds(t0);
    running.store(false);
    sampler.join();
    std::vector<double> all;
    for (auto& v : lat) all.insert(all.end(), v.begin(), v.end());
    const int n = c * calls;
    const double per_call_mb = (peak_kb.load() - idle_kb) / 1024.0 / c;
    std::printf(
        "synthesize ×%d concurrent: %.2f calls/s (%.1f× real time in all), latency p50 %.3f s "
        "max %.3f s, server RSS idle %.0f MB peak %.0f MB: %.1f MB per call in flight "
        "(%d errors)\n",
        c, n / wall, n * clip / wall, Percentile(all, 0.5),
        *std::max_element(all.begin(), all.end()), idle_kb / 1024.0, peak_kb.load() / 1024.0,
        per_call_mb, errors.load());
    out["synthesize_concurrent"].push_back({{"concurrency", c},
                                            {"calls", n},
                                            {"wall_s", wall},
                                            {"calls_per_s", n / wall},
                                            {"real_time_factor", n * clip / wall},
                                            {"p50_s", Percentile(all, 0.5)},
                                            {"max_s", *std::max_element(all.begin(), all.end())},
                                            {"rss_idle_mb", idle_kb / 1024.0},
                                            {"rss_peak_mb", peak_kb.load() / 1024.0},
                                            {"mb_per_call_in_flight", per_call_mb},
                                            {"errors", errors.load()}});
  }
  out["database_segments"] = (*db)->contents().num_segments();
  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  out["server_exit"] = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (!json_out.empty()) {
    if (absl::Status s = fs::WriteFileAtomically(json_out, out.dump(2)); !s.ok())
      return fail(std::string(s.message()));
  }
  return 0;
}
