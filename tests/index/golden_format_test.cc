// Golden files of on-disk format version 1 (tests/data/golden/, see its README.md): files written
// by the code of 2026-12-16 that every later reader must keep reading to the same contents. If one
// of these tests fails, the reader (or the writer) broke version 1: fix the code, never the files
// or the recorded values below. A new format version gets new golden files beside these.
//
// kNN (index/knn_index.h, format 1): one blob per built-in backend over a fixed 256 x 8 matrix;
// header fields, bytes, search results (recorded, and equal to brute force computed here) and
// re-serialization byte for byte. Database (index/database.h, fingersynth-db 1.0): a small file
// built by fingersynth-ingest; counts, names, tables, hashes, a few values, search results by id.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <ostream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "core/hash.h"
#include "index/database.h"
#include "index/h5_file.h"
#include "index/knn_index.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

std::string GoldenPath(const std::string& name) {
  return testing::SourcePath("tests/data/golden/" + name);
}

std::string ReadBytes(const std::string& name) {
  std::ifstream in(GoldenPath(name), std::ios::binary);
  EXPECT_TRUE(in.good()) << GoldenPath(name);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<float> ReadFloats(const std::string& name) {
  const std::string bytes = ReadBytes(name);
  std::vector<float> out(bytes.size() / sizeof(float));
  std::memcpy(out.data(), bytes.data(), out.size() * sizeof(float));  // little-endian host
  return out;
}

template <typename T>
uint64_t Hash(const std::vector<T>& v) {
  return Fnv1a(v.data(), v.size() * sizeof(T));
}

template <typename T>
T At(const std::string& bytes, size_t offset) {
  T v;
  std::memcpy(&v, bytes.data() + offset, sizeof(T));
  return v;
}

// Squared distances by brute force, sorted by (distance, id): the independent truth.
std::vector<std::pair<float, int64_t>> BruteForce(const std::vector<float>& data, int dim,
                                                  const float* q) {
  const int rows = static_cast<int>(data.size()) / dim;
  std::vector<std::pair<float, int64_t>> all;
  for (int r = 0; r < rows; ++r) {
    float s = 0;
    for (int j = 0; j < dim; ++j) {
      const float d = data[static_cast<size_t>(r) * dim + j] - q[j];
      s += d * d;
    }
    all.emplace_back(s, r);
  }
  std::sort(all.begin(), all.end());
  return all;
}

// ---------------------------------------------------------------------------------------------
// kNN format version 1.

constexpr int kKnnRows = 256, kKnnDim = 8, kKnnQueries = 12, kKnnK = 6;
constexpr uint64_t kKnnDataHash = 0x8313c93b032b311aull;  // HashFloatMatrix of knn_v1_data.f32

struct KnnGolden {
  const char* backend;
  uint32_t id;
  size_t bytes;
  uint64_t fnv;  // FNV-1a 64 of the whole file
  int trees, checks;
  uint32_t seed;
  int branching, iterations;
};

constexpr KnnGolden kKnnGoldens[] = {
    {"exact", 0, 80, 0x1330983bd0b5a60bull, 4, 256, 1, 32, 11},
    {"kdtree", 1, 6504, 0x0dbeafb0d2734d86ull, 3, 512, 7, 32, 11},
    {"kmeans", 2, 5211, 0xd40cad0fd3218c70ull, 4, 512, 11, 8, 5},
    {"exact_kdtree", 3, 80, 0x1ae5999146f461f6ull, 4, 256, 1, 32, 11},  // added 2026-12-19
    {"hnsw", 4, 11032, 0x2720df705eaa3462ull, 4, 256, 3, 32, 11},       // added 2026-12-20
};

void PrintTo(const KnnGolden& g, std::ostream* os) { *os << g.backend; }

struct Neighbour {
  int64_t id;
  float sq_dist;
};

// knn_v1_expected.txt: "query id:sq_dist ..." per line, k = 6.
std::vector<std::vector<Neighbour>> ReadExpected() {
  std::vector<std::vector<Neighbour>> out;
  std::istringstream in(ReadBytes("knn_v1_expected.txt"));
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    size_t query = 0;
    fields >> query;
    EXPECT_EQ(query, out.size()) << line;
    std::vector<Neighbour>& row = out.emplace_back();
    std::string pair;
    while (fields >> pair) {
      const size_t colon = pair.find(':');
      row.push_back(
          {std::stoll(pair.substr(0, colon)), std::strtof(pair.c_str() + colon + 1, nullptr)});
    }
  }
  return out;
}

TEST(GoldenKnnV1, DataQueriesAndExpectedResultsAreTheRecordedOnes) {
  const std::vector<float> data = ReadFloats("knn_v1_data.f32");
  const std::vector<float> q = ReadFloats("knn_v1_queries.f32");
  ASSERT_EQ(data.size(), static_cast<size_t>(kKnnRows) * kKnnDim);
  ASSERT_EQ(q.size(), static_cast<size_t>(kKnnQueries) * kKnnDim);
  EXPECT_EQ(HashFloatMatrix(data, kKnnRows, kKnnDim), kKnnDataHash);
  EXPECT_EQ(data[0], -1.63671875f);                    // -419 / 256
  EXPECT_EQ(data[kKnnRows * kKnnDim - 1], 1.671875f);  // 428 / 256
  const auto expected = ReadExpected();
  ASSERT_EQ(expected.size(), static_cast<size_t>(kKnnQueries));
  EXPECT_EQ(expected[0][0].id, 244);
  EXPECT_EQ(expected[11][5].id, 16);
  // The recorded results are brute force's (the data lie on a 1/256 grid, so every squared
  // distance is exact in float and no two backends can disagree by rounding).
  for (int i = 0; i < kKnnQueries; ++i) {
    const auto truth = BruteForce(data, kKnnDim, q.data() + i * kKnnDim);
    ASSERT_EQ(expected[i].size(), static_cast<size_t>(kKnnK));
    for (int j = 0; j < kKnnK; ++j) {
      EXPECT_EQ(expected[i][j].id, truth[j].second) << "query " << i << " slot " << j;
      EXPECT_EQ(expected[i][j].sq_dist, truth[j].first) << "query " << i << " slot " << j;
    }
    EXPECT_LT(truth[kKnnK - 1].first, truth[kKnnK].first) << "tie at k, query " << i;
  }
}

class GoldenKnnV1Backend : public ::testing::TestWithParam<KnnGolden> {};

TEST_P(GoldenKnnV1Backend, ReadsToTheRecordedIndex) {
  const KnnGolden& g = GetParam();
  const std::vector<float> data = ReadFloats("knn_v1_data.f32");
  const std::vector<float> q = ReadFloats("knn_v1_queries.f32");
  const std::string bytes = ReadBytes(std::string("knn_v1_") + g.backend + ".bin");
  ASSERT_EQ(bytes.size(), g.bytes);
  EXPECT_EQ(Fnv1a(bytes.data(), bytes.size()), g.fnv);

  // The header, field by field (index/knn_index.h).
  EXPECT_EQ(std::memcmp(bytes.data(), "FSKNN\0\0\0", 8), 0);
  EXPECT_EQ(At<uint32_t>(bytes, 8), 1u);
  EXPECT_EQ(At<uint32_t>(bytes, 12), g.id);
  EXPECT_EQ(At<uint64_t>(bytes, 16), static_cast<uint64_t>(kKnnRows));
  EXPECT_EQ(At<uint32_t>(bytes, 24), static_cast<uint32_t>(kKnnDim));
  EXPECT_EQ(At<int32_t>(bytes, 28), g.trees);
  EXPECT_EQ(At<int32_t>(bytes, 32), g.checks);
  EXPECT_EQ(At<uint32_t>(bytes, 36), g.seed);
  EXPECT_EQ(At<int32_t>(bytes, 40), g.branching);
  EXPECT_EQ(At<int32_t>(bytes, 44), g.iterations);
  EXPECT_EQ(At<uint64_t>(bytes, 48), kKnnDataHash);
  EXPECT_EQ(At<uint64_t>(bytes, 56), Fnv1a(bytes.data() + 80, bytes.size() - 80));
  EXPECT_EQ(At<uint64_t>(bytes, 64), bytes.size() - 80);
  EXPECT_EQ(At<uint64_t>(bytes, 72), Fnv1a(bytes.data(), 72));

  auto index = KnnIndex::Deserialize(bytes, data, kKnnRows, kKnnDim);
  ASSERT_TRUE(index.ok()) << index.status();
  EXPECT_EQ(index->params().backend, g.backend);
  EXPECT_EQ(index->params().trees, g.trees);
  EXPECT_EQ(index->params().checks, g.checks);
  EXPECT_EQ(index->params().seed, g.seed);
  EXPECT_EQ(index->params().branching, g.branching);
  EXPECT_EQ(index->params().iterations, g.iterations);
  if (std::string(g.backend) == KnnParams::kHnsw) {  // its parameters live in its blob
    EXPECT_EQ(index->params().hnsw_m, 8);
    EXPECT_EQ(index->params().hnsw_ef_construction, 64);
    EXPECT_EQ(index->params().hnsw_ef_search, 256);
  }
  EXPECT_EQ(index->rows(), kKnnRows);
  EXPECT_EQ(index->dim(), kKnnDim);
  // The writer still writes version 1 byte for byte.
  EXPECT_TRUE(index->Serialize() == bytes) << "re-serialized bytes differ";

  std::vector<int64_t> ids;
  std::vector<float> d;
  ASSERT_TRUE(index->Search(q.data(), kKnnQueries, kKnnDim, kKnnK, &ids, &d).ok());
  const auto expected = ReadExpected();
  ASSERT_EQ(expected.size(), static_cast<size_t>(kKnnQueries));
  for (int i = 0; i < kKnnQueries; ++i) {
    const auto truth = BruteForce(data, kKnnDim, q.data() + i * kKnnDim);
    for (int j = 0; j < kKnnK; ++j) {
      const size_t s = static_cast<size_t>(i) * kKnnK + j;
      EXPECT_EQ(ids[s], expected[i][j].id) << "query " << i << " slot " << j;
      EXPECT_EQ(d[s], expected[i][j].sq_dist) << "query " << i << " slot " << j;
      EXPECT_EQ(ids[s], truth[j].second) << "query " << i << " slot " << j;
    }
  }
  // More than the 256 points: the padding of the contract.
  ASSERT_TRUE(index->Search(q.data(), 1, kKnnDim, kKnnRows + 2, &ids, &d).ok());
  EXPECT_GE(ids[kKnnRows - 1], 0);
  EXPECT_EQ(ids[kKnnRows], -1);
  EXPECT_EQ(d[kKnnRows + 1], std::numeric_limits<float>::infinity());
}

std::string GoldenName(const ::testing::TestParamInfo<KnnGolden>& p) { return p.param.backend; }

INSTANTIATE_TEST_SUITE_P(V1, GoldenKnnV1Backend, ::testing::ValuesIn(kKnnGoldens), GoldenName);

// ---------------------------------------------------------------------------------------------
// Database format fingersynth-db 1.0: database_v1.0.h5.

constexpr char kDb[] = "database_v1.0.h5";
constexpr size_t kDbBytes = 301642;

// clang-format off
// {hand, take, frame_begin, frame_end, row_begin, kind, class_id, variant_row, previous, next}
constexpr int32_t kSegments[][10] = {
    {0, 0, 0, 71, 0, 1, 0, 0, -1, 1},      {0, 0, 71, 130, 71, 1, 0, 71, 0, -1},
    {1, 0, 0, 59, 0, 0, -1, -1, -1, 3},    {1, 0, 59, 100, 59, 0, -1, -1, 2, 4},
    {1, 0, 100, 130, 100, 0, -1, -1, 3, -1}, {0, 1, 0, 32, 130, 0, -1, -1, -1, 6},
    {0, 1, 32, 77, 162, 0, -1, -1, 5, 7},  {0, 1, 77, 110, 207, 0, -1, -1, 6, -1},
    {1, 1, 0, 33, 130, 1, 1, 0, -1, 9},    {1, 1, 33, 79, 163, 1, 1, 33, 8, 10},
    {1, 1, 79, 110, 209, 1, 1, 79, 9, -1},
};

struct HandGolden {
  const char* wrist;
  const char* first_joint;
  int frames, variant_rows;
  uint64_t rest, rotations, wrist_position, wrist_rotation, frame_take, frame_index,
      frame_segment;
  float rotation0[4];
  float wrist_position0[3];
  uint64_t variant_rotations[2], variant_change[2], variant_before[2], variant_after[2];
};

const HandGolden kHands[2] = {
    {"mixamorig:LeftHand", "mixamorig:LeftHandThumb1", 240, 130, 0xf3ee7b94664d9ff9ull,
     0x1be95ef092965ca7ull, 0x361373f6cf196ba4ull, 0xafeaa8ad8351912bull, 0x34a29e33527fba35ull,
     0xaef042165ccb9385ull, 0xa889aae46e539f15ull,
     {0.960916102f, -0.0457343683f, 0.262125909f, 0.0764109939f},
     {-0.0678404197f, -0.0517410822f, 0.000489893428f},
     {0x92d334a849ba0927ull, 0x674978d719623cd2ull},
     {0x7270ce3a3ef261c5ull, 0x51d7ab1d781cff85ull},
     {0x7270ce3a3ef261c5ull, 0xd4434d5d52dd7182ull},
     {0x7270ce3a3ef261c5ull, 0x5ececf534b4e993cull}},
    {"mixamorig:RightHand", "mixamorig:RightHandThumb1", 240, 110, 0x959d650a4d359979ull,
     0xf368cbf0c759ccddull, 0x2b3730f6a00b67beull, 0x9dbf248dd6cff8aaull, 0x34a29e33527fba35ull,
     0xaef042165ccb9385ull, 0xef3ea3e5607cc486ull,
     {0.988295078f, -0.00599603448f, -0.150847584f, -0.021951694f},
     {-0.212631822f, -0.0587798841f, 0.0781707168f},
     {0xc31cbf4600c7728dull, 0xc31cbf4600c7728dull},
     {0x08fd0a89c6878385ull, 0x08fd0a89c6878385ull},
     {0x08fd0a89c6878385ull, 0x6dd7b4d2c005f537ull},
     {0x08fd0a89c6878385ull, 0x6dd7b4d2c005f537ull}},
};

struct PartitionGolden {
  const char* name;
  int hand, kind, dim;
  std::vector<int32_t> segments;
  uint64_t feature_hash;  // HashFloatMatrix of its features
  size_t knn_bytes;
  uint64_t knn_fnv;
  // Query: each segment's raw feature + 0.01 in every column, k = 4 (-1: padding).
  std::vector<std::vector<Neighbour>> results;
};

constexpr float kInf = std::numeric_limits<float>::infinity();

const PartitionGolden kPartitions[] = {
    {"left_free", 0, 0, 2, {5, 6, 7}, 0x4ce3bf350a586516ull, 314, 0x2537b082670f8035ull,
     {{{5, 0.00196721451f}, {6, 0.0024747157f}, {7, 0.00297209457f}, {-1, kInf}},
      {{5, 0.00151806523f}, {6, 0.00196721451f}, {7, 0.00241403328f}, {-1, kInf}},
      {{5, 0.00117042696f}, {6, 0.00156901591f}, {7, 0.00196721428f}, {-1, kInf}}}},
    {"left_interaction", 0, 1, 1, {0, 1}, 0x530692da48783909ull, 249, 0x7647e50d208dc9f0ull,
     {{{1, 2.13476469e-05f}, {0, 2.5875479e-05f}, {-1, kInf}, {-1, kInf}},
      {{1, 2.58754826e-05f}, {0, 3.08384551e-05f}, {-1, kInf}, {-1, kInf}}}},
    {"right_free", 1, 0, 2, {2, 3, 4}, 0x60e54a6b7a71c9e7ull, 314, 0xc07ac04ee51ee769ull,
     {{{4, 0.00148848211f}, {3, 0.00152740092f}, {2, 0.00181373954f}, {-1, kInf}},
      {{4, 0.00175930292f}, {3, 0.00181373954f}, {2, 0.00213454058f}, {-1, kInf}},
      {{4, 0.00181373977f}, {3, 0.00188118313f}, {2, 0.0022175021f}, {-1, kInf}}}},
    {"right_interaction", 1, 1, 2, {8, 9, 10}, 0x341acfcfa34f47b1ull, 317, 0xfdb611568972f925ull,
     {{{8, 0.000370246184f}, {9, 0.000370249531f}, {10, 0.000370274676f}, {-1, kInf}},
      {{8, 0.000370242866f}, {9, 0.000370246184f}, {10, 0.000370271329f}, {-1, kInf}},
      {{8, 0.000370217749f}, {9, 0.000370221067f}, {10, 0.000370246242f}, {-1, kInf}}}},
};
// clang-format on

TEST(GoldenDatabaseV1, AttributesAreTheRecordedOnes) {
  EXPECT_EQ(ReadBytes(kDb).size(), kDbBytes);
  auto r = h5::H5Reader::Open(GoldenPath(kDb));
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(*r->ReadAttributeString("/", "format"), "fingersynth-db");
  EXPECT_EQ(*r->ReadAttributeInt64("/", "format_version_major"), 1);
  EXPECT_EQ(*r->ReadAttributeInt64("/", "format_version_minor"), 0);
  EXPECT_EQ(
      *r->ReadAttributeString("/", "index_params"),
      R"({"backend":"kdtree","branching":32,"checks":256,"iterations":11,"seed":1,"trees":4})");
  EXPECT_EQ(*r->ReadAttributeString("/", "feature_hash"), "a01ac7a1d9c33359");
  EXPECT_EQ(*r->ReadAttributeString("/", "generator"), "fingersynth-ingest");
  EXPECT_EQ(*r->ReadAttributeInt64("/index/right_free", "dim"), 2);
  EXPECT_EQ(*r->ReadAttributeString("/index/left_interaction", "kind"), "interaction");
}

TEST(GoldenDatabaseV1, OpensToTheRecordedContents) {
  auto db = Database::Open(GoldenPath(kDb));
  ASSERT_TRUE(db.ok()) << db.status();
  const DatabaseContents& c = (*db)->contents();
  EXPECT_EQ(c.build_id, "86bd98dd558ef51a");
  EXPECT_EQ(c.build_time, "2026-12-16T16:23:04Z");
  EXPECT_EQ(c.generator, "fingersynth-ingest");
  EXPECT_EQ(c.manifest_hash, "b9aaa12cd0cd1148");
  EXPECT_EQ(c.manifest_json.size(), 611u);
  EXPECT_EQ(Fnv1a(c.manifest_json.data(), c.manifest_json.size()), 0xb9aaa12cd0cd1148ull);
  EXPECT_EQ(Fnv1a(c.build_params_json.data(), c.build_params_json.size()), 0x297d87aac180dc07ull);
  EXPECT_EQ(Fnv1a(c.hand_model_json.data(), c.hand_model_json.size()), 0x20a95624aa0b370bull);
  EXPECT_EQ(c.features.ToJson(), FeatureSpec().ToJson());
  EXPECT_EQ(c.knn.backend, "kdtree");
  EXPECT_EQ(c.knn.trees, 4);
  EXPECT_EQ(c.knn.checks, 256);
  EXPECT_EQ(c.knn.seed, 1u);
  EXPECT_EQ(c.knn.branching, 32);
  EXPECT_EQ(c.knn.iterations, 11);

  ASSERT_EQ(c.takes.size(), 2u);
  EXPECT_EQ(c.takes[0].name, "000_grasp_cup");
  EXPECT_EQ(c.takes[0].source, "cap/takes/000_grasp_cup.take.json");
  EXPECT_EQ(c.takes[0].frames, 130);
  EXPECT_EQ(c.takes[1].name, "002_rest_on_table");
  EXPECT_EQ(c.takes[1].frames, 110);
  for (const DbTake& t : c.takes) EXPECT_EQ(t.frame_time, 1.0 / 120);
  ASSERT_EQ(c.classes.size(), 2u);
  EXPECT_EQ(c.classes[0].name, "cup");
  EXPECT_EQ(c.classes[0].mesh, "meshes/cup_m.obj");
  EXPECT_NEAR(c.classes[0].centre[2], 0.05, 1e-9);
  EXPECT_EQ(c.classes[1].name, "table");
  EXPECT_NEAR(c.classes[1].centre[2], 0.475, 1e-9);

  ASSERT_EQ(c.segments.size(), std::size(kSegments));
  for (size_t i = 0; i < c.segments.size(); ++i) {
    const DbSegment& s = c.segments[i];
    const int32_t got[10] = {s.hand,      s.take,        s.frame_begin,
                             s.frame_end, s.row_begin,   static_cast<int32_t>(s.kind),
                             s.class_id,  s.variant_row, s.previous,
                             s.next};
    for (int f = 0; f < 10; ++f)
      EXPECT_EQ(got[f], kSegments[i][f]) << "segment " << i << " field " << f;
  }

  for (int h = 0; h < 2; ++h) {
    const DbHand& d = c.hands[h];
    const HandGolden& g = kHands[h];
    SCOPED_TRACE(g.wrist);
    EXPECT_TRUE(d.present);
    EXPECT_EQ(d.wrist, g.wrist);
    ASSERT_EQ(d.joints.size(), 15u);
    EXPECT_EQ(d.joints[0], g.first_joint);
    EXPECT_EQ(d.num_frames(), g.frames);
    EXPECT_EQ(d.num_variant_rows, g.variant_rows);
    EXPECT_EQ(Hash(d.rest_offsets), g.rest);
    EXPECT_EQ(Hash(d.rotations), g.rotations);
    EXPECT_EQ(Hash(d.wrist_position), g.wrist_position);
    EXPECT_EQ(Hash(d.wrist_rotation), g.wrist_rotation);
    EXPECT_TRUE(d.tip_clearance.empty()) << "format 1.0 has no tip clearances";
    EXPECT_EQ(Hash(d.frame_take), g.frame_take);
    EXPECT_EQ(Hash(d.frame_index), g.frame_index);
    EXPECT_EQ(Hash(d.frame_segment), g.frame_segment);
    for (int i = 0; i < 4; ++i) EXPECT_EQ(d.rotations[i], g.rotation0[i]);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(d.wrist_position[i], g.wrist_position0[i]);
    ASSERT_EQ(d.variants.size(), 2u);
    for (int k = 0; k < 2; ++k) {
      EXPECT_EQ(Hash(d.variants[k].rotations), g.variant_rotations[k]) << "class " << k;
      EXPECT_EQ(Hash(d.variants[k].change), g.variant_change[k]) << "class " << k;
      EXPECT_EQ(Hash(d.variants[k].depth_before), g.variant_before[k]) << "class " << k;
      EXPECT_EQ(Hash(d.variants[k].depth_after), g.variant_after[k]) << "class " << k;
    }
  }
  EXPECT_EQ(c.raw_features.size(), 11u * 96u);
  EXPECT_EQ(Hash(c.raw_features), 0xa1e5ccd0322d8a66ull);
  EXPECT_EQ(HashFloatMatrix(c.raw_features, 11, 96), 0xa01ac7a1d9c33359ull);  // /@feature_hash
}

TEST(GoldenDatabaseV1, IndexPartitionsSearchToTheRecordedSegments) {
  auto db = Database::Open(GoldenPath(kDb));
  ASSERT_TRUE(db.ok()) << db.status();
  const DatabaseContents& c = (*db)->contents();
  const int raw = (*db)->raw_dim();
  ASSERT_EQ(raw, 96);
  ASSERT_EQ(c.partitions.size(), std::size(kPartitions));
  for (size_t p = 0; p < c.partitions.size(); ++p) {
    const DbPartition& part = c.partitions[p];
    const PartitionGolden& g = kPartitions[p];
    SCOPED_TRACE(g.name);
    EXPECT_EQ(part.name(), g.name);
    EXPECT_EQ(part.hand, g.hand);
    EXPECT_EQ(static_cast<int>(part.kind), g.kind);
    EXPECT_EQ(part.projection.dim, g.dim);
    EXPECT_EQ(part.segments, g.segments);
    const int n = static_cast<int>(part.segments.size());
    EXPECT_EQ(HashFloatMatrix(part.features, n, part.projection.dim), g.feature_hash);
    EXPECT_EQ(part.knn_blob.size(), g.knn_bytes);
    EXPECT_EQ(Fnv1a(part.knn_blob.data(), part.knn_blob.size()), g.knn_fnv);
    ASSERT_GE(part.knn_blob.size(), 80u);
    EXPECT_EQ(At<uint32_t>(part.knn_blob, 8), 1u);   // kNN format version
    EXPECT_EQ(At<uint32_t>(part.knn_blob, 12), 1u);  // kdtree
    ASSERT_NE(part.index, nullptr);
    EXPECT_EQ(part.index->params().backend, "kdtree");
    EXPECT_TRUE(part.index->Serialize() == part.knn_blob) << "re-serialized bytes differ";
    EXPECT_EQ((*db)->FindPartition(g.hand == 0 ? Side::kLeft : Side::kRight,
                                   static_cast<SegmentKind>(g.kind)),
              static_cast<int>(p));

    ASSERT_EQ(g.results.size(), part.segments.size());
    for (size_t i = 0; i < part.segments.size(); ++i) {
      const int32_t s = part.segments[i];
      std::vector<float> q(c.raw_features.begin() + static_cast<size_t>(s) * raw,
                           c.raw_features.begin() + static_cast<size_t>(s + 1) * raw);
      for (float& x : q) x += 0.01f;
      DatabaseSearchResult r;
      ASSERT_TRUE((*db)->Search(static_cast<int>(p), q.data(), 1, raw, 4, &r).ok());
      // Brute force over the partition's projected features.
      const std::vector<float> projected = part.projection.Apply(q.data(), 1);
      const auto truth = BruteForce(part.features, part.projection.dim, projected.data());
      for (int j = 0; j < 4; ++j) {
        EXPECT_EQ(r.segments[j], g.results[i][j].id) << "query " << s << " slot " << j;
        EXPECT_EQ(r.sq_dists[j], g.results[i][j].sq_dist) << "query " << s << " slot " << j;
        if (j < n) {
          EXPECT_EQ(r.segments[j], part.segments[truth[j].second])
              << "query " << s << " slot " << j;
          EXPECT_NEAR(r.sq_dists[j], truth[j].first, 1e-6f * (1 + truth[j].first));
        }
      }
    }
  }
}

}  // namespace
}  // namespace fingersynth
