// Load and memory tests against the real server (issue 18): a bounded soak of mixed calls from four
// clients, and the resident memory a burst of large requests leaves behind. Both run for a bounded
// time and stop by themselves; FINGERSYNTH_SOAK_SECONDS sets the soak's length (default 150).
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/client.h"
#include "core/take.h"
#include "index/database.h"
#include "index/features.h"
#include "proto/convert.h"
#include "synth/synthesize.h"
#include "tests/service/server_process.h"

namespace fingersynth {
namespace {

namespace pb = ::fingersynth::v1;
using namespace ::fingersynth::testing_service;  // NOLINT: the shared test fixtures
using Clock = std::chrono::steady_clock;

// Resident set size of a process (MiB; 0 when it cannot be read).
double ResidentMib(pid_t pid) {
  std::FILE* f = std::fopen(("/proc/" + std::to_string(pid) + "/statm").c_str(), "r");
  if (f == nullptr) return 0;
  long long size = 0, resident = 0;
  const bool ok = std::fscanf(f, "%lld %lld", &size, &resident) == 2;
  std::fclose(f);
  return ok ? static_cast<double>(resident) * sysconf(_SC_PAGESIZE) / 1048576.0 : 0;
}

// The memory lines of /proc/PID/status (what a failure shows).
std::string MemoryStatus(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/status");
  std::string line, out;
  while (std::getline(f, line)) {
    if (line.rfind("Rss", 0) == 0 || line.rfind("VmRSS", 0) == 0 || line.rfind("Threads", 0) == 0) {
      out += line + "\n";
    }
  }
  int sockets = 0;
  std::error_code ec;
  for (const auto& e :
       std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec)) {
    std::error_code lec;
    sockets += std::filesystem::read_symlink(e.path(), lec).string().rfind("socket:", 0) == 0;
  }
  return out + "sockets: " + std::to_string(sockets) + "\n";
}

int Count(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// Waits (bounded) until the server has logged more than `before` idle releases, then measures for
// `settle_s` more (connections of the finished calls close, and the server releases again what
// they freed); its resident MiB at the end, or a negative value after the timeout.
double ResidentAfterIdleRelease(const ServerProcess& server, int before, double timeout_s,
                                double settle_s = 3) {
  const auto end = Clock::now() + std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1e3));
  while (Clock::now() < end) {
    if (Count(server.Log(), "idle: resident") > before) {
      std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int64_t>(settle_s * 1e3)));
      return ResidentMib(server.pid());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return -1;
}

// A take of the demo database, its first `frames` frames, with the in-process engine's output.
struct Case {
  Take take;
  pb::SynthesizeRequest request;
  std::vector<Motion> expected;
};

Case MakeCase(const synth::Synthesizer& engine, const std::string& name, int frames) {
  Case c;
  TakeLoadOptions load;  // as the server prepares meshes (ServiceOptions::grid_cell_m)
  load.geometry.distance_grid = true;
  load.geometry.grid.cell_m = 0.002;
  auto take = LoadTake(DemoTakePath(name), load);
  EXPECT_TRUE(take.ok()) << take.status();
  if (!take.ok()) return c;
  c.take = Trim(*take, frames);
  c.request = RequestFor(c.take);
  auto result = engine.Run(c.take);
  EXPECT_TRUE(result.ok()) << result.status();
  if (result.ok()) c.expected = result->motions;
  return c;
}

bool SameMotions(const std::vector<Motion>& a, const std::vector<Motion>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i].channels().rows() != b[i].channels().rows() ||
        a[i].channels().cols() != b[i].channels().cols() || a[i].channels() != b[i].channels()) {
      return false;
    }
  }
  return true;
}

// Four clients for a few minutes of mixed calls: valid synthesis (unary and streamed) and queries,
// each compared with the in-process result; invalid (a NaN), oversized (over --max-frames),
// cancelled and deadline-exceeded calls, each with its status. A fifth thread checks health every
// 100 ms. Resident memory is read when the server is idle (after its idle release) after the
// warm-up and after the run.
TEST(Soak, FourClientsOfMixedCallsForMinutes) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  const double seconds = Env("FINGERSYNTH_SOAK_SECONDS").empty()
                             ? 150.0
                             : std::atof(Env("FINGERSYNTH_SOAK_SECONDS").c_str());
  ASSERT_GT(seconds, 0) << "FINGERSYNTH_SOAK_SECONDS";
  const double warmup_s = std::max(5.0, 0.15 * seconds);
  const int max_frames = 200;
  ServerProcess server(DemoDb(),
                       {"--max-frames", std::to_string(max_frames), "--release-idle-s", "1"});
  ASSERT_TRUE(server.WaitServing(60)) << server.Log();

  auto db = Database::Open(DemoDb());
  ASSERT_TRUE(db.ok()) << db.status();
  auto engine = synth::Synthesizer::Create(*db);
  ASSERT_TRUE(engine.ok()) << engine.status();
  const std::vector<Case> cases = {MakeCase(**engine, "029_grasp_ball", 40),
                                   MakeCase(**engine, "009_gesture", 40),
                                   MakeCase(**engine, "004_touch_head", 40)};
  for (const Case& c : cases) ASSERT_FALSE(c.expected.empty());

  // A query of six wrist trajectories, and what the database answers in process.
  pb::QueryNearestSegmentsRequest query;
  DatabaseSearchResult query_expected;
  {
    const Take& take = cases[0].take;
    query.set_side(SideName(take.hands[0].side));
    query.set_kind(take.colliders[0].class_name);
    query.set_k(5);
    std::vector<float> raw;
    for (int q = 0; q < 6; ++q) {
      const WristTrajectory t =
          SegmentWristTrajectory(take, 0, 0, q * 2, q * 2 + 25, (*db)->feature_spec().up_axis);
      proto::TrajectoryToProto(t, query.add_queries());
      auto back = proto::TrajectoryFromProto(query.queries(q), "q", 1000);
      ASSERT_TRUE(back.ok());
      const std::vector<float> f = RawFeature(*back, (*db)->feature_spec());
      raw.insert(raw.end(), f.begin(), f.end());
    }
    const int part = (*db)->FindPartition(take.hands[0].side, SegmentKind::kInteraction);
    ASSERT_GE(part, 0);
    ASSERT_TRUE((*db)->Search(part, raw.data(), 6, (*db)->raw_dim(), 5, &query_expected).ok());
  }
  auto query_matches = [&](const pb::QueryNearestSegmentsResponse& r) {
    if (r.results_size() != 6) return false;
    for (int q = 0; q < 6; ++q) {
      if (r.results(q).matches_size() != 5) return false;
      for (int i = 0; i < 5; ++i) {
        if (r.results(q).matches(i).segment_id() != query_expected.segments[q * 5 + i]) {
          return false;
        }
      }
    }
    return true;
  };
  pb::SynthesizeRequest invalid = cases[0].request;
  {
    pb::Motion* m = invalid.mutable_take()->mutable_motions(0);
    m->set_channels(m->channels_size() - 1, std::nan(""));
  }
  auto long_take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(long_take.ok());
  ASSERT_GT(long_take->motions[0].motion->num_frames(), max_frames);
  const pb::SynthesizeRequest oversized = RequestFor(Trim(*long_take, max_frames + 1));

  enum Op { kUnary, kStream, kQuery, kInvalid, kOversized, kCancelled, kDeadline, kNumOps };
  const char* op_names[kNumOps] = {"unary",     "stream",    "query",   "invalid",
                                   "oversized", "cancelled", "deadline"};
  std::mutex mu;
  std::vector<std::string> failures;
  std::map<std::string, int> outcomes;  // "op status" → count
  auto fail = [&](const std::string& what) {
    std::lock_guard<std::mutex> lock(mu);
    if (failures.size() < 20) failures.push_back(what);
  };
  auto count = [&](int op, const grpc::Status& s) {
    std::lock_guard<std::mutex> lock(mu);
    ++outcomes[std::string(op_names[op]) + " " + std::to_string(s.error_code())];
  };

  // One client's loop until `end`, with its own channel and a fixed seed.
  auto client_loop = [&](int id, Clock::time_point end) {
    client::Client c(server.address());
    auto stub = pb::FingerSynthesis::NewStub(c.channel());
    std::mt19937 rng(1234 + id);
    while (Clock::now() < end) {
      const int op = static_cast<int>(rng() % kNumOps);
      const Case& cs = cases[rng() % cases.size()];
      auto check_output = [&](const pb::SynthesizeResponse& r, const char* what) {
        auto got = client::OutputMotions(cs.take, r);
        if (!got.ok() || !SameMotions(*got, cs.expected)) {
          fail(std::string(what) + ": differs from the in-process result");
        }
      };
      grpc::Status s;
      switch (op) {
        case kUnary: {
          pb::SynthesizeResponse r;
          s = c.Synthesize(cs.request, &r);
          if (s.ok()) check_output(r, "unary");
          if (!s.ok()) fail("unary: " + s.error_message());
          break;
        }
        case kStream: {
          pb::SynthesizeResponse r;
          s = c.SynthesizeStream(cs.request, &r);
          if (s.ok()) check_output(r, "stream");
          if (!s.ok()) fail("stream: " + s.error_message());
          break;
        }
        case kQuery: {
          pb::QueryNearestSegmentsResponse r;
          s = c.Query(query, &r);
          if (!s.ok() || !query_matches(r)) fail("query: " + s.error_message());
          break;
        }
        case kInvalid: {
          pb::SynthesizeResponse r;
          s = c.Synthesize(invalid, &r);
          if (s.error_code() != grpc::StatusCode::INVALID_ARGUMENT) {
            fail("invalid: " + std::to_string(s.error_code()) + " " + s.error_message());
          }
          break;
        }
        case kOversized: {
          pb::SynthesizeResponse r;
          s = c.Synthesize(oversized, &r);
          if (s.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) {
            fail("oversized: " + std::to_string(s.error_code()) + " " + s.error_message());
          }
          break;
        }
        case kCancelled:
        case kDeadline: {
          // Cancelled by the client after 0–30 ms, or a 1–30 ms deadline: the call ends with that
          // status, or it finished first and its answer is the right one.
          grpc::ClientContext ctx;
          const int ms = static_cast<int>(rng() % 30) + (op == kDeadline ? 1 : 0);
          if (op == kDeadline) {
            ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(ms));
          }
          std::thread canceller;
          if (op == kCancelled) {
            canceller = std::thread([&ctx, ms] {
              std::this_thread::sleep_for(std::chrono::milliseconds(ms));
              ctx.TryCancel();
            });
          }
          pb::SynthesizeResponse r;
          s = stub->Synthesize(&ctx, cs.request, &r);
          if (canceller.joinable()) canceller.join();
          const grpc::StatusCode want =
              op == kDeadline ? grpc::StatusCode::DEADLINE_EXCEEDED : grpc::StatusCode::CANCELLED;
          if (s.ok()) {
            check_output(r, op_names[op]);
          } else if (s.error_code() != want) {
            fail(std::string(op_names[op]) + ": " + std::to_string(s.error_code()) + " " +
                 s.error_message());
          }
          break;
        }
        default:
          break;
      }
      count(op, s);
    }
  };
  // Health every 100 ms and the server's resident memory every 500 ms, until `end`.
  std::atomic<int> health_checks{0}, not_serving{0};
  double peak_mib = 0;
  auto watch = [&](Clock::time_point end) {
    client::ClientOptions plain;
    plain.health_checked = false;
    client::Client c(server.address(), plain);
    int tick = 0;
    while (Clock::now() < end) {
      std::string status;
      if (!c.Health(&status).ok() || status != "SERVING") ++not_serving;
      ++health_checks;
      if (tick++ % 5 == 0) peak_mib = std::max(peak_mib, ResidentMib(server.pid()));
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  };
  auto run_phase = [&](double phase_s) {
    const Clock::time_point end =
        Clock::now() + std::chrono::milliseconds(static_cast<int64_t>(phase_s * 1e3));
    std::vector<std::thread> threads;
    for (int id = 0; id < 4; ++id) threads.emplace_back(client_loop, id, end);
    threads.emplace_back(watch, end);
    for (std::thread& t : threads) t.join();
  };

  run_phase(warmup_s);
  const double after_warmup = ResidentAfterIdleRelease(server, Count(server.Log(), "idle:"), 30);
  ASSERT_GT(after_warmup, 0) << "no idle release after the warm-up\n" << server.Log();
  const int releases = Count(server.Log(), "idle:");
  run_phase(seconds - warmup_s);
  const double after_run = ResidentAfterIdleRelease(server, releases, 30);
  ASSERT_GT(after_run, 0) << "no idle release after the run";

  int calls = 0;
  for (const auto& [what, n] : outcomes) {
    calls += n;
    std::printf("  %-14s %6d\n", what.c_str(), n);
  }
  std::printf(
      "soak: %.0f s, %d calls from 4 clients, %d health checks; server resident %.1f MiB "
      "after the warm-up, %.1f MiB after the run (%+.1f %%), peak %.1f MiB\n",
      seconds, calls, health_checks.load(), after_warmup, after_run,
      100 * (after_run / after_warmup - 1), peak_mib);
  for (const std::string& f : failures) ADD_FAILURE() << f;
  EXPECT_TRUE(failures.empty());
  EXPECT_EQ(not_serving.load(), 0);
  EXPECT_GT(health_checks.load(), 0);
  for (int op = 0; op < kNumOps; ++op) {  // every kind of call was made
    bool made = false;
    for (const auto& [what, n] : outcomes) made = made || what.rfind(op_names[op], 0) == 0;
    EXPECT_TRUE(made) << op_names[op];
  }
  EXPECT_LT(after_run, 1.10 * after_warmup);
  EXPECT_EQ(server.Terminate(), 0) << server.Log();
}

// Eight concurrent ~100 MB requests, all refused as invalid (a NaN in their last frame, found only
// after the whole message was received and converted): the server's resident memory once it is
// idle again returns within 10 % of its level before the burst (it held 4.0 GB after eight 480 MB
// requests before the idle release).
TEST(Soak, ResidentMemoryReturnsAfterABurstOfLargeRequests) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--release-idle-s", "1"});
  ASSERT_TRUE(server.WaitServing(60)) << server.Log();
  client::Client c(server.address());
  // Warm-up: valid calls, then the idle release.
  const Take small = ShortDemoTake();
  for (int i = 0; i < 3; ++i) {
    pb::SynthesizeResponse r;
    ASSERT_TRUE(c.Synthesize(RequestFor(small), &r).ok());
  }
  const double before = ResidentAfterIdleRelease(server, 0, 30);
  ASSERT_GT(before, 0) << server.Log();
  const std::string status_before = MemoryStatus(server.pid());
  const int releases = Count(server.Log(), "idle:");

  // The short take's body motion tiled to ~100 MB of channels, no colliders.
  Take big = small;
  big.colliders.clear();
  {
    const Motion& m = *small.motions[0].motion;
    const int frames = std::min(100000, static_cast<int>(100e6 / 8 / m.channels().cols()));
    auto tiled = std::make_shared<Motion>(m);
    tiled->mutable_channels().resize(frames, m.channels().cols());
    for (int f = 0; f < frames; ++f) {
      tiled->mutable_channels().row(f) = m.channels().row(f % m.channels().rows());
    }
    tiled->mutable_channels()(frames - 1, 3) = std::nan("");
    big.motions.resize(1);
    big.motions[0].motion = tiled;
  }
  const pb::SynthesizeRequest request = RequestFor(big);
  const double request_mib = request.ByteSizeLong() / 1048576.0;
  std::atomic<bool> done{false};
  double peak = before;
  std::thread monitor([&] {
    while (!done.load()) {
      peak = std::max(peak, ResidentMib(server.pid()));
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  std::vector<std::thread> threads;
  std::atomic<int> invalid{0};
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&] {
      client::Client each(server.address());
      pb::SynthesizeResponse r;
      const grpc::Status s = each.Synthesize(request, &r);
      invalid += s.error_code() == grpc::StatusCode::INVALID_ARGUMENT;
    });
  }
  for (std::thread& t : threads) t.join();
  done.store(true);
  monitor.join();
  EXPECT_EQ(invalid.load(), 8);
  const double after = ResidentAfterIdleRelease(server, releases, 30);
  ASSERT_GT(after, 0) << server.Log();
  std::printf(
      "burst: 8 × %.0f MiB requests; server resident %.1f MiB before, peak %.1f MiB, "
      "%.1f MiB once idle (%+.1f %%)\n",
      request_mib, before, peak, after, 100 * (after / before - 1));
  EXPECT_GT(peak, before + request_mib);  // the burst did reach the server
  EXPECT_LT(after, 1.10 * before) << "before:\n"
                                  << status_before << "after:\n"
                                  << MemoryStatus(server.pid()) << server.Log();
  EXPECT_EQ(server.Terminate(), 0);
}

}  // namespace
}  // namespace fingersynth
