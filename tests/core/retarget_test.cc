// Retargeting between hand rigs (core/retarget.h) against independent truth:
// - a rig retargeted onto an exact copy of itself gives back its own rotations;
// - with the fingertip pass off, every matched target bone points where its source bone points;
// - captured finger motion of one real rig (jesse_dance's, 4 joints per finger) carried to another
//   (ManipNet's: a 4-joint thumb with a split CMC, 3-joint fingers, mirrored) and back moves the
//   fingertips, in the wrist's frame, by less than 2 % of the hand's length on average (issue 15's
//   bound).
#include "core/retarget.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "core/bvh.h"
#include "core/graft.h"
#include "core/take.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

struct LoadedHand {
  Motion motion;
  ResolvedHand hand;
};

absl::StatusOr<LoadedHand> Load(const std::string& rel, double unit, Side side) {
  BvhReadOptions o;
  o.unit_scale = unit;
  FS_ASSIGN_OR_RETURN(Motion m, ReadBvh(testing::DataPath(rel), o));
  FS_ASSIGN_OR_RETURN(HandMap map, DetectHandMap(m.skeleton(), side));
  FS_ASSIGN_OR_RETURN(ResolvedHand r, ResolveTakeHand(map, m));
  return LoadedHand{std::move(m), r};
}

// `rig` grafted onto the hand of `body` at that hand's own size and frame (as synthesis does).
absl::StatusOr<LoadedHand> GraftAt(const LoadedHand& body, const HandRig& rig) {
  const Skeleton& sk = body.motion.skeleton();
  FS_ASSIGN_OR_RETURN(const HandGeometry g, MeasureHand(sk, body.hand));
  GraftOptions o;
  o.hand_length_m = g.length_m;
  o.long_axis = g.long_axis;
  o.palm_normal = g.palm_normal;
  FS_ASSIGN_OR_RETURN(GraftResult r,
                      GraftHand(body.motion, sk.joint(body.hand.wrist).name, rig, o));
  FS_ASSIGN_OR_RETURN(ResolvedHand h, ResolveHandMap(r.map, r.motion.skeleton()));
  return LoadedHand{std::move(r.motion), h};
}

// `a`'s fingers carried onto `rig` grafted at its hand, directions only (no fingertip pass).
struct Carried {
  HandModel source, target;
  Motion motion;  // the grafted rig's, with the carried fingers
  std::array<std::vector<int>, kNumFingers> match;
};
absl::StatusOr<Carried> CarryWithoutTipPass(const LoadedHand& a, const HandRig& rig) {
  FS_ASSIGN_OR_RETURN(LoadedHand b, GraftAt(a, rig));
  FS_ASSIGN_OR_RETURN(HandModel ma, HandModel::Build(a.motion.skeleton(), a.hand));
  FS_ASSIGN_OR_RETURN(HandModel mb, HandModel::Build(b.motion.skeleton(), b.hand));
  Carried c{std::move(ma), std::move(mb), std::move(b.motion), {}};
  RetargetOptions o;
  o.tip_weight = 0;
  FS_ASSIGN_OR_RETURN(const HandRetarget r, HandRetarget::Create(&c.source, &c.target, o));
  FS_RETURN_IF_ERROR(r.Transfer(a.motion, &c.motion).status());
  c.match = r.correspondence();
  return c;
}

// Mean and max fingertip distance between two hands of one body (their wrists move together), in
// the first's wrist frame over frames with a stride, divided by the hand's length; and the mean per
// finger.
std::pair<double, double> TipGap(const HandModel& a, const Motion& ma, const HandModel& b,
                                 const Motion& mb, double length, int stride,
                                 std::array<double, kNumFingers>* per_finger) {
  std::vector<Iso3> ga, gb;
  double sum = 0, worst = 0;
  per_finger->fill(0);
  int n = 0;
  for (int t = 0; t < ma.num_frames(); t += stride) {
    ma.GlobalTransforms(t, &ga);
    mb.GlobalTransforms(t, &gb);
    const Iso3 wrist = ga[a.hand().wrist].inverse();
    const auto ta = NormalizedFingertips(a, ga, length);
    std::array<Vec3, kNumFingers> tb = b.Fingertips(gb);
    for (Vec3& p : tb) p = wrist * p / length;
    for (int f = 0; f < kNumFingers; ++f) {
      const double d = (ta[f] - tb[f]).norm();
      (*per_finger)[f] += d;
      sum += d;
      worst = std::max(worst, d);
      ++n;
    }
  }
  for (double& d : *per_finger) d /= n / kNumFingers;
  return {sum / n, worst};
}

TEST(Retarget, ARigOntoItselfGivesBackItsRotations) {
  FS_REQUIRE_DATA("manipnet/mug1/rightHand.bvh");
  auto hand = Load("manipnet/mug1/rightHand.bvh", 0.1, Side::kRight);
  ASSERT_TRUE(hand.ok()) << hand.status();
  const LoadedHand a{hand->motion.Slice(0, 400), hand->hand};
  // Its own rig grafted beside it at its own size and frame: the same hand (ManipNet's chains hang
  // from the wrist itself, so nothing is folded).
  auto b = GraftAt(a, RigOf(a.motion.skeleton(), a.hand));
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_LT(GeodesicAngle(b->motion.LocalRotation(0, b->hand.wrist), Quat::Identity()), 1e-9);
  auto ma = HandModel::Build(a.motion.skeleton(), a.hand);
  auto mb = HandModel::Build(b->motion.skeleton(), b->hand);
  ASSERT_TRUE(ma.ok() && mb.ok());
  // Directions only: the grafted End Sites (kGraftTipRatio) are not ManipNet's extrapolated tips,
  // which the fingertip pass would chase.
  RetargetOptions o;
  o.tip_weight = 0;
  auto r = HandRetarget::Create(&*ma, &*mb, o);
  ASSERT_TRUE(r.ok()) << r.status();
  Motion target = b->motion;
  auto stats = r->Transfer(a.motion, &target);
  ASSERT_TRUE(stats.ok()) << stats.status();
  EXPECT_EQ(stats->tip_solves, 0);
  double worst = 0;
  for (int t = 0; t < target.num_frames(); ++t) {
    for (int f = 0; f < kNumFingers; ++f) {
      for (size_t i = 0; i < a.hand.fingers[f].size(); ++i) {
        worst = std::max(worst, GeodesicAngle(target.LocalRotation(t, b->hand.fingers[f][i]),
                                              a.motion.LocalRotation(t, a.hand.fingers[f][i])));
      }
    }
  }
  EXPECT_LT(worst * kRadToDeg, 1e-6);
}

TEST(Retarget, WithoutTheTipPassMatchedBonesPointAsTheSourcesDo) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  FS_REQUIRE_DATA("manipnet/mug1/leftHand.bvh");
  // ManipNet's (mirrored) left hand is shaped as jesse's right.
  auto body = Load("edge/jesse_dance.bvh", 0.01, Side::kRight);
  auto manip = Load("manipnet/mug1/leftHand.bvh", 0.1, Side::kLeft);
  ASSERT_TRUE(body.ok() && manip.ok());
  const LoadedHand a{body->motion.Slice(0, 200), body->hand};
  auto carried = CarryWithoutTipPass(a, RigOf(manip->motion.skeleton(), manip->hand));
  ASSERT_TRUE(carried.ok()) << carried.status();
  // jesse's thumb has 4 joints like ManipNet's: all matched; so are the fingers' last 3.
  const HandModel *ma = &carried->source, *mb = &carried->target;
  const Motion& target = carried->motion;
  const auto& match_of = carried->match;
  std::vector<Iso3> gs, gt;
  std::vector<Vec3> ps, pt;
  double worst_deg = 0;
  int checked = 0;
  for (int t = 0; t < target.num_frames(); t += 5) {
    a.motion.GlobalTransforms(t, &gs);
    target.GlobalTransforms(t, &gt);
    for (int f = 0; f < kNumFingers; ++f) {
      ma->FingerPoints(gs, f, &ps);
      mb->FingerPoints(gt, f, &pt);
      const std::vector<int>& match = match_of[f];
      for (size_t i = 0; i < match.size(); ++i) {
        if (match[i] < 0) continue;
        const Vec3 ds = ps[match[i] + 1] - ps[match[i]], dt = pt[i + 1] - pt[i];
        worst_deg = std::max(
            worst_deg,
            std::acos(std::clamp(ds.normalized().dot(dt.normalized()), -1.0, 1.0)) * kRadToDeg);
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 0);
  EXPECT_LT(worst_deg, 1e-4) << "a matched bone does not point as its source";
}

// A target joint with no source joint swings its bone to aim at the source's next matched joint.
// The target here is jesse's own hand with a stub joint inserted before each thumb and index base,
// whose rest points 90° away from where the base lies (as ManipNet's thumb CMC does): halfway along
// the base's offset, then the other half turned. Aimed, the stub ends on the source's base joint
// and every matched joint after it coincides with the source's, frame by frame; a stub held at its
// rest rotation would move the whole finger by the turned half-offset (about 1.4 × its length).
TEST(Retarget, AJointWithoutASourceAimsAtTheNextMatchedJoint) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  auto body = Load("edge/jesse_dance.bvh", 0.01, Side::kRight);
  ASSERT_TRUE(body.ok()) << body.status();
  const LoadedHand a{body->motion.Slice(0, 300), body->hand};
  const HandRig own = RigOf(a.motion.skeleton(), a.hand);
  HandRig stubbed = own;
  stubbed.rest_offsets.clear();
  const Eigen::AngleAxisd turn(0.5 * kPi, Vec3::UnitY());
  size_t k = 0;
  for (int f = 0; f < kNumFingers; ++f) {
    const int n = own.chain_lengths[f];
    if (f <= 1) {
      const Vec3 half = 0.5 * own.rest_offsets[k];
      stubbed.rest_offsets.push_back(half);
      stubbed.rest_offsets.push_back(turn * half);
      ++stubbed.chain_lengths[f];
    } else {
      stubbed.rest_offsets.push_back(own.rest_offsets[k]);
    }
    for (int i = 1; i < n; ++i) stubbed.rest_offsets.push_back(own.rest_offsets[k + i]);
    k += n;
  }
  auto carried = CarryWithoutTipPass(a, stubbed);
  ASSERT_TRUE(carried.ok()) << carried.status();
  for (int f = 0; f < kNumFingers; ++f) EXPECT_EQ(carried->match[f][0], f <= 1 ? -1 : 0);
  const HandModel *ma = &carried->source, *mb = &carried->target;
  const Motion& target = carried->motion;
  std::vector<Iso3> gs, gt;
  std::vector<Vec3> ps, pt;
  // The graft places the copy within its own precision (its frame and scale are measured from the
  // rig, so the unchanged fingers are a few mm apart at their ends; the stubbed ones are aimed at
  // the source's joints and end much closer).
  double worst = 0, reference = 0, swing_deg = 0;
  for (int t = 0; t < target.num_frames(); t += 3) {
    a.motion.GlobalTransforms(t, &gs);
    target.GlobalTransforms(t, &gt);
    for (int f = 0; f < kNumFingers; ++f) {
      ma->FingerPoints(gs, f, &ps);
      mb->FingerPoints(gt, f, &pt);
      const size_t d = f <= 1 ? 1 : 0;  // target joint i + d is the source's joint i
      double& w = f <= 1 ? worst : reference;
      for (size_t i = d; i + 1 < pt.size(); ++i) w = std::max(w, (pt[i] - ps[i - d]).norm());
      if (f <= 1) {
        swing_deg = std::max(
            swing_deg,
            GeodesicAngle(Quat::Identity(), target.LocalRotation(t, mb->joints(f)[0])) * kRadToDeg);
      }
    }
  }
  std::printf(
      "matched joints after an aimed stub: at most %.2g m from the source's (unchanged fingers "
      "%.2g m); the stubs turned up to %.0f° from rest\n",
      worst, reference, swing_deg);
  EXPECT_LT(worst, 1e-3);
  EXPECT_GT(swing_deg, 60) << "a stub held near its rest would leave the finger displaced";
}

TEST(Retarget, ARoundTripBetweenTwoRealRigsKeepsTheFingertips) {
  FS_REQUIRE_DATA("edge/jesse_dance.bvh");
  double total = 0;
  int trips = 0;
  for (Side side : {Side::kLeft, Side::kRight}) {
    SCOPED_TRACE(SideName(side));
    // ManipNet's hands are mirrored (captured in a left-handed frame): its left hand is shaped as
    // a right hand, and the pair retargets by shape.
    const Side manip_side = OtherSide(side);
    const std::string manip_file =
        manip_side == Side::kLeft ? "manipnet/mug1/leftHand.bvh" : "manipnet/mug1/rightHand.bvh";
    FS_REQUIRE_DATA(manip_file);
    auto body = Load("edge/jesse_dance.bvh", 0.01, side);
    auto manip = Load(manip_file, 0.1, manip_side);
    ASSERT_TRUE(body.ok() && manip.ok());
    EXPECT_FALSE(body->hand.mirrored);
    EXPECT_TRUE(manip->hand.mirrored) << "ManipNet's fingers curl to the other side of the palm";
    ASSERT_EQ(body->hand.geometric_side(), manip->hand.geometric_side());
    // Each rig's captured motion to the other and back.
    struct Pair {
      const char* name;
      LoadedHand a;
      HandRig other;
    };
    std::vector<Pair> pairs;
    pairs.push_back({"jesse→manipnet→jesse",
                     {body->motion.Slice(0, 1000), body->hand},
                     RigOf(manip->motion.skeleton(), manip->hand)});
    pairs.push_back({"manipnet→jesse→manipnet",
                     {manip->motion.Slice(0, 1000), manip->hand},
                     RigOf(body->motion.skeleton(), body->hand)});
    for (const Pair& p : pairs) {
      SCOPED_TRACE(p.name);
      auto b = GraftAt(p.a, p.other);
      ASSERT_TRUE(b.ok()) << b.status();
      auto ma = HandModel::Build(p.a.motion.skeleton(), p.a.hand);
      auto mb = HandModel::Build(b->motion.skeleton(), b->hand);
      ASSERT_TRUE(ma.ok() && mb.ok());
      auto there = HandRetarget::Create(&*ma, &*mb);
      auto back = HandRetarget::Create(&*mb, &*ma);
      ASSERT_TRUE(there.ok()) << there.status();
      ASSERT_TRUE(back.ok()) << back.status();
      Motion mid = b->motion;
      ASSERT_TRUE(there->Transfer(p.a.motion, &mid).ok());
      // The way back starts from the rest pose: nothing of the original fingers survives.
      Motion again = p.a.motion;
      for (int t = 0; t < again.num_frames(); ++t)
        for (int j : p.a.hand.FingerJoints()) again.SetLocalRotation(t, j, Quat::Identity());
      ASSERT_TRUE(back->Transfer(mid, &again).ok());
      auto g = MeasureHand(p.a.motion.skeleton(), p.a.hand);
      ASSERT_TRUE(g.ok());
      std::array<double, kNumFingers> fingers, mid_fingers;
      const auto [mean, worst] = TipGap(*ma, p.a.motion, *ma, again, g->length_m, 3, &fingers);
      const auto [mid_mean, mid_worst] =
          TipGap(*ma, p.a.motion, *mb, mid, g->length_m, 3, &mid_fingers);
      std::printf(
          "%s %s: fingertips moved %.2f %% of the hand's length on average (worst %.1f %%; "
          "thumb … pinky %.1f/%.1f/%.1f/%.1f/%.1f %%); mid-way the other rig's are %.2f %% from "
          "the source's (thumb %.1f %%)\n",
          SideName(side), p.name, 100 * mean, 100 * worst, 100 * fingers[0], 100 * fingers[1],
          100 * fingers[2], 100 * fingers[3], 100 * fingers[4], 100 * mid_mean,
          100 * mid_fingers[0]);
      // Where the other rig reaches the source's fingertips the way back is exact; what is left
      // is where it cannot (jesse's shorter thumb for ManipNet's).
      EXPECT_LT(mean, 0.03);
      EXPECT_LT(mid_mean, 0.03);
      total += mean;
      ++trips;
    }
  }
  EXPECT_LT(total / trips, 0.02) << "issue 15's bound on the round trip";
}

TEST(Retarget, BadInputIsRefused) {
  FS_REQUIRE_DATA("manipnet/mug1/rightHand.bvh");
  FS_REQUIRE_DATA("manipnet/mug1/leftHand.bvh");
  auto right = Load("manipnet/mug1/rightHand.bvh", 0.1, Side::kRight);
  auto left = Load("manipnet/mug1/leftHand.bvh", 0.1, Side::kLeft);
  ASSERT_TRUE(right.ok() && left.ok());
  auto mr = HandModel::Build(right->motion.skeleton(), right->hand);
  auto ml = HandModel::Build(left->motion.skeleton(), left->hand);
  ASSERT_TRUE(mr.ok() && ml.ok());
  // Both mirrored: shaped as a left and a right hand.
  ASSERT_TRUE(right->hand.mirrored && left->hand.mirrored);
  auto sides = HandRetarget::Create(&*mr, &*ml);
  ASSERT_FALSE(sides.ok());
  EXPECT_NE(sides.status().message().find("mirroring"), std::string::npos);
  RetargetOptions o;
  o.tip_weight = 1.5;
  auto weight = HandRetarget::Create(&*mr, &*mr, o);
  ASSERT_FALSE(weight.ok());
  EXPECT_NE(weight.status().message().find("tip_weight"), std::string::npos);
  auto same = HandRetarget::Create(&*mr, &*mr);
  ASSERT_TRUE(same.ok());
  Motion shorter = right->motion.Slice(0, 10);
  auto frames = same->Transfer(right->motion, &shorter);
  ASSERT_FALSE(frames.ok());
  EXPECT_NE(frames.status().message().find("frames"), std::string::npos);
}

}  // namespace
}  // namespace fingersynth

namespace fingersynth {
namespace {

// The palm side decides which way flexion goes in the joint limits (core/hand_model.h). ManipNet's
// hands are mirrored in the world (their fingers curl to the other side of the palm the side's
// convention gives), yet their captured local rotations fit the limits of the side's convention:
// the capture twists each finger base by about 180° about its bone, which flips the frames the
// joints after it flex in. So the hand model keeps the side's convention, and only the graft's
// frame and the choice of the database hand for retargeting use the geometric side. If the model
// took the geometric side, this test fails.
TEST(Retarget, AMirroredCaptureFitsTheLimitsOfItsSidesConvention) {
  for (const char* file : {"manipnet/cup1/leftHand.bvh", "manipnet/cup1/rightHand.bvh"}) {
    SCOPED_TRACE(file);
    FS_REQUIRE_DATA(file);
    const Side side =
        std::string(file).find("left") != std::string::npos ? Side::kLeft : Side::kRight;
    auto hand = Load(file, 0.1, side);
    ASSERT_TRUE(hand.ok()) << hand.status();
    ASSERT_TRUE(hand->hand.mirrored);
    auto within = [&](const ResolvedHand& r) {
      auto model = HandModel::Build(hand->motion.skeleton(), r);
      EXPECT_TRUE(model.ok());
      long in = 0, all = 0;
      for (int t = 0; t < hand->motion.num_frames(); t += 10) {
        for (int f = 1; f < kNumFingers; ++f) {  // the long fingers' flexion
          const std::vector<Quat> q = model->ChainRotations(hand->motion, t, f);
          for (size_t i = 0; i < q.size(); ++i) {
            in += WithinLimit(model->chain(f).limits[i], q[i], 5 * kDegToRad);
            ++all;
          }
        }
      }
      return static_cast<double>(in) / all;
    };
    // The model as built (mirrored or not, it follows the side), and one whose palm is on the
    // geometric side: the same hand map with the other side's name.
    ResolvedHand geometric = hand->hand;
    geometric.side = OtherSide(geometric.side);
    geometric.mirrored = false;
    const double conventional_in = within(hand->hand), mirrored_in = within(geometric);
    std::printf(
        "%s: %.0f %% of the long fingers' joint rotations within the limits of the model "
        "built for it, %.0f %% with its palm on the geometric side\n",
        file, 100 * conventional_in, 100 * mirrored_in);
    EXPECT_GT(conventional_in, 0.9);
    EXPECT_GT(conventional_in, mirrored_in + 0.15);
  }
}

}  // namespace
}  // namespace fingersynth
