#include "core/mesh.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "tests/test_data.h"

namespace fingersynth {
namespace {

namespace fs = std::filesystem;

std::string Msg(const absl::Status& s) { return std::string(s.message()); }

// A unit cube as quads, counter-clockwise seen from outside (vertex i has coordinates of bits of
// i).
constexpr char kCubeObj[] =
    "# cube\n"
    "mtllib cube.mtl\n"
    "o cube\n"
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 0 0 1\nv 1 0 1\nv 0 1 1\nv 1 1 1\n"
    "vt 0 0\nvn 0 0 1\n"
    "usemtl red\ns off\n"
    "f 1 3 4 2\n"   // z = 0
    "f 5 6 8 7\n"   // z = 1
    "f 1 2 6 5\n"   // y = 0
    "f 3 7 8 4\n"   // y = 1
    "f 1 5 7 3\n"   // x = 0
    "f 2 4 8 6\n";  // x = 1

TEST(ObjTest, ParsesCubeWithQuads) {
  absl::StatusOr<TriangleMesh> mesh = ParseObj(kCubeObj, "cube.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertices.size(), 8u);
  EXPECT_EQ(mesh->faces.size(), 12u);
  EXPECT_TRUE(mesh->closed());
  EXPECT_EQ(mesh->boundary_edges, 0);
  EXPECT_EQ(mesh->nonmanifold_edges, 0);
  EXPECT_EQ(mesh->dropped_degenerate_faces, 0);
  EXPECT_EQ(mesh->source, "cube.obj");
  EXPECT_TRUE(mesh->Bounds().min().isApprox(Vec3::Zero()));
  EXPECT_TRUE(mesh->Bounds().max().isApprox(Vec3::Ones()));
  // Fan triangulation of "f 1 3 4 2".
  EXPECT_EQ(mesh->faces[0], Eigen::Vector3i(0, 2, 3));
  EXPECT_EQ(mesh->faces[1], Eigen::Vector3i(0, 3, 1));
}

TEST(ObjTest, FaceTokenFormsWAndColourAndNegativeIndices) {
  const char* text =
      "v 0 0 0 1\n"               // w
      "v 1 0 0 0.5 0.25 0.125\n"  // colour
      "v 0 1 0\n"
      "v +1 1e0 -0\n"
      "f 1/1 2/2 3/3\n"
      "f 2//7 4//7 3//7\n"
      "f -4/1/1 -3/2/2 -1/3/3\n";
  absl::StatusOr<TriangleMesh> mesh = ParseObj(text, "forms.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->faces.size(), 3u);
  EXPECT_EQ(mesh->faces[0], Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(mesh->faces[1], Eigen::Vector3i(1, 3, 2));
  EXPECT_EQ(mesh->faces[2], Eigen::Vector3i(0, 1, 3));
  EXPECT_EQ(mesh->vertices[3], Vec3(1, 1, 0));
}

TEST(ObjTest, PentagonIsFanTriangulated) {
  absl::StatusOr<TriangleMesh> mesh =
      ParseObj("v 1 0 0\nv 0.3 0.95 0\nv -0.8 0.6 0\nv -0.8 -0.6 0\nv 0.3 -0.95 0\nf 1 2 3 4 5\n",
               "pentagon.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->faces.size(), 3u);
  EXPECT_EQ(mesh->faces[2], Eigen::Vector3i(0, 3, 4));
  EXPECT_EQ(mesh->boundary_edges, 5);
  EXPECT_FALSE(mesh->closed());
}

TEST(ObjTest, ForwardReferencesAreAllowed) {
  absl::StatusOr<TriangleMesh> mesh = ParseObj("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", "fwd.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->faces.size(), 1u);
}

TEST(ObjTest, IgnoresOtherStatementsCrlfAndContinuations) {
  const char* text =
      "# comment ending in a path C:\\models\\\r\n"
      "mtllib missing.mtl\r\n"
      "g group\r\no object\r\ns 1\r\nusemtl m\r\nusemap m\r\nvp 0.1 0.2\r\nl 1 2\r\n"
      "cstype bezier\r\n"
      "v 0 0 0 # trailing comment\r\n"
      "v 1 \\\r\n 0 0\r\n"  // continued vertex
      "vn 0 0 1\r\nvt 0.5 0.5\r\n"
      "v 0 1 0\r\n"
      "f 1 2 \\\n3\r\n"
      "\r\n   \t\r\n";
  absl::StatusOr<TriangleMesh> mesh = ParseObj(text, "crlf.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  ASSERT_EQ(mesh->vertices.size(), 3u);
  EXPECT_EQ(mesh->vertices[1], Vec3(1, 0, 0));
  ASSERT_EQ(mesh->faces.size(), 1u);
  EXPECT_EQ(mesh->faces[0], Eigen::Vector3i(0, 1, 2));
}

TEST(ObjTest, UnitScaleAppliesToVerticesAndDegenerateArea) {
  MeshLoadOptions options;
  options.unit_scale = 0.1;
  absl::StatusOr<TriangleMesh> mesh = ParseObj(kCubeObj, "dm.obj", options);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_TRUE(mesh->Bounds().max().isApprox(Vec3::Constant(0.1)));
  // Each cube triangle has 0.005 m² after scaling: a threshold above that drops them all.
  options.degenerate_area_m2 = 0.006;
  absl::StatusOr<TriangleMesh> none = ParseObj(kCubeObj, "dm.obj", options);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(Msg(none.status()).find("no faces left after dropping 12 degenerate"),
            std::string::npos)
      << none.status();
}

TEST(ObjTest, DegenerateFacesAreDroppedAndCounted) {
  const char* text =
      "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nv 1e-9 0 1e-9\n"
      "f 1 2 3\n"
      "f 1 1 2\n"   // repeated index
      "f 1 2 4\n"   // collinear
      "f 1 2 5\n";  // area 5e-10 m²: kept unless the threshold is raised
  absl::StatusOr<TriangleMesh> mesh = ParseObj(text, "degenerate.obj");
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->dropped_degenerate_faces, 2);
  EXPECT_EQ(mesh->faces.size(), 2u);
  MeshLoadOptions options;
  options.degenerate_area_m2 = 1e-6;
  mesh = ParseObj(text, "degenerate.obj", options);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->dropped_degenerate_faces, 3);
  EXPECT_EQ(mesh->faces.size(), 1u);
}

TEST(ObjTest, EdgeStatistics) {
  // Tetrahedron: closed.
  absl::StatusOr<TriangleMesh> tet =
      ParseObj("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n", "tet");
  ASSERT_TRUE(tet.ok()) << tet.status();
  EXPECT_TRUE(tet->closed());
  // Three triangles on one edge: non-manifold.
  absl::StatusOr<TriangleMesh> fan =
      ParseObj("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n", "fan");
  ASSERT_TRUE(fan.ok()) << fan.status();
  EXPECT_EQ(fan->nonmanifold_edges, 1);
  EXPECT_EQ(fan->boundary_edges, 6);
  EXPECT_FALSE(fan->closed());
}

struct BadObj {
  const char* text;
  int line;
  const char* message;
};

TEST(ObjTest, ErrorsNameFileAndLine) {
  const std::vector<BadObj> cases = {
      {"v 0 0 0\nv nan 0 0\n", 2, "non-finite"},
      {"v 0 0 0\nv 1 inf 0\n", 2, "non-finite"},
      {"v 0 0 0\n\nv 1 0 1e999\n", 3, "non-finite"},
      {"v 0 0 0\nv 1.0abc 0 0\n", 2, "expected a number"},
      {"v 0 0 0\nv 1,5 0 0\n", 2, "expected a number"},
      {"v 0 0\n", 1, "needs x y z"},
      {"v 0 0 0 w\n", 1, "expected a number"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", 4, "index 0"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\n# c\nf 1 2 4\n", 5, "out of range"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", 4, "out of range"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", 4, "out of range"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9223372036854775808\n", 4, "out of range"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", 4, "at least 3 vertices"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", 4, "expected a vertex index"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/a/1\n", 4, "malformed face vertex"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/1/1/1\n", 4, "malformed face vertex"},
      {"v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 /1\r\n", 4, "expected a vertex index"},
      {"v 0 0 0\nv 1 \\\n 0 0\nv 0 1 0\nf 1 2 3 \\\n 9\n", 5,
       "out of range"},  // continued statement
  };
  for (const BadObj& c : cases) {
    absl::StatusOr<TriangleMesh> mesh = ParseObj(c.text, "bad.obj");
    ASSERT_FALSE(mesh.ok()) << c.text;
    EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument) << mesh.status();
    const std::string prefix = "bad.obj:" + std::to_string(c.line) + ": ";
    EXPECT_EQ(Msg(mesh.status()).rfind(prefix, 0), 0u) << mesh.status() << " for\n" << c.text;
    EXPECT_NE(Msg(mesh.status()).find(c.message), std::string::npos) << mesh.status();
  }
}

TEST(ObjTest, NoFacesIsAnError) {
  for (const char* text : {"", "# nothing\n", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"}) {
    absl::StatusOr<TriangleMesh> mesh = ParseObj(text, "empty.obj");
    ASSERT_FALSE(mesh.ok());
    EXPECT_NE(Msg(mesh.status()).find("empty.obj: no faces"), std::string::npos) << mesh.status();
  }
}

TEST(ObjTest, RefusesMoreThanTheBounds) {
  MeshLoadOptions options;
  options.max_vertices = 7;
  absl::StatusOr<TriangleMesh> mesh = ParseObj(kCubeObj, "big.obj", options);
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(Msg(mesh.status()).find("big.obj:11: more than 7 vertices"), std::string::npos)
      << mesh.status();
  options = {};
  options.max_faces = 11;
  mesh = ParseObj(kCubeObj, "big.obj", options);
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(Msg(mesh.status()).find("big.obj:21: more than 11 faces"), std::string::npos)
      << mesh.status();
  // An index beyond max_vertices is refused at once.
  options = {};
  options.max_vertices = 100;
  mesh = ParseObj("f 1 2 1000\n", "idx.obj", options);
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(Msg(mesh.status()).find("idx.obj:1:"), std::string::npos) << mesh.status();
}

TEST(ObjTest, InvalidOptions) {
  for (double scale : {0.0, -1.0, std::nan(""), HUGE_VAL}) {
    MeshLoadOptions options;
    options.unit_scale = scale;
    EXPECT_FALSE(options.Validate().ok());
    EXPECT_FALSE(ParseObj(kCubeObj, "cube.obj", options).ok());
  }
  MeshLoadOptions options;
  options.degenerate_area_m2 = -1;
  EXPECT_FALSE(options.Validate().ok());
  options = {};
  options.max_faces = -1;
  EXPECT_FALSE(options.Validate().ok());
  EXPECT_TRUE(MeshLoadOptions{}.Validate().ok());
}

TEST(ObjTest, FinalizeMeshValidatesHandMadeMeshes) {
  TriangleMesh mesh;
  mesh.source = "hand";
  mesh.vertices = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0)};
  mesh.faces = {Eigen::Vector3i(0, 1, 3)};
  absl::Status s = FinalizeMesh(&mesh, {});
  EXPECT_FALSE(s.ok());
  EXPECT_NE(Msg(s).find("hand: face 0 references vertex 3"), std::string::npos) << s;
  mesh.faces = {Eigen::Vector3i(0, 1, 2)};
  mesh.vertices[1].x() = std::nan("");
  s = FinalizeMesh(&mesh, {});
  EXPECT_NE(Msg(s).find("hand: vertex 1 is not finite"), std::string::npos) << s;
  mesh.vertices[1].x() = 1;
  EXPECT_TRUE(FinalizeMesh(&mesh, {}).ok());
  EXPECT_EQ(mesh.boundary_edges, 3);
}

// Every prefix of a valid file parses or fails cleanly; so do random bytes and mutated files.
// Found by fuzz/fuzz_request.cc (fuzz/regressions/fuzz_request/synthesize_head_mesh_1e293): a
// collider mesh with coordinates of 1e293 m is finite, but every squared distance to it overflowed
// to infinity and one 4-frame request took minutes. FinalizeMesh (every loader, inline meshes and
// MeshGeometry::Build) refuses coordinates beyond MeshLoadOptions::max_coordinate_m (1e6 m).
TEST(ObjTest, FuzzCoordinatesBeyondTheBoundAreRefused) {
  absl::StatusOr<TriangleMesh> mesh =
      ParseObj("v 0 0 0\nv 1 0 0\nv 0 -6.5e293 0\nf 1 2 3\n", "far.obj");
  ASSERT_FALSE(mesh.ok());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(Msg(mesh.status()).find("far.obj: vertex 2 has a coordinate beyond ±1e+06 m"),
            std::string::npos)
      << mesh.status();
  // The bound is on metres, after unit_scale; exactly at it is accepted.
  MeshLoadOptions options;
  options.unit_scale = 0.001;
  EXPECT_TRUE(ParseObj("v 0 0 0\nv 1e9 0 0\nv 0 1e9 0\nf 1 2 3\n", "mm.obj", options).ok());
  options.unit_scale = 1;
  options.max_coordinate_m = 10;
  EXPECT_FALSE(ParseObj("v 0 0 0\nv 10.5 0 0\nv 0 1 0\nf 1 2 3\n", "m.obj", options).ok());
  EXPECT_TRUE(ParseObj("v 0 0 0\nv 10 0 0\nv 0 1 0\nf 1 2 3\n", "m.obj", options).ok());
  options.max_coordinate_m = 0;
  EXPECT_FALSE(options.Validate().ok());
}

TEST(ObjTest, NeverCrashesOnTruncatedOrGarbageInput) {
  const std::string cube = std::string(kCubeObj) + "f -1/2/3 -2//1 -3/4\nv 1e-3 2.5e+2 -7 1\n";
  int ok = 0;
  for (size_t n = 0; n <= cube.size(); ++n) {
    absl::StatusOr<TriangleMesh> mesh = ParseObj(std::string_view(cube).substr(0, n), "trunc.obj");
    if (mesh.ok()) {
      ++ok;
      for (const Eigen::Vector3i& f : mesh->faces) {
        for (int k = 0; k < 3; ++k) ASSERT_LT(f[k], static_cast<int>(mesh->vertices.size()));
      }
    } else {
      EXPECT_EQ(Msg(mesh.status()).rfind("trunc.obj", 0), 0u) << mesh.status();
    }
  }
  EXPECT_GT(ok, 0);
  std::mt19937 rng(12345);
  std::uniform_int_distribution<int> byte(0, 255);
  for (int trial = 0; trial < 2000; ++trial) {
    std::string junk(static_cast<size_t>(rng() % 300), '\0');
    for (char& c : junk) c = static_cast<char>(byte(rng));
    (void)ParseObj(junk, "junk.obj");
    std::string mutated = cube;
    for (int k = 0; k < 5; ++k) mutated[rng() % mutated.size()] = static_cast<char>(byte(rng));
    absl::StatusOr<TriangleMesh> mesh = ParseObj(mutated, "mutated.obj");
    if (mesh.ok()) {
      for (const Eigen::Vector3i& f : mesh->faces) {
        for (int k = 0; k < 3; ++k) ASSERT_LT(f[k], static_cast<int>(mesh->vertices.size()));
      }
    }
  }
  // Token soup from the OBJ vocabulary reaches the deeper code paths.
  const std::vector<std::string> vocabulary = {
      "v", "f",   "vt",    "vn",  "#", "\\", "\n",  "\r\n", " ",     "1",  "-1", "2", "-2", "3",
      "0", "0.5", "1e308", "nan", "/", "//", "1/2", "1//2", "1/2/3", "-0", "+1", "g", "\t"};
  for (int trial = 0; trial < 3000; ++trial) {
    std::string text;
    const int n = static_cast<int>(rng() % 60);
    for (int k = 0; k < n; ++k) text += vocabulary[rng() % vocabulary.size()] + " ";
    (void)ParseObj(text, "soup.obj");
  }
}

// -------------------------------------------------------------------------------------------------
// Files: OBJ through LoadMesh, and OFF, STL and PLY through CGAL.

class MeshFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           ("fingersynth_mesh_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string Write(const std::string& name, const std::string& contents) {
    const std::string path = (dir_ / name).string();
    std::ofstream out(path, std::ios::binary);
    out << contents;
    return path;
  }
  fs::path dir_;
};

constexpr char kCubeOff[] =
    "OFF\n"
    "# a unit cube\n"
    "8 6 0\n"
    "0 0 0\n1 0 0\n0 1 0\n1 1 0\n0 0 1\n1 0 1\n0 1 1\n1 1 1\n"
    "4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n";

constexpr char kCubePly[] =
    "ply\n"
    "format ascii 1.0\n"
    "comment a unit cube\n"
    "element vertex 8\n"
    "property float x\nproperty float y\nproperty float z\n"
    "element face 6\n"
    "property list uchar int vertex_indices\n"
    "end_header\n"
    "0 0 0\n1 0 0\n0 1 0\n1 1 0\n0 0 1\n1 0 1\n0 1 1\n1 1 1\n"
    "4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n";

// Tetrahedron, counter-clockwise from outside.
const std::vector<std::array<Vec3, 3>> kTetra = {{Vec3(0, 0, 0), Vec3(0, 1, 0), Vec3(1, 0, 0)},
                                                 {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 0, 1)},
                                                 {Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(0, 0, 1)},
                                                 {Vec3(0, 1, 0), Vec3(0, 0, 0), Vec3(0, 0, 1)}};

std::string AsciiStl() {
  std::string s = "solid tet\n";
  for (const auto& t : kTetra) {
    s += "  facet normal 0 0 0\n    outer loop\n";
    for (const Vec3& v : t) {
      s += "      vertex " + std::to_string(v.x()) + " " + std::to_string(v.y()) + " " +
           std::to_string(v.z()) + "\n";
    }
    s += "    endloop\n  endfacet\n";
  }
  return s + "endsolid tet\n";
}

std::string BinaryStl() {
  std::string s(80, ' ');
  s.replace(0, 10, "binary tet");
  const std::uint32_t n = static_cast<std::uint32_t>(kTetra.size());
  s.append(reinterpret_cast<const char*>(&n), 4);
  for (const auto& t : kTetra) {
    const float normal[3] = {0, 0, 0};
    s.append(reinterpret_cast<const char*>(normal), 12);
    for (const Vec3& v : t) {
      const float xyz[3] = {static_cast<float>(v.x()), static_cast<float>(v.y()),
                            static_cast<float>(v.z())};
      s.append(reinterpret_cast<const char*>(xyz), 12);
    }
    s.append(2, '\0');
  }
  return s;
}

TEST_F(MeshFileTest, LoadsObjByExtensionCaseInsensitive) {
  const std::string path = Write("cube.OBJ", kCubeObj);
  MeshLoadOptions options;
  options.unit_scale = 0.1;
  absl::StatusOr<TriangleMesh> mesh = LoadMesh(path, options);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->faces.size(), 12u);
  EXPECT_TRUE(mesh->closed());
  EXPECT_EQ(mesh->source, path);
  EXPECT_TRUE(mesh->Bounds().max().isApprox(Vec3::Constant(0.1)));
}

TEST_F(MeshFileTest, LoadErrors) {
  absl::StatusOr<TriangleMesh> mesh = LoadMesh((dir_ / "missing.obj").string());
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(Msg(mesh.status()).find("missing.obj"), std::string::npos);
  mesh = LoadMesh(Write("cube.xyz", kCubeObj));
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(Msg(mesh.status()).find("unsupported mesh format"), std::string::npos) << mesh.status();
  mesh = LoadMesh(dir_.string() + "/");
  EXPECT_FALSE(mesh.ok());
  MeshLoadOptions options;
  options.max_file_bytes = 100;
  mesh = LoadMesh(Write("cube.obj", kCubeObj), options);
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kResourceExhausted) << mesh.status();
  const std::string bad = Write("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n");
  mesh = LoadMesh(bad);
  EXPECT_NE(Msg(mesh.status()).find(bad + ":4: "), std::string::npos) << mesh.status();
}

TEST_F(MeshFileTest, LoadsOff) {
  MeshLoadOptions options;
  options.unit_scale = 0.5;
  absl::StatusOr<TriangleMesh> mesh = LoadMesh(Write("cube.off", kCubeOff), options);
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertices.size(), 8u);
  EXPECT_EQ(mesh->faces.size(), 12u);
  EXPECT_TRUE(mesh->closed());
  EXPECT_TRUE(mesh->Bounds().max().isApprox(Vec3::Constant(0.5)));
}

TEST_F(MeshFileTest, LoadsAsciiAndBinaryStl) {
  for (const auto& [name, contents] : {std::pair<std::string, std::string>{"ascii.stl", AsciiStl()},
                                       {"binary.STL", BinaryStl()}}) {
    absl::StatusOr<TriangleMesh> mesh = LoadMesh(Write(name, contents));
    ASSERT_TRUE(mesh.ok()) << name << ": " << mesh.status();
    // CGAL merges the repeated corners, so the tetrahedron is closed.
    EXPECT_EQ(mesh->vertices.size(), 4u) << name;
    EXPECT_EQ(mesh->faces.size(), 4u) << name;
    EXPECT_TRUE(mesh->closed()) << name;
    // Orientation is preserved: the volume is positive.
    double volume6 = 0;
    for (const Eigen::Vector3i& f : mesh->faces) {
      volume6 += mesh->vertices[f[0]].dot(mesh->vertices[f[1]].cross(mesh->vertices[f[2]]));
    }
    EXPECT_NEAR(volume6, 1.0, 1e-6) << name;
  }
}

TEST_F(MeshFileTest, LoadsAsciiAndBinaryPly) {
  absl::StatusOr<TriangleMesh> mesh = LoadMesh(Write("cube.ply", kCubePly));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->vertices.size(), 8u);
  EXPECT_EQ(mesh->faces.size(), 12u);
  EXPECT_TRUE(mesh->closed());
  // The same cube, binary little-endian.
  std::string bin =
      "ply\nformat binary_little_endian 1.0\nelement vertex 8\n"
      "property float x\nproperty float y\nproperty float z\n"
      "element face 6\nproperty list uchar int vertex_indices\nend_header\n";
  for (int i = 0; i < 8; ++i) {
    const float xyz[3] = {static_cast<float>(i & 1), static_cast<float>((i >> 1) & 1),
                          static_cast<float>((i >> 2) & 1)};
    bin.append(reinterpret_cast<const char*>(xyz), 12);
  }
  const int quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                           {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  for (const auto& q : quads) {
    bin += static_cast<char>(4);
    bin.append(reinterpret_cast<const char*>(q), 16);
  }
  mesh = LoadMesh(Write("cube_bin.ply", bin));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->faces.size(), 12u);
  EXPECT_TRUE(mesh->closed());
  // Truncating the binary body anywhere fails cleanly.
  for (size_t n = bin.size() - 1; n > bin.size() - 120; --n) {
    const std::string path = Write("trunc_bin.ply", bin.substr(0, n));
    absl::StatusOr<TriangleMesh> t = LoadMesh(path);
    EXPECT_FALSE(t.ok()) << n;
    EXPECT_NE(Msg(t.status()).find(path), std::string::npos) << t.status();
  }
}

TEST_F(MeshFileTest, MalformedOffAndPlyFailWithTheFileName) {
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"noheader.off", "8 6 0\n0 0 0\n"},
      {"badcounts.off", "OFF\n8 x 0\n"},
      {"truncated.off", "OFF\n8 6 0\n0 0 0\n1 0 0\n"},
      {"badindex.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n"},
      {"hugepolygon.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n1000000000 0 1 2\n"},
      {"nan.off", "OFF\n3 1 0\n0 nan 0\n1 0 0\n0 1 0\n3 0 1 2\n"},
      {"junk.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0.5.5\n3 0 1 2\n"},
      {"hugecounts.off", "OFF\n2000000000 2000000000 0\n"},
      {"binary.off", "OFF BINARY\n\x00\x00\x00\x03"},
      {"empty.off", ""},
      {"notply.ply", "plyx\n"},
      {"noend.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"},
      {"noformat.ply", "ply\nelement vertex 0\nend_header\n"},
      {"truncated.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
       "0 0 0\n1 0 0\n0 1 0\n3 0 1\n"},
      {"hugelist.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       "property float z\nelement face 1\nproperty list uint int vertex_indices\nend_header\n"
       "0 0 0\n1 0 0\n0 1 0\n4000000000 0 1 2\n"},
      {"badindex.ply",
       "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
       "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
       "0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"},
      {"badtype.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n"},
      {"truncated.stl", "binary header that is far too short"},
      {"shortbody.stl", BinaryStl().substr(0, 150)},
  };
  for (const auto& [name, contents] : cases) {
    const std::string path = Write(name, contents);
    absl::StatusOr<TriangleMesh> mesh = LoadMesh(path);
    ASSERT_FALSE(mesh.ok()) << name;
    EXPECT_NE(Msg(mesh.status()).find(path), std::string::npos) << mesh.status();
  }
  // OFF errors found by the pre-flight pass name the line.
  absl::StatusOr<TriangleMesh> mesh = LoadMesh((dir_ / "badindex.off").string());
  EXPECT_NE(Msg(mesh.status()).find("badindex.off:6: face 0"), std::string::npos) << mesh.status();
  MeshLoadOptions options;
  options.max_faces = 5;
  mesh = LoadMesh(Write("cube.off", kCubeOff), options);
  EXPECT_EQ(mesh.status().code(), absl::StatusCode::kResourceExhausted) << mesh.status();
}

// Found by fuzz/fuzz_mesh.cc (fuzz/regressions/fuzz_mesh/ply_vertex_z_int32: a binary cube whose
// "property float z" became "property int32 z"): CGAL's PLY reader looks properties up by name and
// casts them to the type it expects, so a vertex coordinate that is not float or double was a null
// pointer dereference (UBSan: member call on null pointer, PLY_reader.h:420), as were a colour
// channel or halfedge end of another type and a repeated property name. The pre-flight check
// refuses them, naming the element and property.
TEST_F(MeshFileTest, FuzzPlyPropertiesOfTypesCgalDoesNotReadAreRefused) {
  // A triangle; `extra_header` and `extra_rows` add an element after the face.
  auto ply = [](const std::string& vertex_properties, const std::string& vertex_rows,
                const std::string& extra_header = "", const std::string& extra_rows = "") {
    return "ply\nformat ascii 1.0\nelement vertex 3\n" + vertex_properties +
           "element face 1\nproperty list uchar int vertex_indices\n" + extra_header +
           "end_header\n" + vertex_rows + "3 0 1 2\n" + extra_rows;
  };
  const std::string xyz = "property float x\nproperty float y\nproperty float z\n";
  const std::string rows = "0 0 0\n1 0 0\n0 1 0\n";
  const std::vector<std::tuple<std::string, std::string, std::string>> cases = {
      {"z_int.ply", ply("property float x\nproperty float y\nproperty int z\n", rows),
       "element 'vertex' property 'z' is int32: it must be float or double"},
      {"x_list.ply",
       ply("property list uchar float x\nproperty float y\nproperty float z\n",
           "1 0 0 0\n1 1 0 0\n1 0 1 0\n"),
       "element 'vertex' property 'x' is a list of float32: it must be float or double"},
      {"twice.ply", ply(xyz + "property float y\n", "0 0 0 0\n1 0 0 0\n0 1 0 0\n"),
       "element 'vertex' has two properties named 'y'"},
      {"green_float.ply",
       ply(xyz + "property uchar red\nproperty uchar g\nproperty float green\nproperty uchar b\n",
           "0 0 0 1 2 3 4\n1 0 0 1 2 3 4\n0 1 0 1 2 3 4\n"),
       "element 'vertex' property 'green' is float32: it must be uchar (a colour channel)"},
      {"halfedge.ply", ply(xyz, rows, "element halfedge 1\nproperty float source\n", "0.5\n"),
       "element 'halfedge' property 'source' is float32: it must be uint"},
  };
  for (const auto& [name, contents, message] : cases) {
    const std::string path = Write(name, contents);
    absl::StatusOr<TriangleMesh> mesh = LoadMesh(path);
    ASSERT_FALSE(mesh.ok()) << name;
    EXPECT_EQ(mesh.status().code(), absl::StatusCode::kInvalidArgument) << mesh.status();
    EXPECT_NE(Msg(mesh.status()).find(path + ": " + message), std::string::npos) << mesh.status();
  }
  // What CGAL does read still loads: double coordinates, uchar colours, other properties of any
  // type (ignored).
  absl::StatusOr<TriangleMesh> mesh =
      LoadMesh(Write("ok.ply", ply("property double x\nproperty double y\nproperty double z\n"
                                   "property uchar red\nproperty uchar green\nproperty uchar blue\n"
                                   "property int16 confidence\n",
                                   "0 0 0 1 2 3 7\n1 0 0 1 2 3 7\n0 1 0 1 2 3 7\n")));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  EXPECT_EQ(mesh->faces.size(), 1u);
  // The fuzzer's input (its first byte picked PLY).
  std::ifstream in(
      ::fingersynth::testing::SourcePath("fuzz/regressions/fuzz_mesh/ply_vertex_z_int32"),
      std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  ASSERT_GT(ss.str().size(), 1u);
  mesh = LoadMesh(Write("fuzzed.ply", ss.str().substr(1)));
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(Msg(mesh.status()).find("property 'z' is int32"), std::string::npos) << mesh.status();
}

TEST_F(MeshFileTest, TruncatedOffAndPlyNeverCrash) {
  for (const auto& [name, contents] : {std::pair<std::string, std::string>{"t.off", kCubeOff},
                                       {"t.ply", kCubePly},
                                       {"t.stl", AsciiStl()}}) {
    int ok = 0;
    for (size_t n = 0; n <= contents.size(); ++n) {
      const std::string path = Write(name, contents.substr(0, n));
      absl::StatusOr<TriangleMesh> mesh = LoadMesh(path);
      if (mesh.ok()) {
        ++ok;
      } else {
        EXPECT_NE(Msg(mesh.status()).find(path), std::string::npos) << mesh.status();
      }
    }
    EXPECT_GT(ok, 0) << name;
  }
}

TEST_F(MeshFileTest, MutatedFilesNeverCrash) {
  std::string binary_ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  const float xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  binary_ply.append(reinterpret_cast<const char*>(xyz), sizeof(xyz));
  const int tri[3] = {0, 1, 2};
  binary_ply += static_cast<char>(3);
  binary_ply.append(reinterpret_cast<const char*>(tri), sizeof(tri));
  ASSERT_TRUE(LoadMesh(Write("ok.ply", binary_ply)).ok());
  std::mt19937 rng(99);
  std::uniform_int_distribution<int> byte(0, 255);
  int loaded = 0, refused = 0;
  for (const auto& [ext, original] : {std::pair<std::string, std::string>{".off", kCubeOff},
                                      {".ply", kCubePly},
                                      {".ply", binary_ply},
                                      {".stl", AsciiStl()},
                                      {".stl", BinaryStl()}}) {
    for (int trial = 0; trial < 150; ++trial) {
      std::string mutated = original;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int k = 0; k < edits; ++k) {
        const size_t at = rng() % mutated.size();
        switch (rng() % 3) {
          case 0:
            mutated[at] = static_cast<char>(byte(rng));
            break;
          case 1:
            mutated.erase(at, 1 + rng() % 8);
            break;
          default:
            mutated.insert(at, 1, "0123456789 -.\ne#"[rng() % 17]);
        }
        if (mutated.empty()) mutated = "x";
      }
      const std::string path = Write("mutated" + ext, mutated);
      absl::StatusOr<TriangleMesh> mesh = LoadMesh(path);
      if (mesh.ok()) {
        ++loaded;
        for (const Eigen::Vector3i& f : mesh->faces) {
          for (int k = 0; k < 3; ++k) ASSERT_LT(f[k], static_cast<int>(mesh->vertices.size()));
        }
        for (const Vec3& v : mesh->vertices) ASSERT_TRUE(v.allFinite());
      } else {
        ++refused;
        EXPECT_NE(Msg(mesh.status()).find(path), std::string::npos) << mesh.status();
      }
    }
  }
  EXPECT_GT(loaded, 0);
  EXPECT_GT(refused, 0);
  // A NaN corner in a binary STL is refused (CGAL's corner merging would hide it).
  std::string nan_stl = BinaryStl();
  const float nan = std::nanf("");
  std::memcpy(&nan_stl[84 + 12 + 4], &nan, 4);
  absl::StatusOr<TriangleMesh> mesh = LoadMesh(Write("nan.stl", nan_stl));
  ASSERT_FALSE(mesh.ok());
  EXPECT_NE(Msg(mesh.status()).find("non-finite"), std::string::npos) << mesh.status();
}

// -------------------------------------------------------------------------------------------------
// Real data (../shared/data).

TEST(RealMeshTest, ManipNetMeshes) {
  FS_REQUIRE_DATA("manipnet/meshes/cup1.obj");
  MeshLoadOptions dm;
  dm.unit_scale = 0.1;
  for (const char* name : {"cube_med", "cup1", "cyl_med", "mug1"}) {
    const std::string path = testing::DataPath(std::string("manipnet/meshes/") + name + ".obj");
    absl::StatusOr<TriangleMesh> mesh = LoadMesh(path, dm);
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->nonmanifold_edges, 0) << name;
    const Vec3 size = mesh->Bounds().sizes();
    EXPECT_GT(size.minCoeff(), 0.02) << name;  // centimetres, not metres or decimetres
    EXPECT_LT(size.maxCoeff(), 0.3) << name;
    std::cout << name << ": " << mesh->vertices.size() << " vertices, " << mesh->faces.size()
              << " faces, " << mesh->boundary_edges << " boundary edges, "
              << mesh->dropped_degenerate_faces << " degenerate dropped, size " << size.transpose()
              << " m\n";
  }
  absl::StatusOr<TriangleMesh> cube =
      LoadMesh(testing::DataPath("manipnet/meshes/cube_med.obj"), dm);
  ASSERT_TRUE(cube.ok());
  EXPECT_EQ(cube->vertices.size(), 8u);
  EXPECT_EQ(cube->faces.size(), 12u);
  EXPECT_TRUE(cube->closed());
  Vec3 centroid = Vec3::Zero();
  for (const Vec3& v : cube->vertices) centroid += v / 8;
  EXPECT_GT(centroid.norm(), 0.05);  // offset from its local origin (y ≈ −7.6 cm)
  EXPECT_LT(centroid.y(), -0.05);
  // Turned ~45° about the vertical: its box is about twice the cube's volume.
  const double box_volume = cube->Bounds().volume();
  EXPECT_NEAR(box_volume / (0.06 * 0.06 * 0.06), 2.0, 0.2);

  absl::StatusOr<TriangleMesh> cup = LoadMesh(testing::DataPath("manipnet/meshes/cup1.obj"), dm);
  ASSERT_TRUE(cup.ok());
  EXPECT_EQ(cup->boundary_edges, 6);
  EXPECT_FALSE(cup->closed());
}

TEST(RealMeshTest, YcbMeshes) {
  FS_REQUIRE_DATA("ycb/YcbMustardBottle/mesh.obj");
  for (const char* object : {"YcbMustardBottle", "YcbCrackerBox", "YcbGelatinBox",
                             "YcbTomatoSoupCan", "YcbMasterChefCan", "YcbPottedMeatCan"}) {
    // mesh.obj names a .mtl file that is not there: tolerated.
    absl::StatusOr<TriangleMesh> mesh =
        LoadMesh(testing::DataPath(std::string("ycb/") + object + "/mesh.obj"));
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_TRUE(mesh->closed()) << object << ": " << mesh->boundary_edges << " boundary, "
                                << mesh->nonmanifold_edges << " non-manifold";
    EXPECT_EQ(mesh->faces.size(), 15728u) << object;
    EXPECT_LT(mesh->Bounds().sizes().maxCoeff(), 0.35) << object;  // metres
    absl::StatusOr<TriangleMesh> collision =
        LoadMesh(testing::DataPath(std::string("ycb/") + object + "/collision.obj"));
    ASSERT_TRUE(collision.ok()) << collision.status();
    EXPECT_TRUE(collision->closed()) << object;
    std::cout << object << ": mesh " << mesh->vertices.size() << " v / " << mesh->faces.size()
              << " f (" << mesh->dropped_degenerate_faces << " degenerate dropped); collision "
              << collision->vertices.size() << " v / " << collision->faces.size() << " f, "
              << collision->boundary_edges << " boundary, " << collision->nonmanifold_edges
              << " non-manifold edges\n";
    EXPECT_TRUE(mesh->Bounds().contains(collision->Bounds().center())) << object;
  }
}

}  // namespace
}  // namespace fingersynth
