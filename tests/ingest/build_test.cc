// The database build: determinism across jobs, exclusions, skeleton mismatches, interaction
// segments on real capture, and atomicity under kill.
#include "ingest/build.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/file_io.h"
#include "democap/generator.h"
#include "tests/db_compare.h"
#include "tests/test_data.h"

extern char** environ;

namespace fingersynth::ingest {
namespace {

namespace fs = std::filesystem;

std::string TempDir(const std::string& name) {
  const fs::path p =
      fs::temp_directory_path() / ("fs_ingest_test_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

// A small demo-capture session, generated once per test binary.
const std::string& DemoSession() {
  static const std::string dir = [] {
    const std::string d = TempDir("democap");
    democap::SessionOptions o;
    o.takes = 8;
    o.seed = 5;
    o.min_duration_s = 2.0;
    o.max_duration_s = 3.0;
    auto s = democap::GenerateSession(d, o);
    EXPECT_TRUE(s.ok()) << s.status();
    return d;
  }();
  return dir;
}

Manifest DemoManifest() {
  auto m = LoadManifest(DemoSession() + "/manifest.json");
  EXPECT_TRUE(m.ok()) << m.status();
  return *m;
}

TEST(Build, SameContentsWhateverTheNumberOfJobs) {
  const Manifest m = DemoManifest();
  BuildOptions one, two;
  one.jobs = 1;
  two.jobs = 2;
  one.progress = two.progress = false;
  BuildReport r1, r2;
  auto a = BuildContents(m, one, &r1);
  auto b = BuildContents(m, two, &r2);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(r2.jobs, 2);
  ASSERT_EQ(a->num_segments(), b->num_segments());
  EXPECT_GT(r1.interaction_segments, 0);
  for (int i = 0; i < a->num_segments(); ++i) {
    const DbSegment &x = a->segments[i], &y = b->segments[i];
    EXPECT_EQ(std::tie(x.hand, x.take, x.frame_begin, x.frame_end, x.row_begin, x.class_id,
                       x.variant_row, x.previous, x.next),
              std::tie(y.hand, y.take, y.frame_begin, y.frame_end, y.row_begin, y.class_id,
                       y.variant_row, y.previous, y.next))
        << "segment " << i;
  }
  EXPECT_EQ(a->raw_features, b->raw_features);
  // The default kNN backend (exact_kdtree) builds the same index: the whole file is reproducible.
  ASSERT_EQ(a->partitions.size(), b->partitions.size());
  for (size_t p = 0; p < a->partitions.size(); ++p) {
    EXPECT_EQ(a->partitions[p].features, b->partitions[p].features);
    EXPECT_TRUE(a->partitions[p].knn_blob == b->partitions[p].knn_blob) << a->partitions[p].name();
  }
  for (int h = 0; h < 2; ++h) {
    EXPECT_EQ(a->hands[h].rotations, b->hands[h].rotations);
    EXPECT_EQ(a->hands[h].wrist_position, b->hands[h].wrist_position);
    ASSERT_EQ(a->hands[h].variants.size(), b->hands[h].variants.size());
    for (size_t k = 0; k < a->hands[h].variants.size(); ++k) {
      EXPECT_EQ(a->hands[h].variants[k].rotations, b->hands[h].variants[k].rotations);
      EXPECT_EQ(a->hands[h].variants[k].change, b->hands[h].variants[k].change);
    }
  }
  // Segments tile every take of every hand, in order, and variants sit where the table says.
  for (int h = 0; h < 2; ++h) {
    int row = 0, vrow = 0;
    for (const DbSegment& s : a->segments) {
      if (s.hand != h) continue;
      EXPECT_EQ(s.row_begin, row);
      row += s.length();
      if (s.interaction()) {
        EXPECT_EQ(s.variant_row, vrow);
        vrow += s.length();
      }
    }
    EXPECT_EQ(row, a->hands[h].num_frames());
    EXPECT_EQ(vrow, a->hands[h].num_variant_rows);
  }
}

// The file build streams takes through a bounded window and their rows to the file: whatever the
// window and jobs, the file reads back equal to the in-memory build, table for table.
TEST(Build, StreamedFileEqualsTheInMemoryBuildWhateverTheWindow) {
  const Manifest m = DemoManifest();
  BuildOptions o;
  o.progress = false;
  o.jobs = 2;
  auto mem = BuildContents(m, o, nullptr);
  ASSERT_TRUE(mem.ok()) << mem.status();
  const std::string dir = TempDir("streamed");
  for (const auto& [jobs, window] : std::vector<std::pair<int, int>>{{1, 1}, {2, 1}, {2, 3}}) {
    SCOPED_TRACE(::testing::Message() << jobs << " jobs, window " << window);
    o.jobs = jobs;
    o.max_takes_in_flight = window;
    const std::string out = dir + "/db_" + std::to_string(jobs) + "_" + std::to_string(window);
    BuildReport report;
    ASSERT_TRUE(BuildDatabase(m, out, o, &report).ok());
    EXPECT_EQ(report.takes.size(), mem->takes.size());
    auto db = Database::Open(out);
    ASSERT_TRUE(db.ok()) << db.status();
    // The in-memory build's manifest and parameters are the same: the whole of it compares.
    testing::ExpectSameTables(*mem, (*db)->contents());
  }
}

// The first failing take in manifest order is reported whatever the jobs and window: a later
// broken take does not mask an earlier one.
TEST(Build, FirstErrorInManifestOrderWhateverTheWindow) {
  const std::string dir = TempDir("errors");
  auto text = ReadTextFile(DemoSession() + "/manifest.json", 1 << 24);
  ASSERT_TRUE(text.ok());
  nlohmann::json j = nlohmann::json::parse(*text);
  ASSERT_GE(j["takes"].size(), 6u);
  auto resolve = [&](const std::string& f) { return ResolvePath(DemoSession(), f); };
  for (auto& t : j["takes"]) t["file"] = resolve(t["file"].get<std::string>());
  for (auto& [name, c] : j["classes"].items()) c["mesh"] = resolve(c["mesh"].get<std::string>());
  const std::string broken = dir + "/broken.take.json";
  ASSERT_TRUE(WriteFileAtomically(broken, "{\"name\": ").ok());  // truncated JSON
  j["takes"][2]["file"] = dir + "/missing.take.json";
  j["takes"][5]["file"] = broken;
  const std::string path = dir + "/m.json";
  ASSERT_TRUE(WriteFileAtomically(path, j.dump(2)).ok());
  auto m = LoadManifest(path);
  ASSERT_TRUE(m.ok()) << m.status();
  for (const auto& [jobs, window] : std::vector<std::pair<int, int>>{{1, 1}, {2, 2}, {2, 8}}) {
    BuildOptions o;
    o.progress = false;
    o.jobs = jobs;
    o.max_takes_in_flight = window;
    const absl::Status s = BuildDatabase(*m, dir + "/db.h5", o, nullptr);
    ASSERT_FALSE(s.ok());
    EXPECT_NE(s.message().find("missing.take.json"), std::string::npos) << s;
    EXPECT_FALSE(fs::exists(dir + "/db.h5"));
  }
}

TEST(Build, VariantsRemovePenetrationAndRecordTheChange) {
  const Manifest m = DemoManifest();
  BuildOptions o;
  o.progress = false;
  auto c = BuildContents(m, o, nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  const BuildParams& p = m.build;
  // [0]: the segment's own class, [1]: every other class of the catalog.
  int rows = 0, penetrating[2] = {0, 0}, fixed[2] = {0, 0};
  for (const DbSegment& seg : c->segments) {
    if (!seg.interaction()) continue;
    const DbHand& h = c->hands[seg.hand];
    for (size_t k = 0; k < h.variants.size(); ++k) {
      const DbVariant& v = h.variants[k];
      const int own = static_cast<int>(k) == seg.class_id ? 0 : 1;
      for (int i = seg.variant_row; i < seg.variant_row + seg.length(); ++i) {
        ++rows;
        EXPECT_LE(v.depth_after[i], v.depth_before[i] + 1e-6);
        if (v.depth_before[i] <= p.correction.tolerance_m) {
          EXPECT_NEAR(v.change[i], 0.0f, 1e-6f);  // untouched
          continue;
        }
        ++penetrating[own];
        EXPECT_GT(v.change[i], 0.0f);
        fixed[own] += v.depth_after[i] <= p.correction.tolerance_m + 1e-6;
      }
    }
  }
  ASSERT_GT(penetrating[1], 100);
  // The demo ground truth does not penetrate its own colliders (democap_generator_test), so
  // against its own class's canonical mesh (the same shapes) a variant stays clear. Wrong-class
  // variants put, e.g., a head mesh where a cup was: the palm itself may be inside, which finger
  // motion cannot undo; those keep their depth, and the segment cost sees the recorded change.
  // (Resolution of real penetrations is checked on ManipNet cup1 below.)
  EXPECT_LE(penetrating[0], 2) << "own-class variants penetrating";
  const double own_fixed = penetrating[0] ? static_cast<double>(fixed[0]) / penetrating[0] : 1.0;
  const double other_fixed = static_cast<double>(fixed[1]) / penetrating[1];
  EXPECT_GT(other_fixed, 0.2) << fixed[1] << " of " << penetrating[1];
  RecordProperty("own_class_fixed", std::to_string(own_fixed));
  RecordProperty("other_class_fixed", std::to_string(other_fixed));
  RecordProperty("variant_rows", rows);
  std::printf("own class: %d of %d penetrating frames resolved; other classes: %d of %d\n",
              fixed[0], penetrating[0], fixed[1], penetrating[1]);
}

TEST(Build, VariantStrideCorrectsEveryNthFrameExactlyAndInterpolatesBetween) {
  Manifest m = DemoManifest();
  BuildOptions o;
  o.progress = false;
  auto exact = BuildContents(m, o, nullptr);
  m.build.variant_stride = 3;
  auto strided = BuildContents(m, o, nullptr);
  ASSERT_TRUE(exact.ok() && strided.ok());
  ASSERT_EQ(exact->num_segments(), strided->num_segments());
  int same = 0, between = 0;
  for (const DbSegment& seg : exact->segments) {
    if (!seg.interaction()) continue;
    const DbHand &a = exact->hands[seg.hand], &b = strided->hands[seg.hand];
    const int j = a.num_joints();
    for (size_t k = 0; k < a.variants.size(); ++k) {
      for (int i = 0; i < seg.length(); ++i) {
        const size_t row = seg.variant_row + i;
        const bool on_stride = i % 3 == 0 || i == seg.length() - 1;
        if (on_stride) {
          ++same;
          for (int x = 0; x < j * 4; ++x) {
            ASSERT_EQ(a.variants[k].rotations[row * j * 4 + x],
                      b.variants[k].rotations[row * j * 4 + x]);
          }
          EXPECT_EQ(a.variants[k].depth_after[row], b.variants[k].depth_after[row]);
        } else {
          ++between;
          // In between: the capture's own depth, and a measured (not copied) depth after.
          EXPECT_NEAR(a.variants[k].depth_before[row], b.variants[k].depth_before[row], 1e-6);
          EXPECT_GE(b.variants[k].depth_after[row], 0.0f);
        }
      }
    }
  }
  EXPECT_GT(same, 100);
  EXPECT_GT(between, 100);
}

TEST(Build, ExcludeLeavesATakeOut) {
  const Manifest m = DemoManifest();
  BuildOptions o;
  o.progress = false;
  auto all = BuildContents(m, o, nullptr);
  ASSERT_TRUE(all.ok());
  const std::string name = all->takes[2].name;
  o.exclude_takes = {name};
  auto less = BuildContents(m, o, nullptr);
  ASSERT_TRUE(less.ok()) << less.status();
  EXPECT_EQ(less->takes.size() + 1, all->takes.size());
  for (const DbTake& t : less->takes) EXPECT_NE(t.name, name);
  o.exclude_takes = {"no-such-take"};
  auto bad = BuildContents(m, o, nullptr);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("no-such-take"), std::string::npos);
}

// The same take listed twice: both entries named by their place in the manifest (found by
// scripts/probe_reliability.py: only the take file was named, which is the same for both).
TEST(Build, ATakeListedTwiceNamesBothEntries) {
  Manifest m = DemoManifest();
  ASSERT_GE(m.takes.size(), 3u);
  m.takes.push_back(m.takes[1]);
  BuildOptions o;
  o.progress = false;
  auto built = BuildContents(m, o, nullptr);
  ASSERT_FALSE(built.ok());
  const std::string want =
      absl::StrCat("takes[", m.takes.size() - 1, "] (", m.takes[1].name, "): take name \"");
  EXPECT_NE(built.status().message().find(want), std::string::npos) << built.status();
  EXPECT_NE(built.status().message().find("is used twice (first by takes[1] ("), std::string::npos)
      << built.status();
}

TEST(Build, UnknownClassAndMismatchedSkeletonsAreErrors) {
  FS_REQUIRE_DATA("manipnet/cup1/leftHand.bvh");
  const std::string dir = TempDir("mismatch");
  const std::string cup1 =
      std::string(FINGERSYNTH_SOURCE_DIR) + "/examples/manipnet/cup1.take.json";
  // cup1's collider class "cup" is not in this catalog.
  auto m = ParseManifest(R"({"takes": [{"file": ")" + cup1 + R"("}],
      "classes": {"mug": {"mesh": ")" +
                             testing::DataPath("manipnet/meshes/mug1.obj") +
                             R"(", "unit_scale": 0.1}}})",
                         dir + "/m.json");
  ASSERT_TRUE(m.ok()) << m.status();
  BuildOptions o;
  o.progress = false;
  auto c = BuildContents(*m, o, nullptr);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("class \"cup\""), std::string::npos) << c.status();
  // A Mixamo demo take (3 thumb joints) and a ManipNet take (4) in one database.
  Manifest demo = DemoManifest();
  auto mixed = ParseManifest(R"({"takes": [{"file": ")" + demo.takes[0].file + R"("},
                                           {"file": ")" +
                                 cup1 + R"("}],
      "classes": {"cup": {"mesh": ")" +
                                 testing::DataPath("manipnet/meshes/cup1.obj") +
                                 R"(", "unit_scale": 0.1},
                  "head": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/head.obj"},
                  "table": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/table.obj"},
                  "hand": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/palm_right.obj"},
                  "mug": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/mug_m.obj"},
                  "ball": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/ball_m.obj"},
                  "bottle": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/bottle_m.obj"},
                  "box": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/box_m.obj"},
                  "can": {"mesh": ")" +
                                 DemoSession() + R"(/meshes/can_m.obj"}}})",
                             dir + "/m2.json");
  ASSERT_TRUE(mixed.ok()) << mixed.status();
  auto c2 = BuildContents(*mixed, o, nullptr);
  ASSERT_FALSE(c2.ok());
  EXPECT_NE(c2.status().message().find("finger chains"), std::string::npos) << c2.status();
  EXPECT_NE(c2.status().message().find("cup1.take.json"), std::string::npos) << c2.status();
}

TEST(Build, CapturedCupContactsFallInInteractionSegments) {
  FS_REQUIRE_DATA("manipnet/cup1/leftHand.bvh");
  const std::string dir = TempDir("cup1");
  const std::string cup1 =
      std::string(FINGERSYNTH_SOURCE_DIR) + "/examples/manipnet/cup1.take.json";
  auto m = ParseManifest(R"({"takes": [{"file": ")" + cup1 + R"("}],
      "classes": {"cup": {"mesh": ")" +
                             testing::DataPath("manipnet/meshes/cup1.obj") +
                             R"(", "unit_scale": 0.1}}})",
                         dir + "/m.json");
  ASSERT_TRUE(m.ok()) << m.status();
  BuildOptions o;
  o.progress = false;
  auto c = BuildContents(*m, o, nullptr);
  ASSERT_TRUE(c.ok()) << c.status();
  // The capture penetrates the nominal cup (mocap calibration); its cup variant resolves that.
  int pen = 0, resolved = 0;
  for (const DbHand& h : c->hands) {
    const DbVariant& v = h.variants[0];
    for (int i = 0; i < h.num_variant_rows; ++i) {
      if (v.depth_before[i] <= m->build.correction.tolerance_m) continue;
      ++pen;
      resolved += v.depth_after[i] <= m->build.correction.tolerance_m + 1e-6;
    }
  }
  ASSERT_GT(pen, 500);
  EXPECT_GE(static_cast<double>(resolved) / pen, 0.9) << resolved << " of " << pen;
  RecordProperty("cup_variant_resolved", std::to_string(static_cast<double>(resolved) / pen));
  // Independently: frames where a captured fingertip is within 5 mm of the cup (or inside it).
  auto take = LoadTake(cup1);
  ASSERT_TRUE(take.ok()) << take.status();
  for (size_t h = 0; h < take->hands.size(); ++h) {
    const TakeHand& th = take->hands[h];
    auto model = HandModel::Build(take->motion_of(th).skeleton(), th.resolved, m->build.hand_model);
    ASSERT_TRUE(model.ok());
    const int side = th.side == Side::kLeft ? 0 : 1;
    const DbHand& dh = c->hands[side];
    std::vector<Iso3> globals;
    int contact = 0, inside = 0;
    for (int t = 0; t < take->num_frames(); ++t) {
      take->motion_of(th).GlobalTransforms(t, &globals);
      const Iso3 inv = take->ColliderPose(0, t).inverse();
      bool touching = false;
      for (const Vec3& tip : model->Fingertips(globals)) {
        touching = touching || take->colliders[0].geometry->SignedDistance(inv * tip) <= 0.005;
      }
      if (!touching) continue;
      ++contact;
      ASSERT_EQ(dh.frame_index[t], t);
      inside += c->segments[dh.frame_segment[t]].interaction();
    }
    ASSERT_GT(contact, 100) << SideName(th.side);
    const double frac = static_cast<double>(inside) / contact;
    EXPECT_GE(frac, 0.9) << SideName(th.side) << ": " << inside << " of " << contact;
    RecordProperty(std::string(SideName(th.side)) + "_contact_in_interaction",
                   std::to_string(frac));
  }
}

// ------------------------------------------------------------------------------------------------
// Atomicity: a build killed at any moment leaves the previous file intact.

pid_t Spawn(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  pid_t pid = -1;
  EXPECT_EQ(posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ), 0);
  return pid;
}

TEST(Build, KilledBuildLeavesThePreviousFileIntact) {
  const Manifest m = DemoManifest();
  const std::string dir = TempDir("atomic");
  const std::string out = dir + "/db.h5";
  BuildOptions o;
  o.progress = false;
  ASSERT_TRUE(BuildDatabase(m, out, o, nullptr).ok());
  auto first = Database::Open(out);
  ASSERT_TRUE(first.ok());
  const std::string first_id = (*first)->contents().build_id;
  int killed = 0, finished = 0;
  for (int delay_ms : {30, 150, 400, 800, 1500, 2500, 4000}) {
    const pid_t pid = Spawn({FINGERSYNTH_INGEST_BIN, "build", "--manifest", m.path, "--out", out,
                             "--jobs", "1", "--quiet"});
    ASSERT_GT(pid, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    ::kill(pid, SIGKILL);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    const bool was_killed = WIFSIGNALED(status);
    killed += was_killed;
    finished += !was_killed;
    auto db = Database::Open(out);
    ASSERT_TRUE(db.ok()) << "after a kill at " << delay_ms << " ms: " << db.status();
    if (was_killed) {
      EXPECT_EQ((*db)->contents().build_id, first_id) << "killed at " << delay_ms << " ms";
    }
  }
  EXPECT_GE(killed, 3);
  // Nothing but the database and (from killed builds) hidden temporaries named after it.
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(name == "db.h5" || name.rfind(".db.h5.", 0) == 0) << name;
  }
  RecordProperty("killed", killed);
  RecordProperty("finished", finished);
}

}  // namespace
}  // namespace fingersynth::ingest
