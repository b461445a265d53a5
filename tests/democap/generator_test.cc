// The demo capture session: deterministic, readable by core's readers, with moving fingers and
// ground truth that penetrates nothing (measured independently with core's geometry on the files).
#include "democap/generator.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/correction.h"
#include "core/segmentation.h"
#include "core/take.h"

namespace fingersynth::democap {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class GeneratorTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ =
        new fs::path(fs::temp_directory_path() / ("fs_democap_test_" + std::to_string(::getpid())));
    SessionOptions o;
    o.takes = 30;  // every activity appears (the mix is drawn per take)
    o.seed = 7;
    auto s = GenerateSession((*dir_ / "a").string(), o);
    ASSERT_TRUE(s.ok()) << s.status();
    summary_ = new SessionSummary(*s);
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete summary_;
  }
  static fs::path* dir_;
  static SessionSummary* summary_;
};
fs::path* GeneratorTest::dir_ = nullptr;
SessionSummary* GeneratorTest::summary_ = nullptr;

TEST_F(GeneratorTest, SameSeedSameBytesWhateverTheThreads) {
  SessionOptions o;
  o.takes = 30;
  o.seed = 7;
  o.threads = 1;
  ASSERT_TRUE(GenerateSession((*dir_ / "b").string(), o).ok());
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(*dir_ / "a")) {
    if (e.is_regular_file()) files.push_back(fs::relative(e.path(), *dir_ / "a"));
  }
  ASSERT_GT(files.size(), 60u);
  for (const fs::path& f : files) {
    ASSERT_TRUE(fs::exists(*dir_ / "b" / f)) << f;
    EXPECT_EQ(Slurp(*dir_ / "a" / f), Slurp(*dir_ / "b" / f)) << f;
  }
  // A different seed gives a different session.
  o.seed = 8;
  o.takes = 2;
  ASSERT_TRUE(GenerateSession((*dir_ / "c").string(), o).ok());
  EXPECT_NE(Slurp(*dir_ / "a" / "manifest.json"), Slurp(*dir_ / "c" / "manifest.json"));
}

TEST_F(GeneratorTest, ManifestListsEveryTakeWithASplit) {
  const auto manifest = nlohmann::json::parse(Slurp(*dir_ / "a" / "manifest.json"));
  ASSERT_EQ(manifest["takes"].size(), 30u);
  int eval = 0;
  for (const auto& t : manifest["takes"]) {
    EXPECT_TRUE(fs::exists(*dir_ / "a" / t["file"].get<std::string>()));
    eval += t["split"] == "eval";
  }
  EXPECT_EQ(eval, 3);  // 10 %
  for (const char* cls : {"mug", "cup", "bottle", "ball", "box", "can", "head", "table", "hand"}) {
    EXPECT_TRUE(manifest["classes"].contains(cls)) << cls;
  }
}

// Reads every take back with core's readers and checks, independently of the generator's own
// bookkeeping: the fingers move in interaction takes, and no finger capsule penetrates a collider
// by more than 1 mm in any frame.
TEST_F(GeneratorTest, TakesReadBackWithMovingFingersAndNoPenetration) {
  const auto manifest = nlohmann::json::parse(Slurp(*dir_ / "a" / "manifest.json"));
  MeshCache cache;
  int interaction_takes = 0, moving = 0, contact_phases = 0;
  std::set<std::string> activities;
  double worst = 0;
  for (const auto& entry : manifest["takes"]) {
    auto take =
        LoadTake((*dir_ / "a" / entry["file"].get<std::string>()).string(), {.mesh_cache = &cache});
    ASSERT_TRUE(take.ok()) << take.status();
    ASSERT_EQ(take->hands.size(), 2u);
    EXPECT_EQ(take->hands[0].map.preset, "mixamo");
    EXPECT_NEAR(take->frame_time(), 1.0 / 120, 1e-9);
    EXPECT_GE(take->num_frames() * take->frame_time(), 2.99);
    EXPECT_LE(take->num_frames() * take->frame_time(), 10.01);
    const std::string activity = take->name.substr(4);
    activities.insert(activity.substr(0, activity.find('_')));
    const bool interaction = activity != "gesture";
    double range_deg = 0;
    std::vector<Iso3> g;
    for (size_t h = 0; h < 2; ++h) {
      const TakeHand& hand = take->hands[h];
      const Motion& m = take->motion_of(hand);
      auto model = HandModel::Build(m.skeleton(), hand.resolved);
      ASSERT_TRUE(model.ok()) << model.status();
      for (int j : hand.resolved.FingerJoints()) {
        double lo = 1e9, hi = -1e9;
        for (int t = 0; t < m.num_frames(); t += 4) {
          const double a = GeodesicAngle(m.LocalRotation(t, j), Quat::Identity()) * kRadToDeg;
          lo = std::min(lo, a), hi = std::max(hi, a);
        }
        range_deg = std::max(range_deg, hi - lo);
      }
      for (int t = 0; t < m.num_frames(); t += 2) {
        m.GlobalTransforms(t, &g);
        CorrectionOptions whole;  // count every part of every capsule
        whole.palm_fraction_of_first_bone = 0;
        worst = std::max(
            worst,
            PosePenetration(*model, g, PlaceColliders(*take, static_cast<int>(h), t), whole));
      }
    }
    // During every annotated contact phase the hand is within interaction distance of that
    // collider.
    const auto doc = nlohmann::json::parse(Slurp(*dir_ / "a" / entry["file"].get<std::string>()));
    if (interaction) {
      EXPECT_FALSE(doc["annotations"]["contacts"].empty()) << take->name;
    }
    const double reach = SegmentationOptions{}.hysteresis.exit_m;
    for (const auto& c : doc["annotations"]["contacts"]) {
      const int h = c["hand"] == "left" ? 0 : 1;
      int collider = -1;
      for (size_t k = 0; k < take->colliders.size(); ++k) {
        if (take->colliders[k].name == c["collider"]) collider = static_cast<int>(k);
      }
      ASSERT_GE(collider, 0) << take->name << ": " << c.dump();
      const TakeHand& hand = take->hands[h];
      auto model = HandModel::Build(take->motion_of(hand).skeleton(), hand.resolved);
      const ProximitySignal sig = ComputeProximity(*take, h, *model);
      const int b = static_cast<int>(std::ceil(c["begin_s"].get<double>() / take->frame_time()));
      const int e =
          std::min(take->num_frames() - 1,
                   static_cast<int>(std::floor(c["end_s"].get<double>() / take->frame_time())));
      int near = 0;
      for (int t = b; t <= e; ++t) near += sig.per_collider(t, collider) <= reach;
      EXPECT_GE(near, 0.95 * (e - b + 1)) << take->name << " " << c.dump();
      ++contact_phases;
    }
    if (interaction) {
      ++interaction_takes;
      moving += range_deg >= 20;
    }
  }
  std::printf(
      "[democap] %d interaction takes, %d with fingers moving ≥ 20°; worst penetration %.3f mm; "
      "activities:",
      interaction_takes, moving, worst * 1e3);
  for (const auto& a : activities) std::printf(" %s", a.c_str());
  std::printf("\n");
  EXPECT_GE(activities.size(), 5u);
  EXPECT_GE(contact_phases, interaction_takes);
  ASSERT_GT(interaction_takes, 10);
  EXPECT_GE(moving, 0.9 * interaction_takes);
  EXPECT_LE(worst, 0.001);
  EXPECT_LE(summary_->max_penetration_m, 0.001);
}

TEST(GeneratorOptionsTest, Validate) {
  SessionOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.takes = 0;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.eval_fraction = 1;
  EXPECT_FALSE(o.Validate().ok());
  o = {};
  o.min_duration_s = 5, o.max_duration_s = 4;
  EXPECT_FALSE(o.Validate().ok());
  EXPECT_FALSE(GenerateSession("/proc/definitely/not/writable", SessionOptions{.takes = 1}).ok());
}

}  // namespace
}  // namespace fingersynth::democap
