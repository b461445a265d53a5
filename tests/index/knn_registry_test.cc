// The kNN backend registry (index/knn_registry.h): stable ids, name <-> id round trips, messages
// that list the known backends, the KnnParams JSON (index/database.h) over every backend, and the
// manifest schema's list of names kept equal to the table.
#include "index/knn_registry.h"

#include <gtest/gtest.h>

#include <fstream>
#include <set>
#include <sstream>
#include <string>

#include "index/database.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

std::vector<std::string> Names() {
  std::vector<std::string> out;
  for (const KnnBackendInfo& b : KnnBackends()) out.emplace_back(b.name);
  return out;
}

// Written in version-1 files (tests/data/golden/): these never change.
TEST(KnnRegistry, BuiltInIdsAreStable) {
  const std::pair<const char*, uint32_t> stable[] = {
      {"exact", 0}, {"kdtree", 1}, {"kmeans", 2}, {"exact_kdtree", 3}};
  for (const auto& [name, id] : stable) {
    auto by_name = KnnBackendByName(name);
    ASSERT_TRUE(by_name.ok()) << by_name.status();
    EXPECT_EQ((*by_name)->id, id) << name;
  }
  EXPECT_STREQ(KnnParams::kExact, "exact");
  EXPECT_STREQ(KnnParams::kKdTree, "kdtree");
  EXPECT_STREQ(KnnParams::kKMeansTree, "kmeans");
  EXPECT_STREQ(KnnParams::kExactKdTree, "exact_kdtree");
}

TEST(KnnRegistry, NamesAndIdsRoundTrip) {
  std::set<std::string> names;
  std::set<uint32_t> ids;
  uint32_t previous = 0;
  for (const KnnBackendInfo& b : KnnBackends()) {
    EXPECT_TRUE(names.insert(b.name).second) << "duplicate name " << b.name;
    EXPECT_TRUE(ids.insert(b.id).second) << "duplicate id " << b.id;
    if (&b != &KnnBackends().front()) {
      EXPECT_GT(b.id, previous) << "not in id order";
    }
    previous = b.id;
    ASSERT_NE(b.build, nullptr);
    ASSERT_NE(b.load, nullptr);
    auto by_name = KnnBackendByName(b.name);
    ASSERT_TRUE(by_name.ok());
    EXPECT_EQ(*by_name, &b);
    auto by_id = KnnBackendById(b.id);
    ASSERT_TRUE(by_id.ok());
    EXPECT_EQ(*by_id, &b);
  }
  EXPECT_GE(names.size(), 3u);
  EXPECT_TRUE(KnnBackendByName(KnnParams().backend).ok()) << "the default is not registered";
}

TEST(KnnRegistry, UnknownNamesAndIdsListTheKnownOnes) {
  EXPECT_EQ(KnnBackendNames().rfind("exact, kdtree, kmeans", 0), 0u) << KnnBackendNames();
  const absl::Status name = KnnBackendByName("annoy").status();
  EXPECT_EQ(name.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(name.message().find("\"annoy\""), std::string::npos) << name;
  EXPECT_NE(name.message().find(KnnBackendNames()), std::string::npos) << name;
  const absl::Status id = KnnBackendById(4000000000u).status();
  EXPECT_EQ(id.code(), absl::StatusCode::kUnimplemented);
  EXPECT_NE(id.message().find("4000000000"), std::string::npos) << id;
  for (const KnnBackendInfo& b : KnnBackends()) {
    EXPECT_NE(id.message().find(absl::StrCat(b.id, " ", b.name)), std::string::npos) << id;
  }
}

TEST(KnnRegistry, ParamsJsonRoundTripsEveryBackend) {
  for (const KnnBackendInfo& b : KnnBackends()) {
    KnnParams p;
    p.backend = b.name;
    p.trees = 5;
    p.checks = 77;
    p.seed = 3;
    p.branching = 9;
    p.iterations = 4;
    const std::string json = KnnParamsToJson(p);
    EXPECT_NE(json.find(absl::StrCat("\"backend\":\"", b.name, "\"")), std::string::npos) << json;
    auto back = KnnParamsFromJson(nlohmann::json::parse(json), "ctx");
    ASSERT_TRUE(back.ok()) << back.status();
    EXPECT_EQ(back->backend, b.name);
    EXPECT_EQ(KnnParamsToJson(*back), json);
  }
  auto defaults = KnnParamsFromJson(nlohmann::json::object(), "ctx");
  ASSERT_TRUE(defaults.ok());
  EXPECT_EQ(defaults->backend, KnnParams().backend);
  // What version-1 databases hold in @index_params, byte for byte: the default (exact_kdtree, since
  // 2026-12-20) and FLANN's kd-tree, the default before.
  EXPECT_EQ(
      KnnParamsToJson(KnnParams()),
      R"({"backend":"exact_kdtree","branching":32,"checks":256,"iterations":11,"seed":1,"trees":4})");
  KnnParams flann;
  flann.backend = KnnParams::kKdTree;
  EXPECT_EQ(
      KnnParamsToJson(flann),
      R"({"backend":"kdtree","branching":32,"checks":256,"iterations":11,"seed":1,"trees":4})");
}

TEST(KnnRegistry, UnknownBackendInJsonNamesTheFieldAndTheKnownOnes) {
  auto r = KnnParamsFromJson(nlohmann::json::parse(R"({"backend": "annoy"})"), "build.index");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("build.index: backend"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find(KnnBackendNames()), std::string::npos) << r.status();
  EXPECT_FALSE(KnnParamsFromJson(nlohmann::json::parse(R"({"backend": 1})"), "x").ok());
}

// The manifest schema cannot include the table; this keeps its enum equal to it.
TEST(KnnRegistry, ManifestSchemaListsExactlyTheRegisteredBackends) {
  const std::string path = testing::SourcePath("schemas/manifest.schema.json");
  std::ifstream in(path);
  ASSERT_TRUE(in.good()) << path;
  std::stringstream text;
  text << in.rdbuf();
  const nlohmann::json schema = nlohmann::json::parse(text.str());
  const nlohmann::json& backend = schema.at("properties")
                                      .at("build")
                                      .at("properties")
                                      .at("index")
                                      .at("properties")
                                      .at("backend");
  std::vector<std::string> listed;
  for (const auto& name : backend.at("enum")) listed.push_back(name.get<std::string>());
  EXPECT_EQ(listed, Names()) << path << ": build.index.backend.enum";
}

}  // namespace
}  // namespace fingersynth
