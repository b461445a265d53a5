#include "core/hand_map.h"

#include <gtest/gtest.h>

#include "core/bvh.h"
#include "tests/core/test_skeletons.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

using testing::MakeHandsSkeleton;

TEST(HandMapTest, DetectsManipNetHandWithSideFromCaller) {
  FS_REQUIRE_DATA("manipnet/cup1/rightHand.bvh");
  auto motion = ReadBvh(testing::DataPath("manipnet/cup1/rightHand.bvh"), {.unit_scale = 0.1});
  ASSERT_TRUE(motion.ok()) << motion.status();
  auto maps = DetectHandMaps(motion->skeleton(), Side::kRight);
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 1u);
  EXPECT_EQ((*maps)[0].preset, "manipnet");
  EXPECT_EQ((*maps)[0].fingers[0].size(), 4u);  // CMC_FE, CMC_AA, MCP, IP
  auto resolved = ResolveHandMap((*maps)[0], motion->skeleton());
  ASSERT_TRUE(resolved.ok()) << resolved.status();
  EXPECT_EQ(resolved->FingerJoints().size(), 16u);
  // Without a side, a WRIST skeleton is refused with a message that says why.
  auto no_side = DetectHandMaps(motion->skeleton());
  ASSERT_FALSE(no_side.ok());
  EXPECT_NE(no_side.status().message().find("side"), std::string::npos);
}

TEST(HandMapTest, DetectsPerceptionNeuronHandsOfJesseDance) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  auto motion = ReadBvh(testing::DataPath("edge/jesse_dance.bvh"), {.unit_scale = 0.01});
  ASSERT_TRUE(motion.ok()) << motion.status();
  auto maps = DetectHandMaps(motion->skeleton());
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 2u);
  for (const HandMap& m : *maps) {
    EXPECT_EQ(m.preset, "perception_neuron");
    auto r = ResolveHandMap(m, motion->skeleton());
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->FingerJoints().size(), 15u);
  }
  EXPECT_EQ((*maps)[0].side, Side::kLeft);
  EXPECT_EQ((*maps)[0].fingers[1][0], "LeftHandIndex1");
  EXPECT_EQ((*maps)[1].wrist, "RightHand");
}

TEST(HandMapTest, DetectsMixamoWithPrefixAndTipJoints) {
  const Skeleton sk = MakeHandsSkeleton("mixamorig:", /*tips=*/true);
  auto maps = DetectHandMaps(sk);
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 2u);
  EXPECT_EQ((*maps)[0].preset, "mixamo");
  EXPECT_EQ((*maps)[0].tips[2], "mixamorig:LeftHandMiddle4");
  auto r = ResolveHandMap((*maps)[1], sk);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->tips[1], sk.Find("mixamorig:RightHandIndex4"));
}

TEST(HandMapTest, IncompleteHandListsWhatIsMissing) {
  Skeleton full = MakeHandsSkeleton("", false, false, /*left=*/true, /*right=*/false);
  std::vector<Joint> joints = full.joints();
  for (Joint& j : joints) {
    if (j.name == "LeftHandRing2") j.name = "LeftHandRingMid";
  }
  auto maps = DetectHandMaps(Skeleton(joints));
  ASSERT_FALSE(maps.ok());
  EXPECT_NE(maps.status().message().find("LeftHandRing2"), std::string::npos) << maps.status();
}

TEST(HandMapTest, TwoMatchingPrefixesAreAmbiguous) {
  std::vector<Joint> a = MakeHandsSkeleton("A:", false, false, true, false).joints();
  std::vector<Joint> b = MakeHandsSkeleton("B:", false, false, true, false).joints();
  const int offset = static_cast<int>(a.size());
  for (Joint j : b) {
    if (j.parent >= 0) j.parent += offset;
    a.push_back(j);
  }
  auto maps = DetectHandMaps(Skeleton(a));
  ASSERT_FALSE(maps.ok());
  EXPECT_NE(maps.status().message().find("ambiguous"), std::string::npos) << maps.status();
}

TEST(HandMapTest, NoHandIsNotFound) {
  std::vector<Joint> joints(1);
  joints[0].name = "Root";
  auto maps = DetectHandMaps(Skeleton(joints));
  ASSERT_FALSE(maps.ok());
  EXPECT_TRUE(absl::IsNotFound(maps.status()));
}

TEST(HandMapTest, JsonRoundTripAndResolve) {
  const Skeleton sk = MakeHandsSkeleton("", /*tips=*/true, /*metacarpals=*/true);
  auto detected = DetectHandMap(sk, Side::kLeft);
  ASSERT_TRUE(detected.ok()) << detected.status();
  EXPECT_EQ(detected->preset, "perception_neuron");
  auto parsed = ParseHandMapJson(HandMapToJson(*detected), "round_trip.json");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->wrist, detected->wrist);
  EXPECT_EQ(parsed->fingers, detected->fingers);
  EXPECT_EQ(parsed->tips, detected->tips);
  EXPECT_TRUE(ResolveHandMap(*parsed, sk).ok());
}

TEST(HandMapTest, JsonErrorsNameTheField) {
  struct Case {
    const char* json;
    const char* expect;
  } cases[] = {
      {"not json", "not valid JSON"},
      {"[]", "JSON object"},
      {R"({"wrist": "W", "fingers": {}})", "side"},
      {R"({"side": "up", "wrist": "W", "fingers": {}})", "side"},
      {R"({"side": "left", "fingers": {}})", "wrist"},
      {R"({"side": "left", "wrist": "W", "fingers": {"thumb": ["a", "b"]}})",
       "missing fingers: index, middle, ring, pinky"},
      {R"({"side": "left", "wrist": "W", "fingers": {"toe": ["a"]}})", "fingers.toe"},
      {R"({"side": "left", "wrist": "W", "fingers": {"thumb": [1, 2]}})", "fingers.thumb[0]"},
      {R"({"side": "left", "wrist": "W", "fingerz": {}})", "fingerz"},
  };
  for (const Case& c : cases) {
    auto m = ParseHandMapJson(c.json, "map.json");
    ASSERT_FALSE(m.ok()) << c.json;
    EXPECT_NE(m.status().message().find(c.expect), std::string::npos)
        << c.json << " → " << m.status();
    EXPECT_NE(m.status().message().find("map.json"), std::string::npos);
  }
}

TEST(HandMapTest, ResolveRefusesBrokenChains) {
  const Skeleton sk = MakeHandsSkeleton();
  HandMap m = *DetectHandMap(sk, Side::kLeft);
  std::swap(m.fingers[1][1], m.fingers[1][2]);  // not parent-linked any more
  auto r = ResolveHandMap(m, sk);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("index"), std::string::npos) << r.status();
  m = *DetectHandMap(sk, Side::kLeft);
  m.fingers[2] = {"LeftHandMiddle1"};
  EXPECT_FALSE(ResolveHandMap(m, sk).ok());
  m = *DetectHandMap(sk, Side::kLeft);
  m.fingers[3] = m.fingers[4];
  r = ResolveHandMap(m, sk);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("twice"), std::string::npos) << r.status();
  m = *DetectHandMap(sk, Side::kLeft);
  m.wrist = "RightHand";
  r = ResolveHandMap(m, sk);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("below the wrist"), std::string::npos) << r.status();
}

}  // namespace
}  // namespace fingersynth
