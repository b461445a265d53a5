#include "core/take.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "tests/test_data.h"

namespace fingersynth {
namespace {

std::string Example(const std::string& rel) { return testing::SourcePath("examples/" + rel); }

TEST(TakeTest, LoadsManipNetCup1) {
  FS_REQUIRE_DATA("manipnet/cup1/cup1.bvh");
  MeshCache cache;
  auto take = LoadTake(Example("manipnet/cup1.take.json"), {.mesh_cache = &cache});
  ASSERT_TRUE(take.ok()) << take.status();
  EXPECT_EQ(take->name, "cup1");
  EXPECT_EQ(take->num_frames(), 4000);
  EXPECT_NEAR(take->frame_time(), 1.0 / 120, 1e-6);
  ASSERT_EQ(take->hands.size(), 2u);
  EXPECT_EQ(take->hands[0].side, Side::kLeft);
  EXPECT_EQ(take->hands[0].map.preset, "manipnet");
  ASSERT_EQ(take->colliders.size(), 1u);
  const Collider& cup = take->colliders[0];
  EXPECT_EQ(cup.class_name, "cup");
  EXPECT_FALSE(cup.geometry->closed());  // cup1.obj has a small hole
  EXPECT_EQ(cache.size(), 1u);
  // The collider pose is the track's root transform; the track is in decimetres, so metres here.
  const Iso3 pose = take->ColliderPose(0, 0);
  EXPECT_NEAR(pose.translation().x(), 0.1137328, 1e-6);
  EXPECT_NEAR(pose.translation().y(), 0.3518722, 1e-6);
  // Both hands are within reach of the cup at some frame (the take is about handling it).
  for (const TakeHand& h : take->hands) {
    double best = 1e9;
    for (int t = 0; t < take->num_frames(); t += 10) {
      const Vec3 wrist = take->motion_of(h).GlobalTransform(t, h.resolved.wrist).translation();
      best = std::min(
          best,
          (take->ColliderPose(0, t).inverse() * wrist - cup.geometry->bounds().center()).norm());
    }
    EXPECT_LT(best, 0.25);
  }
}

TEST(TakeTest, EveryManipNetExampleLoads) {
  FS_REQUIRE_DATA("manipnet/cyl_med3/cyl_med.bvh");
  MeshCache cache;
  for (const char* name : {"cup1", "mug1", "cube_med2", "cyl_med3"}) {
    auto take =
        LoadTake(Example(std::string("manipnet/") + name + ".take.json"), {.mesh_cache = &cache});
    ASSERT_TRUE(take.ok()) << take.status();
    EXPECT_GE(take->num_frames(), 4000) << name;
  }
}

class TakeErrorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("fs_take_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
    Write("hand.bvh", HandBvh(10));
    Write("short.bvh", HandBvh(9));
    Write("track.bvh", TrackBvh(10));
    Write("box.obj",
          "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
          "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n");
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  void Write(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
  }
  static std::string HandBvh(int frames) {
    std::string s =
        "HIERARCHY\nROOT WRIST\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
        "Yrotation Xrotation Zrotation\n";
    auto chain = [&](const std::vector<std::string>& names, double y) {
      std::string out;
      for (size_t i = 0; i < names.size(); ++i) {
        out += "JOINT " + names[i] + "\n{\nOFFSET " +
               (i == 0 ? "-1 " + std::to_string(y) + " 0" : "-0.3 0 0") +
               "\nCHANNELS 3 Yrotation Xrotation Zrotation\n";
      }
      out += "End Site\n{\nOFFSET 0 0 0\n}\n";
      for (size_t i = 0; i < names.size(); ++i) out += "}\n";
      return out;
    };
    s += chain({"THUMB_CMC_FE", "THUMB_CMC_AA", "THUMB_MCP_FE", "THUMB_IP_FE"}, 0.5);
    s += chain({"INDEX_MCP", "INDEX_PIP_FE", "INDEX_DIP_FE"}, 0.25);
    s += chain({"MIDDLE_MCP", "MIDDLE_PIP_FE", "MIDDLE_DIP_FE"}, 0.0);
    s += chain({"RING_MCP", "RING_PIP_FE", "RING_DIP_FE"}, -0.2);
    s += chain({"PINKY_MCP", "PINKY_PIP_FE", "PINKY_DIP_FE"}, -0.4);
    s += "}\nMOTION\nFrames: " + std::to_string(frames) + "\nFrame Time: 0.008333333\n";
    for (int t = 0; t < frames; ++t) {
      for (int c = 0; c < 6 + 16 * 3; ++c) s += "0 ";
      s += "\n";
    }
    return s;
  }
  static std::string TrackBvh(int frames) {
    std::string s =
        "HIERARCHY\nROOT obj\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Yrotation "
        "Xrotation Zrotation\nEnd Site\n{\nOFFSET 0 0 0\n}\n}\nMOTION\nFrames: " +
        std::to_string(frames) + "\nFrame Time: 0.008333333\n";
    for (int t = 0; t < frames; ++t) s += "0 0 " + std::to_string(0.01 * t) + " 0 0 0\n";
    return s;
  }
  absl::Status Load(const std::string& json) {
    Write("take.json", json);
    return LoadTake((dir_ / "take.json").string()).status();
  }
  std::filesystem::path dir_;
};

TEST_F(TakeErrorTest, ValidMinimalTakeLoads) {
  EXPECT_TRUE(Load(R"({"motions": [{"id": "r", "file": "hand.bvh"}], "hands": [{"side": "right"}],
                       "colliders": [{"class": "box", "mesh": "box.obj", "pose": {"type": "track", "file": "track.bvh"}}]})")
                  .ok());
}

TEST_F(TakeErrorTest, AnalyticShapesLoad) {
  Write("take.json", R"({"motions": [{"id": "r", "file": "hand.bvh"}], "hands": [{"side": "right"}],
      "colliders": [{"name": "ball", "class": "ball", "shape": {"type": "sphere", "radius": 0.04},
                     "pose": {"type": "static", "translation": [0, 0, 1]}},
                    {"class": "bar", "shape": {"type": "capsule", "radius": 0.02, "length": 0.3},
                     "pose": {"type": "track", "file": "track.bvh"}},
                    {"class": "box", "mesh": "box.obj", "pose": {"type": "static"}}]})");
  auto take = LoadTake((dir_ / "take.json").string());
  ASSERT_TRUE(take.ok()) << take.status();
  ASSERT_EQ(take->colliders.size(), 3u);
  const Collider& ball = take->colliders[0];
  EXPECT_EQ(ball.geometry->kind(), "sphere");
  EXPECT_TRUE(ball.mesh_path.empty());
  EXPECT_NEAR(ball.geometry->SignedDistance(Vec3(0.1, 0, 0)), 0.06, 1e-15);
  EXPECT_TRUE(ball.geometry->Inside(Vec3(0, 0.039, 0)));
  EXPECT_NEAR(take->ColliderPose(0, 0).translation().z(), 1.0, 1e-15);
  const Collider& bar = take->colliders[1];
  EXPECT_EQ(bar.name, "bar");
  EXPECT_EQ(bar.geometry->kind(), "capsule");
  // The axis runs along z from -0.15 to 0.15: 0.1 above the top end is 0.08 outside.
  EXPECT_NEAR(bar.geometry->SignedDistance(Vec3(0, 0, 0.25)), 0.08, 1e-15);
  EXPECT_NEAR(bar.geometry->SignedDistance(Vec3(0.05, 0, 0.1)), 0.03, 1e-15);
  EXPECT_EQ(take->colliders[2].geometry->kind(), "mesh");
}

TEST_F(TakeErrorTest, ErrorsNameFileAndField) {
  struct Case {
    const char* json;
    const char* expect;
  } cases[] = {
      {"{", "not valid JSON"},
      {"{\n  \"motions\": [,]\n}", "take.json:2:"},
      {R"({"motions": []})", "motions"},
      {R"({"motions": [{"id": "r"}]})", "motions[0].file"},
      {R"({"motions": [{"id": "r", "file": "missing.bvh"}]})", "missing.bvh"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh", "unit_scale": -1}]})",
       "motions[0].unit_scale"},
      {R"({"unit_scale": 1e300, "motions": [{"id": "r", "file": "hand.bvh"}]})",
       "unit_scale: must be a number in [1e-06, 1000]"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh", "unit_scale": 1e-9}]})",
       "motions[0].unit_scale: must be a number in [1e-06, 1000]"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "hands": [{"side": "middle"}]})",
       "hands[0].side"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "hands": [{"side": "left", "motion": "x"}]})",
       "hands[0].motion"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "bogus": 1})", "bogus"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}, {"id": "s", "file": "short.bvh"}]})",
       "frames"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "box", "mesh": "box.obj", "pose": {"type": "orbit"}}]})",
       "colliders[0].pose.type"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "box", "mesh": "nope.obj", "pose": {"type": "static"}}]})",
       "colliders[0].mesh"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "box", "mesh": "box.obj", "pose": {"type": "joint", "joint": "Head"}}]})",
       "colliders[0].pose.joint"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "box", "mesh": "box.obj", "pose": {"type": "static", "rotation_wxyz": [0, 0, 0, 0]}}]})",
       "rotation_wxyz"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "box", "mesh": "box.obj", "pose": {"type": "track", "file": "short.bvh"}}]})",
       "frames"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "box", "pose": {"type": "static"}}]})",
       "colliders[0]: needs exactly one of mesh"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "box", "mesh": "box.obj", "shape": {"type": "sphere", "radius": 1}, "pose": {"type": "static"}}]})",
       "colliders[0]: needs exactly one of mesh"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": {"type": "cube", "radius": 1}, "pose": {"type": "static"}}]})",
       "colliders[0].shape.type"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": {"type": "sphere", "radius": -0.1}, "pose": {"type": "static"}}]})",
       "colliders[0].shape: sphere radius must be finite and > 0"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": {"type": "sphere", "radius": "big"}, "pose": {"type": "static"}}]})",
       "colliders[0].shape.radius"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": {"type": "capsule", "radius": 0.1}, "pose": {"type": "static"}}]})",
       "colliders[0].shape.length"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": {"type": "capsule", "radius": 0.1, "length": -1}, "pose": {"type": "static"}}]})",
       "colliders[0].shape: capsule length"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": {"type": "sphere", "radius": 0.1, "length": 1}, "pose": {"type": "static"}}]})",
       "colliders[0].shape.length"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": {"type": "sphere", "radius": 0.1}, "unit_scale": 0.1, "pose": {"type": "static"}}]})",
       "colliders[0].unit_scale"},
      {R"({"motions": [{"id": "r", "file": "hand.bvh"}], "colliders": [{"class": "b", "shape": "sphere", "pose": {"type": "static"}}]})",
       "colliders[0].shape"},
  };
  for (const Case& c : cases) {
    const absl::Status s = Load(c.json);
    ASSERT_FALSE(s.ok()) << c.json;
    EXPECT_NE(s.message().find(c.expect), std::string::npos) << c.json << "\n → " << s;
    EXPECT_NE(s.message().find("take.json"), std::string::npos) << s;
  }
}

}  // namespace
}  // namespace fingersynth
