// The database file: round trip of every dataset, agreement with schemas/database_layout.md,
// search contract, and corruption / truncation / unknown-version handling.
#include "index/database.h"

#include <gtest/gtest.h>
#include <hdf5.h>

#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <regex>
#include <set>

#include "core/file_io.h"
#include "index/h5_file.h"
#include "tests/db_compare.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

namespace fs = std::filesystem;

std::string TempDir() {
  const fs::path p =
      fs::temp_directory_path() / ("fs_db_test_" + std::to_string(::getpid()) + "_" +
                                   ::testing::UnitTest::GetInstance()->current_test_info()->name());
  fs::create_directories(p);
  return p.string();
}

std::vector<float> Random(std::mt19937& rng, size_t n, float lo = -1, float hi = 1) {
  std::uniform_real_distribution<float> u(lo, hi);
  std::vector<float> v(n);
  for (float& x : v) x = u(rng);
  return v;
}

// A small synthetic database: two takes, two classes, both hands (J = 6), mixed segments.
DatabaseContents MakeContents(uint32_t seed = 7) {
  std::mt19937 rng(seed);
  DatabaseContents c;
  c.build_id = "0123456789abcdef";
  c.build_time = "2026-12-13T00:00:00Z";
  c.generator = "database_test";
  c.manifest_hash = "feedfacecafebeef";
  c.manifest_json = R"({"takes": [], "classes": {}})";
  c.build_params_json = R"({"x": 1})";
  c.hand_model_json = R"({"radius_scale": 1})";
  c.features.samples = 4;
  c.knn.backend = KnnParams::kKdTree;
  c.takes = {{"a", "a.take.json", 30, 1.0 / 120}, {"b", "b.take.json", 20, 1.0 / 60}};
  c.classes = {{"cup", "cup.obj", {0, 0.05, 0}}, {"mug", "mug.obj", {0.01, 0.04, 0}}};
  const int j = 6;
  for (int h = 0; h < 2; ++h) {
    DbHand& hand = c.hands[h];
    hand.present = true;
    hand.side = h == 0 ? Side::kLeft : Side::kRight;
    hand.wrist = h == 0 ? "LeftHand" : "RightHand";
    hand.joints = {"t1", "t2", "i1", "m1", "r1", "p1"};
    hand.chain_lengths = {2, 1, 1, 1, 1};
    hand.rest_offsets = Random(rng, j * 3, -0.05f, 0.05f);
    // Segments: take a = [0,10) free, [10,30) interaction (cup); take b = [0,20) interaction (mug).
    struct S {
      int take, begin, end, cls;
    };
    const std::vector<S> segs = {{0, 0, 10, -1}, {0, 10, 30, 0}, {1, 0, 20, 1}};
    int row = 0, vrow = 0;
    for (size_t i = 0; i < segs.size(); ++i) {
      const S& s = segs[i];
      DbSegment d;
      d.hand = h;
      d.take = s.take;
      d.frame_begin = s.begin;
      d.frame_end = s.end;
      d.row_begin = row;
      d.kind = s.cls < 0 ? SegmentKind::kFree : SegmentKind::kInteraction;
      d.class_id = s.cls;
      d.variant_row = s.cls < 0 ? -1 : vrow;
      const int id = c.num_segments();
      d.previous = (i == 0 || segs[i - 1].take != s.take) ? -1 : id - 1;
      d.next = (i + 1 == segs.size() || segs[i + 1].take != s.take) ? -1 : id + 1;
      for (int t = s.begin; t < s.end; ++t) {
        hand.frame_take.push_back(s.take);
        hand.frame_index.push_back(t);
        hand.frame_segment.push_back(id);
      }
      row += s.end - s.begin;
      if (s.cls >= 0) vrow += s.end - s.begin;
      c.segments.push_back(d);
    }
    const int f = row;
    hand.rotations = Random(rng, static_cast<size_t>(f) * j * 4);
    hand.wrist_position = Random(rng, f * 3, -0.3f, 0.3f);
    hand.wrist_rotation = Random(rng, f * 4);
    hand.tip_clearance = Random(rng, f * kNumFingers, -0.01f, 0.9f);
    hand.num_contact_sensors = 25;
    hand.contact_sensors = Random(rng, static_cast<size_t>(f) * 25, -0.03f, 0.03f);
    hand.num_variant_rows = vrow;
    hand.variants.resize(2);
    for (DbVariant& v : hand.variants) {
      v.rotations = Random(rng, static_cast<size_t>(vrow) * j * 4);
      v.change = Random(rng, vrow, 0, 3);
      v.depth_before = Random(rng, vrow, 0, 0.02f);
      v.depth_after = Random(rng, vrow, 0, 0.001f);
    }
  }
  c.raw_features = Random(rng, static_cast<size_t>(c.num_segments()) * c.features.raw_dim());
  EXPECT_TRUE(BuildPartitions(&c).ok());
  return c;
}

TEST(Database, RoundTripsEveryDataset) {
  const DatabaseContents c = MakeContents();
  const std::string path = TempDir() + "/db.h5";
  ASSERT_TRUE(WriteDatabase(c, path).ok());
  auto db = Database::Open(path);
  ASSERT_TRUE(db.ok()) << db.status();
  const DatabaseContents& r = (*db)->contents();
  EXPECT_EQ(r.build_id, c.build_id);
  EXPECT_EQ(r.build_time, c.build_time);
  EXPECT_EQ(r.generator, c.generator);
  EXPECT_EQ(r.manifest_hash, c.manifest_hash);
  EXPECT_EQ(r.manifest_json, c.manifest_json);
  EXPECT_EQ(r.build_params_json, c.build_params_json);
  EXPECT_EQ(r.hand_model_json, c.hand_model_json);
  EXPECT_EQ(r.features.ToJson(), c.features.ToJson());
  EXPECT_EQ(r.knn.backend, c.knn.backend);
  EXPECT_EQ(r.knn.checks, c.knn.checks);
  ASSERT_EQ(r.takes.size(), c.takes.size());
  for (size_t i = 0; i < c.takes.size(); ++i) {
    EXPECT_EQ(r.takes[i].name, c.takes[i].name);
    EXPECT_EQ(r.takes[i].source, c.takes[i].source);
    EXPECT_EQ(r.takes[i].frames, c.takes[i].frames);
    EXPECT_EQ(r.takes[i].frame_time, c.takes[i].frame_time);
  }
  ASSERT_EQ(r.classes.size(), c.classes.size());
  for (size_t i = 0; i < c.classes.size(); ++i) {
    EXPECT_EQ(r.classes[i].name, c.classes[i].name);
    EXPECT_EQ(r.classes[i].mesh, c.classes[i].mesh);
    EXPECT_EQ(r.classes[i].centre, c.classes[i].centre);
  }
  for (int h = 0; h < 2; ++h) {
    const DbHand &a = c.hands[h], &b = r.hands[h];
    EXPECT_TRUE(b.present);
    EXPECT_EQ(b.wrist, a.wrist);
    EXPECT_EQ(b.joints, a.joints);
    EXPECT_EQ(b.chain_lengths, a.chain_lengths);
    EXPECT_EQ(b.rest_offsets, a.rest_offsets);
    EXPECT_EQ(b.frame_take, a.frame_take);
    EXPECT_EQ(b.frame_index, a.frame_index);
    EXPECT_EQ(b.frame_segment, a.frame_segment);
    EXPECT_EQ(b.rotations, a.rotations);
    EXPECT_EQ(b.wrist_position, a.wrist_position);
    EXPECT_EQ(b.wrist_rotation, a.wrist_rotation);
    EXPECT_EQ(b.tip_clearance, a.tip_clearance);
    EXPECT_EQ(b.num_contact_sensors, a.num_contact_sensors);
    EXPECT_EQ(b.contact_sensors, a.contact_sensors);
    EXPECT_EQ(b.num_variant_rows, a.num_variant_rows);
    ASSERT_EQ(b.variants.size(), a.variants.size());
    for (size_t k = 0; k < a.variants.size(); ++k) {
      EXPECT_EQ(b.variants[k].rotations, a.variants[k].rotations);
      EXPECT_EQ(b.variants[k].change, a.variants[k].change);
      EXPECT_EQ(b.variants[k].depth_before, a.variants[k].depth_before);
      EXPECT_EQ(b.variants[k].depth_after, a.variants[k].depth_after);
    }
  }
  ASSERT_EQ(r.segments.size(), c.segments.size());
  for (size_t i = 0; i < c.segments.size(); ++i) {
    const DbSegment &a = c.segments[i], &b = r.segments[i];
    EXPECT_EQ(std::tie(a.hand, a.take, a.frame_begin, a.frame_end, a.row_begin, a.class_id,
                       a.variant_row, a.previous, a.next),
              std::tie(b.hand, b.take, b.frame_begin, b.frame_end, b.row_begin, b.class_id,
                       b.variant_row, b.previous, b.next));
    EXPECT_EQ(a.kind, b.kind);
  }
  EXPECT_EQ(r.raw_features, c.raw_features);
  ASSERT_EQ(r.partitions.size(), c.partitions.size());
  for (size_t i = 0; i < c.partitions.size(); ++i) {
    EXPECT_EQ(r.partitions[i].name(), c.partitions[i].name());
    EXPECT_EQ(r.partitions[i].segments, c.partitions[i].segments);
    EXPECT_EQ(r.partitions[i].projection.mean, c.partitions[i].projection.mean);
    EXPECT_EQ(r.partitions[i].projection.basis, c.partitions[i].projection.basis);
    EXPECT_EQ(r.partitions[i].features, c.partitions[i].features);
    EXPECT_EQ(r.partitions[i].knn_blob, c.partitions[i].knn_blob);
  }
  // The temporary file is gone.
  int files = 0;
  for (const auto& e : fs::directory_iterator(DirName(path))) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

// ------------------------------------------------------------------------------------------------
// Layout document agreement.

struct DocRow {
  std::string kind, dtype;
  std::vector<std::string> dims;  // symbols or literals
};

std::map<std::string, DocRow> ReadLayoutDoc() {
  auto text = ReadTextFile(std::string(FINGERSYNTH_SOURCE_DIR) + "/schemas/database_layout.md");
  EXPECT_TRUE(text.ok());
  std::map<std::string, DocRow> rows;
  std::istringstream in(*text);
  std::string line;
  const std::regex row(R"(^\| `([^`]+)` \|\s*(\w+)\s*\|\s*([\w\[\]]*)\s*\|([^|]*)\|.*)");
  while (std::getline(in, line)) {
    std::smatch m;
    if (!std::regex_match(line, m, row)) continue;
    DocRow r;
    r.kind = m[2];
    r.dtype = m[3];
    std::string shape = m[4];
    shape.erase(std::remove(shape.begin(), shape.end(), ' '), shape.end());
    if (r.kind == "dataset" && shape.size() >= 2 && shape.front() == '[') {
      std::stringstream ss(shape.substr(1, shape.size() - 2));
      std::string d;
      while (std::getline(ss, d, ',')) r.dims.push_back(d);
    }
    rows[m[1]] = r;
  }
  return rows;
}

// The documented pattern of an actual object path.
std::string Pattern(const std::string& path) {
  std::string p = std::regex_replace(path, std::regex("^/hands/(left|right)"), "/hands/<side>");
  p = std::regex_replace(p, std::regex("^(/hands/<side>/variants/)[^/]+"), "$1<class>");
  p = std::regex_replace(p, std::regex("^/index/(left|right)_(free|interaction)"),
                         "/index/<partition>");
  return p;
}

void Walk(const h5::H5Reader& r, const std::string& path,
          std::map<std::string, std::pair<h5::ObjectInfo, std::string>>* out) {
  auto info = r.Describe(path);
  ASSERT_TRUE(info.ok()) << info.status();
  (*out)[path] = {*info, Pattern(path)};
  if (!info->is_group) return;
  auto names = r.ListGroup(path);
  ASSERT_TRUE(names.ok());
  for (const std::string& n : *names) Walk(r, (path == "/" ? "" : path) + "/" + n, out);
}

TEST(Database, FileAgreesWithTheLayoutDocument) {
  const std::map<std::string, DocRow> doc = ReadLayoutDoc();
  ASSERT_GT(doc.size(), 50u);
  const std::string path = TempDir() + "/db.h5";
  ASSERT_TRUE(WriteDatabase(MakeContents(), path).ok());
  auto reader = h5::H5Reader::Open(path);
  ASSERT_TRUE(reader.ok());
  std::map<std::string, std::pair<h5::ObjectInfo, std::string>> objects;
  Walk(*reader, "/", &objects);
  std::set<std::string> seen;
  for (const auto& [actual, entry] : objects) {
    const auto& [info, pattern] = entry;
    if (actual != "/") {
      auto it = doc.find(pattern);
      ASSERT_NE(it, doc.end()) << actual << " (" << pattern << ") is not documented";
      seen.insert(pattern);
      EXPECT_EQ(it->second.kind, info.is_group ? "group" : "dataset") << actual;
      if (!info.is_group) {
        EXPECT_EQ(it->second.dtype, info.dtype) << actual;
        ASSERT_EQ(it->second.dims.size(), info.dims.size()) << actual << ": rank";
        for (size_t d = 0; d < info.dims.size(); ++d) {
          const std::string& sym = it->second.dims[d];
          if (!sym.empty() && std::isdigit(static_cast<unsigned char>(sym[0]))) {
            EXPECT_EQ(std::stoul(sym), info.dims[d]) << actual << " dim " << d;
          }
        }
      }
    }
    for (const auto& [name, type] : info.attributes) {
      const std::string attr = (pattern == "/" ? "/" : pattern) + "@" + name;
      auto it = doc.find(attr);
      ASSERT_NE(it, doc.end()) << actual << "@" << name << " is not documented";
      seen.insert(attr);
      EXPECT_EQ(it->second.kind, "attribute") << attr;
      EXPECT_EQ(it->second.dtype, type) << attr;
    }
  }
  for (const auto& [pattern, row] : doc) {
    EXPECT_TRUE(seen.count(pattern)) << pattern << " is documented but not written";
  }
}

// ------------------------------------------------------------------------------------------------
// Search contract.

TEST(Database, SearchFindsEachSegmentAndChecksItsInput) {
  const std::string path = TempDir() + "/db.h5";
  const DatabaseContents c = MakeContents();
  ASSERT_TRUE(WriteDatabase(c, path).ok());
  auto db_or = Database::Open(path);
  ASSERT_TRUE(db_or.ok());
  const Database& db = **db_or;
  const int raw = db.raw_dim();
  for (int s = 0; s < c.num_segments(); ++s) {
    const DbSegment& seg = c.segments[s];
    const int p = db.FindPartition(seg.hand == 0 ? Side::kLeft : Side::kRight, seg.kind);
    ASSERT_GE(p, 0);
    DatabaseSearchResult res;
    ASSERT_TRUE(db.Search(p, &c.raw_features[static_cast<size_t>(s) * raw], 1, raw, 3, &res).ok());
    EXPECT_EQ(res.segments[0], s);
    EXPECT_NEAR(res.sq_dists[0], 0.0f, 1e-6f);
    // Partitions here have 1 or 2 segments: the rest is padding.
    EXPECT_EQ(res.segments[2], -1);
    EXPECT_TRUE(std::isinf(res.sq_dists[2]));
  }
  DatabaseSearchResult res;
  std::vector<float> q(raw, 0.0f);
  EXPECT_EQ(db.Search(0, q.data(), 1, raw - 1, 3, &res).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db.Search(0, q.data(), 1, raw, 0, &res).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db.Search(0, q.data(), 1, raw, Database::kMaxK + 1, &res).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(db.Search(99, q.data(), 1, raw, 3, &res).code(), absl::StatusCode::kInvalidArgument);
  q[5] = std::nanf("");
  const absl::Status s = db.Search(0, q.data(), 1, raw, 3, &res);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("query 0 value 5"), std::string::npos) << s;
  EXPECT_TRUE(db.Search(0, nullptr, 0, raw, 3, &res).ok());
  EXPECT_TRUE(res.segments.empty());
}

// Moves rows [from, to) of each hand of `all` into `part` (which holds the integer tables whole).
void StageRows(const DatabaseContents& all, int from_row, int to_row, int from_v, int to_v,
               DatabaseContents* part) {
  for (int h = 0; h < 2; ++h) {
    const DbHand& a = all.hands[h];
    DbHand& p = part->hands[h];
    const size_t j4 = static_cast<size_t>(a.num_joints()) * 4, s = a.num_contact_sensors;
    auto rows = [](const std::vector<float>& v, size_t w, int r0, int r1) {
      return std::vector<float>(v.begin() + r0 * w, v.begin() + r1 * w);
    };
    p.rotations = rows(a.rotations, j4, from_row, to_row);
    p.wrist_position = rows(a.wrist_position, 3, from_row, to_row);
    p.wrist_rotation = rows(a.wrist_rotation, 4, from_row, to_row);
    p.tip_clearance = rows(a.tip_clearance, kNumFingers, from_row, to_row);
    p.contact_sensors = rows(a.contact_sensors, s, from_row, to_row);
    for (size_t k = 0; k < a.variants.size(); ++k) {
      p.variants[k].rotations = rows(a.variants[k].rotations, j4, from_v, to_v);
      p.variants[k].change = rows(a.variants[k].change, 1, from_v, to_v);
      p.variants[k].depth_before = rows(a.variants[k].depth_before, 1, from_v, to_v);
      p.variants[k].depth_after = rows(a.variants[k].depth_after, 1, from_v, to_v);
    }
  }
}

// Rows streamed in pieces (Flush, then Finish with the rest) read back equal to one WriteDatabase;
// the tables without the bulk rows (ReadDatabaseTables) and the rows read back by range
// (DatabaseRowReader) agree with it; misuse is an error naming the file.
TEST(Database, StreamedRowsReadBackEqualToAWholeWrite) {
  const DatabaseContents all = MakeContents(11);
  const std::string dir = TempDir();
  const std::string whole = dir + "/whole.h5", streamed = dir + "/streamed.h5";
  ASSERT_TRUE(WriteDatabase(all, whole).ok());
  {
    auto w = DatabaseStreamWriter::Create(streamed);
    ASSERT_TRUE(w.ok()) << w.status();
    DatabaseContents part = all;  // every hand: 50 rows, 40 variant rows
    StageRows(all, 0, 7, 0, 3, &part);
    ASSERT_TRUE((*w)->Flush(&part).ok());
    EXPECT_TRUE(part.hands[0].rotations.empty());
    EXPECT_EQ((*w)->streamed().frames[1], 7);
    StageRows(all, 7, 7, 3, 3, &part);  // an empty flush
    ASSERT_TRUE((*w)->Flush(&part).ok());
    StageRows(all, 7, 31, 3, 22, &part);
    ASSERT_TRUE((*w)->Flush(&part).ok());
    // Finish validates what is left against the streamed counts: one row short is refused.
    DatabaseContents short_part = part;
    StageRows(all, 31, 49, 22, 40, &short_part);
    EXPECT_FALSE((*w)->Finish(short_part).ok());
  }
  {
    auto w = DatabaseStreamWriter::Create(streamed);
    ASSERT_TRUE(w.ok());
    DatabaseContents part = all;
    StageRows(all, 0, 31, 0, 22, &part);
    ASSERT_TRUE((*w)->Flush(&part).ok());
    StageRows(all, 31, 50, 22, 40, &part);
    ASSERT_TRUE((*w)->Finish(part).ok());
    EXPECT_EQ((*w)->Finish(part).code(), absl::StatusCode::kFailedPrecondition);
  }
  auto a = Database::Open(whole);
  auto b = Database::Open(streamed);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  testing::ExpectSameTables((*a)->contents(), (*b)->contents());
  StreamedRows in_file;
  auto tables = ReadDatabaseTables(streamed, &in_file);
  ASSERT_TRUE(tables.ok()) << tables.status();
  EXPECT_EQ(in_file.frames[0], 50);
  EXPECT_EQ(in_file.variant_rows[1], 40);
  EXPECT_TRUE(tables->hands[0].rotations.empty());
  EXPECT_EQ(tables->hands[0].frame_segment, all.hands[0].frame_segment);
  EXPECT_EQ(tables->hands[1].num_contact_sensors, 25);
  EXPECT_EQ(tables->raw_features, all.raw_features);
  auto reader = DatabaseRowReader::Open(streamed, *tables);
  ASSERT_TRUE(reader.ok()) << reader.status();
  DbHand got = tables->hands[1];
  ASSERT_TRUE((*reader)->Append(1, 10, 20, 5, 15, &got).ok());
  DatabaseContents expect = all;
  StageRows(all, 10, 30, 5, 20, &expect);
  EXPECT_EQ(got.rotations, expect.hands[1].rotations);
  EXPECT_EQ(got.contact_sensors, expect.hands[1].contact_sensors);
  EXPECT_EQ(got.variants[1].depth_after, expect.hands[1].variants[1].depth_after);
  EXPECT_EQ((*reader)->Append(1, 45, 10, 0, 0, &got).code(), absl::StatusCode::kOutOfRange);
}

TEST(Database, StreamWriterRefusesNonFiniteRowsAndLayoutChanges) {
  const DatabaseContents all = MakeContents(12);
  const std::string dir = TempDir();
  {
    auto w = DatabaseStreamWriter::Create(dir + "/nan.h5");
    ASSERT_TRUE(w.ok());
    DatabaseContents part = all;
    StageRows(all, 0, 5, 0, 0, &part);
    part.hands[1].wrist_position[4] = std::numeric_limits<float>::quiet_NaN();
    const absl::Status s = (*w)->Flush(&part);
    EXPECT_FALSE(s.ok());
    EXPECT_NE(s.message().find("/hands/right/wrist_position"), std::string::npos) << s;
  }
  {
    auto w = DatabaseStreamWriter::Create(dir + "/layout.h5");
    ASSERT_TRUE(w.ok());
    DatabaseContents part = all;
    StageRows(all, 0, 5, 0, 0, &part);
    ASSERT_TRUE((*w)->Flush(&part).ok());
    StageRows(all, 5, 9, 0, 0, &part);
    part.hands[0].num_contact_sensors = 24;
    part.hands[0].contact_sensors.resize(4 * 24);
    const absl::Status s = (*w)->Flush(&part);
    EXPECT_FALSE(s.ok());
    EXPECT_NE(s.message().find("layout changed"), std::string::npos) << s;
  }
}

TEST(Database, RejectsInconsistentContentsBeforeWriting) {
  DatabaseContents c = MakeContents();
  c.segments[1].row_begin += 3;
  const std::string path = TempDir() + "/db.h5";
  const absl::Status s = WriteDatabase(c, path);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("/segments row 1"), std::string::npos) << s;
  EXPECT_FALSE(fs::exists(path));
}

TEST(Database, RejectsBadTipClearancesBeforeWriting) {
  for (const float bad : {2.0f, std::numeric_limits<float>::quiet_NaN()}) {
    DatabaseContents c = MakeContents();
    c.hands[0].tip_clearance[7] = bad;
    const std::string path = TempDir() + "/db.h5";
    const absl::Status s = WriteDatabase(c, path);
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
    EXPECT_NE(s.message().find("tip_clearance"), std::string::npos) << s;
    EXPECT_FALSE(fs::exists(path));
  }
  DatabaseContents c = MakeContents();
  c.hands[1].tip_clearance.pop_back();  // not F × 5
  EXPECT_FALSE(WriteDatabase(c, TempDir() + "/db.h5").ok());
}

// ------------------------------------------------------------------------------------------------
// Damage.

std::string ReadBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

class DamagedDatabase : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir();
    good_ = dir_ + "/good.h5";
    contents_ = MakeContents();
    ASSERT_TRUE(WriteDatabase(contents_, good_).ok());
    bytes_ = ReadBytes(good_);
  }
  // Opens a copy with byte `offset` XOR-ed; returns the status.
  absl::Status OpenFlipped(size_t offset) {
    std::string b = bytes_;
    b[offset] = static_cast<char>(b[offset] ^ 0x5a);
    const std::string path = dir_ + "/flipped.h5";
    WriteBytes(path, b);
    return Database::Open(path).status();
  }
  size_t Find(const std::string& needle) const {
    const size_t at = bytes_.find(needle);
    EXPECT_NE(at, std::string::npos) << "pattern not in the file";
    return at;
  }
  std::string dir_, good_, bytes_;
  DatabaseContents contents_;
};

TEST_F(DamagedDatabase, FlippedMetadataByteIsAnError) {
  // Inside the stored attribute value of @feature_spec (root object header metadata).
  const size_t at = Find("\"position_weight\"");
  const absl::Status s = OpenFlipped(at + 3);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find(dir_), std::string::npos) << s;
}

TEST_F(DamagedDatabase, FlippedDataChunkByteIsAnError) {
  const std::vector<float>& rot = contents_.hands[1].rotations;
  const std::string pattern(reinterpret_cast<const char*>(rot.data()), 32);
  const absl::Status s = OpenFlipped(Find(pattern) + 17);
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
  EXPECT_NE(s.message().find("/hands/right/rotations"), std::string::npos) << s;
}

TEST_F(DamagedDatabase, FlippedKnnBlobByteIsAnError) {
  const size_t magic = Find(std::string("FSKNN\0\0\0", 8));
  for (size_t off : {size_t{8}, size_t{30}, size_t{100}}) {
    const absl::Status s = OpenFlipped(magic + off);
    EXPECT_FALSE(s.ok()) << "offset " << off;
    EXPECT_NE(s.message().find("/knn"), std::string::npos) << s;
  }
}

TEST_F(DamagedDatabase, EverySampledFlipIsDetectedOrHarmless) {
  // Byte flips spread over the whole file: each either fails to open with an error, or opens to
  // exactly the original contents (a flip in unused space); none returns different data.
  int detected = 0, harmless = 0;
  for (size_t off = 0; off < bytes_.size(); off += std::max<size_t>(1, bytes_.size() / 300)) {
    std::string b = bytes_;
    b[off] = static_cast<char>(b[off] ^ 0x01);
    const std::string path = dir_ + "/sampled.h5";
    WriteBytes(path, b);
    auto db = Database::Open(path);
    if (!db.ok()) {
      ++detected;
      continue;
    }
    const DatabaseContents& r = (*db)->contents();
    EXPECT_EQ(r.raw_features, contents_.raw_features) << "offset " << off;
    EXPECT_EQ(r.hands[0].rotations, contents_.hands[0].rotations) << "offset " << off;
    EXPECT_EQ(r.hands[1].variants[1].rotations, contents_.hands[1].variants[1].rotations);
    EXPECT_EQ(r.build_id, contents_.build_id);
    ++harmless;
  }
  EXPECT_GT(detected, 0);
  RecordProperty("detected", detected);
  RecordProperty("harmless", harmless);
}

// Found by fuzz/fuzz_db.cc (fuzz/regressions/fuzz_db/golden_v1.0_object_header_checksum: the golden
// 1.0 file with byte 1781 changed, inside the object header of /build/manifest_json). Both readers
// refuse it with DATA_LOSS naming the dataset and HDF5's reason; LeakSanitizer showed that
// libhdf5 1.10.8 itself loses the 424-byte cache entry on this path (H5C_load_entry after a failed
// checksum), which fuzz/lsan.supp suppresses for that function only.
TEST(Database, FuzzObjectHeaderChecksumFailureIsDataLoss) {
  const std::string path = ::fingersynth::testing::SourcePath(
      "fuzz/regressions/fuzz_db/golden_v1.0_object_header_checksum");
  const absl::Status opened = Database::Open(path).status();
  EXPECT_EQ(opened.code(), absl::StatusCode::kDataLoss) << opened;
  EXPECT_NE(opened.message().find(path + ": /build/manifest_json: cannot open dataset"),
            std::string::npos)
      << opened;
  EXPECT_NE(opened.message().find("incorrect metadata checksum"), std::string::npos) << opened;
  const absl::Status tables = ReadDatabaseTables(path).status();
  EXPECT_EQ(tables.code(), absl::StatusCode::kDataLoss) << tables;
  EXPECT_NE(tables.message().find("/build/manifest_json"), std::string::npos) << tables;
}

TEST_F(DamagedDatabase, TruncationIsAnError) {
  for (double frac : {0.0, 0.1, 0.5, 0.9, 0.99}) {
    const size_t n = static_cast<size_t>(frac * bytes_.size());
    const std::string path = dir_ + "/truncated.h5";
    WriteBytes(path, bytes_.substr(0, n));
    const absl::Status s = Database::Open(path).status();
    EXPECT_FALSE(s.ok()) << n << " bytes";
    EXPECT_NE(s.message().find(path), std::string::npos) << s;
  }
  WriteBytes(dir_ + "/truncated.h5", bytes_.substr(0, bytes_.size() - 1));
  EXPECT_FALSE(Database::Open(dir_ + "/truncated.h5").ok());
}

TEST_F(DamagedDatabase, UnknownMajorVersionIsRejectedAsSuch) {
  // Rewrite the root attribute with the HDF5 C API (independently of our writer).
  const hid_t file = H5Fopen(good_.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  const hid_t attr = H5Aopen_by_name(file, "/", "format_version_major", H5P_DEFAULT, H5P_DEFAULT);
  ASSERT_GE(attr, 0);
  const int64_t two = 2;
  ASSERT_GE(H5Awrite(attr, H5T_NATIVE_INT64, &two), 0);
  H5Aclose(attr);
  H5Fclose(file);
  const absl::Status s = Database::Open(good_).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kUnimplemented) << s;
  EXPECT_NE(s.message().find("version 2." + std::to_string(kDatabaseVersionMinor)),
            std::string::npos)
      << s;
}

TEST_F(DamagedDatabase, NotADatabaseAndMissingFile) {
  const std::string other = dir_ + "/other.h5";
  {
    auto w = h5::H5Writer::Create(other);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->WriteAttribute("/", "format", "something-else").ok());
    ASSERT_TRUE(w->Close().ok());
  }
  const absl::Status s = Database::Open(other).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find("not a fingersynth database"), std::string::npos);
  EXPECT_EQ(Database::Open(dir_ + "/missing.h5").status().code(), absl::StatusCode::kNotFound);
  WriteBytes(dir_ + "/text.h5", "hello, not HDF5\n");
  EXPECT_FALSE(Database::Open(dir_ + "/text.h5").ok());
}

}  // namespace
}  // namespace fingersynth
