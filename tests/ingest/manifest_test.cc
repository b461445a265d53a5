// Manifest parsing: defaults, strict members, errors that name the member.
#include "ingest/manifest.h"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "tests/test_data.h"

namespace fingersynth::ingest {
namespace {

constexpr char kMinimal[] = R"({
  "takes": [{"file": "takes/a.take.json"}, {"file": "/abs/b.take.json", "split": "eval"}],
  "classes": {"mug": {"mesh": "meshes/mug.obj"}, "cup": {"mesh": "meshes/cup.obj", "unit_scale": 0.1}}
})";

TEST(Manifest, ParsesTakesClassesAndDefaults) {
  auto m = ParseManifest(kMinimal, "/data/db/manifest.json");
  ASSERT_TRUE(m.ok()) << m.status();
  ASSERT_EQ(m->takes.size(), 2u);
  EXPECT_EQ(m->takes[0].file, "/data/db/takes/a.take.json");
  EXPECT_EQ(m->takes[0].split, "train");
  EXPECT_EQ(m->takes[1].file, "/abs/b.take.json");
  EXPECT_EQ(m->takes[1].split, "eval");
  ASSERT_EQ(m->classes.size(), 2u);
  EXPECT_EQ(m->classes[0].name, "cup");  // sorted
  EXPECT_EQ(m->classes[0].mesh, "/data/db/meshes/cup.obj");
  EXPECT_DOUBLE_EQ(m->classes[0].unit_scale, 0.1);
  EXPECT_EQ(m->FindClass("mug"), 1);
  EXPECT_EQ(m->FindClass("plate"), -1);
  const BuildParams defaults;
  EXPECT_EQ(m->build.ToJson(), defaults.ToJson());
  EXPECT_EQ(m->text, kMinimal);
}

TEST(Manifest, BuildParamsRoundTripThroughTheirJson) {
  BuildParams p;
  p.splits = {"train"};
  p.segmentation.hysteresis.enter_m = 0.01;
  p.correction.tolerance_m = 0.001;
  p.features.samples = 6;
  p.features.pca_variance = 1.0;
  p.knn.backend = KnnParams::kKMeansTree;
  p.knn.checks = 64;
  p.variant_stride = 2;
  p.canonical_geometry.distance_grid = false;
  auto back = ParseBuildParams(nlohmann::json::parse(p.ToJson()), "build");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ToJson(), p.ToJson());
}

TEST(Manifest, InlineTake) {
  auto m = ParseManifest(R"({"takes": [{"take": {"name": "x", "motions": []}}],
                             "classes": {"cup": {"mesh": "c.obj"}}})",
                         "dir/m.json");
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_TRUE(m->takes[0].file.empty());
  EXPECT_NE(m->takes[0].inline_json.find("\"name\":\"x\""), std::string::npos);
}

void ExpectError(const std::string& text, const std::string& fragment) {
  auto m = ParseManifest(text, "m.json");
  ASSERT_FALSE(m.ok()) << "accepted: " << text;
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(m.status().message().find(fragment), std::string::npos)
      << "message: " << m.status().message() << "\nexpected to contain: " << fragment;
}

TEST(Manifest, ErrorsNameTheMember) {
  const std::string classes = R"("classes": {"cup": {"mesh": "c.obj"}})";
  ExpectError("{", "m.json:1:2");
  ExpectError(R"({"takes": [], )" + classes + "}", "takes: must be a non-empty list");
  ExpectError(R"({"takes": [{"file": "a"}], "classes": {}})", "classes: must be a non-empty");
  ExpectError(R"({"takes": [{"file": "a"}], )" + classes + R"(, "bogus": 1})",
              "unknown member \"bogus\"");
  ExpectError(R"({"takes": [{"file": "a", "slpit": "x"}], )" + classes + "}",
              "takes[0]: unknown member \"slpit\"");
  ExpectError(R"({"takes": [{"file": "a", "split": "test"}], )" + classes + "}", "takes[0]: split");
  ExpectError(R"({"takes": [{}], )" + classes + "}", "exactly one of \"file\" and \"take\"");
  ExpectError(R"({"takes": [{"file": "a"}], "classes": {"cup/x": {"mesh": "c.obj"}}})",
              "classes.cup/x");
  ExpectError(R"({"takes": [{"file": "a"}], "classes": {"cup": {}}})", "classes.cup: mesh");
  ExpectError(R"({"takes": [{"file": "a"}], "classes": {"cup": {"mesh": "c", "unit_scale": 0}}})",
              "classes.cup: unit_scale");
  ExpectError(
      R"({"takes": [{"file": "a"}], )" + classes + R"(, "build": {"features": {"samples": 1}}})",
      "build: features: samples: 1 is outside [2, 256]");
  ExpectError(
      R"({"takes": [{"file": "a"}], )" + classes + R"(, "build": {"index": {"backend": "annoy"}}})",
      "build: index: backend");
  ExpectError(R"({"takes": [{"file": "a"}], )" + classes +
                  R"(, "build": {"segmentation": {"enter_m": 0.05, "exit_m": 0.01}}})",
              "build.segmentation");
  ExpectError(R"({"takes": [{"file": "a"}], )" + classes +
                  R"(, "build": {"correction": {"tolerance_mm": 1}}})",
              "build: correction: unknown member \"tolerance_mm\"");
  ExpectError(R"({"takes": [{"file": "a"}], )" + classes + R"(, "build": {"splits": ["x"]}})",
              "build.splits: unknown split \"x\"");
  ExpectError(
      R"({"takes": [{"file": "a"}], )" + classes + R"(, "build": {"features": {"samples": "8"}}})",
      "samples: must be an integer");
  // The distance grid's largest size (2^23 corners; 2^28 was allowed and ran for many minutes).
  const std::string base = R"({"takes": [{"file": "a"}], )" + classes;
  EXPECT_TRUE(
      ParseManifest(base + R"(, "build": {"distance_grid": {"max_points": 8388608}}})", "m.json")
          .ok());
  ExpectError(base + R"(, "build": {"distance_grid": {"max_points": 8388609}}})", "max_points");
}

// Found by fuzzing the manifest reader (fuzz/regressions/fuzz_json/
// manifest_inline_take_nested_100000_deep, fuzz_json's selector byte 2 and the manifest): an
// inline take nested 100 000 arrays deep parsed, and dumping it for its take (nlohmann::json's
// serializer recurses per level) overflowed the stack. ParseJson refuses nesting deeper than
// kMaxJsonDepth, naming the line and column.
TEST(Manifest, FuzzDeeplyNestedInlineTakeIsRefused) {
  std::ifstream in(::fingersynth::testing::SourcePath(
                       "fuzz/regressions/fuzz_json/manifest_inline_take_nested_100000_deep"),
                   std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string input = ss.str();
  ASSERT_GT(input.size(), 200000u);
  auto m = ParseManifest(std::string_view(input).substr(1), "m.json");  // after the selector byte
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(m.status().message().find("m.json:1:276: JSON nested deeper than 256 levels"),
            std::string::npos)
      << m.status();
  // At the limit it still parses; one level more does not.
  auto nested = [](int levels) {
    return R"({"takes": [{"take": {"a": )" + std::string(levels, '[') + std::string(levels, ']') +
           R"(}}], "classes": {"cup": {"mesh": "c"}}})";
  };
  EXPECT_TRUE(ParseManifest(nested(kMaxJsonDepth - 4), "m.json").ok());
  ExpectError(nested(kMaxJsonDepth - 3), "JSON nested deeper than 256 levels");
  // Brackets inside strings do not count.
  const std::string text = R"({"takes": [{"file": ")" + std::string(1000, '[') +
                           R"("}], "classes": {"cup": {"mesh": "c.obj"}}})";
  EXPECT_TRUE(ParseManifest(text, "m.json").ok());
}

// A key twice in one object was read as its last value (found by scripts/probe_reliability.py): a
// manifest edited by hand could mean something other than it says. Refused with a JSON pointer to
// the object; the same key in different objects is fine.
TEST(Manifest, DuplicateKeysAreRefusedWithWhereTheyAre) {
  const std::string classes = R"("classes": {"cup": {"mesh": "c.obj"}})";
  ExpectError(R"({"takes": [{"file": "a"}], )" + classes + R"(, "takes": []})",
              "m.json: /: the key \"takes\" appears twice in one object");
  ExpectError(
      R"({"takes": [{"file": "a"}, {"file": "b", "split": "eval", "file": "c"}], )" + classes + "}",
      "m.json: /takes/1: the key \"file\" appears twice in one object");
  ExpectError(R"({"takes": [{"file": "a"}], "classes": {"cup": {"mesh": "c.obj"}, )"
              R"("table": {"mesh": "t.obj", "unit_scale": 1, "unit_scale": 0.01}}})",
              "m.json: /classes/table: the key \"unit_scale\" appears twice");
  EXPECT_TRUE(ParseManifest(R"({"takes": [{"file": "a", "split": "train"}, {"file": "b", )"
                            R"("split": "eval"}], )" +
                                classes + "}",
                            "m.json")
                  .ok());
}

TEST(Manifest, MissingFileIsNamed) {
  auto m = LoadManifest("/nonexistent/manifest.json");
  ASSERT_FALSE(m.ok());
  EXPECT_NE(m.status().message().find("/nonexistent/manifest.json"), std::string::npos);
}

}  // namespace
}  // namespace fingersynth::ingest
