#include "core/correction.h"

#include <gtest/gtest.h>

#include "tests/core/test_hand.h"

namespace fingersynth {
namespace {

class CorrectionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NO_FATAL_FAILURE(testing::BuildLeftTestHand(&skeleton_, &model_));
    motion_ = testing::MakeRestMotion(skeleton_);
    motion_.GlobalTransforms(0, &globals_);
  }

  // Index finger flexed by (mcp, pip, dip) degrees about the model's flexion axes.
  std::vector<Quat> IndexPose(double mcp, double pip, double dip) const {
    const FingerChainModel& c = model_->chain(1);
    return {ComposeFromLimit(c.limits[0], {mcp * kDegToRad, 0, 0}),
            ComposeFromLimit(c.limits[1], {pip * kDegToRad, 0, 0}),
            ComposeFromLimit(c.limits[2], {dip * kDegToRad, 0, 0})};
  }

  std::shared_ptr<const MeshGeometry> Sphere(double r, const Vec3& centre) const {
    TriangleMesh mesh = testing::MakeSphereMesh(r, centre);
    EXPECT_TRUE(FinalizeMesh(&mesh, {}).ok());
    auto g = MeshGeometry::Build(std::move(mesh));
    EXPECT_TRUE(g.ok()) << g.status();
    return *g;
  }

  Skeleton skeleton_;
  std::unique_ptr<HandModel> model_;
  Motion motion_;
  std::vector<Iso3> globals_;
};

TEST_F(CorrectionTest, FlexionCurlsTowardThePalm) {
  // Palms face −y in the test skeleton: a flexed fingertip must be lower than the flat one.
  const Iso3 base = model_->ChainBase(globals_, 1);
  const auto flat = ChainPositions(model_->chain(1), base, IndexPose(0, 0, 0));
  const auto bent = ChainPositions(model_->chain(1), base, IndexPose(30, 60, 30));
  EXPECT_LT(bent.back().y(), flat.back().y() - 0.02);
}

TEST_F(CorrectionTest, FingerPosedIntoASphereIsPushedOutAndKeepsContact) {
  const Iso3 base = model_->ChainBase(globals_, 1);
  const std::vector<Quat> pose = IndexPose(35, 70, 40);
  const std::vector<Vec3> pts = ChainPositions(model_->chain(1), base, pose);
  // A 3 cm ball whose surface the middle phalanx sinks into by about 8 mm.
  const Vec3 mid = 0.5 * (pts[1] + pts[2]);
  const Vec3 palm_side = Vec3(0, -1, 0);
  const double r = 0.03, radius = model_->radius(1, 1);
  const auto sphere = Sphere(r, mid + palm_side * (r + radius - 0.008));
  const PlacedCollider placed = PlacedCollider::At(sphere.get(), Iso3::Identity());
  const std::vector<PlacedCollider> colliders = {placed};

  CorrectionOptions options;
  options.tolerance_m = 5e-5;
  const FingerCorrection fc = CorrectFinger(*model_, 1, base, pose, colliders, options);
  EXPECT_GT(fc.depth_before, 0.006);
  EXPECT_LE(fc.depth_after, 1e-4) << "passes " << fc.passes;
  // Independent check of the result: every capsule's axis stays ≥ radius − 0.1 mm from the centre.
  const std::vector<Vec3> out = ChainPositions(model_->chain(1), base, fc.rotations);
  std::vector<Capsule> caps;
  model_->FingerCapsules(1, out, &caps);
  double min_clearance = 1e9;
  for (const Capsule& c : caps) {
    for (int i = 0; i <= 200; ++i) {
      const Vec3 p = c.a + (c.b - c.a) * (i / 200.0);
      const double clearance = (p - (mid + palm_side * (r + radius - 0.008))).norm() - r - c.radius;
      min_clearance = std::min(min_clearance, clearance);
    }
  }
  // Faceting of the 48×96 sphere is below 0.1 mm at this size.
  EXPECT_GT(min_clearance, -2e-4);
  EXPECT_LT(min_clearance, 1.5e-3) << "the finger should still touch the ball";
  // Limits respected, bone lengths preserved, change reported.
  for (int j = 0; j < 3; ++j) {
    EXPECT_TRUE(WithinLimit(model_->chain(1).limits[j], fc.rotations[j], 1e-6));
    EXPECT_NEAR((out[j + 1] - out[j]).norm(), (pts[j + 1] - pts[j]).norm(), 1e-9);
  }
  double total = 0;
  for (double c : fc.change) total += c;
  EXPECT_GT(total, 0.01);
}

TEST_F(CorrectionTest, FreeFingerIsUntouched) {
  const Iso3 base = model_->ChainBase(globals_, 1);
  const std::vector<Quat> pose = IndexPose(20, 30, 10);
  const auto far = Sphere(0.03, Vec3(0, -1, 0));
  const std::vector<PlacedCollider> colliders = {PlacedCollider::At(far.get(), Iso3::Identity())};
  const FingerCorrection fc = CorrectFinger(*model_, 1, base, pose, colliders);
  EXPECT_EQ(fc.passes, 0);
  EXPECT_EQ(fc.depth_before, 0);
  for (int j = 0; j < 3; ++j) EXPECT_LT(GeodesicAngle(fc.rotations[j], pose[j]), 1e-12);
}

TEST_F(CorrectionTest, WholeHandAgainstAPlacedTable) {
  // A flat hand lowered into a table whose top is 4 mm below the finger axes: every finger is
  // pushed up.
  const Vec3 wrist = globals_[model_->hand().wrist].translation();
  TriangleMesh box =
      testing::MakeBoxMesh(wrist + Vec3(-0.5, -0.5, -0.5), wrist + Vec3(0.5, -0.004, 0.5));
  ASSERT_TRUE(FinalizeMesh(&box, {}).ok());
  const auto table = *MeshGeometry::Build(std::move(box));
  const std::vector<PlacedCollider> colliders = {PlacedCollider::At(table.get(), Iso3::Identity())};
  const HandCorrection hc = CorrectHandPose(*model_, motion_, 0, globals_, colliders);
  // The four fingers lift off by extending at the MCP (the test thumb sits lower, in the palm's
  // plane below the fingers, and cannot clear the table within its limits).
  for (int f = 1; f < kNumFingers; ++f) {
    EXPECT_GT(hc.fingers[f].depth_before, 0.003) << FingerName(f);
    EXPECT_LE(hc.fingers[f].depth_after, 5e-4) << FingerName(f);
  }
  EXPECT_GT(hc.magnitude, 0);
}

TEST(RotationDifferenceNormTest, MatchesFrobeniusNorm) {
  const Quat a = QuatExp(Vec3(0.3, 0.1, -0.2)), b = QuatExp(Vec3(-0.5, 0.4, 0.9));
  const double frob = (a.toRotationMatrix() - b.toRotationMatrix()).norm();
  EXPECT_NEAR(RotationDifferenceNorm(a, b), frob, 1e-12);
}

}  // namespace
}  // namespace fingersynth
