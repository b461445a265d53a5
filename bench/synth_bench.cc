// Synthesis speed on one core: a take synthesized in process, per stage, as a real-time factor.
//
//   fingersynth-synth-bench --manifest examples/manipnet/manifest.json --take cyl_med3
//                           [--repeats 5]
//   fingersynth-synth-bench --db db.h5 --take-file take.json
//   fingersynth-synth-bench --manifest … --take mug1 --unseen-class   (its classes left out too)
//
// With --manifest the database is built in memory without the take (leave-one-take-out, as in the
// evaluation). The take's collider meshes are loaded once with their distance grids (timed apart:
// a server keeps them in its mesh cache), then synthesis runs --repeats times on one thread; the
// median run is reported. Baseline in the same run: the same synthesis with exact geometry queries
// only (no distance grid), so the grid's effect is a ratio on the same machine at the same time.
//
// Allocations: this binary counts every operator new (count and bytes). The grid runs reuse one
// synth::Workspace (as the server's workers do); one more run with a fresh workspace and its
// allocation count are printed beside them, so the workspace's effect is measured in the same run.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <nlohmann/json.hpp>

#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/version.h"
#include "ingest/build.h"
#include "ingest/manifest.h"
#include "synth/synthesize.h"
#include "synth/workspace.h"

namespace fs = fingersynth;

namespace {

std::atomic<long> g_allocations{0};
std::atomic<long> g_allocated_bytes{0};

}  // namespace

// Counting global allocator (this benchmark binary only). Every operator new here is malloc-based,
// so every operator delete frees with free() (GCC cannot see the pairing across the replacement).
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  g_allocated_bytes.fetch_add(static_cast<long>(n), std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  g_allocated_bytes.fetch_add(static_cast<long>(n), std::memory_order_relaxed);
  const std::size_t align = static_cast<std::size_t>(a);
  if (void* p = std::aligned_alloc(align, (n + align - 1) / align * align)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

namespace {

struct AllocCount {
  long calls = 0, bytes = 0;
  static AllocCount Now() { return {g_allocations.load(), g_allocated_bytes.load()}; }
  AllocCount Since(const AllocCount& a) const { return {calls - a.calls, bytes - a.bytes}; }
};

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

fs::synth::SynthesisTimes Median(std::vector<fs::synth::SynthesisTimes> runs) {
  std::sort(runs.begin(), runs.end(),
            [](const auto& a, const auto& b) { return a.total < b.total; });
  return runs[runs.size() / 2];
}

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "fingersynth-synth-bench: %s\n", std::string(s.message()).c_str());
  return 1;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"fingersynth synthesis benchmark (one core)"};
  app.set_version_flag("--version", fingersynth::VersionLine("fingersynth-synth-bench"));
  std::string manifest_path, take_name, db_path, take_file, json_out;
  int repeats = 5;
  double grid_cell_mm = 2.0;
  int grid_max_points = fs::DistanceGridOptions().max_points;
  fs::synth::SynthesisOptions synthesis;
  app.add_option("--manifest", manifest_path, "Manifest: build the database without --take");
  app.add_option("--take", take_name, "Take name in the manifest");
  app.add_option("--db", db_path, "Or: an existing database");
  app.add_option("--take-file", take_file, "With --db: the take JSON");
  app.add_option("--repeats", repeats, "Synthesis runs (median reported)")
      ->check(CLI::Range(1, 100));
  app.add_option("--grid-cell-mm", grid_cell_mm, "Distance-grid cell of the take's colliders (mm)");
  app.add_option("--grid-max-points", grid_max_points, "Distance-grid corner budget per mesh");
  app.add_option("--final-refine-steps", synthesis.final_refine_steps,
                 "Capsule-query refinement steps of the final correction");
  app.add_option("--json", json_out, "Also write the figures as JSON here");
  bool grid_only = false;
  app.add_flag("--grid-only", grid_only, "Skip the exact-query baseline (for profiling)");
  bool unseen_class = false;
  app.add_flag("--unseen-class", unseen_class,
               "With --manifest: also leave the take's collider classes out of the catalog (the "
               "unseen-class protocol: they take the query-time path)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return fingersynth::UsageExit(app.exit(e));
  }

  std::shared_ptr<const fs::Database> db;
  std::string take_json_path;
  const fs::ingest::ManifestTake* manifest_take = nullptr;
  fs::ingest::Manifest manifest;
  double build_s = 0;
  if (!manifest_path.empty()) {
    auto m = fs::ingest::LoadManifest(manifest_path);
    if (!m.ok()) return Fail(m.status());
    manifest = *std::move(m);
    std::vector<std::string> take_classes;
    for (const auto& mt : manifest.takes) {
      auto t = fs::ingest::LoadManifestTake(manifest, mt);
      if (t.ok() && t->name == take_name) {
        manifest_take = &mt;
        for (const fs::Collider& c : t->colliders) {
          if (std::find(take_classes.begin(), take_classes.end(), c.class_name) ==
              take_classes.end())
            take_classes.push_back(c.class_name);
        }
      }
    }
    if (manifest_take == nullptr)
      return Fail(absl::NotFoundError("no take " + take_name + " in " + manifest_path));
    fs::ingest::BuildOptions build;
    build.exclude_takes = {take_name};
    if (unseen_class) {
      // As eval's protocol (synth/protocol.cc): the take's classes, and every take using one.
      build.exclude_classes = take_classes;
      for (const auto& mt : manifest.takes) {
        auto t = fs::ingest::LoadManifestTake(manifest, mt);
        if (!t.ok() || t->name == take_name) continue;
        for (const fs::Collider& other : t->colliders) {
          if (std::find(take_classes.begin(), take_classes.end(), other.class_name) !=
              take_classes.end()) {
            build.exclude_takes.push_back(t->name);
            break;
          }
        }
      }
    }
    build.progress = false;
    fs::ingest::BuildReport report;
    const auto t0 = Clock::now();
    auto contents = fs::ingest::BuildContents(manifest, build, &report);
    if (!contents.ok()) return Fail(contents.status());
    auto opened =
        fs::Database::FromContents(*std::move(contents), manifest.name + " without " + take_name);
    if (!opened.ok()) return Fail(opened.status());
    db = *opened;
    build_s = Seconds(t0);
  } else {
    auto opened = fs::Database::Open(db_path);
    if (!opened.ok()) return Fail(opened.status());
    db = *opened;
  }
  auto load = [&](bool grid) -> absl::StatusOr<fs::Take> {
    fs::TakeLoadOptions options;
    options.geometry.distance_grid = grid;
    options.geometry.grid.cell_m = grid_cell_mm * 1e-3;
    options.geometry.grid.threads = 1;  // one core throughout
    options.geometry.grid.max_points = grid_max_points;
    return manifest_take != nullptr
               ? fs::ingest::LoadManifestTake(manifest, *manifest_take, options)
               : fs::LoadTake(take_file, options);
  };
  auto engine = fs::synth::Synthesizer::Create(db, synthesis);
  if (!engine.ok()) return Fail(engine.status());
  nlohmann::json out;
  out["database_build_s"] = build_s;
  std::printf("database: %s (%d segments)%s\n", db->path().c_str(), db->contents().num_segments(),
              build_s > 0 ? absl::StrCat(", built in memory in ", build_s, " s").c_str() : "");
  double clip = 0;
  for (bool grid : {true, false}) {
    if (!grid && grid_only) break;
    const auto t0 = Clock::now();
    auto take = load(grid);
    if (!take.ok()) return Fail(take.status());
    const double load_s = Seconds(t0);
    clip = take->num_frames() * take->frame_time();
    std::vector<fs::synth::SynthesisTimes> runs;
    fs::synth::Workspace workspace;  // reused by every run, as a server worker reuses its own
    AllocCount reused;
    for (int r = 0; r < (grid ? repeats : std::max(1, repeats / 2)); ++r) {
      const AllocCount before = AllocCount::Now();
      auto result = (*engine)->Run(*take, fs::synth::RunControl{}, &workspace);
      if (!result.ok()) return Fail(result.status());
      if (r > 0 || repeats == 1) reused = AllocCount::Now().Since(before);  // warm workspace
      runs.push_back(result->times);
    }
    if (grid) {
      // One run on a fresh workspace: its allocations (and time) against the reused one's.
      const AllocCount before = AllocCount::Now();
      auto fresh_result = (*engine)->Run(*take);
      if (!fresh_result.ok()) return Fail(fresh_result.status());
      const AllocCount fresh = AllocCount::Now().Since(before);
      std::printf(
          "allocations per call: reused workspace %ld (%.1f MB), fresh workspace %ld (%.1f MB)\n",
          reused.calls, reused.bytes / 1e6, fresh.calls, fresh.bytes / 1e6);
      out["allocations"] = {{"reused_workspace", reused.calls},
                            {"reused_workspace_bytes", reused.bytes},
                            {"fresh_workspace", fresh.calls},
                            {"fresh_workspace_bytes", fresh.bytes},
                            {"fresh_workspace_total_s", fresh_result->times.total}};
    }
    const fs::synth::SynthesisTimes m = Median(runs);
    // This VM has slow phases (every stage ~30 % slower for seconds at a time): the fastest run is
    // the one they spared, printed beside the median.
    const fs::synth::SynthesisTimes fastest = *std::min_element(
        runs.begin(), runs.end(), [](const auto& a, const auto& b) { return a.total < b.total; });
    const char* name = grid ? "grid" : "exact";
    std::printf(
        "%-5s  load+geometry %.3f s | synthesis %.3f s = %.1f× real time for %d frames (%.1f s) | "
        "segment %.3f search %.3f cost %.3f graph %.3f combine %.3f correct %.3f smooth %.3f "
        "write %.3f | fastest of %zu runs %.3f s = %.1f×\n",
        name, load_s, m.total, clip / m.total, take->num_frames(), clip, m.segment, m.search,
        m.cost, m.graph, m.combine, m.correct, m.smooth, m.write, runs.size(), fastest.total,
        clip / fastest.total);
    out[name] = {{"load_and_geometry_s", load_s},
                 {"runs", runs.size()},
                 {"median", fs::synth::SynthesisTimesJson(m)},
                 {"fastest", fs::synth::SynthesisTimesJson(fastest)},
                 {"realtime_factor", clip / m.total},
                 {"realtime_factor_fastest", clip / fastest.total},
                 {"run_totals_s",
                  [&] {
                    std::vector<double> t;
                    for (const auto& r : runs) t.push_back(r.total);
                    return t;
                  }()},
                 {"frames", take->num_frames()},
                 {"clip_s", clip}};
  }
  if (!grid_only) {
    const double ratio = out["exact"]["median"]["total"].get<double>() /
                         out["grid"]["median"]["total"].get<double>();
    std::printf("grid vs exact-only synthesis time: %.2f× faster\n", ratio);
    out["grid_speedup"] = ratio;
  }
  if (!json_out.empty()) {
    const absl::Status s = fs::WriteFileAtomically(json_out, out.dump(2));
    if (!s.ok()) return Fail(s);
  }
  return 0;
}
