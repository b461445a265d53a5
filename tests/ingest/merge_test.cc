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
  std::string key = m.build.knn.backend + "/" + std::to_string(shard) + "/" + std::to_string(count);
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

void ExpectSameTables(const DatabaseContents& a, const DatabaseContents& b) {
  ASSERT_EQ(a.takes.size(), b.takes.size());
  for (size_t t = 0; t < a.takes.size(); ++t) {
    EXPECT_EQ(a.takes[t].name, b.takes[t].name);
    EXPECT_EQ(a.takes[t].source, b.takes[t].source);
    EXPECT_EQ(a.takes[t].frames, b.takes[t].frames);
    EXPECT_EQ(a.takes[t].frame_time, b.takes[t].frame_time);
  }
  EXPECT_EQ(a.manifest_hash, b.manifest_hash);
  EXPECT_EQ(a.build_params_json, b.build_params_json);
  EXPECT_EQ(a.hand_model_json, b.hand_model_json);
  ASSERT_EQ(a.num_segments(), b.num_segments());
  for (int i = 0; i < a.num_segments(); ++i) {
    const DbSegment &x = a.segments[i], &y = b.segments[i];
    EXPECT_EQ(std::tie(x.hand, x.take, x.frame_begin, x.frame_end, x.row_begin, x.kind, x.class_id,
                       x.variant_row, x.previous, x.next),
              std::tie(y.hand, y.take, y.frame_begin, y.frame_end, y.row_begin, y.kind, y.class_id,
                       y.variant_row, y.previous, y.next))
        << "segment " << i;
  }
  EXPECT_EQ(a.raw_features, b.raw_features);
  for (int h = 0; h < 2; ++h) {
    const DbHand &x = a.hands[h], &y = b.hands[h];
    EXPECT_EQ(x.present, y.present);
    EXPECT_EQ(x.joints, y.joints);
    EXPECT_EQ(x.rest_offsets, y.rest_offsets);
    EXPECT_EQ(x.frame_take, y.frame_take);
    EXPECT_EQ(x.frame_index, y.frame_index);
    EXPECT_EQ(x.frame_segment, y.frame_segment);
    EXPECT_EQ(x.rotations, y.rotations);
    EXPECT_EQ(x.wrist_position, y.wrist_position);
    EXPECT_EQ(x.wrist_rotation, y.wrist_rotation);
    EXPECT_EQ(x.tip_clearance, y.tip_clearance);
    EXPECT_EQ(x.contact_sensors, y.contact_sensors);
    EXPECT_EQ(x.num_variant_rows, y.num_variant_rows);
    ASSERT_EQ(x.variants.size(), y.variants.size());
    for (size_t k = 0; k < x.variants.size(); ++k) {
      EXPECT_EQ(x.variants[k].rotations, y.variants[k].rotations);
      EXPECT_EQ(x.variants[k].change, y.variants[k].change);
      EXPECT_EQ(x.variants[k].depth_before, y.variants[k].depth_before);
      EXPECT_EQ(x.variants[k].depth_after, y.variants[k].depth_after);
    }
  }
  ASSERT_EQ(a.partitions.size(), b.partitions.size());
  for (size_t p = 0; p < a.partitions.size(); ++p) {
    EXPECT_EQ(a.partitions[p].segments, b.partitions[p].segments);
    EXPECT_EQ(a.partitions[p].features, b.partitions[p].features);
    EXPECT_TRUE(a.partitions[p].knn_blob == b.partitions[p].knn_blob) << a.partitions[p].name();
  }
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
    ExpectSameTables(single, *merged);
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
  ExpectSameTables(single, *merged);
  const std::string out = (dir / "merged.h5").string();
  ASSERT_TRUE(WriteDatabase(*merged, out).ok());
  auto back = Database::Open(out);
  ASSERT_TRUE(back.ok()) << back.status();
  ExpectSameTables(single, (*back)->contents());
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

}  // namespace
}  // namespace fingersynth::ingest
