// Bit-identical output across engine changes: every evaluation method on the demo evaluation split
// and on the ManipNet leave-one-take-out is fingerprinted (synth/evaluate.h: the bytes of every
// output channel, and the report without its timings) and compared with fingerprints recorded
// before the change, in tests/data/golden/synth_outputs_<split>.json.
//
// The databases are built with the exact kNN backend: Debian's FLANN 1.9.2 shuffles its kd-tree
// builds with std::random_device, so two builds of the default index can return different
// approximate neighbours (seen: 5 of 24 ManipNet and 20 of 78 demo outputs differ between two runs
// of the same code). Everything else is deterministic.
//
// A change that alters output on purpose re-records the files and says why in its commit:
//   FINGERSYNTH_GOLDEN_RECORD=1 ctest --test-dir build -R GoldenOutput
// FINGERSYNTH_GOLDEN_DUMP=DIR also writes every report there (to diff two builds' reports).
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/file_io.h"
#include "ingest/build.h"
#include "ingest/manifest.h"
#include "synth/evaluate.h"
#include "tests/test_data.h"

namespace fingersynth::synth {
namespace {

std::string Env(const char* name) {
  const char* v = std::getenv(name);
  return v == nullptr ? "" : v;
}

bool Recording() { return Env("FINGERSYNTH_GOLDEN_RECORD") == "1"; }

// Fingerprints of every method on every evaluated take: {take: {method: {output, report}}}.
// leave_one_out: each take of the manifest against the others; else the takes of split `split`
// against the rest.
nlohmann::json Fingerprints(const std::string& manifest_path, bool leave_one_out,
                            const std::string& split) {
  auto manifest = ingest::LoadManifest(manifest_path);
  EXPECT_TRUE(manifest.ok()) << manifest.status();
  if (!manifest.ok()) return {};
  manifest->build.knn.backend = KnnParams::kExact;  // deterministic (see above)
  MeshCache cache;
  TakeLoadOptions load;
  load.mesh_cache = &cache;
  load.geometry.distance_grid = true;  // as `fingersynth eval` loads them (--grid-cell-mm 2)
  load.geometry.grid.cell_m = 0.002;
  std::vector<Take> takes;
  for (const ingest::ManifestTake& mt : manifest->takes) {
    if (!leave_one_out && mt.split != split) continue;
    auto t = ingest::LoadManifestTake(*manifest, mt, load);
    EXPECT_TRUE(t.ok()) << t.status();
    if (t.ok()) takes.push_back(*std::move(t));
  }
  ingest::BuildOptions build;
  build.progress = false;
  nlohmann::json out = nlohmann::json::object();
  std::shared_ptr<const Database> db;
  for (size_t i = 0; i < takes.size(); ++i) {
    if (leave_one_out || db == nullptr) {
      build.exclude_takes.clear();
      if (leave_one_out) {
        build.exclude_takes = {takes[i].name};
      } else {
        for (const Take& t : takes) build.exclude_takes.push_back(t.name);
      }
      ingest::BuildReport report;
      auto contents = ingest::BuildContents(*manifest, build, &report);
      EXPECT_TRUE(contents.ok()) << contents.status();
      if (!contents.ok()) return {};
      auto opened = Database::FromContents(*std::move(contents), "golden");
      EXPECT_TRUE(opened.ok()) << opened.status();
      if (!opened.ok()) return {};
      db = *opened;
    }
    auto ev = EvaluateTake(db, takes[i], StandardMethods({}));
    EXPECT_TRUE(ev.ok()) << ev.status();
    if (!ev.ok()) continue;
    for (const MethodResult& m : ev->methods) {
      out[takes[i].name][m.method] = {{"output", m.output_hash}, {"report", m.report_hash}};
      // FINGERSYNTH_GOLDEN_DUMP=DIR: the reports too, to see what differs.
      if (const std::string dump = Env("FINGERSYNTH_GOLDEN_DUMP");
          !dump.empty() && !m.report_json.empty()) {
        EXPECT_TRUE(WriteFileAtomically(dump + "/" + takes[i].name + "." + m.method + ".json",
                                        m.report_json)
                        .ok());
      }
    }
  }
  return out;
}

std::string GoldenPath(const std::string& key) {
  return testing::SourcePath("tests/data/golden/synth_outputs_" + key + ".json");
}

nlohmann::json ReadGolden(const std::string& key) {
  std::ifstream in(GoldenPath(key));
  if (!in) return nlohmann::json::object();
  std::stringstream ss;
  ss << in.rdbuf();
  return nlohmann::json::parse(ss.str(), nullptr, false);
}

void CheckOrRecord(const std::string& key, const nlohmann::json& got) {
  ASSERT_FALSE(got.empty());
  if (Recording()) {
    ASSERT_TRUE(WriteFileAtomically(GoldenPath(key), got.dump(1) + "\n").ok());
    GTEST_SKIP() << "recorded " << GoldenPath(key);
  }
  const nlohmann::json want = ReadGolden(key);
  ASSERT_TRUE(want.is_object() && !want.empty()) << GoldenPath(key) << ": missing or unreadable";
  int compared = 0;
  for (const auto& [take, methods] : want.items()) {
    for (const auto& [method, fp] : methods.items()) {
      ++compared;
      ASSERT_TRUE(got.contains(take) && got[take].contains(method)) << take << " " << method;
      EXPECT_EQ(got[take][method]["output"], fp["output"]) << take << " " << method << ": output";
      EXPECT_EQ(got[take][method]["report"], fp["report"]) << take << " " << method << ": report";
    }
  }
  // Every take is recorded; a method newer than the recording (its outputs cannot predate it) is
  // named here and recorded with the next FINGERSYNTH_GOLDEN_RECORD=1.
  EXPECT_EQ(want.size(), got.size());
  for (const auto& [method, fp] : got.begin()->items()) {
    if (!want.begin()->contains(method))
      std::printf("not in %s yet: %s\n", key.c_str(), method.c_str());
  }
  EXPECT_GT(compared, 0);
}

TEST(GoldenOutput, DemoEvaluationSplitIsBitIdentical) {
  std::string demo = Env("FINGERSYNTH_DEMO_DB");
  ASSERT_FALSE(demo.empty()) << "run through ctest (fixture demo_db)";
  demo.resize(demo.size() - 3);  // test_out/democap.h5 → test_out/democap
  CheckOrRecord("demo_eval", Fingerprints(demo + "/manifest.json", false, "eval"));
}

TEST(GoldenOutput, ManipNetLeaveOneOutIsBitIdentical) {
  FS_REQUIRE_DATA("manipnet");
  CheckOrRecord("manipnet_loo",
                Fingerprints(testing::SourcePath("examples/manipnet/manifest.json"), true, ""));
}

}  // namespace
}  // namespace fingersynth::synth
