// Wrist-trajectory features: the distance identity with the segment cost, invariance of the
// reference frames, and the PCA projection.
#include "index/features.h"

#include <gtest/gtest.h>

#include <random>

#include "core/geometry.h"
#include "tests/core/test_skeletons.h"

namespace fingersynth {
namespace {

Quat RandomQuat(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Quat q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized();
}

TEST(Features, SquaredDistanceIsTheRmsOfTheCostTerms) {
  std::mt19937 rng(3);
  FeatureSpec spec;
  spec.samples = 6;
  spec.position_weight = 2.0;
  spec.rotation_weight = 0.3;
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  for (int trial = 0; trial < 20; ++trial) {
    WristTrajectory a, b;
    for (int i = 0; i < spec.samples; ++i) {  // exactly `samples` poses: no resampling
      a.positions.emplace_back(u(rng), u(rng), u(rng));
      b.positions.emplace_back(u(rng), u(rng), u(rng));
      a.rotations.push_back(RandomQuat(rng));
      b.rotations.push_back(RandomQuat(rng));
    }
    double expected = 0;
    for (int i = 0; i < spec.samples; ++i) {
      const double dp = (a.positions[i] - b.positions[i]).norm();
      const double dr =
          (a.rotations[i].toRotationMatrix() - b.rotations[i].toRotationMatrix()).norm();
      expected += spec.position_weight * spec.position_weight * dp * dp +
                  spec.rotation_weight * spec.rotation_weight * dr * dr;
    }
    expected /= spec.samples;
    const std::vector<float> fa = RawFeature(a, spec), fb = RawFeature(b, spec);
    ASSERT_EQ(static_cast<int>(fa.size()), spec.raw_dim());
    double d2 = 0;
    for (size_t i = 0; i < fa.size(); ++i) d2 += (fa[i] - fb[i]) * (fa[i] - fb[i]);
    EXPECT_NEAR(d2, expected, 1e-5 * (1 + expected));
  }
}

TEST(Features, ResamplingInterpolatesUniformly) {
  FeatureSpec spec;
  spec.samples = 3;
  spec.position_weight = 1.0;
  spec.rotation_weight = 1.0;
  WristTrajectory t;
  for (int i = 0; i < 5; ++i) {  // x = 0 .. 0.4, constant rotation
    t.positions.emplace_back(0.1 * i, 0, 0);
    t.rotations.push_back(Quat::Identity());
  }
  const std::vector<float> f = RawFeature(t, spec);
  const double s = 1.0 / std::sqrt(3.0);
  EXPECT_NEAR(f[0], 0.0, 1e-7);
  EXPECT_NEAR(f[12], 0.2 * s, 1e-6);  // middle sample at frame 2
  EXPECT_NEAR(f[24], 0.4 * s, 1e-6);
  EXPECT_NEAR(f[3], s, 1e-6);  // R(0,0) of the identity
  // A one-pose trajectory is allowed (every sample is that pose).
  WristTrajectory one;
  one.positions.push_back(Vec3(1, 2, 3));
  one.rotations.push_back(Quat::Identity());
  const std::vector<float> g = RawFeature(one, spec);
  EXPECT_NEAR(g[24 + 2], 3 * s, 1e-6);
}

TEST(Features, HeadingFrameKeepsOnlyTheTwistAboutUp) {
  const Quat yaw(Eigen::AngleAxisd(0.7, Vec3::UnitY()));
  const Quat swing(Eigen::AngleAxisd(0.4, Vec3(1, 0, 0.5).normalized()));
  Iso3 t = Iso3::Identity();
  t.linear() = (yaw * swing).toRotationMatrix();
  t.translation() = Vec3(1, 2, 3);
  const Iso3 h = HeadingFrame(t, 1);
  EXPECT_TRUE(h.translation().isApprox(Vec3(1, 2, 3)));
  // The heading's rotation is about y only, and the remainder has no twist about y.
  const Eigen::AngleAxisd aa(Quat(h.linear()));
  EXPECT_TRUE(std::abs(aa.angle()) < 1e-12 || std::abs(std::abs(aa.axis().y()) - 1) < 1e-9);
  const Quat rest(h.linear().transpose() * t.linear());
  EXPECT_NEAR(rest.y(), 0.0, 1e-12);
  // Adding a yaw to the input adds it to the heading.
  Iso3 turned = Iso3::Identity();
  turned.linear() = Eigen::AngleAxisd(0.5, Vec3::UnitY()).toRotationMatrix();
  const Iso3 h2 = HeadingFrame(turned * t, 1);
  EXPECT_TRUE((h2.linear()).isApprox(turned.linear() * h.linear(), 1e-9));
}

// A take of one body with a left hand whose root walks and turns; `world` moves everything.
Take MakeTake(const Iso3& world, std::shared_ptr<const MeshGeometry> sphere) {
  const Skeleton sk = testing::MakeHandsSkeleton("", false, false, true, false);
  Motion m = testing::MakeRestMotion(sk, 40);
  int wrist = -1;
  for (int j = 0; j < sk.num_joints(); ++j) {
    if (sk.joint(j).name == "LeftHand") wrist = j;
  }
  for (int t = 0; t < m.num_frames(); ++t) {
    Iso3 root = Iso3::Identity();
    root.translation() = Vec3(0.01 * t, 1.0 + 0.002 * t, -0.005 * t);
    root.linear() =
        (Eigen::AngleAxisd(0.02 * t, Vec3::UnitY()) * Eigen::AngleAxisd(0.1, Vec3::UnitX()))
            .toRotationMatrix();
    root = world * root;
    m.mutable_channels()(t, 0) = root.translation().x();
    m.mutable_channels()(t, 1) = root.translation().y();
    m.mutable_channels()(t, 2) = root.translation().z();
    m.SetLocalRotation(t, 0, Quat(root.linear()));
    m.SetLocalRotation(t, wrist, Quat(Eigen::AngleAxisd(0.03 * t, Vec3(0, 0, 1))));
  }
  Take take;
  take.name = "synthetic";
  take.motions.push_back({"body", "", 1.0, std::make_shared<Motion>(std::move(m))});
  TakeHand hand;
  hand.side = Side::kLeft;
  auto map = DetectHandMap(sk, Side::kLeft);
  EXPECT_TRUE(map.ok()) << map.status();
  hand.map = *map;
  auto resolved = ResolveHandMap(hand.map, sk);
  EXPECT_TRUE(resolved.ok());
  hand.resolved = *resolved;
  take.hands.push_back(hand);
  Collider ball;
  ball.name = "ball";
  ball.class_name = "ball";
  ball.geometry = std::move(sphere);
  ball.pose.kind = ColliderPoseSource::Kind::kStatic;
  ball.pose.offset = world * Eigen::Translation3d(0.3, 1.0, 0.1);
  take.colliders.push_back(ball);
  return take;
}

TEST(Features, ReferenceFramesMakeFeaturesInvariantToWorldPlacementAndHeading) {
  auto sphere = MeshGeometry::Build(testing::MakeSphereMesh(0.04, Vec3(0.01, 0.02, 0)));
  ASSERT_TRUE(sphere.ok());
  Iso3 moved = Iso3::Identity();
  moved.linear() = Eigen::AngleAxisd(1.1, Vec3::UnitY()).toRotationMatrix();
  moved.translation() = Vec3(2, 0.5, -3);
  const Take a = MakeTake(Iso3::Identity(), *sphere);
  const Take b = MakeTake(moved, *sphere);
  FeatureSpec spec;
  for (int collider : {-1, 0}) {
    const WristTrajectory ta = SegmentWristTrajectory(a, 0, collider, 5, 35, 1);
    const WristTrajectory tb = SegmentWristTrajectory(b, 0, collider, 5, 35, 1);
    ASSERT_EQ(ta.size(), 30);
    for (int i = 0; i < ta.size(); ++i) {
      EXPECT_TRUE(ta.positions[i].isApprox(tb.positions[i], 1e-9)) << collider << " " << i;
      EXPECT_NEAR(ta.rotations[i].angularDistance(tb.rotations[i]), 0.0, 1e-9);
    }
    const std::vector<float> fa = RawFeature(ta, spec), fb = RawFeature(tb, spec);
    for (size_t i = 0; i < fa.size(); ++i) EXPECT_NEAR(fa[i], fb[i], 1e-5);
  }
  // The interaction frame is centred on the mesh's bounds centre: a wrist at that centre is at 0.
  const Iso3 ref = SegmentReferenceFrame(a, 0, 0, 0, 0, 1);
  EXPECT_TRUE(ref.translation().isApprox(Vec3(0.31, 1.02, 0.1), 1e-9));
  // A moving world yaw between frames does not change the heading-relative trajectory of a free
  // segment, but does change the world trajectory (the check is not vacuous).
  EXPECT_FALSE(
      a.motion_of(a.hands[0])
          .GlobalTransform(10, a.hands[0].resolved.wrist)
          .translation()
          .isApprox(
              b.motion_of(b.hands[0]).GlobalTransform(10, b.hands[0].resolved.wrist).translation(),
              1e-3));
}

TEST(Features, ProjectionKeepsDistancesAndFindsTheSubspace) {
  std::mt19937 rng(5);
  std::normal_distribution<float> n(0, 1);
  const int rows = 400, raw = 24;
  // Data in a 3-D subspace of R^24 plus tiny noise.
  std::vector<float> basis(3 * raw);
  for (float& x : basis) x = n(rng);
  std::vector<float> x(rows * raw);
  for (int r = 0; r < rows; ++r) {
    const float a = n(rng), b = n(rng), c = n(rng);
    for (int d = 0; d < raw; ++d) {
      x[r * raw + d] = a * basis[d] + b * basis[raw + d] + c * basis[2 * raw + d] + 1e-4f * n(rng);
    }
  }
  FeatureSpec spec;
  spec.pca_variance = 0.999;
  spec.max_dims = 24;
  const FeatureProjection p = FeatureProjection::Fit(x, rows, raw, spec);
  EXPECT_EQ(p.dim, 3);
  EXPECT_GT(p.kept_variance, 0.999);
  // Orthonormal columns.
  for (int i = 0; i < p.dim; ++i) {
    for (int j = 0; j < p.dim; ++j) {
      double dot = 0;
      for (int d = 0; d < raw; ++d) dot += p.basis[d * p.dim + i] * p.basis[d * p.dim + j];
      EXPECT_NEAR(dot, i == j ? 1.0 : 0.0, 1e-5);
    }
  }
  const std::vector<float> y = p.Apply(x.data(), rows);
  for (int r = 1; r < 50; ++r) {
    double dx = 0, dy = 0;
    for (int d = 0; d < raw; ++d) dx += std::pow(x[r * raw + d] - x[d], 2);
    for (int d = 0; d < p.dim; ++d) dy += std::pow(y[r * p.dim + d] - y[d], 2);
    EXPECT_NEAR(std::sqrt(dy), std::sqrt(dx), 1e-3 * (1 + std::sqrt(dx)));
  }
  // pca_variance = 1 keeps the raw features.
  spec.pca_variance = 1.0;
  const FeatureProjection id = FeatureProjection::Fit(x, rows, raw, spec);
  EXPECT_EQ(id.dim, raw);
  EXPECT_TRUE(id.basis.empty());
  EXPECT_EQ(id.Apply(x.data(), rows), x);
  // max_dims caps the dimension.
  spec.pca_variance = 0.999999;
  spec.max_dims = 2;
  EXPECT_EQ(FeatureProjection::Fit(x, rows, raw, spec).dim, 2);
}

TEST(Features, SpecJsonRoundTripsAndRejectsBadValues) {
  FeatureSpec s;
  s.samples = 5;
  s.rotation_weight = 0.4;
  auto back = FeatureSpec::FromJson(s.ToJson(), "spec");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->ToJson(), s.ToJson());
  EXPECT_FALSE(FeatureSpec::FromJson(R"({"samples": 1})", "spec").ok());
  EXPECT_FALSE(FeatureSpec::FromJson(R"({"sample": 4})", "spec").ok());
  EXPECT_FALSE(
      FeatureSpec::FromJson(R"({"position_weight": 0, "rotation_weight": 0})", "spec").ok());
}

}  // namespace
}  // namespace fingersynth
