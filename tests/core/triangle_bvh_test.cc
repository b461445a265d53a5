// TriangleBvh against a brute-force scan of every triangle (the independent truth): random soups,
// a real mesh, degenerate and coincident triangles, hints that must not change the answer.
#include "core/triangle_bvh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "core/mesh.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

double BruteForceD2(const Vec3& p, const std::vector<Vec3>& v,
                    const std::vector<Eigen::Vector3i>& f) {
  double best = INFINITY;
  for (const Eigen::Vector3i& t : f) {
    int feature = 0;
    best = std::min(best,
                    (p - ClosestOnTriangle(p, v[t[0]], v[t[1]], v[t[2]], &feature)).squaredNorm());
  }
  return best;
}

void ExpectMatchesBruteForce(const std::vector<Vec3>& v, const std::vector<Eigen::Vector3i>& f,
                             const Eigen::AlignedBox3d& box, int queries, unsigned seed) {
  const TriangleBvh bvh(v, f);
  ASSERT_EQ(bvh.num_faces(), static_cast<int>(f.size()));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::uniform_int_distribution<int> face(-1, static_cast<int>(f.size()) - 1);
  const Vec3 pad = Vec3::Constant(0.25 * box.sizes().maxCoeff());
  for (int i = 0; i < queries; ++i) {
    Vec3 p;
    for (int k = 0; k < 3; ++k)
      p[k] = box.min()[k] - pad[k] + u(rng) * (box.sizes()[k] + 2 * pad[k]);
    const double truth = BruteForceD2(p, v, f);
    const ClosestFace c = bvh.Closest(p);
    ASSERT_GE(c.face, 0);
    ASSERT_EQ(c.squared_distance, truth) << "query " << i;
    // The reported face and point are consistent with the distance.
    int feature = 0;
    const Eigen::Vector3i& t = f[c.face];
    const Vec3 q = ClosestOnTriangle(p, v[t[0]], v[t[1]], v[t[2]], &feature);
    EXPECT_EQ((p - q).squaredNorm(), truth);
    EXPECT_EQ(c.feature, feature);
    EXPECT_EQ((c.point - q).norm(), 0.0);
    // Any hint gives the same distance.
    const int hint = face(rng);
    EXPECT_EQ(bvh.Closest(p, hint).squared_distance, truth) << "hint " << hint;
  }
}

TEST(TriangleBvh, RandomSoupsMatchBruteForce) {
  for (int n : {1, 2, 3, 4, 5, 17, 300, 2000}) {
    std::mt19937 rng(n);
    std::normal_distribution<double> g(0, 1);
    std::uniform_real_distribution<double> size(0.001, 0.2);
    std::vector<Vec3> v;
    std::vector<Eigen::Vector3i> f;
    Eigen::AlignedBox3d box;
    box.setEmpty();
    for (int i = 0; i < n; ++i) {
      const Vec3 c(g(rng), g(rng), g(rng));
      const double s = size(rng);
      for (int k = 0; k < 3; ++k) {
        v.push_back(c + s * Vec3(g(rng), g(rng), g(rng)));
        box.extend(v.back());
      }
      f.emplace_back(3 * i, 3 * i + 1, 3 * i + 2);
    }
    SCOPED_TRACE(n);
    ExpectMatchesBruteForce(v, f, box, 400, 7 + n);
  }
}

TEST(TriangleBvh, DegenerateAndCoincidentTrianglesMatchBruteForce) {
  // Many copies of the same triangle (every centroid coincides: no split separates them), slivers,
  // collinear and point triangles, and a far-away normal one.
  std::vector<Vec3> v = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 2, 2}, {3, 3, 3},
                         {4, 4, 4}, {5, 5, 5}, {5, 5, 5}, {5, 5, 5}, {1, 1e-12, 0},
                         {9, 0, 0}, {9, 1, 0}, {9, 0, 1}};
  std::vector<Eigen::Vector3i> f;
  for (int i = 0; i < 11; ++i) f.emplace_back(0, 1, 2);
  f.emplace_back(3, 4, 5);  // collinear
  f.emplace_back(6, 7, 8);  // a point
  f.emplace_back(0, 1, 9);  // a sliver
  f.emplace_back(10, 11, 12);
  Eigen::AlignedBox3d box;
  box.setEmpty();
  for (const Vec3& p : v) box.extend(p);
  ExpectMatchesBruteForce(v, f, box, 2000, 3);
}

TEST(TriangleBvh, RealMeshMatchesBruteForce) {
  FS_REQUIRE_DATA("manipnet/meshes/mug1.obj");
  auto mesh = LoadMesh(testing::DataPath("manipnet/meshes/mug1.obj"));
  ASSERT_TRUE(mesh.ok()) << mesh.status();
  Eigen::AlignedBox3d box;
  box.setEmpty();
  for (const Vec3& p : mesh->vertices) box.extend(p);
  ExpectMatchesBruteForce(mesh->vertices, mesh->faces, box, 300, 11);
  // Points on the surface (vertices and face centres) are at distance 0.
  const TriangleBvh bvh(mesh->vertices, mesh->faces);
  for (size_t i = 0; i < mesh->faces.size(); i += 97) {
    const Eigen::Vector3i& t = mesh->faces[i];
    const Vec3 c = (mesh->vertices[t[0]] + mesh->vertices[t[1]] + mesh->vertices[t[2]]) / 3;
    EXPECT_LT(bvh.Closest(c).squared_distance, 1e-24);
    EXPECT_EQ(bvh.Closest(mesh->vertices[t[0]]).squared_distance, 0.0);
  }
  // Median splits keep the tree shallow.
  EXPECT_LE(bvh.depth(), 2 + static_cast<int>(std::ceil(std::log2(mesh->faces.size()))));
}

TEST(TriangleBvh, EmptyTreeAndNonFiniteQueries) {
  const TriangleBvh empty;
  EXPECT_EQ(empty.Closest(Vec3::Zero()).face, -1);
  const std::vector<Vec3> v = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const std::vector<Eigen::Vector3i> f = {{0, 1, 2}};
  const TriangleBvh one(v, f);
  const ClosestFace nan = one.Closest(Vec3(NAN, 0, 0));
  EXPECT_EQ(nan.face, -1);
  EXPECT_TRUE(std::isnan(nan.squared_distance));
  EXPECT_EQ(one.Closest(Vec3(INFINITY, 0, 0)).face, -1);
  // Out-of-range hints are ignored.
  EXPECT_EQ(one.Closest(Vec3(0.2, 0.2, 1), 5).squared_distance, 1.0);
  EXPECT_EQ(one.Closest(Vec3(0.2, 0.2, 1), -7).squared_distance, 1.0);
}

}  // namespace
}  // namespace fingersynth
