// Integration tests against the real fingersynth-server binary on ephemeral loopback ports. The
// demo database comes from the ctest fixture (FINGERSYNTH_DEMO_DB); the ManipNet database is built
// here from ../shared/data by fingersynth-ingest (fails under CI=true when the data is missing).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "clients/cpp/client.h"
#include "core/bvh.h"
#include "index/database.h"
#include "index/features.h"
#include "proto/convert.h"
#include "service/service.h"
#include "synth/option_table.h"
#include "synth/synthesize.h"
#include "tests/core/test_skeletons.h"
#include "tests/service/server_process.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

namespace pb = ::fingersynth::v1;
namespace fsys = std::filesystem;
using namespace ::fingersynth::testing_service;  // NOLINT: the shared test fixtures

class DemoServer : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (DemoDb().empty()) return;
    server_ = new ServerProcess(DemoDb());
  }
  static void TearDownTestSuite() {
    delete server_;
    server_ = nullptr;
  }
  void SetUp() override {
    ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(server_->port(), 0) << server_->Log();
    client::Client c(server_->address());
    ASSERT_TRUE(c.WaitUntilServing(60)) << server_->Log();
  }
  static ServerProcess* server_;
};
ServerProcess* DemoServer::server_ = nullptr;

TEST_F(DemoServer, SynthesisOverRpcIsIdenticalToInProcess) {
  const std::string path = DemoTakePath("029_grasp_ball");
  const std::vector<Motion> expected = InProcess(DemoDb(), path);
  auto take = LoadTake(path);
  ASSERT_TRUE(take.ok());
  client::Client c(server_->address());
  pb::SynthesizeResponse unary, streamed;
  ASSERT_TRUE(c.Synthesize(RequestFor(*take), &unary).ok());
  int progress = 0;
  ASSERT_TRUE(c.SynthesizeStream(RequestFor(*take), &streamed, [&](const std::string&, double) {
                 ++progress;
               }).ok());
  auto a = client::OutputMotions(*take, unary);
  auto b = client::OutputMotions(*take, streamed);
  ASSERT_TRUE(a.ok() && b.ok());
  ExpectSameMotions(*a, expected);
  ExpectSameMotions(*b, expected);
  EXPECT_GT(progress, 0);
  // The finger tracks agree with the written channels, and the report parses.
  ASSERT_EQ(unary.tracks_size(), static_cast<int>(take->hands.size()));
  EXPECT_EQ(unary.tracks(0).rotations_size(),
            4 * unary.tracks(0).num_frames() * unary.tracks(0).joints_size());
  EXPECT_TRUE(nlohmann::json::accept(unary.report_json()));
}

// Every synthesis flag of the command line reaches the server: `fingersynth synthesize` with the
// flag at a non-default value (each row of synth/option_table.h in turn, and none) writes the same
// BVH bytes in process (--db) as through the server (--server), and the server's report shows the
// value in its effective options.
TEST_F(DemoServer, EveryFlagGivesTheSameOutputInProcessAndOverTheServer) {
  const std::string take = DemoTakePath("009_gesture");
  const std::string dir = TempDir("flags");
  auto run = [&](const std::string& where, const std::vector<std::string>& flag,
                 const std::string& out) {
    std::string cmd = std::string(FINGERSYNTH_CLI_BIN) + " synthesize " + where + " --take " +
                      take + " --out " + out;
    for (const std::string& a : flag) cmd += " " + a;
    cmd += " >" + out + ".log 2>&1";
    return std::system(cmd.c_str());
  };
  auto read = [](const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  };
  std::vector<std::pair<std::string, std::vector<std::string>>> cases = {{"defaults", {}}};
  for (const synth::OptionSpec& o : synth::OptionTable()) {
    std::vector<std::string> flag = {o.flag};
    switch (o.type) {
      case synth::OptionType::kBool:
        break;  // the flag alone flips the default
      case synth::OptionType::kString:
        flag.push_back(o.choices()[static_cast<size_t>(o.test_value)]);
        break;
      case synth::OptionType::kInt:
        flag.push_back(std::to_string(static_cast<int>(o.test_value)));
        break;
      case synth::OptionType::kDouble: {
        char b[64];
        std::snprintf(b, sizeof b, "%.17g", o.test_value / o.flag_scale);
        flag.push_back(b);
        break;
      }
    }
    cases.emplace_back(o.name, flag);
  }
  for (const auto& [name, flag] : cases) {
    SCOPED_TRACE(name);
    const std::string local = dir + "/" + name + "_local", remote = dir + "/" + name + "_remote";
    ASSERT_EQ(run("--db " + DemoDb(), flag, local), 0) << read(local + ".log");
    ASSERT_EQ(run("--server " + server_->address(), flag, remote), 0) << read(remote + ".log");
    const std::string bvh = read(local + "/body.bvh");
    ASSERT_FALSE(bvh.empty());
    EXPECT_TRUE(bvh == read(remote + "/body.bvh"))
        << "the output differs in process and over the server";
    const nlohmann::json report = nlohmann::json::parse(read(remote + "/report.json"));
    const nlohmann::json local_report = nlohmann::json::parse(read(local + "/report.json"));
    EXPECT_EQ(report["options"], local_report["options"]);
    const synth::OptionSpec* o = synth::FindOption(name);
    if (o == nullptr) continue;
    const nlohmann::json& got = report["options"][name];
    switch (o->type) {
      case synth::OptionType::kDouble:
        EXPECT_NEAR(got.get<double>(), o->test_value, 1e-12 * std::abs(o->test_value));
        break;
      case synth::OptionType::kInt:
        EXPECT_EQ(got.get<int>(), static_cast<int>(o->test_value));
        break;
      case synth::OptionType::kBool:
        EXPECT_EQ(got.get<bool>(), o->test_value != 0);
        break;
      case synth::OptionType::kString:
        EXPECT_EQ(got.get<std::string>(), o->choices()[static_cast<size_t>(o->test_value)]);
        break;
    }
  }
}

// BVH in, BVH out (issue 15, item 4): `synthesize --bvh CLIP --object MESH --object-track TRACK
// --object-class C` infers the take (hands, unit, collider), writes it beside the result, and
// writes the same bytes as `--take` with the equivalent hand-written take, in process and over the
// server.
// The first motion of a demo take without its hands' finger joints (and tips), in the capture's
// centimetres: a finger-less body clip with every other channel as captured.
Motion WithoutFingers(const Take& take) {
  const Motion& body = *take.motions[0].motion;
  std::vector<bool> finger(body.skeleton().num_joints(), false);
  for (const TakeHand& h : take.hands) {
    for (const auto& chain : h.resolved.fingers)
      for (int j : chain) finger[j] = true;
    for (int t : h.resolved.tips)
      if (t >= 0) finger[t] = true;
  }
  std::vector<Joint> kept;
  std::vector<int> index(body.skeleton().num_joints(), -1);
  std::vector<int> columns;
  for (int j = 0; j < body.skeleton().num_joints(); ++j) {
    const Joint& jt = body.skeleton().joint(j);
    if (finger[j] || (jt.parent >= 0 && index[jt.parent] < 0)) continue;
    Joint k = jt;
    k.parent = jt.parent >= 0 ? index[jt.parent] : -1;
    index[j] = static_cast<int>(kept.size());
    for (size_t c = 0; c < jt.channels.size(); ++c)
      columns.push_back(jt.first_channel + static_cast<int>(c));
    kept.push_back(k);
  }
  Motion::ChannelMatrix ch(body.num_frames(), static_cast<Eigen::Index>(columns.size()));
  for (size_t c = 0; c < columns.size(); ++c) ch.col(c) = body.channels().col(columns[c]);
  Motion stripped(Skeleton(kept), body.frame_time(), ch);
  stripped.set_source_unit_scale(0.01);
  return stripped;
}

TEST_F(DemoServer, ABareBvhClipGivesTheOutputOfItsHandWrittenTake) {
  const std::string takes = fsys::path(DemoTakePath("000_grasp_cup")).parent_path().string();
  const std::string clip = takes + "/000_grasp_cup.bvh", track = takes + "/000_grasp_cup_cup.bvh";
  const std::string mesh = takes + "/../meshes/cup_l.obj";
  const std::string dir = TempDir("bvh_in");
  const std::string written = dir + "/written.take.json";
  {
    std::ofstream f(written);
    f << nlohmann::json{{"name", "000_grasp_cup"},
                        {"unit_scale", 0.01},
                        {"motions", {{{"id", "000_grasp_cup"}, {"file", clip}}}},
                        {"hands", {{{"side", "left"}}, {{"side", "right"}}}},
                        {"colliders",
                         {{{"name", "cup_l"},
                           {"class", "cup"},
                           {"mesh", mesh},
                           {"unit_scale", 1.0},
                           {"pose", {{"type", "track"}, {"file", track}}}}}}}
             .dump();
  }
  auto read = [](const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  };
  auto run = [&](const std::string& args, const std::string& out) {
    const std::string cmd = std::string(FINGERSYNTH_CLI_BIN) + " synthesize " + args + " --out " +
                            out + " >" + out + ".log 2>&1";
    return std::system(cmd.c_str());
  };
  const std::string objects = " --object " + mesh + " --object-track " + track +
                              " --object-class cup --object-unit-scale 1";
  ASSERT_EQ(run("--db " + DemoDb() + " --take " + written, dir + "/take"), 0)
      << read(dir + "/take.log");
  ASSERT_EQ(run("--db " + DemoDb() + " --bvh " + clip + objects, dir + "/local"), 0)
      << read(dir + "/local.log");
  ASSERT_EQ(run("--server " + server_->address() + " --bvh " + clip + objects, dir + "/remote"), 0)
      << read(dir + "/remote.log");
  const std::string expected = read(dir + "/take/000_grasp_cup.bvh");
  ASSERT_FALSE(expected.empty());
  EXPECT_TRUE(read(dir + "/local/000_grasp_cup.bvh") == expected);
  EXPECT_TRUE(read(dir + "/remote/000_grasp_cup.bvh") == expected);
  // The inferred take is beside the result and loads on its own.
  const nlohmann::json inferred =
      nlohmann::json::parse(read(dir + "/local/000_grasp_cup.take.json"));
  EXPECT_EQ(inferred["unit_scale"], 0.01);
  EXPECT_EQ(inferred["hands"].size(), 2u);
  EXPECT_EQ(inferred["hands"][0]["hand_map"]["wrist"], "mixamorig:LeftHand");
  ASSERT_TRUE(LoadTake(dir + "/local/000_grasp_cup.take.json").ok());
  // A clip without hands is refused, saying so, and writes nothing.
  EXPECT_NE(run("--db " + DemoDb() + " --bvh " + track, dir + "/no_hands"), 0);
  EXPECT_NE(read(dir + "/no_hands.log").find("no hand in this skeleton"), std::string::npos)
      << read(dir + "/no_hands.log");
  EXPECT_FALSE(fsys::exists(dir + "/no_hands/000_grasp_cup_cup.bvh"));
  // The same body without its fingers: the server's GetDatabaseInfo gives the client the rigs to
  // graft (HandInfo.rest_offsets_m), so the output is the in-process one, byte for byte.
  auto take = LoadTake(DemoTakePath("000_grasp_cup"));
  ASSERT_TRUE(take.ok()) << take.status();
  const std::string bare = dir + "/bare.bvh";
  ASSERT_TRUE(WriteBvh(WithoutFingers(*take), bare).ok());
  ASSERT_EQ(run("--db " + DemoDb() + " --bvh " + bare + objects, dir + "/bare_local"), 0)
      << read(dir + "/bare_local.log");
  ASSERT_EQ(
      run("--server " + server_->address() + " --bvh " + bare + objects, dir + "/bare_remote"), 0)
      << read(dir + "/bare_remote.log");
  const std::string grafted = read(dir + "/bare_local/bare.bvh");
  EXPECT_NE(grafted.find("LeftHandIndex1"), std::string::npos);
  EXPECT_TRUE(read(dir + "/bare_remote/bare.bvh") == grafted);
  EXPECT_TRUE(read(dir + "/bare_remote/bare.take.json").size() > 0);
  // A palm normal given per side turns that hand's graft (the palms up instead of the T-pose's
  // down), and says so; a degenerate one is refused, naming the flag.
  ASSERT_EQ(run("--db " + DemoDb() + " --bvh " + bare + objects + " --right-palm-normal 0 1 0",
                dir + "/bare_up"),
            0)
      << read(dir + "/bare_up.log");
  EXPECT_NE(read(dir + "/bare_up.log").find("palm normal given"), std::string::npos)
      << read(dir + "/bare_up.log");
  EXPECT_FALSE(read(dir + "/bare_up/bare.bvh") == grafted);
  EXPECT_NE(
      run("--db " + DemoDb() + " --bvh " + bare + " --left-palm-normal 0 0 0", dir + "/bare_zero"),
      0);
  EXPECT_NE(read(dir + "/bare_zero.log").find("--left-palm-normal"), std::string::npos)
      << read(dir + "/bare_zero.log");
}

// Any skeleton in (issue 15): demo bodies with their finger joints stripped (written here, in the
// capture's centimetres) go through `synthesize --bvh` from the demo database and from the ManipNet
// database and come back with fingers: the grafted joints have motion, every original channel is
// unchanged, and no finger penetrates the take's tracked object by more than 1 mm. Every fifth demo
// take (both hands: 27 takes of grasps, gestures, table rests and head touches), or every
// FINGERSYNTH_GRAFT_STRIDE-th; then every body and hand clip of ../shared/data as it is (below).
TEST(Server, EveryBodyAndHandClipComesBackWithFingers) {
  FS_REQUIRE_DATA("manipnet/cup1/cup1.bvh");
  const std::string dir = TempDir("graft");
  const std::string manipnet = dir + "/manipnet.h5";
  const std::string build = std::string(FINGERSYNTH_INGEST_BIN) + " build --manifest " +
                            FINGERSYNTH_SOURCE_DIR + "/examples/manipnet/manifest.json --out " +
                            manipnet + " --jobs 2 >" + dir + "/ingest.log 2>&1";
  ASSERT_EQ(std::system(build.c_str()), 0);
  const std::string takes = fsys::path(DemoTakePath("000_grasp_cup")).parent_path().string();
  std::vector<std::string> names;
  for (const auto& e : fsys::directory_iterator(takes)) {
    const std::string n = e.path().filename().string();
    if (n.size() > 10 && n.substr(n.size() - 10) == ".take.json")
      names.push_back(n.substr(0, n.size() - 10));
  }
  std::sort(names.begin(), names.end());
  ASSERT_GE(names.size(), 100u);
  int checked = 0, moving = 0;
  // Every fifth take in CI; FINGERSYNTH_GRAFT_STRIDE=1 runs every take (about 5× as long).
  const char* stride_env = std::getenv("FINGERSYNTH_GRAFT_STRIDE");
  const size_t stride = stride_env && std::atoi(stride_env) > 0 ? std::atoi(stride_env) : 5;
  for (size_t i = 0; i < names.size(); i += stride) {
    const std::string& name = names[i];
    SCOPED_TRACE(name);
    auto take = LoadTake(takes + "/" + name + ".take.json");
    ASSERT_TRUE(take.ok()) << take.status();
    // The body without its finger joints.
    const Motion& body = *take->motions[0].motion;
    const Motion stripped = WithoutFingers(*take);
    const std::string clip = dir + "/" + name + ".bvh";
    ASSERT_TRUE(WriteBvh(stripped, clip).ok());
    std::string objects;
    for (const Collider& c : take->colliders) {
      if (c.pose.kind != ColliderPoseSource::Kind::kTrack) continue;
      objects += " --object " + c.mesh_path + " --object-track " + c.pose.track_path +
                 " --object-class " + c.class_name + " --object-unit-scale 1";
    }
    for (const std::string& db : {DemoDb(), manipnet}) {
      const std::string out = dir + "/" + name + (db == manipnet ? "_manipnet" : "_demo");
      const std::string cmd = std::string(FINGERSYNTH_CLI_BIN) + " synthesize --db " + db +
                              " --bvh " + clip + objects + " --out " + out + " >" + out +
                              ".log 2>&1";
      ASSERT_EQ(std::system(cmd.c_str()), 0) << std::ifstream(out + ".log").rdbuf();
      BvhReadOptions cm;
      cm.unit_scale = 0.01;
      auto result = ReadBvh(out + "/" + name + ".bvh", cm);
      ASSERT_TRUE(result.ok()) << result.status();
      const Skeleton& sk = result->skeleton();
      // Every original channel unchanged.
      for (const Joint& j : stripped.skeleton().joints()) {
        const int k = sk.Find(j.name);
        ASSERT_GE(k, 0) << j.name;
        for (size_t c = 0; c < j.channels.size(); ++c) {
          ASSERT_TRUE(stripped.channels()
                          .col(j.first_channel + c)
                          .isApprox(result->channels().col(sk.joint(k).first_channel + c), 1e-9))
              << j.name;
        }
      }
      // Fingers with motion where the captured fingers moved.
      for (const TakeHand& h : take->hands) {
        const int captured = h.resolved.fingers[1][1];
        const int k = sk.Find(h.side == Side::kLeft ? "LeftHandIndex2" : "RightHandIndex2");
        ASSERT_GE(k, 0);
        double moved = 0, moved_captured = 0;
        for (int t = 1; t < result->num_frames(); ++t) {
          moved = std::max(moved,
                           GeodesicAngle(result->LocalRotation(0, k), result->LocalRotation(t, k)));
          moved_captured = std::max(moved_captured, GeodesicAngle(body.LocalRotation(0, captured),
                                                                  body.LocalRotation(t, captured)));
        }
        if (moved_captured > 0.1) {
          EXPECT_GT(moved, 0.02) << SideName(h.side) << " index never moves";
          ++moving;
        }
      }
      const nlohmann::json report = nlohmann::json::parse(std::ifstream(out + "/report.json"));
      for (const auto& h : report["hands"])
        EXPECT_LE(h["penetration_after"]["max_mm"].get<double>(), 1.0);
    }
    ++checked;
  }
  EXPECT_GE(checked, static_cast<int>(names.size() / stride));
  if (stride <= 5) {
    EXPECT_GE(moving, 20) << "few captured hands move: the check says little";
  }

  // Every body or hand clip of ../shared/data as it is, from both databases: jesse_dance (another
  // rig, frozen fingers) and each ManipNet take's two hands (one-hand files: --hand-side) with
  // their object. Each comes back with moving fingers that do not penetrate the object by more
  // than 1 mm; an object track is refused as a skeleton without a hand.
  struct Clip {
    std::string file, args;
  };
  std::vector<Clip> clips = {{testing::DataPath("edge/jesse_dance.bvh"), ""}};
  const std::pair<const char*, const char*> objects_of[] = {{"cup1", "cup1 cup"},
                                                            {"mug1", "mug1 mug"},
                                                            {"cube_med2", "cube_med box"},
                                                            {"cyl_med3", "cyl_med cylinder"}};
  for (const auto& [take_name, object] : objects_of) {
    const std::string o(object);
    const std::string mesh = o.substr(0, o.find(' ')), cls = o.substr(o.find(' ') + 1);
    for (const char* side : {"left", "right"}) {
      const std::string base = testing::DataPath(std::string("manipnet/") + take_name);
      clips.push_back({base + "/" + side + "Hand.bvh",
                       std::string(" --hand-side ") + side + " --object " +
                           testing::DataPath("manipnet/meshes/" + mesh + ".obj") +
                           " --object-track " + base + "/" + mesh + ".bvh --object-class " + cls});
    }
  }
  int clip_index = 0;
  for (const Clip& clip : clips) {
    SCOPED_TRACE(clip.file);
    for (const std::string& db : {DemoDb(), manipnet}) {
      const std::string out =
          dir + "/clip" + std::to_string(clip_index) + (db == manipnet ? "_manipnet" : "_demo");
      const std::string cmd = std::string(FINGERSYNTH_CLI_BIN) + " synthesize --db " + db +
                              " --bvh " + clip.file + clip.args + " --out " + out + " >" + out +
                              ".log 2>&1";
      ASSERT_EQ(std::system(cmd.c_str()), 0) << std::ifstream(out + ".log").rdbuf();
      const nlohmann::json report = nlohmann::json::parse(std::ifstream(out + "/report.json"));
      ASSERT_GE(report["hands"].size(), 1u);
      const std::string stem = fsys::path(clip.file).stem().string();
      auto result = ReadBvh(out + "/" + stem + ".bvh");
      ASSERT_TRUE(result.ok()) << result.status();
      for (const auto& h : report["hands"])
        EXPECT_LE(h["penetration_after"]["max_mm"].get<double>(), 1.0);
      // The finger joints, by the hand maps of the take inferred beside the result.
      const nlohmann::json inferred =
          nlohmann::json::parse(std::ifstream(out + "/" + stem + ".take.json"));
      for (const auto& h : inferred["hands"]) {
        double moved = 0;
        for (const auto& [finger, chain] : h["hand_map"]["fingers"].items()) {
          const int j = result->skeleton().Find(chain.back().get<std::string>());
          ASSERT_GE(j, 0) << finger;
          for (int t = 1; t < result->num_frames(); t += 11) {
            moved = std::max(
                moved, GeodesicAngle(result->LocalRotation(0, j), result->LocalRotation(t, j)));
          }
        }
        EXPECT_GT(moved * kRadToDeg, 5) << "the fingers never move";
      }
    }
    ++clip_index;
  }
  EXPECT_EQ(clip_index, 9);
  const std::string track = testing::DataPath("manipnet/cup1/cup1.bvh");
  const std::string refused = dir + "/track";
  EXPECT_NE(std::system((std::string(FINGERSYNTH_CLI_BIN) + " synthesize --db " + manipnet +
                         " --bvh " + track + " --out " + refused + " >" + refused + ".log 2>&1")
                            .c_str()),
            0);
  std::stringstream log;
  log << std::ifstream(refused + ".log").rdbuf();
  EXPECT_NE(log.str().find("no hand in this skeleton"), std::string::npos) << log.str();
}

TEST_F(DemoServer, InfoDescribesTheDatabase) {
  auto db = Database::Open(DemoDb());
  ASSERT_TRUE(db.ok());
  const DatabaseContents& c = (*db)->contents();
  client::Client cl(server_->address());
  pb::DatabaseInfo info;
  ASSERT_TRUE(cl.Info(&info).ok());
  EXPECT_EQ(info.build_id(), c.build_id);
  EXPECT_EQ(info.num_segments(), c.num_segments());
  EXPECT_EQ(info.num_takes(), static_cast<int>(c.takes.size()));
  EXPECT_EQ(info.collider_classes_size(), static_cast<int>(c.classes.size()));
  EXPECT_EQ(info.feature_samples(), c.features.samples);
  int segments = 0;
  for (const pb::HandInfo& h : info.hands()) {
    segments += h.num_segments();
    ASSERT_EQ(h.joints_per_finger_size(), kNumFingers);
    ASSERT_EQ(h.chain_lengths_m_size(), kNumFingers);
    for (double l : h.chain_lengths_m()) {
      EXPECT_GT(l, 0.01);  // adult fingers: centimetres, not metres or millimetres
      EXPECT_LT(l, 0.2);
    }
    // The rig, as the database has it (for grafting on the client).
    const Side side = h.side() == "left" ? Side::kLeft : Side::kRight;
    const HandRig rig = RigOf(c.hands[side == Side::kLeft ? 0 : 1]);
    ASSERT_EQ(h.rest_offsets_m_size(), 3 * h.num_joints());
    ASSERT_EQ(rig.rest_offsets.size(), static_cast<size_t>(h.num_joints()));
    for (int j = 0; j < h.num_joints(); ++j)
      for (int k = 0; k < 3; ++k) EXPECT_EQ(h.rest_offsets_m(3 * j + k), rig.rest_offsets[j][k]);
    EXPECT_EQ(h.mirrored(), rig.mirrored);
  }
  EXPECT_EQ(segments, c.num_segments());
  EXPECT_GT(info.max_receive_bytes(), 4 << 20) << "above gRPC's default 4 MiB";
  EXPECT_FALSE(info.name().empty());
}

// FindHands: the server's rules over RPC. A body's own hands come back as the take's hand maps; a
// body without fingers gets the database's rig grafted under each wrist, by core/graft.h's
// contract checked here from the outside (original joints untouched, the rig's offsets scaled to
// 0.64 × the forearm, a unit hand-frame rotation); refusals name the wrist or the field.
TEST_F(DemoServer, FindHandsFindsAndGraftsByTheServersRules) {
  auto take = LoadTake(DemoTakePath("000_grasp_cup"));
  ASSERT_TRUE(take.ok()) << take.status();
  client::Client cl(server_->address());
  pb::DatabaseInfo info;
  ASSERT_TRUE(cl.Info(&info).ok());
  // The full body: its two hands, as the take's.
  pb::FindHandsRequest req;
  proto::SkeletonToProto(take->motions[0].motion->skeleton(), req.mutable_skeleton());
  pb::FindHandsResponse resp;
  ASSERT_TRUE(cl.FindHands(req, &resp).ok());
  ASSERT_EQ(resp.hands_size(), 2);
  for (const pb::FoundHand& h : resp.hands()) {
    const TakeHand& th = take->hands[h.hand().side() == "left" ? 0 : 1];
    EXPECT_EQ(h.hand().wrist(), th.map.wrist);
    ASSERT_EQ(h.hand().index_size(), static_cast<int>(th.map.fingers[1].size()));
    for (int k = 0; k < h.hand().index_size(); ++k)
      EXPECT_EQ(h.hand().index(k), th.map.fingers[1][k]);
    EXPECT_EQ(h.rule(), "mixamo");
    EXPECT_TRUE(h.added().empty());
  }
  // Without fingers and without `graft`: refused, naming the wrist and the way out.
  const Motion bare = WithoutFingers(*take);
  pb::FindHandsRequest bare_req;
  proto::SkeletonToProto(bare.skeleton(), bare_req.mutable_skeleton());
  grpc::Status s = cl.FindHands(bare_req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNIMPLEMENTED) << s.error_message();
  EXPECT_NE(s.error_message().find("mixamorig:LeftHand"), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("graft"), std::string::npos) << s.error_message();
  // With it: each wrist gets the rig.
  bare_req.set_graft(true);
  ASSERT_TRUE(cl.FindHands(bare_req, &resp).ok());
  ASSERT_EQ(resp.hands_size(), 2);
  const Skeleton& sk = bare.skeleton();
  ASSERT_GT(resp.skeleton().joints_size(), sk.num_joints());
  for (int j = 0; j < sk.num_joints(); ++j) {
    const pb::Joint& pj = resp.skeleton().joints(j);
    EXPECT_EQ(pj.name(), sk.joint(j).name);
    EXPECT_EQ(pj.parent(), sk.joint(j).parent);
    EXPECT_EQ(Vec3(pj.offset().x(), pj.offset().y(), pj.offset().z()), sk.joint(j).offset);
    EXPECT_EQ(pj.channels_size(), static_cast<int>(sk.joint(j).channels.size()));
  }
  std::map<std::string, int> index;
  for (int j = 0; j < resp.skeleton().joints_size(); ++j)
    index[resp.skeleton().joints(j).name()] = j;
  auto offset = [&](const std::string& name) {
    const pb::Vec3& o = resp.skeleton().joints(index.at(name)).offset();
    return Vec3(o.x(), o.y(), o.z());
  };
  int added = 0;
  for (const pb::FoundHand& h : resp.hands()) {
    EXPECT_EQ(h.rule(), "graft");
    added += h.added_size();
    ASSERT_EQ(h.frame_rotation_size(), 4);
    const double qn = std::hypot(std::hypot(h.frame_rotation(0), h.frame_rotation(1)),
                                 std::hypot(h.frame_rotation(2), h.frame_rotation(3)));
    EXPECT_NEAR(qn, 1.0, 1e-12);
    const std::string wrist =
        h.hand().side() == "left" ? "mixamorig:LeftHand" : "mixamorig:RightHand";
    const pb::Joint& frame = resp.skeleton().joints(index.at(h.hand().wrist()));
    EXPECT_EQ(resp.skeleton().joints(frame.parent()).name(), wrist);
    // The middle finger's path from the hand frame: 0.64 × the forearm (the wrist's offset).
    double length = 0;
    for (const std::string& j : h.hand().middle()) length += offset(j).norm();
    EXPECT_NEAR(length, kGraftHandToForearm * offset(wrist).norm(), 1e-9);
    // Every grafted offset is the rig's (the database's hand of that side), scaled by one factor.
    const pb::HandInfo* rig = nullptr;
    for (const pb::HandInfo& hi : info.hands())
      if (hi.side() == h.hand().side()) rig = &hi;
    ASSERT_NE(rig, nullptr);
    std::vector<std::string> grafted;
    for (const auto* chain : {&h.hand().thumb(), &h.hand().index(), &h.hand().middle(),
                              &h.hand().ring(), &h.hand().pinky()})
      grafted.insert(grafted.end(), chain->begin(), chain->end());
    ASSERT_EQ(static_cast<int>(grafted.size()), rig->num_joints());
    auto rig_norm = [&](int k) {
      return Vec3(rig->rest_offsets_m(3 * k), rig->rest_offsets_m(3 * k + 1),
                  rig->rest_offsets_m(3 * k + 2))
          .norm();
    };
    const double scale = offset(grafted[0]).norm() / rig_norm(0);
    EXPECT_GT(scale, 0.5);
    EXPECT_LT(scale, 2.0);
    for (int k = 0; k < rig->num_joints(); ++k)
      EXPECT_NEAR(offset(grafted[k]).norm(), scale * rig_norm(k), 1e-12) << grafted[k];
  }
  EXPECT_EQ(added, resp.skeleton().joints_size() - sk.num_joints());
  // The grafted skeleton takes a synthesis request as is.
  EXPECT_TRUE(proto::SkeletonFromProto(resp.skeleton(), "skeleton", {}).ok());
  // Malformed: a NaN offset and a zero palm normal name their fields.
  pb::FindHandsRequest nan_req = bare_req;
  nan_req.mutable_skeleton()->mutable_joints(3)->mutable_offset()->set_y(NAN);
  s = cl.FindHands(nan_req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("skeleton.joints[3].offset"), std::string::npos)
      << s.error_message();
  pb::FindHandsRequest zero_req = bare_req;
  zero_req.mutable_left_palm_normal()->set_x(0);
  s = cl.FindHands(zero_req, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("left_palm_normal"), std::string::npos) << s.error_message();
}

TEST_F(DemoServer, QueryNearestSegmentsEqualsTheDatabase) {
  auto db = Database::Open(DemoDb());
  ASSERT_TRUE(db.ok());
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(take.ok());
  client::Client c(server_->address());
  for (int collider : {-1, 0}) {
    pb::QueryNearestSegmentsRequest req;
    req.set_side(SideName(take->hands[0].side));
    req.set_kind(collider < 0 ? "free" : take->colliders[0].class_name);
    req.set_k(7);
    std::vector<float> raw;
    const int n = 6;
    for (int q = 0; q < n; ++q) {
      const int begin = q * 20, end = begin + 30;
      const WristTrajectory t =
          SegmentWristTrajectory(*take, 0, collider, begin, end, (*db)->feature_spec().up_axis);
      proto::TrajectoryToProto(t, req.add_queries());
      // What the server computes from the message (the trajectory as it arrives).
      auto back = proto::TrajectoryFromProto(req.queries(q), "q", 1000);
      ASSERT_TRUE(back.ok());
      const std::vector<float> f = RawFeature(*back, (*db)->feature_spec());
      raw.insert(raw.end(), f.begin(), f.end());
    }
    pb::QueryNearestSegmentsResponse resp;
    ASSERT_TRUE(c.Query(req, &resp).ok());
    const int part = (*db)->FindPartition(
        take->hands[0].side, collider < 0 ? SegmentKind::kFree : SegmentKind::kInteraction);
    ASSERT_GE(part, 0);
    DatabaseSearchResult expected;
    ASSERT_TRUE((*db)->Search(part, raw.data(), n, (*db)->raw_dim(), 7, &expected).ok());
    ASSERT_EQ(resp.results_size(), n);
    for (int q = 0; q < n; ++q) {
      ASSERT_EQ(resp.results(q).matches_size(), 7);
      for (int i = 0; i < 7; ++i) {
        EXPECT_EQ(resp.results(q).matches(i).segment_id(), expected.segments[q * 7 + i]);
        EXPECT_EQ(static_cast<float>(resp.results(q).matches(i).distance()),
                  expected.sq_dists[q * 7 + i]);
      }
    }
  }
}

TEST_F(DemoServer, EightConcurrentClientsGetTheSequentialResults) {
  auto full = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(full.ok());
  const Take take = Trim(*full, 90);
  const pb::SynthesizeRequest request = RequestFor(take);
  client::Client seq(server_->address());
  pb::SynthesizeResponse reference;
  ASSERT_TRUE(seq.Synthesize(request, &reference).ok());
  std::atomic<int> ok{0}, same{0};
  std::mutex mu;
  std::vector<std::string> errors;
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&] {
      client::Client c(server_->address());  // a channel per client
      for (int i = 0; i < 25; ++i) {
        pb::SynthesizeResponse r;
        const grpc::Status st = c.Synthesize(request, &r);
        if (!st.ok()) {
          std::lock_guard<std::mutex> lock(mu);
          errors.push_back(std::to_string(st.error_code()) + " " + st.error_message());
          continue;
        }
        ++ok;
        bool eq = r.motions_size() == reference.motions_size();
        for (int m = 0; eq && m < r.motions_size(); ++m) {
          eq = std::equal(r.motions(m).channels().begin(), r.motions(m).channels().end(),
                          reference.motions(m).channels().begin(),
                          reference.motions(m).channels().end());
        }
        same += eq;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(ok.load(), 200) << (errors.empty() ? "" : errors.front());
  EXPECT_EQ(same.load(), 200);
}

TEST_F(DemoServer, TinyDeadlineIsDeadlineExceededAndTheServerStaysServing) {
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(take.ok());
  client::Client c(server_->address());
  pb::SynthesizeResponse r;
  const grpc::Status s = c.Synthesize(RequestFor(*take), &r, 0.05);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  EXPECT_TRUE(c.Health().ok());
  pb::DatabaseInfo info;
  EXPECT_TRUE(c.Info(&info).ok());
}

TEST_F(DemoServer, MalformedRequestsGetTheirStatus) {
  auto loaded = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(loaded.ok());
  const Take take = Trim(*loaded, 60);
  client::Client c(server_->address());
  auto expect = [&](pb::SynthesizeRequest req, grpc::StatusCode code, const std::string& mention) {
    pb::SynthesizeResponse r;
    const grpc::Status s = c.Synthesize(req, &r);
    EXPECT_EQ(s.error_code(), code) << s.error_message();
    EXPECT_NE(s.error_message().find(mention), std::string::npos) << s.error_message();
  };
  {  // A NaN channel value: the field and the frame.
    pb::SynthesizeRequest req = RequestFor(take);
    const int cols = static_cast<int>(req.take().motions(0).channels_size() /
                                      req.take().motions(0).num_frames());
    req.mutable_take()->mutable_motions(0)->set_channels(17 * cols + 4, std::nan(""));
    expect(req, grpc::StatusCode::INVALID_ARGUMENT, "take.motions[0].channels: frame 17");
  }
  {  // Zero frames.
    pb::SynthesizeRequest req = RequestFor(take);
    req.mutable_take()->mutable_motions(0)->set_num_frames(0);
    req.mutable_take()->mutable_motions(0)->clear_channels();
    expect(req, grpc::StatusCode::INVALID_ARGUMENT, "at least one frame");
  }
  {  // A mesh index out of range.
    pb::SynthesizeRequest req = RequestFor(take);
    ASSERT_GT(req.take().colliders_size(), 0);
    req.mutable_take()->mutable_colliders(0)->mutable_mesh()->set_faces(5, 1 << 30);
    expect(req, grpc::StatusCode::INVALID_ARGUMENT, "take.colliders[0].mesh.faces: triangle 1");
  }
  {  // A hand map naming a joint the skeleton does not have.
    pb::SynthesizeRequest req = RequestFor(take);
    req.mutable_take()->mutable_hands(0)->set_index(1, "NoSuchJoint");
    expect(req, grpc::StatusCode::INVALID_ARGUMENT, "NoSuchJoint");
  }
  {  // A rotation that is not one.
    pb::SynthesizeRequest req = RequestFor(take);
    pb::Transform* t =
        req.mutable_take()->mutable_colliders(0)->mutable_pose()->mutable_static_pose();
    t->clear_m();
    for (int i = 0; i < 12; ++i) t->add_m(i % 5 == 0 ? 2.0 : 0.0);
    expect(req, grpc::StatusCode::INVALID_ARGUMENT, "not a rotation");
  }
  {  // A rig the database does not serve with retarget off: 30 % longer finger bones.
    pb::SynthesizeRequest req = RequestFor(take);
    req.mutable_options()->set_retarget("off");
    pb::Skeleton* sk = req.mutable_take()->mutable_motions(0)->mutable_skeleton();
    for (pb::Joint& j : *sk->mutable_joints()) {
      if (j.name().find("Index") != std::string::npos) {
        j.mutable_offset()->set_x(j.offset().x() * 1.3);
        j.mutable_offset()->set_y(j.offset().y() * 1.3);
        j.mutable_offset()->set_z(j.offset().z() * 1.3);
      }
    }
    expect(req, grpc::StatusCode::FAILED_PRECONDITION, "retarget is off");
  }
  {  // A zero-norm quaternion in a query.
    pb::QueryNearestSegmentsRequest q;
    q.set_side("right");
    q.set_kind("free");
    q.set_k(3);
    pb::WristTrajectory* t = q.add_queries();
    for (int i = 0; i < 3; ++i) t->add_positions(0.1);
    for (int i = 0; i < 4; ++i) t->add_rotations(0.0);
    pb::QueryNearestSegmentsResponse r;
    const grpc::Status s = c.Query(q, &r);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("queries[0].rotations: frame 0 is a zero-norm quaternion"),
              std::string::npos)
        << s.error_message();
  }
  EXPECT_TRUE(c.Health().ok());
}

// The listening sockets of a process: the ports of its TCP sockets in state LISTEN (from its file
// descriptors' inodes and /proc/net/tcp{,6}).
std::vector<int> ListeningPorts(pid_t pid) {
  std::set<std::string> inodes;
  const fsys::path fds = "/proc/" + std::to_string(pid) + "/fd";
  std::error_code ec;
  for (const auto& e : fsys::directory_iterator(fds, ec)) {
    const std::string target = fsys::read_symlink(e.path(), ec).string();
    if (target.rfind("socket:[", 0) == 0) inodes.insert(target.substr(8, target.size() - 9));
  }
  std::vector<int> ports;
  for (const char* table : {"/proc/net/tcp", "/proc/net/tcp6"}) {
    std::ifstream f(table);
    std::string line;
    std::getline(f, line);  // header
    while (std::getline(f, line)) {
      std::istringstream ss(line);
      std::string sl, local, remote, state, queues, timer, retr, uid, timeout, inode;
      ss >> sl >> local >> remote >> state >> queues >> timer >> retr >> uid >> timeout >> inode;
      if (state != "0A" || inodes.count(inode) == 0) continue;
      ports.push_back(std::stoi(local.substr(local.rfind(':') + 1), nullptr, 16));
    }
  }
  return ports;
}

// Issue 18, item 3: `--listen localhost:0` used to bind 127.0.0.1 and ::1, two ports of which one
// was reported. Now one socket, the reported one; and GetDatabaseInfo tells no path or PID unless
// asked to.
TEST(Server, ExactlyOneListeningSocketAndNoHostDetails) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  for (const char* listen : {"localhost:0", "127.0.0.1:0"}) {
    ServerProcess server(DemoDb(), {"--listen", listen});
    ASSERT_GT(server.port(), 0) << server.Log();
    client::Client c(server.address());
    ASSERT_TRUE(c.WaitUntilServing(60)) << server.Log();
    EXPECT_EQ(ListeningPorts(server.pid()), std::vector<int>{server.port()}) << listen;
    pb::DatabaseInfo info;
    ASSERT_TRUE(c.Info(&info).ok());
    EXPECT_EQ(info.path(), fsys::path(DemoDb()).filename().string());
    EXPECT_EQ(info.server_instance().find("pid"), std::string::npos) << info.server_instance();
    EXPECT_NE(info.server_instance().find(" id "), std::string::npos) << info.server_instance();
  }
  ServerProcess exposed(DemoDb(), {"--expose-host-details"});
  ASSERT_GT(exposed.port(), 0) << exposed.Log();
  client::Client c(exposed.address());
  ASSERT_TRUE(c.WaitUntilServing(60)) << exposed.Log();
  pb::DatabaseInfo info;
  ASSERT_TRUE(c.Info(&info).ok());
  EXPECT_EQ(info.path(), DemoDb());
  EXPECT_NE(info.server_instance().find("pid " + std::to_string(exposed.pid())), std::string::npos)
      << info.server_instance();
  // A name that does not resolve, and no host: usage errors naming the address.
  for (const char* bad : {"no-such-host.invalid:0", ":50051"}) {
    ServerProcess refused(DemoDb(), {"--listen", bad});
    EXPECT_EQ(refused.Wait(30), 2) << bad;
    EXPECT_NE(refused.Log().find("--listen"), std::string::npos) << refused.Log();
  }
}

// Runs a shell command, its output into `log`; the exit status.
int Shell(const std::string& command, const std::string& log) {
  const int rc = std::system(("( " + command + " ) >" + log + " 2>&1").c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// Issue 18, item 3: TLS, mutual TLS and the bearer token, with certificates made here by openssl
// (a CA, the server's for IP 127.0.0.1, a client's, and a client's from another CA).
TEST(Server, TlsMutualTlsAndTokens) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  const std::string dir = TempDir("tls");
  const std::string make = R"(set -e; cd )" + dir + R"(
openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=fs-ca -keyout ca.key -out ca.pem
openssl req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=rogue-ca -keyout rogue.key -out rogue.pem
printf 'subjectAltName=IP:127.0.0.1\n' > san.ext
openssl req -newkey rsa:2048 -nodes -subj /CN=server -keyout server.key -out server.csr
openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2 -extfile san.ext -out server.pem
openssl req -newkey rsa:2048 -nodes -subj /CN=client -keyout client.key -out client.csr
openssl x509 -req -in client.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2 -out client.pem
openssl req -newkey rsa:2048 -nodes -subj /CN=intruder -keyout intruder.key -out intruder.csr
openssl x509 -req -in intruder.csr -CA rogue.pem -CAkey rogue.key -CAcreateserial -days 2 -out intruder.pem
printf 's3cret-token\n' > token)";
  ASSERT_EQ(Shell(make, dir + "/openssl.log"), 0) << "openssl failed";
  auto read = [](const std::string& path) {
    std::ifstream f(path);
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  };
  ServerProcess server(DemoDb(),
                       {"--tls-cert", dir + "/server.pem", "--tls-key", dir + "/server.key",
                        "--tls-client-ca", dir + "/ca.pem", "--token-file", dir + "/token"});
  ASSERT_GT(server.port(), 0) << server.Log();
  auto client_with = [&](bool tls, const std::string& cert, const std::string& token) {
    client::ClientOptions o;
    o.health_checked = false;
    o.deadline_s = 20;
    o.tls = tls;
    o.tls_root_pem = read(dir + "/ca.pem");
    if (!cert.empty()) {
      o.tls_cert_pem = read(dir + "/" + cert + ".pem");
      o.tls_key_pem = read(dir + "/" + cert + ".key");
    }
    o.token = token;
    return client::Client(server.address(), o);
  };
  // Serving, over mutual TLS (health answers without the token).
  {
    client::Client ok = client_with(true, "client", "");
    bool serving = false;
    for (int i = 0; i < 600 && !serving; ++i) {
      serving = ok.Health().ok();
      if (!serving) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_TRUE(serving) << server.Log();
  }
  pb::DatabaseInfo info;
  // Plaintext, TLS without a client certificate, and a certificate of another CA: no connection.
  for (auto [tls, cert] :
       {std::pair{false, ""}, std::pair{true, ""}, std::pair{true, "intruder"}}) {
    client::Client c = client_with(tls, cert, "s3cret-token");
    const grpc::Status s = c.Info(&info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE)
        << "tls " << tls << " cert '" << cert << "': " << s.error_message();
  }
  // The right certificate: no token, a wrong one, a prefix of the right one → UNAUTHENTICATED;
  // the token → served.
  for (const char* token : {"", "wrong", "s3cret"}) {
    client::Client c = client_with(true, "client", token);
    grpc::Status s = c.Info(&info);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED)
        << token << ": " << s.error_message();
    pb::FindHandsResponse hands;
    s = c.FindHands(pb::FindHandsRequest(), &hands);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << token;
    pb::SynthesizeResponse r;
    s = c.Synthesize(pb::SynthesizeRequest(), &r);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << token;
  }
  {
    client::Client c = client_with(true, "client", "s3cret-token");
    ASSERT_TRUE(c.Info(&info).ok());
    auto take = LoadTake(DemoTakePath("029_grasp_ball"));
    ASSERT_TRUE(take.ok());
    pb::SynthesizeResponse r;
    const grpc::Status s = c.SynthesizeStream(RequestFor(Trim(*take, 30)), &r);
    EXPECT_TRUE(s.ok()) << s.error_message();
  }
  // The command-line tools and the Python client read the same settings from the environment.
  const std::string env = "FINGERSYNTH_TLS_CA=" + dir + "/ca.pem FINGERSYNTH_TLS_CERT=" + dir +
                          "/client.pem FINGERSYNTH_TLS_KEY=" + dir +
                          "/client.key FINGERSYNTH_TOKEN_FILE=" + dir + "/token ";
  EXPECT_EQ(Shell(env + FINGERSYNTH_CLI_BIN + " info --json --server " + server.address(),
                  dir + "/cli.log"),
            0)
      << read(dir + "/cli.log");
  EXPECT_NE(read(dir + "/cli.log").find(info.build_id()), std::string::npos);
  EXPECT_EQ(Shell("FINGERSYNTH_TLS_CA=" + dir + "/ca.pem " + FINGERSYNTH_CLI_BIN +
                      " info --server " + server.address(),
                  dir + "/cli_nocert.log"),
            3)
      << read(dir + "/cli_nocert.log");
  EXPECT_EQ(
      Shell(env + "PYTHONPATH=" + FINGERSYNTH_PYTHON_DIR +
                " /usr/bin/python3 -m fingersynth_client info --json --server " + server.address(),
            dir + "/py.log"),
      0)
      << read(dir + "/py.log");
  EXPECT_NE(read(dir + "/py.log").find(info.build_id()), std::string::npos);
  EXPECT_EQ(Shell(env + "FINGERSYNTH_TOKEN=wrong PYTHONPATH=" + FINGERSYNTH_PYTHON_DIR +
                      " /usr/bin/python3 -m fingersynth_client info --server " + server.address(),
                  dir + "/py_wrong.log"),
            1)
      << read(dir + "/py_wrong.log");
  EXPECT_NE(read(dir + "/py_wrong.log").find("UNAUTHENTICATED"), std::string::npos)
      << read(dir + "/py_wrong.log");
  // TLS without client certificates: a TLS client without one is served.
  ServerProcess plain_tls(DemoDb(),
                          {"--tls-cert", dir + "/server.pem", "--tls-key", dir + "/server.key"});
  ASSERT_GT(plain_tls.port(), 0) << plain_tls.Log();
  {
    client::ClientOptions o;
    o.tls = true;
    o.tls_root_pem = read(dir + "/ca.pem");
    client::Client c(plain_tls.address(), o);
    ASSERT_TRUE(c.WaitUntilServing(60)) << plain_tls.Log();
    EXPECT_TRUE(c.Info(&info).ok());
  }
  // Refused at start-up: reflection with a token, a key that is not PEM, a token that is empty.
  {
    ServerProcess refused(DemoDb(), {"--token-file", dir + "/token", "--reflection"});
    EXPECT_EQ(refused.Wait(30), 2);
    EXPECT_NE(refused.Log().find("--reflection"), std::string::npos) << refused.Log();
  }
  {
    ServerProcess refused(DemoDb(),
                          {"--tls-cert", dir + "/server.pem", "--tls-key", dir + "/san.ext"});
    EXPECT_EQ(refused.Wait(30), 2);
    EXPECT_NE(refused.Log().find("san.ext: not PEM"), std::string::npos) << refused.Log();
  }
  {
    std::ofstream(dir + "/empty_token") << "\n";
    ServerProcess refused(DemoDb(), {"--token-file", dir + "/empty_token"});
    EXPECT_EQ(refused.Wait(30), 2);
    EXPECT_NE(refused.Log().find("empty"), std::string::npos) << refused.Log();
  }
}

// Issue 18, item 5: request text in errors cannot forge or flood the log, an error message over
// gRPC's trailer limit still reaches the client with its own code, and --unknown-classes refuse
// refuses a class without variants, naming the field.
TEST(Server, LogFieldsAreEscapedAndErrorsFitTheirTrailer) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--unknown-classes", "refuse"});
  ASSERT_TRUE(server.WaitServing(60)) << server.Log();
  client::Client c(server.address());
  // A joint name used twice ends up in the error message.
  auto twice = [](const std::string& name) {
    pb::FindHandsRequest req;
    for (int i = 0; i < 2; ++i) {
      pb::Joint* j = req.mutable_skeleton()->add_joints();
      j->set_name(name);
      j->set_parent(i - 1);
    }
    return req;
  };
  pb::FindHandsResponse r;
  const std::string forged =
      "x\nfingersynth-server: method=Synthesize frames=100 status=OK ms=1.0\n";
  grpc::Status s = c.FindHands(twice(forged), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  const std::string huge(5 << 20, 'n');
  s = c.FindHands(twice(huge), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message().size();
  EXPECT_LE(s.error_message().size(), service::kMaxStatusMessageBytes + 64);
  EXPECT_NE(s.error_message().find("more bytes"), std::string::npos);
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(take.ok());
  pb::SynthesizeRequest req = RequestFor(Trim(*take, 20));
  req.mutable_take()->mutable_colliders(0)->set_class_name("teapot");
  pb::SynthesizeResponse sr;
  s = c.Synthesize(req, &sr);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << s.error_message();
  EXPECT_NE(s.error_message().find("take.colliders[0].class_name: 'teapot'"), std::string::npos)
      << s.error_message();
  EXPECT_EQ(server.Terminate(), 0);
  // One line per call; none starts with the forged text, none is longer than 2 KiB.
  std::istringstream log(server.Log());
  std::string line;
  int calls = 0;
  while (std::getline(log, line)) {
    EXPECT_LE(line.size(), 2048u) << line.substr(0, 200);
    EXPECT_NE(line.rfind("fingersynth-server: method=Synthesize frames=100 status=OK", 0), 0u)
        << line;
    calls += line.find("method=FindHands") != std::string::npos;
  }
  EXPECT_EQ(calls, 2);
}

// The server's own limit per call (--max-call-s) ends a call that runs longer, whatever the
// client's deadline (here none), with DEADLINE_EXCEEDED naming the flag: the bound on what the work
// budget cannot see (fuzz/fuzz_request.cc found hands inside their collider costing ~50 times a
// free frame in the instrumented build). Here a take ten times over with every finger inside a
// sphere (~2 s in a release build) against a limit of 1 s; the slot comes back and the next call is
// served.
TEST(Server, TheServersLimitPerCallEndsACallTheBudgetCannotSee) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--max-call-s", "1"});
  ASSERT_TRUE(server.WaitServing(60)) << server.Log();
  auto loaded = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  // The take ten times over (every motion and track).
  Take tiled = *loaded;
  auto tile = [](const std::shared_ptr<const Motion>& m) {
    const Motion::ChannelMatrix& c = m->channels();
    Motion::ChannelMatrix out(c.rows() * 10, c.cols());
    for (int i = 0; i < 10; ++i) out.middleRows(i * c.rows(), c.rows()) = c;
    return std::make_shared<Motion>(m->skeleton(), m->frame_time(), out);
  };
  for (TakeMotion& m : tiled.motions) m.motion = tile(m.motion);
  for (Collider& col : tiled.colliders) {
    if (col.pose.track) col.pose.track = tile(col.pose.track);
  }
  const Take* take = &tiled;
  pb::SynthesizeRequest req = RequestFor(tiled);
  // The ball becomes a sphere of 0.6 m radius around its centre: every finger inside it.
  proto::MeshToProto(testing::MakeSphereMesh(0.6, Vec3::Zero(), 16, 32),
                     req.mutable_take()->mutable_colliders(0)->mutable_mesh());
  client::Client c(server.address());  // no deadline of its own
  pb::SynthesizeResponse r;
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status s = c.Synthesize(req, &r);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "%d frames with every finger inside a 0.6 m sphere, --max-call-s 1: %s after %.2f s\n",
      take->num_frames(), s.error_message().c_str(), wall);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
  EXPECT_NE(s.error_message().find("--max-call-s"), std::string::npos) << s.error_message();
  EXPECT_GE(wall, 1.0);
  EXPECT_LT(wall, 5.0) << "1 s and the engine's cancellation poll";
  pb::DatabaseInfo info;
  ASSERT_TRUE(c.Info(&info).ok());
  EXPECT_EQ(info.synthesis_in_flight(), 0);
  // The next call is served (without colliders: no mesh to prepare, quick in every build).
  pb::SynthesizeRequest quick = RequestFor(ShortDemoTake());
  quick.mutable_take()->clear_colliders();
  const grpc::Status next = c.Synthesize(quick, &r);
  EXPECT_TRUE(next.ok()) << next.error_message();
  EXPECT_TRUE(c.Health().ok());
}

// Issue 18, item 1: abandoned calls used to keep preparing their meshes (24–27 s each for new
// 10k-face meshes), holding their slots, so that a well-behaved client then met RESOURCE_EXHAUSTED.
// Now mesh preparation polls the call's deadline: twelve calls with new meshes and a 200 ms
// deadline, on a server that admits four at a time, all end DEADLINE_EXCEEDED (or, over the
// limit, RESOURCE_EXHAUSTED), their slots come back, and the next call is served. The log's
// per-call times are printed (the figures of docs/reliability.md).
TEST(Server, AbandonedCallsFreeTheirSlotsAtOnce) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--max-in-flight", "4"});
  ASSERT_TRUE(server.WaitServing(60)) << server.Log();
  client::Client c(server.address());
  const Take short_take = ShortDemoTake();
  ASSERT_GT(short_take.num_frames(), 0);
  auto with_new_mesh = [&](int i) {
    pb::SynthesizeRequest req = RequestFor(short_take);
    // A sphere of ~37k faces no earlier call sent (its radius differs), as the collider: seconds
    // of preparation (tree and distance grid) when nothing stops it.
    proto::MeshToProto(testing::MakeSphereMesh(0.3 + 1e-4 * i, Vec3(0.0, 1.0, 0.4), 96, 192),
                       req.mutable_take()->mutable_colliders(0)->mutable_mesh());
    return req;
  };
  std::vector<std::thread> callers;
  std::vector<grpc::StatusCode> codes(12, grpc::StatusCode::OK);
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 12; ++i) {
    callers.emplace_back([&, i] {
      client::ClientOptions o;
      o.deadline_s = 0.2;
      client::Client ci(server.address(), o);
      pb::SynthesizeResponse r;
      codes[i] = ci.Synthesize(with_new_mesh(i), &r).error_code();
    });
  }
  for (std::thread& t : callers) t.join();
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (int i = 0; i < 12; ++i) {
    EXPECT_TRUE(codes[i] == grpc::StatusCode::DEADLINE_EXCEEDED ||
                codes[i] == grpc::StatusCode::RESOURCE_EXHAUSTED)
        << i << ": " << codes[i];
  }
  // Every slot comes back (the handlers have returned; within a second, where the preparation
  // alone takes seconds), then a call is served.
  int in_flight = -1;
  for (int i = 0; i < 20 && in_flight != 0; ++i) {
    pb::DatabaseInfo info;
    ASSERT_TRUE(c.Info(&info).ok());
    in_flight = info.synthesis_in_flight();
    if (in_flight != 0) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(in_flight, 0) << server.Log();
  pb::SynthesizeResponse r;
  const grpc::Status s = c.Synthesize(RequestFor(short_take), &r);
  EXPECT_TRUE(s.ok()) << s.error_message();
  EXPECT_TRUE(c.Health().ok());
  // The handlers' own times, from the log.
  std::istringstream log(server.Log());
  std::string line;
  double worst_ms = 0;
  int deadline_lines = 0;
  while (std::getline(log, line)) {
    if (line.find("status=DEADLINE_EXCEEDED") == std::string::npos) continue;
    ++deadline_lines;
    const size_t at = line.find(" ms=");
    if (at != std::string::npos) worst_ms = std::max(worst_ms, std::stod(line.substr(at + 4)));
  }
  std::printf(
      "12 abandoned calls with new meshes: %d ended DEADLINE_EXCEEDED in the server, the "
      "slowest handler after %.0f ms; all answered within %.2f s\n",
      deadline_lines, worst_ms, wall);
  EXPECT_GT(deadline_lines, 0);
}

// Issue 18, item 1: SIGTERM's 10 s grace used to become 22 s with a large mesh in preparation.
// Four calls preparing new 37k-face meshes (no deadline: seconds of work together), SIGTERM with a
// 1 s grace: the server cancels them when the grace ends and exits 0 well before they would have
// finished.
TEST(Server, ShutdownKeepsItsGraceWhileMeshesArePrepared) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--grace-s", "1", "--drain-linger-s", "0"});
  ASSERT_TRUE(server.WaitServing(60)) << server.Log();
  client::Client c(server.address());
  const Take short_take = ShortDemoTake();
  ASSERT_GT(short_take.num_frames(), 0);
  std::vector<std::thread> callers;
  std::vector<grpc::StatusCode> codes(4, grpc::StatusCode::OK);
  for (int i = 0; i < 4; ++i) {
    callers.emplace_back([&, i] {
      pb::SynthesizeRequest req = RequestFor(short_take);
      proto::MeshToProto(testing::MakeSphereMesh(0.31 + 1e-4 * i, Vec3(0.0, 1.0, 0.4), 96, 192),
                         req.mutable_take()->mutable_colliders(0)->mutable_mesh());
      client::Client ci(server.address());
      pb::SynthesizeResponse r;
      codes[i] = ci.Synthesize(req, &r).error_code();
    });
  }
  // Once all four are inside their handlers, SIGTERM.
  int in_flight = 0;
  for (int i = 0; i < 200 && in_flight < 4; ++i) {
    pb::DatabaseInfo info;
    if (c.Info(&info).ok()) in_flight = info.synthesis_in_flight();
    if (in_flight < 4) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(in_flight, 4);
  const auto t0 = std::chrono::steady_clock::now();
  const int rc = server.Terminate(30);
  const double stop_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  for (std::thread& t : callers) t.join();
  EXPECT_EQ(rc, 0) << server.Log();
  std::printf(
      "SIGTERM with 4 mesh preparations in flight and a 1 s grace: exited %d after %.2f s\n", rc,
      stop_s);
  EXPECT_LT(stop_s, 3.0) << "the grace period (1 s) and the cancellation's poll";
  for (grpc::StatusCode code : codes) EXPECT_NE(code, grpc::StatusCode::OK);
}

// Issue 18, item 2: the mesh cache is bounded in bytes as well as entries (it was 32 entries of
// ~280 MB for 1M-face meshes), and a query's response size is checked before any search.
TEST(Server, MeshCacheIsBoundedInBytes) {
  GeometryOptions g;
  g.distance_grid = true;
  auto one = MeshGeometry::Build(testing::MakeSphereMesh(0.1), g);
  ASSERT_TRUE(one.ok());
  const int64_t size = static_cast<int64_t>((*one)->ApproxBytes());
  EXPECT_GT(size, (*one)->grid()->num_points() * 4);
  service::MeshContentCache cache(32, size * 3 / 2);
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(cache.Get(testing::MakeSphereMesh(0.1 + 1e-4 * i), g).ok());
    EXPECT_EQ(cache.size(), 1u) << "room for one in 1.5 × its size";
    EXPECT_LE(cache.bytes(), size * 3 / 2);
  }
  service::MeshContentCache tiny(32, size / 2);
  ASSERT_TRUE(tiny.Get(testing::MakeSphereMesh(0.1), g).ok());
  EXPECT_EQ(tiny.size(), 0u) << "a mesh larger than the budget is built, not kept";
  EXPECT_EQ(tiny.bytes(), 0);
}

TEST(Server, QueriesAskingForTooManyMatchesAreRefusedBeforeTheSearch) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--max-query-matches", "1000"});
  ASSERT_TRUE(server.WaitServing(60)) << server.Log();
  client::Client c(server.address());
  pb::QueryNearestSegmentsRequest q;
  q.set_side("right");
  q.set_kind("free");
  q.set_k(11);
  for (int n = 0; n < 100; ++n) {
    pb::WristTrajectory* t = q.add_queries();
    for (int f = 0; f < 8; ++f) {
      for (double v : {0.1, 1.0, 0.2 + 0.01 * f}) t->add_positions(v);
      for (double v : {1.0, 0.0, 0.0, 0.0}) t->add_rotations(v);
    }
  }
  pb::QueryNearestSegmentsResponse r;
  grpc::Status s = c.Query(q, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  EXPECT_NE(s.error_message().find("100 × 11 = 1100 matches"), std::string::npos)
      << s.error_message();
  q.set_k(10);
  s = c.Query(q, &r);
  EXPECT_TRUE(s.ok()) << s.error_message();
}

TEST(Server, BeforeTheDatabaseIsLoadedCallsAreUnavailable) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(take.ok());
  // The database is not there yet: with --wait-for-db-s the server binds and waits for it (a
  // database staged by another process) — listening but not ready, for as long as the test needs.
  const std::string staged = TempDir("staged") + "/db.h5";
  fsys::remove(staged);
  ServerProcess server(staged, {"--wait-for-db-s", "120"});
  ASSERT_GT(server.port(), 0) << server.Log();
  // An unchecked channel: the calls reach the server, which answers them itself.
  client::Client c(server.address(), {.health_checked = false});
  std::string health;
  EXPECT_EQ(c.Health(&health).error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(health, "NOT_SERVING");
  pb::DatabaseInfo info;
  grpc::Status s = c.Info(&info);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE) << s.error_message();
  EXPECT_NE(s.error_message().find("still loading"), std::string::npos) << s.error_message();
  pb::SynthesizeResponse r;
  s = c.Synthesize(RequestFor(Trim(*take, 10)), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE) << s.error_message();
  pb::QueryNearestSegmentsRequest q;
  q.set_side("right");
  q.set_kind("free");
  pb::QueryNearestSegmentsResponse qr;
  s = c.Query(q, &qr);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE) << s.error_message();
  // A health-checked channel sends nothing to a server that is not SERVING.
  EXPECT_FALSE(client::Client(server.address()).WaitUntilServing(0.5));
  // Stage bytes that are not a database (written, then renamed into place): the server exits 1
  // naming the file.
  {
    std::ofstream(staged + ".part") << "not an HDF5 file\n";
    fsys::rename(staged + ".part", staged);
  }
  EXPECT_EQ(server.Wait(60), 1) << server.Log();
  EXPECT_NE(server.Log().find(staged), std::string::npos) << server.Log();
  // A FIFO as the database is refused at once (it used to hold the loader until a writer came).
  const std::string fifo = TempDir("fifo") + "/db.h5";
  fsys::remove(fifo);
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  ServerProcess fifo_server(fifo);
  EXPECT_EQ(fifo_server.Wait(30), 1) << fifo_server.Log();
  EXPECT_NE(fifo_server.Log().find("not a regular file"), std::string::npos) << fifo_server.Log();
}

TEST(Server, InvalidAllocatorSettingsAreRefusedAtStartUp) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--mmap-threshold-mib", "64"});  // glibc's maximum is 32
  EXPECT_EQ(server.port(), 0);
  EXPECT_EQ(server.Wait(30), 2) << server.Log();
  EXPECT_NE(server.Log().find("mmap threshold must be in [0, 32] MiB, got 64"), std::string::npos)
      << server.Log();
}

TEST(Server, OversizedRequestsAreResourceExhausted) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--max-frames", "100", "--max-work", "150"});
  client::Client c(server.address());
  ASSERT_TRUE(c.WaitUntilServing(60)) << server.Log();
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(take.ok());
  pb::SynthesizeResponse r;
  grpc::Status s = c.Synthesize(RequestFor(Trim(*take, 101)), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  EXPECT_NE(s.error_message().find("limit of 100"), std::string::npos) << s.error_message();
  // Within the frame limit but over the work budget (frames × hands × colliders).
  s = c.Synthesize(RequestFor(Trim(*take, 100)), &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
  EXPECT_NE(s.error_message().find("budget"), std::string::npos) << s.error_message();
  EXPECT_EQ(server.Terminate(), 0);
}

TEST(Server, OverTheInFlightLimitIsResourceExhausted) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb(), {"--max-in-flight", "1"});
  client::Client c(server.address());
  ASSERT_TRUE(c.WaitUntilServing(60)) << server.Log();
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(take.ok());
  const pb::SynthesizeRequest request = RequestFor(*take);
  // Two calls at once, repeated until they overlap (bounded): one of the pair is refused.
  bool refused = false;
  for (int round = 0; round < 10 && !refused; ++round) {
    grpc::Status a, b;
    std::thread first([&] {
      pb::SynthesizeResponse r;
      a = client::Client(server.address()).Synthesize(request, &r);
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    pb::SynthesizeResponse r;
    b = c.Synthesize(request, &r);
    first.join();
    for (const grpc::Status& s : {a, b}) {
      if (s.ok()) continue;
      EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << s.error_message();
      EXPECT_NE(s.error_message().find("in flight"), std::string::npos) << s.error_message();
      refused = true;
    }
  }
  EXPECT_TRUE(refused);
  EXPECT_EQ(server.Terminate(), 0);
}

TEST(Server, SigtermDuringACallDrainsItAndExitsZero) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  // A grace period longer than the call takes even under ThreadSanitizer (calls still running when
  // it ends are cancelled: "Cancelling all calls").
  ServerProcess server(DemoDb(), {"--grace-s", "300"});
  client::Client c(server.address());
  ASSERT_TRUE(c.WaitUntilServing(60)) << server.Log();
  auto take = LoadTake(DemoTakePath("029_grasp_ball"));
  ASSERT_TRUE(take.ok());
  grpc::Status s;
  std::thread call([&] {
    pb::SynthesizeResponse r;
    s = c.Synthesize(RequestFor(*take), &r);
  });
  // Wait until the server has the call (DatabaseInfo counts it; bounded).
  int in_flight = 0;
  for (int i = 0; i < 6000 && in_flight == 0; ++i) {
    pb::DatabaseInfo info;
    ASSERT_TRUE(c.Info(&info).ok());
    in_flight = info.synthesis_in_flight();
    if (in_flight == 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(in_flight, 1) << server.Log();
  // The server exits once the call is done: allow for the call itself (tens of seconds under
  // ThreadSanitizer on a loaded machine), still within the grace period.
  EXPECT_EQ(server.Terminate(/*timeout_s=*/240), 0) << server.Log();
  call.join();
  EXPECT_TRUE(s.ok()) << "the in-flight call should drain: " << s.error_message() << "\n"
                      << server.Log();
  EXPECT_NE(server.Log().find("draining"), std::string::npos);
}

TEST(Server, RoundRobinSpreadsCallsOverTwoReplicas) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess a(DemoDb()), b(DemoDb());
  ASSERT_TRUE(client::Client(a.address()).WaitUntilServing(60));
  ASSERT_TRUE(client::Client(b.address()).WaitUntilServing(60));
  client::Client c(a.address() + "," + b.address());
  // The channel picks among the subchannels whose health check has passed; under load the second
  // one can become ready some calls after the first, so keep calling (bounded: 200 calls or 20 s)
  // until both have answered. A balancer that never spreads still fails.
  std::set<std::string> seen;
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  for (int i = 0; i < 200 && seen.size() < 2 && std::chrono::steady_clock::now() < give_up; ++i) {
    pb::DatabaseInfo info;
    ASSERT_TRUE(c.Info(&info).ok());
    seen.insert(info.server_instance());
    if (i >= 20) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(seen.size(), 2u);
  // Replicas of the same file report the same build.
  pb::DatabaseInfo ia, ib;
  ASSERT_TRUE(client::Client(a.address()).Info(&ia).ok());
  ASSERT_TRUE(client::Client(b.address()).Info(&ib).ok());
  EXPECT_EQ(ia.build_id(), ib.build_id());
  EXPECT_NE(ia.server_instance(), ib.server_instance());
}

TEST(Server, ManipNetTakeOverRpcIsIdenticalToInProcess) {
  FS_REQUIRE_DATA("manipnet/cyl_med3");
  const std::string dir = TempDir("manipnet");
  const std::string db = dir + "/manipnet_no_cyl_med3.h5";
  const std::string manifest =
      std::string(FINGERSYNTH_SOURCE_DIR) + "/examples/manipnet/manifest.json";
  const std::string cmd = std::string(FINGERSYNTH_INGEST_BIN) + " build --manifest " + manifest +
                          " --out " + db + " --exclude cyl_med3 --quiet --jobs 2";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const std::string take_path =
      std::string(FINGERSYNTH_SOURCE_DIR) + "/examples/manipnet/cyl_med3.take.json";
  const std::vector<Motion> expected = InProcess(db, take_path);
  ServerProcess server(db);
  client::Client c(server.address());
  ASSERT_TRUE(c.WaitUntilServing(60)) << server.Log();
  auto take = LoadTake(take_path);
  ASSERT_TRUE(take.ok());
  pb::SynthesizeResponse r;
  const grpc::Status s = c.SynthesizeStream(RequestFor(*take), &r);
  ASSERT_TRUE(s.ok()) << s.error_message();
  auto got = client::OutputMotions(*take, r);
  ASSERT_TRUE(got.ok());
  ExpectSameMotions(*got, expected);
  EXPECT_EQ(server.Terminate(), 0);
}

TEST(Server, PythonClientRoundTrips) {
  ASSERT_FALSE(DemoDb().empty()) << "run through ctest (fixture demo_db)";
  ServerProcess server(DemoDb());
  ASSERT_TRUE(client::Client(server.address()).WaitUntilServing(60));
  const std::string take_path = DemoTakePath("029_grasp_ball");
  auto take = LoadTake(take_path);
  ASSERT_TRUE(take.ok());
  const std::string dir = TempDir("python");
  // Hand maps as the C++ loader resolved them.
  std::string maps;
  for (const TakeHand& h : take->hands) {
    nlohmann::json j;
    j["wrist"] = h.map.wrist;
    const char* names[] = {"thumb", "index", "middle", "ring", "pinky"};
    for (int f = 0; f < kNumFingers; ++f) j[names[f]] = h.map.fingers[f];
    std::vector<std::string> tips(h.map.tips.begin(), h.map.tips.end());
    bool any = false;
    for (const std::string& t : tips) any = any || !t.empty();
    if (any) j["tips"] = tips;
    const std::string path = dir + "/" + SideName(h.side) + ".json";
    std::ofstream(path) << j.dump();
    maps += std::string(" --hand-map ") + SideName(h.side) + "=" + path;
  }
  const std::string cmd = "PYTHONPATH=" + std::string(FINGERSYNTH_PYTHON_DIR) +
                          " /usr/bin/python3 -m fingersynth_client synthesize --server " +
                          server.address() + " --take " + take_path + maps + " --out " + dir +
                          "/out 2>" + dir + "/py.log";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const std::vector<Motion> expected = InProcess(DemoDb(), take_path);
  for (size_t m = 0; m < take->motions.size(); ++m) {
    const std::string out = dir + "/out/" + take->motions[m].id + ".bvh";
    if (!fsys::exists(out)) continue;
    auto got = ReadBvh(out);
    ASSERT_TRUE(got.ok()) << got.status();
    ASSERT_EQ(got->channels().rows(), expected[m].channels().rows());
    // The Python client writes repr() of every double: the file holds the server's exact values.
    EXPECT_LT((got->channels() - expected[m].channels()).cwiseAbs().maxCoeff(), 1e-9);
  }
  EXPECT_TRUE(fsys::exists(dir + "/out/report.json"));
}

}  // namespace
}  // namespace fingersynth
