#include "core/obj_writer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "core/file_io.h"
#include "core/mesh.h"

namespace fingersynth {
namespace {

// Distance in units in the last place between two finite doubles of the same sign.
std::int64_t UlpDistance(double a, double b) {
  std::int64_t ia, ib;
  std::memcpy(&ia, &a, sizeof a);
  std::memcpy(&ib, &b, sizeof b);
  return ia > ib ? ia - ib : ib - ia;
}

// A tetrahedron with awkward coordinates (not short decimals), counter-clockwise from outside.
TriangleMesh Tetrahedron() {
  TriangleMesh mesh;
  mesh.vertices = {Vec3(0.1, 1.0 / 3, -0.0), Vec3(std::sqrt(2.0), 1e-7, 0.3),
                   Vec3(-2.5e-3, std::acos(-1.0), 0.2), Vec3(0.7, 0.6, 123456.789)};
  mesh.faces = {Eigen::Vector3i(0, 2, 1), Eigen::Vector3i(0, 1, 3), Eigen::Vector3i(1, 2, 3),
                Eigen::Vector3i(0, 3, 2)};
  return mesh;
}

// Random vertices over many magnitudes, faces a fan (the parser does not care about geometry).
TriangleMesh RandomMesh(int n, std::uint32_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> mantissa(-1, 1);
  std::uniform_int_distribution<int> exponent(-12, 6);
  TriangleMesh mesh;
  for (int i = 0; i < n; ++i) {
    Vec3 v;
    for (int k = 0; k < 3; ++k) v[k] = std::ldexp(mantissa(rng), exponent(rng));
    mesh.vertices.push_back(v);
  }
  for (int i = 1; i + 1 < n; ++i) mesh.faces.emplace_back(0, i, i + 1);
  return mesh;
}

TriangleMesh MustParse(const std::string& text, double unit_scale) {
  MeshLoadOptions options;
  options.unit_scale = unit_scale;
  options.degenerate_area_m2 = 0;  // keep every face, so that faces compare one to one
  absl::StatusOr<TriangleMesh> parsed = ParseObj(text, "roundtrip.obj", options);
  EXPECT_TRUE(parsed.ok()) << parsed.status();
  return parsed.ok() ? *std::move(parsed) : TriangleMesh{};
}

void ExpectSameFaces(const TriangleMesh& a, const TriangleMesh& b) {
  ASSERT_EQ(a.faces.size(), b.faces.size());
  for (size_t f = 0; f < a.faces.size(); ++f) EXPECT_EQ(a.faces[f], b.faces[f]) << "face " << f;
}

TEST(FormatObjTest, WritesCommentUnitVerticesAndOneBasedFaces) {
  TriangleMesh mesh;
  mesh.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 0.5, -2)};
  mesh.faces = {Eigen::Vector3i(0, 1, 2)};
  const std::string text = FormatObj(mesh, 1.0, "made by a test\r\nsecond line\n\nlast");
  EXPECT_EQ(text,
            "# made by a test\n"
            "# second line\n"
            "#\n"
            "# last\n"
            "# unit: 1 m per file unit; 3 vertices, 1 triangles\n"
            "v 0 0 0\n"
            "v 1 0 0\n"
            "v 0 0.5 -2\n"
            "f 1 2 3\n");
}

TEST(FormatObjTest, CentimetreFilePrefersShortExactValues) {
  TriangleMesh mesh;
  mesh.vertices = {Vec3(0.05, -0.12, 0.3), Vec3(0.01, 0, 0), Vec3(0, 0.07, 0)};
  mesh.faces = {Eigen::Vector3i(0, 1, 2)};
  const std::string text = FormatObj(mesh, 0.01);
  EXPECT_NE(text.find("\nv 5 -12 30\n"), std::string::npos) << text;
  EXPECT_NE(text.find("# unit: 0.01 m per file unit"), std::string::npos) << text;
  const TriangleMesh back = MustParse(text, 0.01);
  ASSERT_EQ(back.vertices.size(), 3u);
  for (size_t i = 0; i < 3; ++i) EXPECT_EQ(back.vertices[i], mesh.vertices[i]) << i;
}

TEST(FormatObjTest, MetreRoundTripIsBitExact) {
  for (const TriangleMesh& mesh : {Tetrahedron(), RandomMesh(2000, 7)}) {
    const TriangleMesh back = MustParse(FormatObj(mesh), 1.0);
    ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
    for (size_t i = 0; i < mesh.vertices.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        EXPECT_EQ(std::signbit(back.vertices[i][k]), std::signbit(mesh.vertices[i][k]));
        EXPECT_EQ(back.vertices[i][k], mesh.vertices[i][k]) << "vertex " << i;
      }
    }
    ExpectSameFaces(mesh, back);
  }
}

// Every vertex a file in these units can express (a double x with x * scale == v) comes back
// exactly.
TEST(FormatObjTest, ScaledRoundTripIsExactForEveryReachableVertex) {
  for (const double scale : {0.01, 0.1, 0.001, 0.0254, 10.0}) {
    TriangleMesh file_units = RandomMesh(3000, 11);
    TriangleMesh mesh = file_units;
    for (Vec3& v : mesh.vertices) v = v * scale;  // the loader's own arithmetic
    const TriangleMesh back = MustParse(FormatObj(mesh, scale), scale);
    ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
    int mismatches = 0;
    for (size_t i = 0; i < mesh.vertices.size(); ++i)
      mismatches += back.vertices[i] != mesh.vertices[i];
    EXPECT_EQ(mismatches, 0) << "unit_scale " << scale;
    ExpectSameFaces(mesh, back);
  }
}

// Arbitrary metre values: x * scale cannot produce every double (for 0.01 about one in seven is
// skipped), so those come back at most 1 ulp off; the rest exactly.
TEST(FormatObjTest, ScaledRoundTripOfArbitraryVerticesIsWithinOneUlp) {
  for (const double scale : {0.01, 0.1}) {
    const TriangleMesh mesh = RandomMesh(3000, 5);
    const TriangleMesh back = MustParse(FormatObj(mesh, scale), scale);
    ASSERT_EQ(back.vertices.size(), mesh.vertices.size());
    int exact = 0, total = 0;
    for (size_t i = 0; i < mesh.vertices.size(); ++i) {
      for (int k = 0; k < 3; ++k) {
        const double a = mesh.vertices[i][k], b = back.vertices[i][k];
        ASSERT_EQ(std::signbit(a), std::signbit(b));
        EXPECT_LE(UlpDistance(a, b), 1) << a << " came back as " << b;
        exact += a == b;
        ++total;
      }
    }
    EXPECT_GT(exact, total * 0.75) << "unit_scale " << scale;
    ExpectSameFaces(mesh, back);
  }
}

class WriteObjTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("obj_writer_test_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::vector<std::string> Files() const {
    std::vector<std::string> names;
    for (const auto& entry : std::filesystem::directory_iterator(dir_)) {
      names.push_back(entry.path().filename().string());
    }
    return names;
  }

  std::filesystem::path dir_;
};

TEST_F(WriteObjTest, WritesAFileThatLoadsBackAndLeavesNoTemporaries) {
  const TriangleMesh mesh = Tetrahedron();
  const std::string path = (dir_ / "tet.obj").string();
  ASSERT_TRUE(WriteObj(mesh, path, 0.01, "tetrahedron").ok());
  // Overwriting is atomic too.
  ASSERT_TRUE(WriteObj(mesh, path, 0.01, "tetrahedron").ok());
  EXPECT_EQ(Files(), std::vector<std::string>{"tet.obj"});
  MeshLoadOptions options;
  options.unit_scale = 0.01;
  absl::StatusOr<TriangleMesh> back = LoadMesh(path, options);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(back->closed());
  ASSERT_EQ(back->vertices.size(), mesh.vertices.size());
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_LE(UlpDistance(back->vertices[i][k], mesh.vertices[i][k]), 1);
    }
  }
  ExpectSameFaces(mesh, *back);
  absl::StatusOr<std::string> text = ReadTextFile(path);
  ASSERT_TRUE(text.ok());
  EXPECT_EQ(*text, FormatObj(mesh, 0.01, "tetrahedron"));
}

TEST_F(WriteObjTest, RefusesInvalidInputAndWritesNothing) {
  const std::string path = (dir_ / "bad.obj").string();
  TriangleMesh mesh = Tetrahedron();
  for (const double scale : {0.0, -1.0, std::nan(""), double{INFINITY}}) {
    const absl::Status s = WriteObj(mesh, path, scale);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
    EXPECT_NE(s.message().find("unit_scale"), std::string::npos) << s;
  }
  // Finite in metres but not in file units.
  TriangleMesh huge = mesh;
  huge.vertices[1].x() = 1e300;
  EXPECT_EQ(WriteObj(huge, path, 1e-10).code(), absl::StatusCode::kInvalidArgument);
  TriangleMesh nan = mesh;
  nan.vertices[2].y() = std::nan("");
  const absl::Status s_nan = WriteObj(nan, path);
  EXPECT_NE(s_nan.message().find("vertex 2"), std::string::npos) << s_nan;
  TriangleMesh bad_face = mesh;
  bad_face.faces[3] = Eigen::Vector3i(0, 4, 2);
  const absl::Status s_face = WriteObj(bad_face, path);
  EXPECT_NE(s_face.message().find("face 3"), std::string::npos) << s_face;
  EXPECT_TRUE(Files().empty());
  EXPECT_FALSE(WriteObj(mesh, (dir_ / "missing" / "x.obj").string()).ok());
  EXPECT_TRUE(Files().empty());
}

}  // namespace
}  // namespace fingersynth
