// Segment cost against hand-computed cases; the motion graph's shortest path against brute force.
#include "synth/motion_graph.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace fingersynth::synth {
namespace {

WristTrajectory Line(int n, const Vec3& from, const Vec3& to, const Quat& q = Quat::Identity()) {
  WristTrajectory t;
  for (int i = 0; i < n; ++i) {
    const double a = n == 1 ? 0.0 : static_cast<double>(i) / (n - 1);
    t.positions.push_back((1 - a) * from + a * to);
    t.rotations.push_back(q);
  }
  return t;
}

TEST(SegmentCost, HandComputedCases) {
  CostWeights w;
  w.position = 2.0;
  w.rotation = 0.5;
  w.correction = 0.1;
  const WristTrajectory a = Line(10, Vec3(0, 0, 0), Vec3(0.3, 0, 0));
  EXPECT_NEAR(SegmentCost(a, a, {}, w), 0.0, 1e-12);
  // A constant offset of 5 cm costs w_p × 0.05.
  const WristTrajectory b = Line(10, Vec3(0, 0.05, 0), Vec3(0.3, 0.05, 0));
  EXPECT_NEAR(SegmentCost(a, b, {}, w), 2.0 * 0.05, 1e-12);
  // Time normalisation: the same motion sampled at a different rate costs nothing.
  const WristTrajectory c = Line(19, Vec3(0, 0, 0), Vec3(0.3, 0, 0));
  EXPECT_NEAR(SegmentCost(a, c, {}, w), 0.0, 1e-12);
  // A constant rotation difference θ costs w_r × 2√2 sin(θ/2).
  const double theta = 0.6;
  const WristTrajectory d =
      Line(10, Vec3(0, 0, 0), Vec3(0.3, 0, 0), Quat(Eigen::AngleAxisd(theta, Vec3::UnitZ())));
  EXPECT_NEAR(SegmentCost(a, d, {}, w), 0.5 * 2 * std::sqrt(2.0) * std::sin(theta / 2), 1e-12);
  // The correction term: the mean of the (time-normalised) change, times w_c.
  std::vector<float> change(19);
  for (int i = 0; i < 19; ++i) change[i] = static_cast<float>(i);  // linear 0 … 18
  EXPECT_NEAR(SegmentCost(a, c, change, w), 0.1 * 9.0, 1e-6);
}

TEST(SensorDifference, HandComputedCases) {
  // q = 2 sensors; the candidate's m = 3 frames hold (0, 0), (0.01, 0.03), (0.02, 0.06).
  const std::vector<float> cand = {0, 0, 0.01f, 0.03f, 0.02f, 0.06f};
  // Input of n = 5 frames sampled at 0, 2 and 4 ↔ candidate frames 0, 1, 2: identical values
  // cost nothing.
  const std::vector<int> at = {0, 2, 4};
  EXPECT_NEAR(SensorDifference(cand, at, 5, cand, 3, 2), 0.0, 1e-9);
  // A constant offset (0.003, −0.004) is an RMS of √((9 + 16) / 2) mm at every sample.
  std::vector<float> off = cand;
  for (size_t k = 0; k < off.size(); k += 2) {
    off[k] += 0.003f;
    off[k + 1] -= 0.004f;
  }
  EXPECT_NEAR(SensorDifference(off, at, 5, cand, 3, 2), 1e-3 * std::sqrt(12.5), 1e-7);
  // Time normalisation: input frame 1 of 5 ↔ candidate position 0.5, halfway between its first
  // two frames, (0.005, 0.015); against (0, 0) that is √((25 + 225) / 2) mm.
  const std::vector<float> one = {0, 0};
  const std::vector<int> at1 = {1};
  EXPECT_NEAR(SensorDifference(one, at1, 5, cand, 3, 2), 1e-3 * std::sqrt(125.0), 1e-7);
  // The mean over samples: one exact sample and one 5 mm off in both sensors.
  const std::vector<float> two = {0, 0, 0.025f, 0.065f};
  const std::vector<int> at2 = {0, 4};
  EXPECT_NEAR(SensorDifference(two, at2, 5, cand, 3, 2), 0.5 * 0.005, 1e-7);
  // No samples: no term.
  EXPECT_EQ(SensorDifference({}, {}, 5, cand, 3, 2), 0.0);
}

TEST(ShortestPath, MatchesBruteForceEnumeration) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(0, 1);
  for (int trial = 0; trial < 200; ++trial) {
    const int layers = 1 + trial % 5;
    std::vector<std::vector<double>> unary(layers);
    for (auto& layer : unary) {
      layer.resize(1 + rng() % 4);
      for (double& c : layer) c = u(rng);
    }
    // A fixed random transition table.
    std::vector<std::vector<std::vector<double>>> table(layers);
    for (int l = 1; l < layers; ++l) {
      table[l].assign(unary[l - 1].size(), std::vector<double>(unary[l].size()));
      for (auto& row : table[l]) {
        for (double& c : row) c = u(rng);
      }
    }
    auto transition = [&](int l, int i, int j) { return table[l][i][j]; };
    auto path = ShortestPath(unary, transition);
    ASSERT_TRUE(path.ok());
    // Brute force over every sequence; also the cheapest sequence through each candidate.
    double best = std::numeric_limits<double>::infinity();
    std::vector<std::vector<double>> through(layers);
    for (int l = 0; l < layers; ++l) through[l].assign(unary[l].size(), best);
    std::vector<int> idx(layers, 0);
    for (;;) {
      double c = 0;
      for (int l = 0; l < layers; ++l) {
        c += unary[l][idx[l]];
        if (l > 0) c += table[l][idx[l - 1]][idx[l]];
      }
      best = std::min(best, c);
      for (int l = 0; l < layers; ++l) through[l][idx[l]] = std::min(through[l][idx[l]], c);
      int l = layers - 1;
      while (l >= 0 && ++idx[l] == static_cast<int>(unary[l].size())) idx[l--] = 0;
      if (l < 0) break;
    }
    EXPECT_NEAR(path->cost, best, 1e-12) << "trial " << trial;
    ASSERT_EQ(path->through.size(), static_cast<size_t>(layers));
    for (int l = 0; l < layers; ++l) {
      ASSERT_EQ(path->through[l].size(), unary[l].size());
      for (size_t i = 0; i < unary[l].size(); ++i) {
        EXPECT_NEAR(path->through[l][i], through[l][i], 1e-12)
            << "trial " << trial << " layer " << l;
      }
      EXPECT_NEAR(path->through[l][path->choice[l]], path->cost, 1e-12);
    }
    // The reported choice has the reported cost.
    double c = 0;
    for (int l = 0; l < layers; ++l) {
      c += unary[l][path->choice[l]];
      if (l > 0) c += table[l][path->choice[l - 1]][path->choice[l]];
    }
    EXPECT_NEAR(c, path->cost, 1e-12);
  }
}

TEST(ShortestPath, BadInput) {
  auto zero = [](int, int, int) { return 0.0; };
  EXPECT_FALSE(ShortestPath({{1.0}, {}}, zero).ok());
  EXPECT_FALSE(ShortestPath({{1.0}, {std::nan("")}}, zero).ok());
  EXPECT_FALSE(ShortestPath({{1.0}, {1.0}}, [](int, int, int) {
                 return std::numeric_limits<double>::infinity();
               }).ok());
  auto empty = ShortestPath({}, zero);
  ASSERT_TRUE(empty.ok());
  EXPECT_TRUE(empty->choice.empty());
  // Ties go to the lower index.
  auto tie = ShortestPath({{1.0, 1.0}, {2.0, 2.0}}, zero);
  ASSERT_TRUE(tie.ok());
  EXPECT_EQ(tie->choice, (std::vector<int>{0, 0}));
}

JoinState State(std::vector<Quat> r, std::vector<Vec3> w) { return {std::move(r), std::move(w)}; }

TEST(TransitionCost, HandComputedCases) {
  TransitionWeights w;
  w.pose = 0.5;
  w.velocity = 0.25;
  w.consecutive_factor = 0.2;
  const Quat id = Quat::Identity();
  const Quat x90(Eigen::AngleAxisd(kPi / 2, Vec3::UnitX()));
  // Identical states cost nothing.
  EXPECT_NEAR(TransitionCost(State({id, x90}, {Vec3(1, 0, 0), Vec3::Zero()}),
                             State({id, x90}, {Vec3(1, 0, 0), Vec3::Zero()}), false, w),
              0.0, 1e-12);
  // One of two joints off by 90°: ‖R_a − R_b‖_F = 2√2 sin(45°) = 2, mean over joints 1, × w_pose.
  EXPECT_NEAR(TransitionCost(State({id, id}, {Vec3::Zero(), Vec3::Zero()}),
                             State({id, x90}, {Vec3::Zero(), Vec3::Zero()}), false, w),
              0.5 * 1.0, 1e-12);
  // Velocity: |Δω| = 3 rad/s on one of two joints → mean 1.5, × w_vel; consecutive × 0.2.
  const JoinState a = State({id, id}, {Vec3::Zero(), Vec3(0, 3, 0)});
  const JoinState b = State({id, id}, {Vec3::Zero(), Vec3::Zero()});
  EXPECT_NEAR(TransitionCost(a, b, false, w), 0.25 * 1.5, 1e-12);
  EXPECT_NEAR(TransitionCost(a, b, true, w), 0.2 * 0.25 * 1.5, 1e-12);
  // q and −q are the same rotation.
  EXPECT_NEAR(TransitionCost(State({x90}, {Vec3::Zero()}),
                             State({Quat(-x90.w(), -x90.x(), -x90.y(), -x90.z())}, {Vec3::Zero()}),
                             false, w),
              0.0, 1e-12);
  // Mismatched joint counts are infinitely expensive (ShortestPath then refuses them).
  EXPECT_TRUE(std::isinf(TransitionCost(State({id}, {Vec3::Zero()}), b, false, w)));
  TransitionWeights bad;
  bad.consecutive_factor = 2;
  EXPECT_FALSE(bad.Validate().ok());
}

TEST(TransitionCost, GraphOverRandomJoinStatesMatchesBruteForce) {
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  auto random_state = [&](int joints) {
    JoinState s;
    for (int j = 0; j < joints; ++j) {
      s.rotations.push_back(Quat(g(rng), g(rng), g(rng), g(rng)).normalized());
      s.velocities.push_back(Vec3(g(rng), g(rng), g(rng)));
    }
    return s;
  };
  const TransitionWeights w;
  for (int trial = 0; trial < 50; ++trial) {
    const int layers = 2 + trial % 4, joints = 3;
    std::vector<std::vector<double>> unary(layers);
    std::vector<std::vector<JoinState>> starts(layers), ends(layers);
    std::vector<std::vector<int>> next(
        layers);  // candidate i of layer l "continues" into next[l][i]
    for (int l = 0; l < layers; ++l) {
      const int k = 1 + (trial + l) % 4;
      for (int i = 0; i < k; ++i) {
        unary[l].push_back(std::abs(g(rng)));
        starts[l].push_back(random_state(joints));
        ends[l].push_back(random_state(joints));
        next[l].push_back(static_cast<int>(rng() % 4));
      }
    }
    auto transition = [&](int l, int i, int j) {
      return TransitionCost(ends[l - 1][i], starts[l][j], next[l - 1][i] == j, w);
    };
    auto path = ShortestPath(unary, transition);
    ASSERT_TRUE(path.ok());
    double best = std::numeric_limits<double>::infinity();
    std::vector<int> idx(layers, 0);
    for (;;) {
      double c = unary[0][idx[0]];
      for (int l = 1; l < layers; ++l) c += unary[l][idx[l]] + transition(l, idx[l - 1], idx[l]);
      best = std::min(best, c);
      int l = 0;
      while (l < layers && ++idx[l] == static_cast<int>(unary[l].size())) idx[l++] = 0;
      if (l == layers) break;
    }
    EXPECT_NEAR(path->cost, best, 1e-9);
  }
}

}  // namespace
}  // namespace fingersynth::synth
