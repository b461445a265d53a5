// Fingertip contact (core/contact.h) against independent truth: clearances against analytic
// distances, and closing to contact against a fine scan of the same curl path.
#include "core/contact.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/analytic_geometry.h"
#include "core/correction.h"
#include "core/distance_grid.h"
#include "core/geometry.h"
#include "core/ik.h"
#include "tests/core/test_hand.h"
#include "tests/core/test_skeletons.h"

namespace fingersynth {
namespace {

TEST(TipClearance, IsTheDistanceToTheNearestSphereMinusTheRadius) {
  auto small = *SphereGeometry::Build(0.02);
  auto big = *SphereGeometry::Build(0.05);
  const std::vector<PlacedCollider> colliders = {
      PlacedCollider::At(small.get(), Iso3(Eigen::Translation3d(0.1, 0, 0))),
      PlacedCollider::At(big.get(), Iso3(Eigen::Translation3d(0, 0.2, 0)))};
  const Vec3 tip(0.1, 0.05, 0);  // 30 mm from the small sphere's surface, 100 mm from the big's
  EXPECT_NEAR(TipClearance(tip, 0.008, colliders, 1.0), 0.03 - 0.008, 1e-12);
  const Vec3 near_big(0, 0.14, 0);  // 10 mm from the big sphere, 105 mm from the small one
  EXPECT_NEAR(TipClearance(near_big, 0.008, colliders, 1.0), 0.01 - 0.008, 1e-12);
  const Vec3 inside(0.1, 0.01, 0);  // 10 mm inside the small sphere
  EXPECT_NEAR(TipClearance(inside, 0.008, colliders, 1.0), -0.018, 1e-12);
  // The cap: nothing nearer than it gives the cap itself.
  EXPECT_EQ(TipClearance(Vec3(3, 3, 3), 0.008, colliders, 0.25), 0.25);
  EXPECT_EQ(TipClearance(tip, 0.008, {}, 0.5), 0.5);
}

class CloseToContactTest : public testing::LeftTestHandTest {
 protected:
  double TipRadius() const { return model_->radius(1, model_->num_bones(1) - 1); }
  Vec3 Tip(const std::vector<Quat>& q) const {
    return ChainPositions(model_->chain(1), base_, q).back();
  }
  double Clearance(const std::vector<Quat>& q, std::span<const PlacedCollider> c) const {
    return TipClearance(Tip(q), TipRadius(), c, 1.0);
  }
  // The curl path evaluated independently: every flexion + u, clamped to its limits.
  std::vector<Quat> Curled(const std::vector<Quat>& q, double u) const {
    const FingerChainModel& c = model_->chain(1);
    std::vector<Quat> out = q;
    for (int j = 0; j < c.size(); ++j) {
      LimitAngles a = DecomposeForLimit(c.limits[j], q[j]);
      a.flex = std::clamp(a.flex + u, c.limits[j].flex_min, c.limits[j].flex_max);
      out[j] = ComposeFromLimit(c.limits[j], a);
    }
    return out;
  }
  // The first u (from 0 outward in the direction `sign`, steps of 0.01°) whose clearance reaches
  // `target`; NaN when none within `max`.
  double FirstTouch(const std::vector<Quat>& q, std::span<const PlacedCollider> c, double target,
                    double sign, double max) const {
    for (double u = 0; u <= max; u += 0.01 * kDegToRad) {
      if (Clearance(Curled(q, sign * u), c) <= target) return sign * u;
    }
    return std::nan("");
  }
};

// The palm faces −y and the fingers point along +x: a table top below the palm, its surface the
// plane y = −h (the half-space z ≤ 0 turned so that +z maps to +y).
PlacedCollider TableBelow(const HalfSpaceGeometry* table, double h) {
  const Iso3 pose =
      Eigen::Translation3d(0, -h, 0) * Eigen::AngleAxisd(-0.5 * kPi, Vec3::UnitX());  // +z → +y
  return PlacedCollider::At(table, pose);
}

TEST_F(CloseToContactTest, CurlsAnOpenFingerOntoATableBelowIt) {
  auto table = HalfSpaceGeometry::Build();
  const std::vector<Quat> pose = IndexPose(10, 10, 5);
  // The table 12 mm below the tip's lowest point.
  const double h = -(Tip(pose).y() - TipRadius()) + 0.012;
  const std::vector<PlacedCollider> colliders = {TableBelow(table.get(), h)};
  ASSERT_NEAR(Clearance(pose, colliders), 0.012, 1e-9);
  ContactCloseOptions o;
  std::vector<Quat> out;
  const ContactCloseResult r = CloseToContact(*model_, 1, base_, pose, colliders, o, &out);
  EXPECT_TRUE(r.in_reach);
  EXPECT_TRUE(r.touching);
  EXPECT_GT(r.curl_rad, 0);
  EXPECT_NEAR(r.clearance_before, 0.012, 1e-9);
  EXPECT_LE(r.clearance_after, o.target_m);
  EXPECT_NEAR(r.clearance_after, Clearance(out, colliders), 1e-12);
  // The same point as a fine scan of the curl path finds (the bisection's resolution is
  // max_curl / scan_steps / 2^bisect_steps).
  const double truth = FirstTouch(pose, colliders, o.target_m, 1.0, o.max_curl_rad);
  ASSERT_TRUE(std::isfinite(truth));
  const double resolution = o.max_curl_rad / o.scan_steps / std::pow(2.0, o.bisect_steps);
  EXPECT_NEAR(r.curl_rad, truth, resolution + 0.01 * kDegToRad);
  // The result is the curl path's pose: the abduction and twist kept, the limits respected.
  const FingerChainModel& c = model_->chain(1);
  for (int j = 0; j < c.size(); ++j) {
    EXPECT_TRUE(WithinLimit(c.limits[j], out[j], 1e-9));
    EXPECT_LT(GeodesicAngle(out[j], Curled(pose, r.curl_rad)[j]), 1e-9);
  }
  // And the tip ends just at the surface, not far into it.
  EXPECT_GT(r.clearance_after, -0.003);
}

TEST_F(CloseToContactTest, OpensACurledFingerTowardASurfaceBeyondIt) {
  // A ball where the straight finger's tip is: curling further leads away from it, opening
  // reaches it.
  const std::vector<Quat> flat = IndexPose(0, 0, 0);
  const Vec3 along = (Tip(flat) - ChainPositions(model_->chain(1), base_, flat)[2]).normalized();
  auto ball = *SphereGeometry::Build(0.03);
  const std::vector<PlacedCollider> colliders = {PlacedCollider::At(
      ball.get(), Iso3(Eigen::Translation3d(Tip(flat) + along * (0.03 + TipRadius()))))};
  ASSERT_NEAR(Clearance(flat, colliders), 0, 1e-9);
  const std::vector<Quat> curled = IndexPose(5, 6, 4);
  const double before = Clearance(curled, colliders);
  ASSERT_GT(before, 0.003);
  ASSERT_LT(before, 0.02);
  ContactCloseOptions o;
  std::vector<Quat> out;
  const ContactCloseResult r = CloseToContact(*model_, 1, base_, curled, colliders, o, &out);
  EXPECT_TRUE(r.touching);
  EXPECT_LT(r.curl_rad, 0);
  EXPECT_LE(Clearance(out, colliders), o.target_m);
  const double truth = FirstTouch(curled, colliders, o.target_m, -1.0, o.max_curl_rad);
  ASSERT_TRUE(std::isfinite(truth));
  EXPECT_NEAR(r.curl_rad, truth, o.max_curl_rad / o.scan_steps / 256 + 0.01 * kDegToRad);
}

TEST_F(CloseToContactTest, LeavesFingersOutOfReachOrOffThePathAlone) {
  auto table = HalfSpaceGeometry::Build();
  const std::vector<Quat> pose = IndexPose(10, 10, 5);
  ContactCloseOptions o;
  std::vector<Quat> out;
  // 50 mm below the tip: beyond the 20 mm reach.
  const double h = -(Tip(pose).y() - TipRadius()) + 0.05;
  const std::vector<PlacedCollider> far = {TableBelow(table.get(), h)};
  ContactCloseResult r = CloseToContact(*model_, 1, base_, pose, far, o, &out);
  EXPECT_FALSE(r.in_reach);
  EXPECT_FALSE(r.touching);
  EXPECT_EQ(r.curl_rad, 0);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(out[j].coeffs(), pose[j].coeffs());
  // A ball beside the fingertip (across the finger, +z), 10 mm away: within reach, but curling
  // moves the tip in the x–y plane, never nearer than the ball's side.
  auto ball = *SphereGeometry::Build(0.01);
  const Vec3 side = Tip(pose) + Vec3(0, 0, TipRadius() + 0.01 + 0.01);
  const std::vector<PlacedCollider> beside = {
      PlacedCollider::At(ball.get(), Iso3(Eigen::Translation3d(side)))};
  ASSERT_NEAR(Clearance(pose, beside), 0.01, 1e-9);
  r = CloseToContact(*model_, 1, base_, pose, beside, o, &out);
  EXPECT_TRUE(r.in_reach);
  EXPECT_FALSE(r.touching);
  EXPECT_EQ(r.curl_rad, 0);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(out[j].coeffs(), pose[j].coeffs());
  // Already touching: nothing moves.
  const double h2 = -(Tip(pose).y() - TipRadius()) + 0.0005;
  const std::vector<PlacedCollider> touching = {TableBelow(table.get(), h2)};
  r = CloseToContact(*model_, 1, base_, pose, touching, o, &out);
  EXPECT_TRUE(r.touching);
  EXPECT_EQ(r.curl_rad, 0);
}

// A plate thinner than the distance grid's cell has no lattice point inside it, so the grid sees
// it only as a thin ridge of small positive values. Closing screened by the grid
// (capsule.approximate: the tip clearances and depths from the grid) must still stop at the plate,
// not curl through it: its result, measured exactly, is within the grid's error bound of the target
// and of max_depth_m, like the exact closing's.
TEST_F(CloseToContactTest, GridScreenedClosingStopsAtAPlateThinnerThanACell) {
  const std::vector<Quat> pose = IndexPose(10, 10, 5);
  const Vec3 tip = Tip(pose);
  const double top = tip.y() - TipRadius() - 0.012;  // the plate's top 12 mm below the tip
  const double thickness = 0.0006;
  GeometryOptions go;
  go.distance_grid = true;
  go.grid.cell_m = 0.002;
  go.grid.threads = 1;
  auto plate = MeshGeometry::Build(
      testing::MakeBoxMesh(Vec3(tip.x() - 0.06, top - thickness, tip.z() - 0.04),
                           Vec3(tip.x() + 0.04, top, tip.z() + 0.04)),
      go);
  ASSERT_TRUE(plate.ok()) << plate.status();
  const DistanceGrid* grid = (*plate)->grid();
  ASSERT_NE(grid, nullptr);
  ASSERT_GT(grid->cell(), 3 * thickness);
  const double slack = grid->error_bound();
  // The premise: inside the plate (exactly −thickness/2 at its mid-plane) the grid reads far
  // shallower, so its screening alone cannot see a capsule pass through.
  double v = 0;
  const Vec3 inside(tip.x(), top - 0.5 * thickness, tip.z());
  ASSERT_TRUE(grid->Lookup(inside, &v));
  EXPECT_NEAR((*plate)->SignedDistance(inside), -0.5 * thickness, 1e-9);
  EXPECT_GT(v, -0.25 * thickness);
  const std::vector<PlacedCollider> colliders = {
      PlacedCollider::At(plate->get(), Iso3::Identity())};
  ASSERT_NEAR(Clearance(pose, colliders), 0.012, 1e-9);
  ContactCloseOptions exact;
  ContactCloseOptions screened = exact;
  screened.capsule.approximate = true;
  for (const ContactCloseOptions* o : {&exact, &screened}) {
    SCOPED_TRACE(o->capsule.approximate ? "grid-screened" : "exact");
    std::vector<Quat> out;
    const ContactCloseResult r = CloseToContact(*model_, 1, base_, pose, colliders, *o, &out);
    EXPECT_TRUE(r.in_reach);
    EXPECT_GT(r.curl_rad, 0);
    // Measured exactly: at the plate's top, not through it (the tip below the plate's bottom
    // would be ≥ thickness + radius inside).
    const double clearance = Clearance(out, colliders);
    EXPECT_LE(clearance, o->target_m + (o->capsule.approximate ? slack : 1e-9));
    EXPECT_GT(clearance, -(o->capsule.approximate ? slack : o->max_depth_m) - 1e-9);
    EXPECT_GT(Tip(out).y(), top - thickness);
    EXPECT_LE(FingerPenetration(*model_, 1, base_, out, colliders, exact),
              o->max_depth_m + (o->capsule.approximate ? slack : 1e-9));
  }
}

TEST_F(CloseToContactTest, SensorPointsFollowEachFingersCurlAndMeasureSignedDistances) {
  ContactSensorOptions o;
  o.curl_samples = 3;
  o.curl_max_rad = 60 * kDegToRad;
  const std::vector<Vec3> points = ContactSensorPoints(*model_, skeleton_, o);
  ASSERT_EQ(static_cast<int>(points.size()), o.count());
  // The rest motion's wrist: the sensor points, placed on it, are the index fingertip of the flat
  // hand, then of the hand curled by 30° and 60° (per joint, within the limits).
  const Iso3 wrist = globals_[model_->hand().wrist];
  const Vec3 flat = Tip(IndexPose(0, 0, 0));
  EXPECT_LT((wrist * points[1 * 3 + 0] - flat).norm(), 1e-9);
  const Vec3 curled = Tip(IndexPose(30, 30, 30));
  EXPECT_LT((wrist * points[1 * 3 + 1] - curled).norm(), 1e-9);
  const Vec3 more = Tip(IndexPose(60, 60, 60));
  EXPECT_LT((wrist * points[1 * 3 + 2] - more).norm(), 1e-9);
  // Curling moves the tip toward the palm side (−y).
  EXPECT_LT(curled.y(), flat.y());
  // Values: signed distances to a ball around the flat index tip, clamped to ±cap.
  auto ball = *SphereGeometry::Build(0.01);
  const std::vector<PlacedCollider> colliders = {
      PlacedCollider::At(ball.get(), Iso3(Eigen::Translation3d(flat)))};
  std::vector<float> v(points.size());
  MeasureContactSensors(points, wrist, colliders, o, v.data());
  EXPECT_NEAR(v[3], -0.01, 1e-6);  // the centre: 10 mm inside
  EXPECT_NEAR(v[4], std::min((curled - flat).norm() - 0.01, o.cap_m), 1e-6);
  for (float x : v) EXPECT_LE(std::abs(x), o.cap_m + 1e-7);
  // Far from everything: every sensor at the cap.
  MeasureContactSensors(points, Iso3(Eigen::Translation3d(5, 5, 5)) * wrist, colliders, o,
                        v.data());
  for (float x : v) EXPECT_FLOAT_EQ(x, static_cast<float>(o.cap_m));
}

TEST(ContactCloseOptions, ValidateNamesTheField) {
  ContactCloseOptions o;
  EXPECT_TRUE(o.Validate().ok());
  o.target_m = o.reach_m;
  EXPECT_NE(o.Validate().message().find("target_m"), std::string::npos);
  o = {};
  o.max_curl_rad = 0;
  EXPECT_NE(o.Validate().message().find("max_curl_rad"), std::string::npos);
  o = {};
  o.scan_steps = 0;
  EXPECT_NE(o.Validate().message().find("scan_steps"), std::string::npos);
}

}  // namespace
}  // namespace fingersynth
