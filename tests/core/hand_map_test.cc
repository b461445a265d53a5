#include "core/hand_map.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>

#include "absl/strings/str_cat.h"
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

TEST(HandMapTest, MisnamedJointFallsBackToStructureAndSaysWhy) {
  Skeleton full = MakeHandsSkeleton("", false, false, /*left=*/true, /*right=*/false);
  std::vector<Joint> joints = full.joints();
  for (Joint& j : joints) {
    if (j.name == "LeftHandRing2") j.name = "LeftHandRingMid";
  }
  auto maps = DetectHandMaps(Skeleton(joints));
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 1u);
  const HandMap& m = (*maps)[0];
  EXPECT_EQ(m.preset, "structural");
  EXPECT_EQ(m.side, Side::kLeft);
  EXPECT_EQ(m.fingers[3],
            (std::vector<std::string>{"LeftHandRing1", "LeftHandRingMid", "LeftHandRing3"}));
  // Why no preset took it: the incomplete HumanIK match is named with what it lacks.
  EXPECT_NE(m.detection.find("humanik (wrist LeftHand) lacks LeftHandRing2"), std::string::npos)
      << m.detection;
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
  EXPECT_FALSE(parsed->mirrored.has_value());
  EXPECT_TRUE(ResolveHandMap(*parsed, sk).ok());
  // An explicit mirrored flag survives the round trip and reaches the resolved hand's geometry.
  HandMap mirrored = *detected;
  mirrored.mirrored = true;
  auto again = ParseHandMapJson(HandMapToJson(mirrored), "mirrored.json");
  ASSERT_TRUE(again.ok()) << again.status();
  ASSERT_TRUE(again->mirrored.has_value());
  EXPECT_TRUE(*again->mirrored);
  auto resolved = ResolveHandMap(*again, sk);
  ASSERT_TRUE(resolved.ok());
  EXPECT_EQ(resolved->side, Side::kLeft);
  EXPECT_EQ(resolved->geometric_side(), Side::kRight);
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
      {R"({"side": "left", "wrist": "W", "fingers": {}, "mirrored": "yes"})", "mirrored"},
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

// ---------------------------------------------------------------------------------------------
// Rigs with other naming conventions, built in the rest pose of a T-pose body (metres, +Y up, the
// body facing +Z, its left at +X): fingers along ±X, palms down, thumbs forward.

class RigBuilder {
 public:
  int Add(const std::string& name, int parent, const Vec3& offset) {
    Joint j;
    j.name = name;
    j.parent = parent;
    j.offset = offset;
    if (parent < 0) {
      j.channels = {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition};
    }
    j.channels.insert(j.channels.end(),
                      {ChannelType::kZrotation, ChannelType::kXrotation, ChannelType::kYrotation});
    joints_.push_back(j);
    return static_cast<int>(joints_.size()) - 1;
  }
  void EndSite(int j, const Vec3& offset) { joints_[j].end_site = offset; }
  Skeleton Build() const { return Skeleton(joints_); }
  const Joint& joint(int j) const { return joints_[j]; }

 private:
  std::vector<Joint> joints_;
};

// How one hand's joints are named: "" leaves a palm or tip joint out.
struct HandNaming {
  std::string wrist;
  std::function<std::string(int finger, int k)> joint;  // k = 0, 1, 2: base to last
  std::function<std::string(int finger)> metacarpal = [](int) { return std::string(); };
  std::function<std::string(int finger)> tip = [](int) { return std::string(); };
  // Palm joints shared by two fingers (Genesis 3: carpal 1 for index and middle, 2 for ring and
  // pinky): the name of finger f's shared palm joint, or "".
  std::function<std::string(int finger)> shared_palm = [](int) { return std::string(); };
  int links = 3;  // chain joints per finger (Biped may have 2)
};

// Realistic adult hand, left side (mirror x for the right): bases from the wrist, then bones.
const Vec3 kBase[5] = {{0.026, -0.012, 0.030},
                       {0.094, 0.002, 0.025},
                       {0.097, 0.004, 0.004},
                       {0.090, 0.002, -0.016},
                       {0.080, -0.002, -0.034}};
const double kBones[5][3] = {{0.040, 0.032, 0.026},
                             {0.045, 0.026, 0.020},
                             {0.050, 0.030, 0.022},
                             {0.046, 0.028, 0.021},
                             {0.036, 0.021, 0.018}};

// Adds a hand below `parent` (the forearm); fingers are written in `file_order`. Returns the wrist.
int AddHand(RigBuilder& b, int parent, const Vec3& wrist_offset, double mx, const HandNaming& n,
            std::array<int, 5> file_order = {0, 1, 2, 3, 4}, double scale = 1.0) {
  const int wrist = b.Add(n.wrist, parent, wrist_offset);
  std::map<std::string, int> shared;
  for (int f : file_order) {
    Vec3 base = kBase[f] * scale;
    base.x() *= mx;
    int at = wrist;
    Vec3 from_at = base;  // offset of the finger base from `at`
    const std::string sp = n.shared_palm(f);
    if (!sp.empty()) {
      // A palm joint between two fingers' bases, a third of the way from the wrist.
      const int other = f <= 2 ? (f == 1 ? 2 : 1) : (f == 3 ? 4 : 3);
      Vec3 other_base = kBase[other] * scale;
      other_base.x() *= mx;
      const Vec3 at_pos = (base + other_base) / 2 * 0.35;
      if (!shared.count(sp)) shared[sp] = b.Add(sp, wrist, at_pos);
      at = shared[sp];
      from_at = base - at_pos;
    }
    const std::string mc = n.metacarpal(f);
    if (!mc.empty()) {
      at = b.Add(mc, at, from_at * 0.3);
      from_at *= 0.7;
    }
    const Vec3 dir = f == 0 ? Vec3(mx * 0.7, -0.15, 0.7).normalized() : Vec3(mx, 0, 0);
    int j = b.Add(n.joint(f, 0), at, from_at);
    for (int k = 1; k < n.links; ++k) j = b.Add(n.joint(f, k), j, dir * kBones[f][k - 1] * scale);
    const Vec3 last = dir * kBones[f][n.links - 1] * scale;
    const std::string t = n.tip(f);
    if (t.empty()) {
      b.EndSite(j, last);
    } else {
      b.EndSite(b.Add(t, j, last), dir * 0.004 * scale);
    }
  }
  return wrist;
}

// Body joint names: part ("hips", "spine", "chest", "neck", "head", "shoulder", "arm", "forearm",
// "upleg", "leg", "foot", "toe") and side ("" for the trunk, else "left" / "right").
using BodyNaming = std::function<std::string(const std::string& part, const std::string& side)>;

std::string PlainBody(const std::string& part, const std::string& side) {
  return side.empty() ? part : side + "_" + part;
}

// A T-pose body with the two hands; `left_hand_at` receives the wrist of the +X hand.
Skeleton MakeBody(const BodyNaming& body, const HandNaming& left, const HandNaming& right,
                  std::array<int, 5> order = {0, 1, 2, 3, 4}, int* left_hand_at = nullptr) {
  RigBuilder b;
  const int hips = b.Add(body("hips", ""), -1, Vec3(0, 1.0, 0));
  int j = b.Add(body("spine", ""), hips, Vec3(0, 0.12, 0));
  const int chest = b.Add(body("chest", ""), j, Vec3(0, 0.22, 0));
  j = b.Add(body("neck", ""), chest, Vec3(0, 0.18, 0));
  b.EndSite(b.Add(body("head", ""), j, Vec3(0, 0.10, 0.01)), Vec3(0, 0.18, 0));
  for (int s = 0; s < 2; ++s) {
    const std::string side = s == 0 ? "left" : "right";
    const double mx = s == 0 ? 1 : -1;
    j = b.Add(body("shoulder", side), chest, Vec3(mx * 0.04, 0.14, 0));
    j = b.Add(body("arm", side), j, Vec3(mx * 0.13, 0, 0));
    j = b.Add(body("forearm", side), j, Vec3(mx * 0.28, 0, 0));
    const int w = AddHand(b, j, Vec3(mx * 0.26, 0, 0), mx, s == 0 ? left : right, order);
    if (s == 0 && left_hand_at) *left_hand_at = w;
  }
  for (int s = 0; s < 2; ++s) {
    const std::string side = s == 0 ? "left" : "right";
    const double mx = s == 0 ? 1 : -1;
    j = b.Add(body("upleg", side), hips, Vec3(mx * 0.09, -0.06, 0));
    j = b.Add(body("leg", side), j, Vec3(0, -0.42, 0));
    j = b.Add(body("foot", side), j, Vec3(0, -0.40, 0));
    b.EndSite(b.Add(body("toe", side), j, Vec3(0, -0.05, 0.12)), Vec3(0, 0, 0.06));
  }
  return b.Build();
}

struct PresetCase {
  const char* preset;
  std::function<HandNaming(Side)> naming;
  BodyNaming body = PlainBody;
};

std::vector<PresetCase> PresetCases() {
  std::vector<PresetCase> cases;
  const auto lr = [](Side s, const char* l, const char* r) {
    return std::string(s == Side::kLeft ? l : r);
  };
  // UE4 mannequin: hand_l, thumb_01_l, ...; with a namespace prefix from an FBX round trip.
  cases.push_back({"ue4_mannequin", [=](Side s) {
                     HandNaming n;
                     const std::string x = lr(s, "l", "r");
                     n.wrist = "Armature|hand_" + x;
                     n.joint = [=](int f, int k) {
                       static const char* w[] = {"thumb", "index", "middle", "ring", "pinky"};
                       return absl::StrCat("Armature|", w[f], "_0", k + 1, "_", x);
                     };
                     return n;
                   }});
  // UE5 mannequin: metacarpals for the four fingers, leaf tips.
  cases.push_back({"ue5_mannequin", [=](Side s) {
                     HandNaming n;
                     const std::string x = lr(s, "l", "r");
                     static const char* w[] = {"thumb", "index", "middle", "ring", "pinky"};
                     n.wrist = "hand_" + x;
                     n.joint = [=](int f, int k) {
                       return absl::StrCat(w[f], "_0", k + 1, "_", x);
                     };
                     n.metacarpal = [=](int f) {
                       return f == 0 ? std::string() : absl::StrCat(w[f], "_metacarpal_", x);
                     };
                     n.tip = [=](int f) { return absl::StrCat(w[f], "_04_leaf_", x); };
                     return n;
                   }});
  // Rokoko's Finger1..5 skeleton: thumb = Finger1 (its metacarpal is its CMC), metacarpals and
  // tips for the others.
  cases.push_back({"rokoko", [=](Side s) {
                     HandNaming n;
                     const std::string S = lr(s, "Left", "Right");
                     n.wrist = S + "Hand";
                     n.joint = [=](int f, int k) {
                       static const char* thumb[] = {"Metacarpal", "Proximal", "Distal"};
                       static const char* other[] = {"Proximal", "Medial", "Distal"};
                       return absl::StrCat(S, "Finger", f + 1, f == 0 ? thumb[k] : other[k]);
                     };
                     n.metacarpal = [=](int f) {
                       return f == 0 ? std::string()
                                     : absl::StrCat(S, "Finger", f + 1, "Metacarpal");
                     };
                     n.tip = [=](int f) { return absl::StrCat(S, "Finger", f + 1, "Tip"); };
                     return n;
                   }});
  // Unity humanoid (HumanTrait names, with spaces), prefixed.
  cases.push_back({"unity_humanoid", [=](Side s) {
                     HandNaming n;
                     const std::string S = lr(s, "Left", "Right");
                     n.wrist = "Character1_" + S + "Hand";
                     n.joint = [=](int f, int k) {
                       static const char* w[] = {"Thumb", "Index", "Middle", "Ring", "Little"};
                       static const char* p[] = {"Proximal", "Intermediate", "Distal"};
                       return absl::StrCat("Character1_", S, " ", w[f], " ", p[k]);
                     };
                     return n;
                   }});
  // Unity HumanBodyBones names (no spaces).
  cases.push_back({"unity_humanoid", [=](Side s) {
                     HandNaming n;
                     const std::string S = lr(s, "Left", "Right");
                     n.wrist = S + "Hand";
                     n.joint = [=](int f, int k) {
                       static const char* w[] = {"Thumb", "Index", "Middle", "Ring", "Little"};
                       static const char* p[] = {"Proximal", "Intermediate", "Distal"};
                       return absl::StrCat(S, w[f], p[k]);
                     };
                     return n;
                   }});
  // VRM 1.0.
  cases.push_back({"vrm", [=](Side s) {
                     HandNaming n;
                     const std::string S = lr(s, "left", "right");
                     n.wrist = S + "Hand";
                     n.joint = [=](int f, int k) {
                       static const char* w[] = {"Thumb", "Index", "Middle", "Ring", "Little"};
                       static const char* thumb[] = {"Metacarpal", "Proximal", "Distal"};
                       static const char* p[] = {"Proximal", "Intermediate", "Distal"};
                       return absl::StrCat(S, w[f], f == 0 ? thumb[k] : p[k]);
                     };
                     return n;
                   }});
  // 3ds Max Biped, Nub tips.
  cases.push_back(
      {"biped",
       [=](Side s) {
         HandNaming n;
         const std::string L = lr(s, "L", "R");
         n.wrist = "Bip01 " + L + " Hand";
         n.joint = [=](int f, int k) {
           return absl::StrCat("Bip01 ", L, " Finger", f, k == 0 ? "" : absl::StrCat(k));
         };
         n.tip = [=](int f) { return absl::StrCat("Bip01 ", L, " Finger", f, "Nub"); };
         return n;
       },
       [](const std::string& part, const std::string& side) {
         return side.empty() ? "Bip01 " + part
                             : absl::StrCat("Bip01 ", side == "left" ? "L " : "R ", part);
       }});
  // Biped of Max 2010 and later (Bip001), underscores, two links per finger.
  cases.push_back({"biped", [=](Side s) {
                     HandNaming n;
                     const std::string L = lr(s, "L", "R");
                     n.wrist = "Bip001_" + L + "_Hand";
                     n.links = 2;
                     n.joint = [=](int f, int k) {
                       return absl::StrCat("Bip001_", L, "_Finger", f,
                                           k == 0 ? "" : absl::StrCat(k));
                     };
                     return n;
                   }});
  // Daz Genesis 8: one carpal per finger.
  cases.push_back({"daz_genesis", [=](Side s) {
                     HandNaming n;
                     const std::string x = lr(s, "l", "r");
                     static const char* w[] = {"Thumb", "Index", "Mid", "Ring", "Pinky"};
                     n.wrist = x + "Hand";
                     n.joint = [=](int f, int k) { return absl::StrCat(x, w[f], k + 1); };
                     n.metacarpal = [=](int f) {
                       return f == 0 ? std::string() : absl::StrCat(x, "Carpal", f);
                     };
                     return n;
                   }});
  // Daz Genesis 3: two carpals, each shared by two fingers.
  cases.push_back({"daz_genesis", [=](Side s) {
                     HandNaming n;
                     const std::string x = lr(s, "l", "r");
                     static const char* w[] = {"Thumb", "Index", "Mid", "Ring", "Pinky"};
                     n.wrist = x + "Hand";
                     n.joint = [=](int f, int k) { return absl::StrCat(x, w[f], k + 1); };
                     n.shared_palm = [=](int f) {
                       return f == 0 ? std::string() : absl::StrCat(x, "Carpal", f <= 2 ? 1 : 2);
                     };
                     return n;
                   }});
  // Blender Rigify deform bones with palm bones.
  cases.push_back({"rigify",
                   [=](Side s) {
                     HandNaming n;
                     const std::string L = lr(s, "L", "R");
                     static const char* w[] = {"thumb", "f_index", "f_middle", "f_ring", "f_pinky"};
                     n.wrist = "DEF-hand." + L;
                     n.joint = [=](int f, int k) {
                       return absl::StrCat("DEF-", w[f], ".0", k + 1, ".", L);
                     };
                     n.metacarpal = [=](int f) {
                       return f == 0 ? std::string() : absl::StrCat("DEF-palm.0", f, ".", L);
                     };
                     return n;
                   },
                   [](const std::string& part, const std::string& side) {
                     return side.empty() ? "DEF-" + part
                                         : absl::StrCat("DEF-", part, side == "left" ? ".L" : ".R");
                   }});
  // SEG-style numbered fingers under <S>Wrist.
  cases.push_back({"seg", [=](Side s) {
                     HandNaming n;
                     const std::string S = lr(s, "Left", "Right");
                     n.wrist = S + "Wrist";
                     n.joint = [=](int f, int k) {
                       return absl::StrCat(S, "Finger", f, k == 0 ? "" : absl::StrCat(k));
                     };
                     return n;
                   }});
  // The same with the base numbered N0 under <S>Hand, prefixed.
  cases.push_back({"seg", [=](Side s) {
                     HandNaming n;
                     const std::string S = lr(s, "Left", "Right");
                     n.wrist = "mixamorig:" + S + "Hand";
                     n.joint = [=](int f, int k) {
                       return absl::StrCat("mixamorig:", S, "Finger", f, k);
                     };
                     return n;
                   }});
  return cases;
}

TEST(HandMapTest, DetectsEveryPresetAndTheStructuralRuleAgrees) {
  for (const PresetCase& c : PresetCases()) {
    const HandNaming left = c.naming(Side::kLeft), right = c.naming(Side::kRight);
    const Skeleton sk = MakeBody(c.body, left, right);
    SCOPED_TRACE(left.wrist);
    auto maps = DetectHandMaps(sk);
    ASSERT_TRUE(maps.ok()) << maps.status();
    ASSERT_EQ(maps->size(), 2u);
    for (int s = 0; s < 2; ++s) {
      const HandMap& m = (*maps)[s];
      const HandNaming& n = s == 0 ? left : right;
      EXPECT_EQ(m.preset, c.preset);
      EXPECT_EQ(m.side, s == 0 ? Side::kLeft : Side::kRight);
      EXPECT_EQ(m.wrist, n.wrist);
      for (int f = 0; f < kNumFingers; ++f) {
        std::vector<std::string> expect;
        for (int k = 0; k < n.links; ++k) expect.push_back(n.joint(f, k));
        EXPECT_EQ(m.fingers[f], expect) << FingerName(f);
        EXPECT_EQ(m.tips[f], n.tip(f)) << FingerName(f);
      }
      EXPECT_NE(m.detection.find(c.preset), std::string::npos) << m.detection;
      auto r = ResolveHandMap(m, sk);
      ASSERT_TRUE(r.ok()) << r.status();
    }
    // Independent truth: the structural rule, blind to the names' meaning, finds the same chains.
    const StructuralSearch st = FindHandsByStructure(sk);
    ASSERT_EQ(st.hands.size(), 2u) << st.summary;
    for (const StructuralHand& h : st.hands) {
      ASSERT_TRUE(h.side.has_value()) << h.evidence;
      const HandMap& preset = (*maps)[*h.side == Side::kLeft ? 0 : 1];
      EXPECT_EQ(h.map.wrist, preset.wrist);
      EXPECT_EQ(h.map.fingers, preset.fingers) << h.evidence;
      EXPECT_EQ(h.map.tips, preset.tips) << h.evidence;
    }
  }
}

// Made-up names that carry no side, the fingers written in a shuffled order.
HandNaming Meaningless(const std::string& hand) {
  HandNaming n;
  n.wrist = hand;
  n.joint = [=](int f, int k) { return absl::StrCat(hand, "_q", (f * 7 + 3) % 5, "_", k); };
  return n;
}

std::string CounterBody(const std::string& part, const std::string& side) {
  return "b_" + std::to_string(std::hash<std::string>{}(part + side) % 100000);
}

TEST(HandMapTest, StructuralRuleOrdersByGeometryAndTakesTheSideFromTheBody) {
  int left_wrist = -1;
  // Ring, thumb, pinky, index, middle in the file: the order must come from the geometry.
  const Skeleton sk =
      MakeBody(CounterBody, Meaningless("p"), Meaningless("k"), {3, 0, 4, 1, 2}, &left_wrist);
  auto maps = DetectHandMaps(sk);
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 2u);
  for (int s = 0; s < 2; ++s) {
    const HandMap& m = (*maps)[s];
    const std::string hand = s == 0 ? "p" : "k";
    EXPECT_EQ(m.preset, "structural");
    EXPECT_EQ(m.wrist, hand) << "the +X hand is the left one";
    for (int f = 0; f < kNumFingers; ++f) {
      EXPECT_EQ(m.fingers[f], (std::vector<std::string>{Meaningless(hand).joint(f, 0),
                                                        Meaningless(hand).joint(f, 1),
                                                        Meaningless(hand).joint(f, 2)}))
          << FingerName(f);
    }
    EXPECT_NE(m.detection.find("by position"), std::string::npos) << m.detection;
    EXPECT_TRUE(ResolveHandMap(m, sk).ok());
  }
  EXPECT_EQ(sk.Find("p"), left_wrist);
  // FindHands says the same, with the rule.
  const auto both = FindHands(sk);
  EXPECT_EQ(both[0].outcome, HandSearchOutcome::kFound);
  EXPECT_EQ(both[0].rule, "structural");
  EXPECT_EQ(both[1].map.wrist, "k");
}

TEST(HandMapTest, StructuralRuleTakesTheSideFromNamesItDoesNotKnow) {
  // Names of no preset ("finger_index_1_l"), and the hands swapped in position: the names win.
  const auto naming = [](const std::string& x) {
    HandNaming n;
    n.wrist = "wrist_" + x;
    n.joint = [=](int f, int k) {
      static const char* w[] = {"thumb", "index", "middle", "ring", "little"};
      return absl::StrCat("finger_", w[f], "_", k + 1, "_", x);
    };
    return n;
  };
  const Skeleton sk = MakeBody(CounterBody, naming("r"), naming("l"));  // "r" hand at +X
  auto maps = DetectHandMaps(sk);
  ASSERT_TRUE(maps.ok()) << maps.status();
  ASSERT_EQ(maps->size(), 2u);
  EXPECT_EQ((*maps)[0].wrist, "wrist_l");
  EXPECT_EQ((*maps)[0].fingers[1][0], "finger_index_1_l");
  EXPECT_EQ((*maps)[1].fingers[4][2], "finger_little_3_r");
  EXPECT_NE((*maps)[0].detection.find("by its names"), std::string::npos) << (*maps)[0].detection;
}

TEST(HandMapTest, StructuralRuleSkipsPalmJointsHelpersAndTips) {
  // Metacarpals in the runs, a palm joint shared by two fingers, tip joints, a helper leaf on a
  // finger and a one-joint prop under the wrist.
  RigBuilder b;
  const int root = b.Add("n0", -1, Vec3(0, 1, 0));
  HandNaming n;
  n.wrist = "w";
  n.joint = [](int f, int k) { return absl::StrCat("c", f, k); };
  n.metacarpal = [](int f) { return f == 1 || f == 2 ? absl::StrCat("m", f) : std::string(); };
  n.shared_palm = [](int f) { return f >= 3 ? std::string("sp") : std::string(); };
  n.tip = [](int f) { return absl::StrCat("t", f); };
  const int w = AddHand(b, root, Vec3(0.5, 0.4, 0), 1, n, {4, 2, 0, 3, 1});
  b.EndSite(b.Add("prop", w, Vec3(0.05, -0.05, 0)), Vec3(0.02, 0, 0));
  // A nail helper: a leaf beside the next joint of the middle finger (parents precede children).
  b.Add("nail", b.Build().Find("c21"), Vec3(0, 0.004, 0.002));
  const Skeleton sk = b.Build();
  auto m = DetectHandMap(sk, Side::kLeft);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->preset, "structural");
  for (int f = 0; f < kNumFingers; ++f) {
    EXPECT_EQ(m->fingers[f],
              (std::vector<std::string>{absl::StrCat("c", f, 0), absl::StrCat("c", f, 1),
                                        absl::StrCat("c", f, 2)}))
        << FingerName(f);
    EXPECT_EQ(m->tips[f], absl::StrCat("t", f));
  }
  // A one-hand file without a body: the side came from the caller.
  EXPECT_NE(m->detection.find("from the caller"), std::string::npos) << m->detection;
  // With both sides asked of the skeleton, nothing tells this hand's side.
  auto both = DetectHandMaps(sk);
  ASSERT_FALSE(both.ok());
  EXPECT_NE(both.status().message().find("side"), std::string::npos) << both.status();
}

TEST(HandMapTest, CmuStyleWristWithStubsIsWristOnly) {
  // CMU (cgspeed) BVH: LeftHand → LeftFingerBase → LeftHandIndex1, and LThumb.
  RigBuilder b;
  const int hips = b.Add("Hips", -1, Vec3(0, 1, 0));
  const int chest = b.Add("Spine1", hips, Vec3(0, 0.35, 0));
  b.EndSite(b.Add("Head", chest, Vec3(0, 0.25, 0)), Vec3(0, 0.15, 0));
  for (int s = 0; s < 2; ++s) {
    const std::string S = s == 0 ? "Left" : "Right", L = s == 0 ? "L" : "R";
    const double mx = s == 0 ? 1 : -1;
    int j = b.Add(S + "Arm", chest, Vec3(mx * 0.17, 0.14, 0));
    j = b.Add(S + "ForeArm", j, Vec3(mx * 0.28, 0, 0));
    const int hand = b.Add(S + "Hand", j, Vec3(mx * 0.26, 0, 0));
    j = b.Add(S + "FingerBase", hand, Vec3(mx * 0.03, 0, 0));
    b.EndSite(b.Add(S + "HandIndex1", j, Vec3(mx * 0.05, 0, 0)), Vec3(mx * 0.03, 0, 0));
    b.EndSite(b.Add(L + "Thumb", hand, Vec3(mx * 0.02, 0, 0.02)), Vec3(mx * 0.03, 0, 0.03));
  }
  const Skeleton sk = b.Build();
  const auto both = FindHands(sk);
  for (const HandSearch& h : both) {
    EXPECT_EQ(h.outcome, HandSearchOutcome::kWristOnly) << h.reason;
    EXPECT_EQ(h.rule, "humanik");
    EXPECT_EQ(h.finger_chains, 1);
    EXPECT_TRUE(absl::IsNotFound(h.ToStatus()));
    EXPECT_NE(h.reason.find("Thumb (a single joint)"), std::string::npos) << h.reason;
  }
  EXPECT_EQ(both[0].wrist, "LeftHand");
  EXPECT_EQ(both[1].wrist, "RightHand");
  auto maps = DetectHandMaps(sk);
  ASSERT_FALSE(maps.ok());
  EXPECT_TRUE(absl::IsNotFound(maps.status()));
  EXPECT_NE(maps.status().message().find("wrist only: LeftHand"), std::string::npos)
      << maps.status();
  // A wrist known only by its name tokens.
  RigBuilder c;
  const int r = c.Add("pelvis", -1, Vec3(0, 1, 0));
  c.EndSite(c.Add("L_Wrist", c.Add("L_Elbow", r, Vec3(0.3, 0.4, 0)), Vec3(0.26, 0, 0)),
            Vec3(0.08, 0, 0));
  const HandSearch h = FindHand(c.Build(), Side::kLeft);
  EXPECT_EQ(h.outcome, HandSearchOutcome::kWristOnly) << h.reason;
  EXPECT_EQ(h.wrist, "L_Wrist");
  EXPECT_EQ(h.rule, "name");
  EXPECT_EQ(h.finger_chains, 0);
}

TEST(HandMapTest, MissingFingerIsWristOnlyAndListsWhatTheNamesLack) {
  const Skeleton full = MakeHandsSkeleton("", false, false, /*left=*/true, /*right=*/false);
  std::vector<Joint> joints;
  std::vector<int> new_index(full.num_joints(), -1);
  for (int i = 0; i < full.num_joints(); ++i) {
    Joint j = full.joint(i);
    if (j.name.find("Ring") != std::string::npos) continue;
    if (j.parent >= 0) j.parent = new_index[j.parent];
    new_index[i] = static_cast<int>(joints.size());
    joints.push_back(j);
  }
  const HandSearch h = FindHand(Skeleton(joints), Side::kLeft);
  EXPECT_EQ(h.outcome, HandSearchOutcome::kWristOnly);
  EXPECT_EQ(h.finger_chains, 4);
  EXPECT_NE(h.reason.find("lacks LeftHandRing1, LeftHandRing2, LeftHandRing3"), std::string::npos)
      << h.reason;
}

TEST(HandMapTest, NamesThatContradictTheGeometryAreRefused) {
  // HumanIK names with index and pinky swapped in position, and one name broken so that the
  // structural rule runs: it puts LeftHandIndex1 where the pinky is.
  std::vector<Joint> joints = MakeHandsSkeleton("", false, false, true, false).joints();
  for (Joint& j : joints) {
    if (j.name.find("LeftHandIndex") == 0) {
      j.name.replace(0, 13, "LeftHandXinky");
    } else if (j.name.find("LeftHandPinky") == 0) {
      j.name.replace(0, 13, "LeftHandIndex");
    }
  }
  for (Joint& j : joints) {
    if (j.name.find("LeftHandXinky") == 0) j.name.replace(0, 13, "LeftHandPinky");
    if (j.name == "LeftHandThumb3") j.name = "LeftHandThumbTop";
  }
  const HandSearch h = FindHand(Skeleton(joints), Side::kLeft);
  EXPECT_EQ(h.outcome, HandSearchOutcome::kRefused) << h.reason;
  EXPECT_NE(h.reason.find("LeftHandIndex1 (index by its name) is the pinky by position"),
            std::string::npos)
      << h.reason;
  EXPECT_TRUE(absl::IsInvalidArgument(h.ToStatus()));
}

// A crab: on each side of the body a claw and four walking legs fanned over 90°, all five below
// one joint, the claw standing apart like a thumb.
Skeleton MakeCrab() {
  RigBuilder b;
  const int body = b.Add("body", -1, Vec3(0, 0.1, 0));
  for (int s = 0; s < 2; ++s) {
    const double mx = s == 0 ? 1 : -1;
    const int group = b.Add(s == 0 ? "legs_l" : "legs_r", body, Vec3(mx * 0.04, 0, 0));
    for (int k = 0; k < 4; ++k) {
      const double a = (-75 + 30 * k) * kDegToRad;
      const Vec3 dir = Vec3(mx * std::cos(a), -0.3, std::sin(a)).normalized();
      int j = b.Add(absl::StrCat("leg", s, k, "a"), group, Vec3(mx * 0.01, 0, -0.045 + 0.02 * k));
      j = b.Add(absl::StrCat("leg", s, k, "b"), j, dir * 0.05);
      j = b.Add(absl::StrCat("leg", s, k, "c"), j, dir * 0.06);
      b.EndSite(j, Vec3(0, -0.05, 0));
    }
    int j = b.Add(absl::StrCat("claw", s, "a"), group, Vec3(mx * 0.01, 0, 0.05));
    j = b.Add(absl::StrCat("claw", s, "b"), j, Vec3(mx * 0.03, 0, 0.04));
    b.EndSite(b.Add(absl::StrCat("claw", s, "c"), j, Vec3(0, 0, 0.05)), Vec3(0, 0, 0.03));
  }
  return b.Build();
}

// An elephant: four legs, a tail, a head with a trunk, two tusks and two ears (five chains below
// one joint). With `toes`, every foot ends in five hand-like toes.
Skeleton MakeElephant(bool toes) {
  RigBuilder b;
  const int root = b.Add("root", -1, Vec3(0, 2.4, 0));
  for (int k = 0; k < 4; ++k) {
    const double mx = k % 2 == 0 ? 1 : -1, mz = k < 2 ? 1 : -1;
    int j = b.Add(absl::StrCat("hip", k), root, Vec3(mx * 0.5, 0, mz * 0.8));
    j = b.Add(absl::StrCat("knee", k), j, Vec3(0, -0.9, 0));
    j = b.Add(absl::StrCat("ankle", k), j, Vec3(0, -0.8, 0.05));
    if (toes) {
      HandNaming n;
      n.wrist = absl::StrCat("foot", k);
      n.joint = [k](int f, int l) { return absl::StrCat("toe", k, f, l); };
      // Toes pointing forward and down would be more natural; the fan is what matters here.
      AddHand(b, j, Vec3(0, -0.4, 0), mx, n, {0, 1, 2, 3, 4}, 2.0);
    } else {
      b.EndSite(b.Add(absl::StrCat("foot", k), j, Vec3(0, -0.4, 0.1)), Vec3(0, -0.1, 0.2));
    }
  }
  int j = root;
  for (int k = 0; k < 4; ++k) j = b.Add(absl::StrCat("tail", k), j, Vec3(0, -0.2, -0.25));
  b.EndSite(j, Vec3(0, -0.1, -0.1));
  j = b.Add("neck", root, Vec3(0, 0.3, 1.1));
  const int head = b.Add("head", j, Vec3(0, 0.2, 0.4));
  const Vec3 trunk[] = {
      {0, -0.2, 0.4}, {0, -0.4, 0.2}, {0, -0.4, 0.05}, {0, -0.4, 0}, {0, -0.3, 0}};
  j = head;
  for (int k = 0; k < 5; ++k) j = b.Add(absl::StrCat("trunk", k), j, trunk[k]);
  b.EndSite(j, Vec3(0, -0.2, 0.05));
  for (int s = 0; s < 2; ++s) {
    const double mx = s == 0 ? 1 : -1;
    j = b.Add(absl::StrCat("tusk", s, "a"), head, Vec3(mx * 0.25, -0.3, 0.3));
    b.EndSite(b.Add(absl::StrCat("tusk", s, "b"), j, Vec3(mx * 0.05, 0.05, 0.5)),
              Vec3(0, 0.1, 0.3));
    j = b.Add(absl::StrCat("ear", s, "a"), head, Vec3(mx * 0.4, 0.1, -0.1));
    b.EndSite(b.Add(absl::StrCat("ear", s, "b"), j, Vec3(mx * 0.5, -0.3, -0.1)),
              Vec3(mx * 0.3, -0.3, 0));
  }
  return b.Build();
}

TEST(HandMapTest, CrabsAndElephantsHaveNoHands) {
  const Skeleton crab = MakeCrab();
  StructuralSearch st = FindHandsByStructure(crab);
  EXPECT_TRUE(st.hands.empty());
  EXPECT_NE(st.summary.find("legs_l: not a hand"), std::string::npos) << st.summary;
  auto maps = DetectHandMaps(crab);
  EXPECT_TRUE(absl::IsNotFound(maps.status())) << maps.status();

  const Skeleton elephant = MakeElephant(/*toes=*/false);
  st = FindHandsByStructure(elephant);
  EXPECT_TRUE(st.hands.empty());
  EXPECT_NE(st.summary.find("head: "), std::string::npos) << st.summary;
  maps = DetectHandMaps(elephant);
  EXPECT_TRUE(absl::IsNotFound(maps.status())) << maps.status();

  // Four hand-like feet: more than a body's two hands, so none is taken.
  st = FindHandsByStructure(MakeElephant(/*toes=*/true));
  EXPECT_TRUE(st.hands.empty());
  EXPECT_NE(st.summary.find("4 joints look like hands"), std::string::npos) << st.summary;
}

TEST(HandMapTest, OddSkeletonsDoNotBreakTheSearch) {
  // No joints, one joint, a star of six chains, zero offsets, a deep chain.
  EXPECT_EQ(FindHands(Skeleton()).at(0).outcome, HandSearchOutcome::kNotFound);
  std::vector<Joint> one(1);
  one[0].name = "only";
  EXPECT_EQ(FindHand(Skeleton(one), Side::kLeft).outcome, HandSearchOutcome::kNotFound);

  RigBuilder six;
  const int w = six.Add("hub", -1, Vec3::Zero());
  for (int k = 0; k < 6; ++k) {
    const Vec3 d(std::cos(k), 0, std::sin(k));
    six.EndSite(
        six.Add(absl::StrCat("s", k, "b"), six.Add(absl::StrCat("s", k), w, d * 0.05), d * 0.03),
        d * 0.02);
  }
  EXPECT_TRUE(FindHandsByStructure(six.Build()).hands.empty());

  // A hand with every offset zero (a broken export): refused, not divided by zero.
  std::vector<Joint> flat = MakeHandsSkeleton("x", false, false, true, false).joints();
  for (Joint& j : flat) {
    j.offset = Vec3::Zero();
    j.end_site.reset();
    j.name = "j" + std::to_string(&j - flat.data());
  }
  const StructuralSearch st = FindHandsByStructure(Skeleton(flat));
  EXPECT_TRUE(st.hands.empty());
  EXPECT_NE(st.summary.find("zero"), std::string::npos) << st.summary;

  RigBuilder deep;
  int j = deep.Add("d0", -1, Vec3::Zero());
  for (int k = 1; k < 3000; ++k) j = deep.Add(absl::StrCat("d", k), j, Vec3(0.01, 0, 0));
  EXPECT_EQ(FindHand(deep.Build(), Side::kRight).outcome, HandSearchOutcome::kNotFound);
}

// A copy of a skeleton whose joints are all named "j<index>".
Skeleton Renamed(const Skeleton& sk) {
  std::vector<Joint> joints = sk.joints();
  for (size_t i = 0; i < joints.size(); ++i) joints[i].name = "j" + std::to_string(i);
  return Skeleton(joints);
}

// The chains of a map as joint indices.
std::array<std::vector<int>, kNumFingers> ChainIndices(const HandMap& m, const Skeleton& sk) {
  std::array<std::vector<int>, kNumFingers> out;
  for (int f = 0; f < kNumFingers; ++f) {
    for (const std::string& n : m.fingers[f]) out[f].push_back(sk.Find(n));
  }
  return out;
}

TEST(HandMapTest, StructuralRuleFindsThePresetChainsOfRenamedRealFiles) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  auto motion = ReadBvh(testing::DataPath("edge/jesse_dance.bvh"), {.unit_scale = 0.01});
  ASSERT_TRUE(motion.ok()) << motion.status();
  const Skeleton& sk = motion->skeleton();
  auto truth = DetectHandMaps(sk);
  ASSERT_TRUE(truth.ok()) << truth.status();
  const Skeleton renamed = Renamed(sk);
  const StructuralSearch st = FindHandsByStructure(renamed);
  ASSERT_EQ(st.hands.size(), 2u) << st.summary;
  for (const StructuralHand& h : st.hands) {
    const int wrist = renamed.Find(h.map.wrist);
    const auto it = std::find_if(truth->begin(), truth->end(),
                                 [&](const HandMap& m) { return sk.Find(m.wrist) == wrist; });
    ASSERT_NE(it, truth->end()) << h.map.wrist;
    EXPECT_EQ(ChainIndices(h.map, renamed), ChainIndices(*it, sk)) << h.evidence;
    // The rest pose of this file is not a T-pose (its zero rotations bend the spine by 90°), so
    // the body may not tell the side; when it does, it must be right.
    if (h.side) {
      EXPECT_EQ(*h.side, it->side) << h.evidence;
    }
  }
}

TEST(HandMapTest, StructuralRuleFindsTheManipNetChainsOfRenamedHands) {
  for (const char* take : {"cup1", "mug1", "cube_med2", "cyl_med3"}) {
    for (const char* file : {"leftHand.bvh", "rightHand.bvh"}) {
      const std::string rel = absl::StrCat("manipnet/", take, "/", file);
      FS_REQUIRE_DATA(rel);
      auto motion = ReadBvh(testing::DataPath(rel), {.unit_scale = 0.1});
      ASSERT_TRUE(motion.ok()) << motion.status();
      const Side side = file[0] == 'l' ? Side::kLeft : Side::kRight;
      auto truth = DetectHandMap(motion->skeleton(), side, /*side_in_names=*/false);
      ASSERT_TRUE(truth.ok()) << truth.status();
      ASSERT_EQ(truth->preset, "manipnet");
      const Skeleton renamed = Renamed(motion->skeleton());
      // As a take would ask: this side, the names carrying none.
      auto m = DetectHandMap(renamed, side);
      ASSERT_TRUE(m.ok()) << rel << ": " << m.status();
      EXPECT_EQ(m->preset, "structural");
      EXPECT_EQ(m->side, side);
      EXPECT_EQ(ChainIndices(*m, renamed), ChainIndices(*truth, motion->skeleton()))
          << rel << ": " << m->detection;
      auto one_hand = DetectHandMaps(renamed, side);
      ASSERT_TRUE(one_hand.ok()) << one_hand.status();
      EXPECT_EQ((*one_hand)[0].fingers, m->fingers);
    }
  }
}

TEST(HandMapTest, PresetsTakePrecedenceAndSayWhichRuleFoundTheHand) {
  const Skeleton sk = MakeHandsSkeleton("mixamorig:", /*tips=*/true);
  const auto both = FindHands(sk);
  for (const HandSearch& h : both) {
    EXPECT_EQ(h.outcome, HandSearchOutcome::kFound);
    EXPECT_EQ(h.rule, "mixamo");
    EXPECT_EQ(h.map.preset, "mixamo");
    EXPECT_EQ(h.finger_chains, 5);
    EXPECT_TRUE(h.ToStatus().ok());
  }
  // The structural rule alone finds the same hands.
  const StructuralSearch st = FindHandsByStructure(sk);
  ASSERT_EQ(st.hands.size(), 2u) << st.summary;
  EXPECT_EQ(st.hands[0].map.fingers, both[0].map.fingers);
  EXPECT_EQ(st.hands[0].map.tips, both[0].map.tips);
  EXPECT_STREQ(HandSearchOutcomeName(HandSearchOutcome::kWristOnly), "wrist_only");
}

TEST(HandMapTest, ExtraChainUnderANamedWristIsNotAStructuralHand) {
  // A prop chain of two joints under the left wrist: the names still make the hand; the structural
  // rule alone sees six chains there and says so.
  std::vector<Joint> joints = MakeHandsSkeleton().joints();
  const int wrist = Skeleton(joints).Find("LeftHand");
  Joint a, b;
  a.name = "LeftProp";
  a.parent = wrist;
  a.offset = Vec3(0.02, -0.05, 0);
  joints.push_back(a);
  b.name = "LeftPropEnd";
  b.parent = static_cast<int>(joints.size()) - 1;
  b.offset = Vec3(0, -0.05, 0);
  joints.push_back(b);
  const Skeleton sk(joints);
  auto m = DetectHandMap(sk, Side::kLeft);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->preset, "humanik");
  const StructuralSearch st = FindHandsByStructure(sk);
  ASSERT_EQ(st.hands.size(), 1u) << st.summary;
  EXPECT_EQ(st.hands[0].map.wrist, "RightHand");
  EXPECT_NE(st.summary.find("LeftHand: 6 chains, a hand has five"), std::string::npos)
      << st.summary;
}

TEST(HandMapTest, OneHandFileSearchesOneSide) {
  FS_REQUIRE_DATA("manipnet/cup1/leftHand.bvh");
  auto motion = ReadBvh(testing::DataPath("manipnet/cup1/leftHand.bvh"), {.unit_scale = 0.1});
  ASSERT_TRUE(motion.ok()) << motion.status();
  const auto both = FindHands(motion->skeleton(), Side::kLeft);
  EXPECT_EQ(both[0].outcome, HandSearchOutcome::kFound);
  EXPECT_EQ(both[0].rule, "manipnet");
  EXPECT_EQ(both[1].outcome, HandSearchOutcome::kNotFound);
  EXPECT_NE(both[1].reason.find("one-hand file"), std::string::npos) << both[1].reason;
}

}  // namespace
}  // namespace fingersynth
