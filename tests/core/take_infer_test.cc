// The take inferred from a bare BVH clip (core/take_infer.h): hands found, the unit inferred from
// the hand's length (checked against the units the shared files are documented in, and against
// the same clip rewritten in other units), objects as colliders, and the refusals.
#include "core/take_infer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "core/bvh.h"
#include "core/take.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

std::string TempPath(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("fingersynth_take_infer_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

// The inferred take loads like a hand-written one.
absl::StatusOr<Take> Load(const InferredTake& t) {
  return ParseTake(t.json, t.name + ".take.json", "/");
}

TEST(TakeInfer, ManipNetHandNeedsItsSideAndIsInDecimetres) {
  FS_REQUIRE_DATA("manipnet/mug1/rightHand.bvh");
  InferTakeOptions o;
  o.bvh = testing::DataPath("manipnet/mug1/rightHand.bvh");
  auto refused = InferTake(o);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("--hand-side"), std::string::npos) << refused.status();
  o.hand_side = Side::kRight;
  o.objects.push_back({testing::DataPath("manipnet/meshes/mug1.obj"),
                       testing::DataPath("manipnet/mug1/mug1.bvh"),
                       "mug",
                       {}});
  auto t = InferTake(o);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->unit_scale, 0.1);  // ../shared/data/README.md: decimetres
  EXPECT_EQ(t->name, "rightHand");
  auto take = Load(*t);
  ASSERT_TRUE(take.ok()) << take.status();
  ASSERT_EQ(take->hands.size(), 1u);
  EXPECT_EQ(take->hands[0].side, Side::kRight);
  ASSERT_EQ(take->colliders.size(), 1u);
  EXPECT_EQ(take->colliders[0].class_name, "mug");
  // The same as the hand-written take of the examples: same hand joints, same collider pose.
  auto example = LoadTake(testing::SourcePath("examples/manipnet/mug1.take.json"));
  ASSERT_TRUE(example.ok()) << example.status();
  EXPECT_EQ(take->hands[0].resolved.fingers, example->hands[1].resolved.fingers);
  for (int f : {0, 1000, 3999}) {
    const Iso3 a = take->ColliderPose(0, f), b = example->ColliderPose(0, f);
    EXPECT_LT((a.matrix() - b.matrix()).norm(), 1e-12) << "frame " << f;
  }
}

TEST(TakeInfer, BodyClipsFindBothHandsInCentimetres) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  InferTakeOptions o;
  o.bvh = testing::DataPath("edge/jesse_dance.bvh");
  auto t = InferTake(o);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->unit_scale, 0.01);  // README: centimetres
  auto take = Load(*t);
  ASSERT_TRUE(take.ok()) << take.status();
  ASSERT_EQ(take->hands.size(), 2u);
  EXPECT_EQ(take->hands[0].side, Side::kLeft);
  EXPECT_EQ(take->hands[1].side, Side::kRight);
  EXPECT_TRUE(take->colliders.empty());
}

// The same clip written in metres, millimetres and inches: the rule picks each unit.
TEST(TakeInfer, TheUnitFollowsTheFile) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  for (double unit : {1.0, 0.001, 0.0254, 0.1}) {
    SCOPED_TRACE(unit);
    BvhReadOptions read;
    read.unit_scale = 0.01;  // the file is in centimetres …
    auto clip = ReadBvh(testing::DataPath("edge/jesse_dance.bvh"), read);
    ASSERT_TRUE(clip.ok()) << clip.status();
    clip->set_source_unit_scale(unit);  // … and is written in `unit`
    const std::string path = TempPath("clip.bvh");
    ASSERT_TRUE(WriteBvh(*clip, path).ok());
    InferTakeOptions o;
    o.bvh = path;
    auto t = InferTake(o);
    ASSERT_TRUE(t.ok()) << t.status();
    EXPECT_EQ(t->unit_scale, unit);
    o.unit_scale = 0.5;  // given: used as is
    auto given = InferTake(o);
    ASSERT_TRUE(given.ok());
    EXPECT_EQ(given->unit_scale, 0.5);
  }
}

TEST(TakeInfer, ASkeletonWithoutHandsAndBadObjectsAreRefused) {
  FS_REQUIRE_DATA("manipnet/mug1/mug1.bvh");
  InferTakeOptions o;
  o.bvh = testing::DataPath("manipnet/mug1/mug1.bvh");  // an object track: one root joint
  auto t = InferTake(o);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(t.status().message().find("no hand in this skeleton"), std::string::npos) << t.status();
  o.bvh = testing::DataPath("edge/jesse_dance.bvh");
  o.objects.push_back({testing::DataPath("manipnet/meshes/mug1.obj"), "", "", {}});
  t = InferTake(o);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("--object-class"), std::string::npos) << t.status();
  o.objects[0].class_name = "mug";
  o.unit_scale = -1;
  EXPECT_EQ(InferTake(o).status().code(), absl::StatusCode::kInvalidArgument);
  o.unit_scale.reset();
  o.bvh = TempPath("missing.bvh");
  t = InferTake(o);
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("missing.bvh"), std::string::npos) << t.status();
  // Two objects of the same mesh get distinct names; an object without a track is static.
  o.bvh = testing::DataPath("edge/jesse_dance.bvh");
  o.objects.push_back(o.objects[0]);
  auto two = InferTake(o);
  ASSERT_TRUE(two.ok()) << two.status();
  const nlohmann::json j = nlohmann::json::parse(two->json);
  EXPECT_EQ(j["colliders"][0]["name"], "mug1");
  EXPECT_EQ(j["colliders"][1]["name"], "mug1_2");
  EXPECT_EQ(j["colliders"][0]["pose"]["type"], "static");
}

}  // namespace
}  // namespace fingersynth
