// fingersynth-ingest: builds the database file from a manifest, and describes a database file.
//
//   fingersynth-ingest build --manifest M.json --out db.h5 [--jobs N] [--exclude TAKE]...
//                            [--exclude-class CLASS]... [--shard I/N] [--max-takes-in-flight N]
//   fingersynth-ingest merge --out db.h5 PART.h5...   (the N shards of a build, and/or whole
//                                                      databases to join: ingest/merge.h)
//   fingersynth-ingest inspect db.h5 [--json]
#include <CLI/CLI.hpp>
#include <cstdio>
#include <map>
#include <new>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "absl/strings/str_format.h"
#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/stats.h"
#include "core/version.h"
#include "index/database.h"
#include "ingest/build.h"
#include "ingest/merge.h"

namespace fingersynth::ingest {
namespace {

int RunBuild(const std::string& manifest_path, const std::string& out, BuildOptions options,
             const std::string& shard, bool quiet) {
  absl::StatusOr<Manifest> manifest = LoadManifest(manifest_path);
  if (!manifest.ok()) {
    std::fprintf(stderr, "fingersynth-ingest: %s\n", manifest.status().ToString().c_str());
    return kExitFailure;
  }
  options.progress = !quiet;
  if (!shard.empty()) {
    int i = -1, n = -1;
    char tail = 0;
    if (std::sscanf(shard.c_str(), "%d/%d%c", &i, &n, &tail) != 2 || n < 1 || i < 0 || i >= n) {
      std::fprintf(stderr, "fingersynth-ingest: --shard \"%s\": expected I/N with 0 <= I < N\n",
                   shard.c_str());
      return kExitUsage;
    }
    options.shard_index = i;
    options.shard_count = n;
  }
  BuildReport report;
  const absl::Status s = BuildDatabase(*manifest, out, options, &report);
  if (!s.ok()) {
    std::fprintf(stderr, "fingersynth-ingest: %s\n", s.ToString().c_str());
    return 1;
  }
  if (!quiet) std::printf("wrote %s\n%s", out.c_str(), report.Summary().c_str());
  return 0;
}

// What `inspect` reports, as JSON for scripts (`inspect --json`) and rendered as text by Describe;
// lengths in frames, depths in metres.
nlohmann::json DescribeJson(const Database& db) {
  const DatabaseContents& c = db.contents();
  nlohmann::json j;
  j["path"] = db.path();
  j["format"] = kDatabaseFormat;
  j["format_major"] = kDatabaseVersionMajor;
  j["build_id"] = c.build_id;
  j["build_time"] = c.build_time;
  j["generator"] = c.generator;
  j["manifest_hash"] = c.manifest_hash;
  j["feature_hash"] =
      HexHash(HashFloatMatrix(c.raw_features, c.num_segments(), c.features.raw_dim()));
  long frames = 0;
  nlohmann::json takes = nlohmann::json::array();
  for (const DbTake& t : c.takes) {
    frames += t.frames;
    takes.push_back({{"name", t.name}, {"frames", t.frames}});
  }
  j["takes"] = takes;
  j["frames"] = frames;
  j["segments"] = c.num_segments();
  nlohmann::json classes = nlohmann::json::array();
  for (const DbClass& k : c.classes) classes.push_back(k.name);
  j["classes"] = classes;
  nlohmann::json hands = nlohmann::json::array();
  for (const DbHand& h : c.hands) {
    if (!h.present) continue;
    const int hand = h.side == Side::kLeft ? 0 : 1;
    std::map<std::string, int> count;
    std::vector<double> lengths;
    for (const DbSegment& seg : c.segments) {
      if (seg.hand != hand) continue;
      ++count[seg.interaction() ? c.classes[seg.class_id].name : std::string("(free)")];
      lengths.push_back(seg.length());
    }
    const Summary l = Summarize(lengths);
    nlohmann::json variants = nlohmann::json::object();
    for (size_t k = 0; k < c.classes.size(); ++k) {
      const DbVariant& v = h.variants[k];
      if (v.change.empty()) continue;
      std::vector<double> change(v.change.begin(), v.change.end());
      std::vector<double> before(v.depth_before.begin(), v.depth_before.end());
      std::vector<double> after(v.depth_after.begin(), v.depth_after.end());
      variants[c.classes[k].name] = {{"change_mean", Summarize(change).mean},
                                     {"depth_p95_before_m", Percentile(before, 95)},
                                     {"depth_p95_after_m", Percentile(after, 95)}};
    }
    hands.push_back(
        {{"side", SideName(h.side)},
         {"wrist", h.wrist},
         {"finger_joints", h.num_joints()},
         {"frames", h.num_frames()},
         {"variant_rows", h.num_variant_rows},
         {"segments_by_class", count},
         {"segment_length_frames", {{"mean", l.mean}, {"median", l.p50}, {"max", l.max}}},
         {"variants", variants}});
  }
  j["hands"] = hands;
  j["features"] = nlohmann::json::parse(c.features.ToJson());
  nlohmann::json partitions = nlohmann::json::array();
  for (const DbPartition& p : c.partitions) {
    partitions.push_back(
        {{"name", p.name()},
         {"segments", p.segments.size()},
         {"dims", p.projection.dim},
         {"kept_variance", p.projection.kept_variance},
         {"hash", HexHash(HashFloatMatrix(p.features, static_cast<int64_t>(p.segments.size()),
                                          p.projection.dim))}});
  }
  j["index"] = {{"backend", c.knn.backend},
                {"trees", c.knn.trees},
                {"checks", c.knn.checks},
                {"partitions", partitions}};
  return j;
}

// `inspect`'s text: DescribeJson's figures, one line per take summary, hand, variant and partition.
std::string Describe(const nlohmann::json& j) {
  std::string s;
  absl::StrAppend(&s, j["path"].get<std::string>(), ": ", j["format"].get<std::string>(), " ",
                  j["format_major"].get<int>(), ".x\n");
  absl::StrAppend(&s, "  build id ", j["build_id"].get<std::string>(), ", built ",
                  j["build_time"].get<std::string>(), " by ", j["generator"].get<std::string>(),
                  "\n  manifest hash ", j["manifest_hash"].get<std::string>(), ", feature hash ",
                  j["feature_hash"].get<std::string>(), "\n");
  absl::StrAppend(&s, "  takes ", j["takes"].size(), ", frames ", j["frames"].get<long>(), "\n");
  absl::StrAppend(&s, "  classes:");
  for (const auto& k : j["classes"]) absl::StrAppend(&s, " ", k.get<std::string>());
  absl::StrAppend(&s, "\n");
  for (const auto& h : j["hands"]) {
    absl::StrAppend(&s, "  ", h["side"].get<std::string>(), " hand: wrist ",
                    h["wrist"].get<std::string>(), ", ", h["finger_joints"].get<int>(),
                    " finger joints, ", h["frames"].get<long>(), " frames, ",
                    h["variant_rows"].get<long>(), " interaction frames with variants\n");
    absl::StrAppend(&s, "    segments:");
    for (const auto& [k, n] : h["segments_by_class"].items())
      absl::StrAppend(&s, " ", k, " ", n.get<int>());
    const auto& l = h["segment_length_frames"];
    absl::StrAppend(
        &s, absl::StrFormat("\n    segment length (frames): mean %.1f, median %.0f, max %.0f\n",
                            l["mean"].get<double>(), l["median"].get<double>(),
                            l["max"].get<double>()));
    for (const auto& [name, v] : h["variants"].items()) {
      absl::StrAppend(
          &s, absl::StrFormat("    variant %-10s change mean %.3f; depth p95 before %.1f mm, "
                              "after %.1f mm\n",
                              name, v["change_mean"].get<double>(),
                              1000 * v["depth_p95_before_m"].get<double>(),
                              1000 * v["depth_p95_after_m"].get<double>()));
    }
  }
  const auto& index = j["index"];
  absl::StrAppend(&s, "  features: ", j["features"].dump(), "\n  index: ");
  absl::StrAppend(&s, "backend ", index["backend"].get<std::string>(), ", trees ",
                  index["trees"].get<int>(), ", checks ", index["checks"].get<int>(), "\n");
  for (const auto& p : index["partitions"]) {
    absl::StrAppend(
        &s, absl::StrFormat("    %-18s %6d segments, %2d dims (%.1f%% of variance), hash %s\n",
                            p["name"].get<std::string>(), p["segments"].get<int>(),
                            p["dims"].get<int>(), 100 * p["kept_variance"].get<double>(),
                            p["hash"].get<std::string>()));
  }
  return s;
}

int RunMerge(const std::vector<std::string>& inputs, const std::string& out, bool quiet) {
  MergeReport report;
  const absl::Status s = MergeDatabaseFiles(inputs, out, "fingersynth-ingest merge", &report);
  if (!s.ok()) {
    std::fprintf(stderr, "fingersynth-ingest: %s\n", s.ToString().c_str());
    return 1;
  }
  if (!quiet) {
    std::printf("wrote %s: %d takes, %d segments from %d parts\n", out.c_str(), report.takes,
                report.segments, report.parts);
  }
  return 0;
}

int RunInspect(const std::string& path, bool json) {
  auto db = Database::Open(path);
  if (!db.ok()) {
    std::fprintf(stderr, "fingersynth-ingest: %s\n", db.status().ToString().c_str());
    return kExitFailure;
  }
  if (json) {
    std::printf("%s\n", DescribeJson(**db).dump(2).c_str());
  } else {
    std::printf("%s", Describe(DescribeJson(**db)).c_str());
  }
  return 0;
}

}  // namespace
}  // namespace fingersynth::ingest

int main(int argc, char** argv) {
  fingersynth::InstallTempFileCleanup();  // SIGTERM/SIGINT remove unfinished outputs
  CLI::App app{"fingersynth-ingest: build the finger-motion database from a capture manifest"};
  app.set_version_flag("--version", fingersynth::VersionLine("fingersynth-ingest"));
  app.require_subcommand(1);
  std::string manifest, out, inspect_path;
  fingersynth::ingest::BuildOptions options;
  bool quiet = false;
  CLI::App* build = app.add_subcommand("build", "segment, correct per class, index, write db.h5");
  build->add_option("--manifest", manifest, "manifest JSON (schemas/manifest.schema.json)")
      ->required();
  build->add_option("--out", out, "database file to write (atomically)")->required();
  build->add_option("--jobs", options.jobs, "worker threads (0 = all cores)")
      ->check(CLI::Range(0, 1024));
  build
      ->add_option("--max-takes-in-flight", options.max_takes_in_flight,
                   "takes held in memory at once (0 = 2 x jobs); the build streams the rest")
      ->check(CLI::Range(0, 100000));
  build->add_option("--exclude", options.exclude_takes, "leave a take out (by name; repeatable)");
  build->add_option("--exclude-class", options.exclude_classes,
                    "leave a class out of the catalog (no variants for it; repeatable)");
  std::string shard;
  build->add_option("--shard", shard,
                    "build shard I of N (I/N, 0-based): every N-th selected take from the I-th, "
                    "into a partial database for `merge`");
  build->add_flag("--quiet", quiet, "no progress and no summary");
  std::vector<std::string> merge_inputs;
  std::string merge_out;
  CLI::App* merge = app.add_subcommand(
      "merge",
      "join the shards of a build, or an existing database and new takes' database, into one");
  merge->add_option("--out", merge_out, "database file to write (atomically)")->required();
  merge
      ->add_option("parts", merge_inputs,
                   "the partial databases: a build's N shards in any order; the builds of "
                   "several manifests in the order their takes should come")
      ->required();
  merge->add_flag("--quiet", quiet, "no summary");
  CLI::App* inspect = app.add_subcommand("inspect", "describe a database file");
  inspect->add_option("database", inspect_path, "db.h5")->required();
  bool inspect_json = false;
  inspect->add_flag("--json", inspect_json, "print the description as JSON");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return fingersynth::UsageExit(app.exit(e));
  }
  return fingersynth::ExitCodeOf("fingersynth-ingest", [&] {
    if (*build) return fingersynth::ingest::RunBuild(manifest, out, options, shard, quiet);
    if (*merge) return fingersynth::ingest::RunMerge(merge_inputs, merge_out, quiet);
    return fingersynth::ingest::RunInspect(inspect_path, inspect_json);
  });
}
