// Sharded builds and their merge against a single build of the same takes (the independent truth):
// every table equal bit for bit, and with a deterministic kNN backend the index blobs too; and the
// merge refuses parts that are not the shards of one build.
#include "ingest/merge.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>

#include "core/file_io.h"
#include "democap/generator.h"
#include "ingest/build.h"
#include "tests/db_compare.h"

namespace fingersynth::ingest {
namespace {

namespace fs = std::filesystem;

// A small demo-capture session (7 takes: not a multiple of the shard counts), generated once.
const std::string& Session() {
  static const std::string dir = [] {
    const fs::path p = fs::temp_directory_path() / ("fs_merge_test_" + std::to_string(::getpid()));
    fs::remove_all(p);
    fs::create_directories(p);
    democap::SessionOptions o;
    o.takes = 7;
    o.seed = 11;
    o.eval_fraction = 0;
    o.min_duration_s = 1.5;
    o.max_duration_s = 2.5;
    auto s = democap::GenerateSession(p.string(), o);
    EXPECT_TRUE(s.ok()) << s.status();
    return p.string();
  }();
  return dir;
}

// The session's manifest with a deterministic kNN backend (hnsw), so that the index blobs can be
// compared too.
Manifest DemoManifest() {
  auto m = LoadManifest(Session() + "/manifest.json");
  EXPECT_TRUE(m.ok()) << m.status();
  m->build.knn.backend = KnnParams::kHnsw;
  return *m;
}

// Builds (or returns the cached build of) one shard; the manifest is identified by its kNN backend.
const DatabaseContents& Build(const Manifest& m, int shard, int count,
                              std::vector<std::string> exclude = {}) {
  static std::map<std::string, DatabaseContents> cache;
  std::string key = m.path + "/" + m.build.knn.backend + "/" + std::to_string(shard) + "/" +
                    std::to_string(count);
  for (const std::string& x : exclude) key += "/-" + x;
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  BuildOptions o;
  o.jobs = 2;
  o.progress = false;
  o.shard_index = shard;
  o.shard_count = count;
  o.exclude_takes = std::move(exclude);
  auto c = BuildContents(m, o, nullptr);
  EXPECT_TRUE(c.ok()) << c.status();
  return cache[key] = c.ok() ? *std::move(c) : DatabaseContents();
}

TEST(Merge, ShardsMergeToTheSingleBuildBitForBit) {
  const Manifest m = DemoManifest();
  const DatabaseContents& single = Build(m, 0, 1);
  ASSERT_EQ(single.takes.size(), 7u);
  for (int n : {2, 3}) {
    SCOPED_TRACE(n);
    std::vector<MergePart> parts;
    for (int i = n - 1; i >= 0; --i)  // any order
      parts.push_back({&Build(m, i, n), "shard" + std::to_string(i)});
    auto merged = MergeShards(parts, "test");
    ASSERT_TRUE(merged.ok()) << merged.status();
    testing::ExpectSameTables(single, *merged);
  }
}

TEST(Merge, ExclusionsAndAFileRoundTrip) {
  const Manifest m = DemoManifest();
  const DatabaseContents& one = Build(m, 0, 1);
  const std::string dropped = one.takes[3].name;  // position 3: shard 1 of 2
  const DatabaseContents& single = Build(m, 0, 1, {dropped});
  const fs::path dir = fs::path(Session()) / "merge_files";
  fs::create_directories(dir);
  std::vector<std::shared_ptr<const Database>> opened;
  for (int i = 0; i < 2; ++i) {
    const std::string path = (dir / ("s" + std::to_string(i) + ".h5")).string();
    ASSERT_TRUE(WriteDatabase(Build(m, i, 2, {dropped}), path).ok());
    auto db = Database::Open(path);
    ASSERT_TRUE(db.ok()) << db.status();
    opened.push_back(*db);
  }
  auto merged =
      MergeShards({{&opened[0]->contents(), "s0.h5"}, {&opened[1]->contents(), "s1.h5"}}, "test");
  ASSERT_TRUE(merged.ok()) << merged.status();
  testing::ExpectSameTables(single, *merged);
  const std::string out = (dir / "merged.h5").string();
  ASSERT_TRUE(WriteDatabase(*merged, out).ok());
  auto back = Database::Open(out);
  ASSERT_TRUE(back.ok()) << back.status();
  testing::ExpectSameTables(single, (*back)->contents());
  // The command's merge: the parts' tables read, their rows streamed take by take to the file.
  const std::string streamed = (dir / "streamed.h5").string();
  MergeReport report;
  ASSERT_TRUE(MergeDatabaseFiles({(dir / "s1.h5").string(), (dir / "s0.h5").string()}, streamed,
                                 "test", &report)
                  .ok());
  EXPECT_EQ(report.takes, static_cast<int>(single.takes.size()));
  auto streamed_back = Database::Open(streamed);
  ASSERT_TRUE(streamed_back.ok()) << streamed_back.status();
  testing::ExpectSameTables(single, (*streamed_back)->contents());
  // A part that is not there, or not a database: an error naming it, no output.
  const std::string none = (dir / "none.h5").string();
  const absl::Status missing =
      MergeDatabaseFiles({(dir / "s0.h5").string(), (dir / "nope.h5").string()}, none, "test");
  EXPECT_NE(missing.message().find("nope.h5"), std::string::npos) << missing;
  EXPECT_FALSE(fs::exists(none));
}

TEST(Merge, PartsThatAreNotTheShardsOfOneBuildAreRefused) {
  const Manifest m = DemoManifest();
  const DatabaseContents &s0 = Build(m, 0, 3), &s1 = Build(m, 1, 3);
  const DatabaseContents& t1 = Build(m, 1, 2);
  const DatabaseContents& whole = Build(m, 0, 1);
  auto message = [](const std::vector<MergePart>& parts) {
    auto r = MergeShards(parts, "test");
    EXPECT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(r.status().message());
  };
  EXPECT_NE(message({{&s0, "a"}, {&s1, "b"}}).find("shards 2 of 3 are missing"), std::string::npos);
  EXPECT_NE(message({{&s0, "a"}, {&s1, "b"}, {&s1, "c"}}).find("c: shard 1/3 given twice"),
            std::string::npos);
  EXPECT_NE(message({{&s0, "a"}, {&t1, "b"}}).find("b: the shard count differs"),
            std::string::npos);
  EXPECT_NE(message({{&whole, "w"}, {&s1, "b"}}).find("w: not a shard"), std::string::npos);
  EXPECT_NE(message({{&whole, "w"}, {&whole, "v"}}).find("v: the same database given twice"),
            std::string::npos);
  EXPECT_NE(message({{&s0, "a"}}).find("at least 2"), std::string::npos);
  // Another kNN backend: not the same build.
  Manifest other = m;
  other.build.knn.backend = KnnParams::kExact;
  const DatabaseContents& o2 = Build(other, 2, 3);
  EXPECT_NE(message({{&s0, "a"}, {&s1, "b"}, {&o2, "c"}}).find("c: the build parameters differ"),
            std::string::npos);
  // An exclusion no shard found.
  const DatabaseContents& x0 = Build(m, 0, 2, {"no_such_take"});
  const DatabaseContents& x1 = Build(m, 1, 2, {"no_such_take"});
  EXPECT_NE(message({{&x0, "a"}, {&x1, "b"}}).find("no shard has a take named \"no_such_take\""),
            std::string::npos);
  // A shard count larger than the takes: the empty shard is refused at build time.
  BuildOptions o;
  o.progress = false;
  o.shard_index = 8;
  o.shard_count = 9;
  auto empty = BuildContents(m, o, nullptr);
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("shard 8/9 has no takes"), std::string::npos);
  o.shard_index = 9;
  EXPECT_FALSE(BuildContents(m, o, nullptr).ok());
}

// A manifest of the session's takes [begin, end) (the shared build block), written beside it.
Manifest SliceManifest(const std::string& name, size_t begin, size_t end,
                       const std::string& backend) {
  auto text = ReadTextFile(Session() + "/manifest.json", 1 << 24);
  EXPECT_TRUE(text.ok()) << text.status();
  nlohmann::json j = nlohmann::json::parse(*text);
  nlohmann::json takes = nlohmann::json::array();
  for (size_t t = begin; t < end; ++t) takes.push_back(j["takes"][t]);
  j["takes"] = takes;
  j["build"]["index"]["backend"] = backend;
  const std::string path = Session() + "/" + name;
  EXPECT_TRUE(WriteFileAtomically(path, j.dump(2)).ok());
  auto m = LoadManifest(path);
  EXPECT_TRUE(m.ok()) << m.status();
  return *m;
}

TEST(Merge, AnExistingDatabasePlusNewTakesEqualsASingleBuildOfAllOfThem) {
  const Manifest all = DemoManifest();
  const DatabaseContents& single = Build(all, 0, 1);
  ASSERT_EQ(single.takes.size(), 7u);
  const Manifest old_takes = SliceManifest("old.json", 0, 4, "hnsw");
  const Manifest new_takes = SliceManifest("new.json", 4, 7, "hnsw");
  const DatabaseContents& existing = Build(old_takes, 0, 1);
  // The new takes as a whole database, and as two shards given out of order.
  for (bool sharded : {false, true}) {
    SCOPED_TRACE(sharded);
    std::vector<MergePart> parts = {{&existing, "existing.h5"}};
    if (sharded) {
      parts.push_back({&Build(new_takes, 1, 2), "new1.h5"});
      parts.push_back({&Build(new_takes, 0, 2), "new0.h5"});
    } else {
      parts.push_back({&Build(new_takes, 0, 1), "new.h5"});
    }
    auto merged = MergeShards(parts, "test");
    ASSERT_TRUE(merged.ok()) << merged.status();
    testing::ExpectSameTables(single, *merged, /*same_build=*/false);
    // Provenance: both builds, and a manifest listing all seven takes.
    const nlohmann::json params = nlohmann::json::parse(merged->build_params_json);
    ASSERT_TRUE(params.contains("merged_from"));
    EXPECT_EQ(params["merged_from"].size(), 2u);
    EXPECT_EQ(params["merged_from"][1]["takes"], 3);
    EXPECT_EQ(nlohmann::json::parse(merged->manifest_json)["takes"].size(), 7u);
    EXPECT_FALSE(params.contains("shard"));
    // And that merged database plus nothing new is refused; the merge of it with the new takes
    // again names the duplicate take.
    auto again = MergeShards({{&*merged, "merged.h5"}, {&Build(new_takes, 0, 1), "new.h5"}}, "t");
    ASSERT_FALSE(again.ok());
    EXPECT_NE(again.status().message().find("is used twice"), std::string::npos) << again.status();
  }
  // New takes built with other parameters cannot join.
  const Manifest other = SliceManifest("new_exact.json", 4, 7, "exact");
  auto refused = MergeShards({{&existing, "existing.h5"}, {&Build(other, 0, 1), "new.h5"}}, "t");
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("new.h5: the build parameters differ"),
            std::string::npos)
      << refused.status();
}

}  // namespace
}  // namespace fingersynth::ingest
