// The evaluation protocol (synth/protocol.h): folds that never see their test takes (checked on
// the databases they get, by name and by the captured frames they hold), the unseen-class
// catalog, and nested selection whose choice is the argmin of scores recomputed here from inner
// folds built independently.
#include "synth/protocol.h"

#include <gtest/gtest.h>

#include "../test_data.h"
#include "ingest/build.h"
#include "ingest/manifest.h"
#include "synth/option_table.h"

namespace fingersynth::synth {
namespace {

Take FakeTake(const std::string& name, const std::vector<std::string>& classes) {
  Take t;
  t.name = name;
  for (const std::string& c : classes) {
    Collider col;
    col.name = name + "_" + c;
    col.class_name = c;
    t.colliders.push_back(std::move(col));
  }
  return t;
}

TEST(Protocol, SelectionTextIsParsedAndCheckedAgainstTheOptionTable) {
  auto p = ParseSelection("penetration_weight=0,50,100");
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->name, "penetration_weight");
  ASSERT_EQ(p->values.size(), 3u);
  EXPECT_EQ(p->values[1], 50);
  EXPECT_TRUE(ParseSelection("smooth=true,false").ok());
  for (const char* bad : {"penetration_weight", "=1,2", "no_such_option=1", "method=full",
                          "probe_k=1.5", "probe_k=0", "nearest_frame_blend=2", "probe_k=x"}) {
    EXPECT_FALSE(ParseSelection(bad).ok()) << bad;
  }
  auto err = ParseSelection("no_such_option=1");
  EXPECT_NE(err.status().message().find("w_position"), std::string::npos) << err.status();
}

TEST(Protocol, FoldsLeaveOutTheirTakeAndUnseenAlsoItsClassAndTheTakesSharingIt) {
  const std::vector<Take> takes = {FakeTake("a", {"mug"}), FakeTake("b", {"mug", "table"}),
                                   FakeTake("c", {"cup"}), FakeTake("d", {})};
  const auto pt = ProtocolTakes(takes);
  EXPECT_EQ(pt[1].classes, (std::vector<std::string>{"mug", "table"}));
  const auto seen = LeaveOneOutFolds(pt, false);
  ASSERT_EQ(seen.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(seen[i].test, std::vector<int>{i});
    EXPECT_EQ(seen[i].database.exclude_takes, std::vector<std::string>{takes[i].name});
    EXPECT_TRUE(seen[i].database.exclude_classes.empty());
  }
  const auto unseen = LeaveOneOutFolds(pt, true);
  // a's mug is also b's: the database without a's class has never seen the mug, so b goes too.
  EXPECT_EQ(unseen[0].database.exclude_takes, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(unseen[0].database.exclude_classes, std::vector<std::string>{"mug"});
  EXPECT_EQ(unseen[1].database.exclude_takes, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(unseen[1].database.exclude_classes, (std::vector<std::string>{"mug", "table"}));
  EXPECT_EQ(unseen[2].database.exclude_takes, std::vector<std::string>{"c"});
  EXPECT_EQ(unseen[3].database.exclude_takes, std::vector<std::string>{"d"});
  const Fold split = SplitFold(pt, {2, 3}, true);
  EXPECT_EQ(split.database.exclude_takes, (std::vector<std::string>{"c", "d"}));
  EXPECT_EQ(split.database.exclude_classes, std::vector<std::string>{"cup"});
}

// ManipNet's four takes, databases built with the exact kNN backend (deterministic builds).
class ManipNetProtocol : public ::testing::Test {
 protected:
  void SetUp() override {
    FS_REQUIRE_DATA("manipnet");
    auto manifest = ingest::LoadManifest(testing::SourcePath("examples/manipnet/manifest.json"));
    ASSERT_TRUE(manifest.ok()) << manifest.status();
    manifest_ = *std::move(manifest);
    manifest_.build.knn.backend = KnnParams::kExact;
    TakeLoadOptions load;
    load.mesh_cache = &cache_;
    for (const ingest::ManifestTake& mt : manifest_.takes) {
      auto t = ingest::LoadManifestTake(manifest_, mt, load);
      ASSERT_TRUE(t.ok()) << t.status();
      takes_.push_back(*std::move(t));
    }
    ptakes_ = ProtocolTakes(takes_);
  }
  absl::StatusOr<std::shared_ptr<const Database>> Build(const DatabaseRequest& r) {
    ++builds_;
    ingest::BuildOptions b;
    b.progress = false;
    b.exclude_takes = r.exclude_takes;
    b.exclude_classes = r.exclude_classes;
    ingest::BuildReport report;
    FS_ASSIGN_OR_RETURN(DatabaseContents c, ingest::BuildContents(manifest_, b, &report));
    return Database::FromContents(std::move(c), r.Label());
  }
  ingest::Manifest manifest_;
  MeshCache cache_;
  std::vector<Take> takes_;
  std::vector<ProtocolTake> ptakes_;
  int builds_ = 0;
};

TEST_F(ManipNetProtocol, UnseenClassFoldsNeverSeeTheirTakeOrItsClassAndALeakIsCaught) {
  const auto folds = LeaveOneOutFolds(ptakes_, true);
  ProtocolOptions options;
  const std::vector<Method> methods = {{"mean_pose", {}}};
  auto results = RunProtocol(ptakes_, folds, methods, options,
                             [&](const DatabaseRequest& r) { return Build(r); });
  ASSERT_TRUE(results.ok()) << results.status();
  ASSERT_EQ(results->size(), takes_.size());
  for (size_t f = 0; f < results->size(); ++f) {
    const FoldResult& fr = (*results)[f];
    const Take& test = takes_[fr.fold.test.front()];
    SCOPED_TRACE(test.name);
    EXPECT_EQ(fr.database_takes.size(), takes_.size() - 1);
    for (const std::string& name : fr.database_takes) EXPECT_NE(name, test.name);
    for (const Collider& c : test.colliders) {
      for (const std::string& k : fr.database_classes) EXPECT_NE(k, c.class_name);
    }
    EXPECT_EQ(fr.database_classes.size(), manifest_.classes.size() - 1);
    EXPECT_EQ(fr.leaked_frames, 0);
    ASSERT_EQ(fr.evaluations.size(), 1u);
    EXPECT_EQ(fr.evaluations[0].take, test.name);
  }
  // The frame check by itself: a database holding the take has all its hand frames.
  auto whole = Build({});
  ASSERT_TRUE(whole.ok()) << whole.status();
  const Take& t = takes_[0];
  EXPECT_EQ(LeakedFrames(**whole, t), t.num_frames() * static_cast<int>(t.hands.size()));
  // A catalog without a class that a kept take uses is refused, naming both.
  DatabaseRequest inconsistent;
  inconsistent.exclude_classes = {"mug"};
  auto refused = Build(inconsistent);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("\"mug\""), std::string::npos) << refused.status();
  EXPECT_NE(refused.status().message().find("exclude the take"), std::string::npos);
  // A builder that ignores what it is asked to leave out is refused.
  auto leaky = RunProtocol(ptakes_, folds, methods, options,
                           [&](const DatabaseRequest&) { return Build({}); });
  ASSERT_FALSE(leaky.ok());
  EXPECT_EQ(leaky.status().code(), absl::StatusCode::kFailedPrecondition) << leaky.status();
}

TEST_F(ManipNetProtocol, NestedSelectionChoosesTheInnerArgminComputedFromIndependentFolds) {
  const auto folds = LeaveOneOutFolds(ptakes_, false);
  ProtocolOptions options;
  auto p = ParseSelection("nearest_frame_blend=0,1");
  ASSERT_TRUE(p.ok());
  options.select = {*p};
  options.jobs = 2;
  SynthesisOptions base;
  base.method = "nearest_frame";
  const std::vector<Method> methods = {{"nearest_frame", base}};
  auto results = RunProtocol(ptakes_, {folds[0]}, methods, options,
                             [&](const DatabaseRequest& r) { return Build(r); });
  ASSERT_TRUE(results.ok()) << results.status();
  const FoldResult& fr = results->front();
  const std::string& test = takes_[0].name;
  ASSERT_EQ(fr.inner_takes.size(), takes_.size() - 1);
  for (const std::string& name : fr.inner_takes) EXPECT_NE(name, test);
  ASSERT_EQ(fr.selection.size(), 1u);
  const MethodSelection& sel = fr.selection[0];
  ASSERT_EQ(sel.inner_score.size(), 2u);
  // The inner scores again, from databases built here without the test take and each inner take.
  for (int g = 0; g < 2; ++g) {
    double sum = 0, frames = 0;
    for (size_t i = 1; i < takes_.size(); ++i) {
      DatabaseRequest r;
      r.exclude_takes = {test, takes_[i].name};
      std::sort(r.exclude_takes.begin(), r.exclude_takes.end());
      auto db = Build(r);
      ASSERT_TRUE(db.ok());
      Method m = methods[0];
      m.options.nearest_frame_blend = g;
      auto ev = EvaluateTake(*db, takes_[i], {m});
      ASSERT_TRUE(ev.ok()) << ev.status();
      sum += ev->methods[0].summary.angle_error_deg * ev->methods[0].summary.frames;
      frames += ev->methods[0].summary.frames;
    }
    EXPECT_NEAR(sel.inner_score[g], sum / frames, 1e-9) << g;
  }
  const int argmin = sel.inner_score[1] < sel.inner_score[0] ? 1 : 0;
  EXPECT_EQ(sel.chosen, argmin);
  EXPECT_EQ(sel.chosen_values["nearest_frame_blend"], argmin);
  // The outer evaluation used the chosen value: its output is that of a direct run with it.
  auto outer_db = Build(fr.fold.database);
  ASSERT_TRUE(outer_db.ok());
  Method chosen = methods[0];
  chosen.options.nearest_frame_blend = argmin;
  auto direct = EvaluateTake(*outer_db, takes_[0], {chosen});
  ASSERT_TRUE(direct.ok());
  EXPECT_EQ(fr.evaluations[0].methods[0].output_hash, direct->methods[0].output_hash);
  // Too few takes for inner folds.
  auto two =
      RunProtocol({ptakes_[0], ptakes_[1]}, LeaveOneOutFolds({ptakes_[0], ptakes_[1]}, false),
                  methods, options, [&](const DatabaseRequest& r) { return Build(r); });
  EXPECT_EQ(two.status().code(), absl::StatusCode::kInvalidArgument) << two.status();
}

}  // namespace
}  // namespace fingersynth::synth
