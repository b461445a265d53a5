// The least-change correction (core/least_change.h) against independent truth: its quadratic
// programme against brute force over active sets, its result against a grid search of the joint
// angles on an analytic sphere, and convergence on a finger threaded through a torus (a handle).
#include "core/least_change.h"

#include <gtest/gtest.h>

#include <random>

#include "core/analytic_geometry.h"
#include "core/correction.h"
#include "tests/core/test_hand.h"

namespace fingersynth {
namespace {

// ---------------------------------------------------------------------------------------------
// The QP: min ½ Σ w x² s.t. A x ≥ b, lo ≤ x ≤ hi. Brute force: every subset of the rows and bounds
// taken as equalities, solved exactly, the feasible solution of least objective.

struct Qp {
  std::vector<double> w, rows, rhs, soft, lo, hi;
  int n = 0, m = 0;
};

double Objective(const Qp& qp, const std::vector<double>& x) {
  double f = 0;
  for (int k = 0; k < qp.n; ++k) f += 0.5 * qp.w[k] * x[k] * x[k];
  return f;
}

bool Feasible(const Qp& qp, const std::vector<double>& x, double tol) {
  for (int i = 0; i < qp.m; ++i) {
    double ax = 0;
    for (int k = 0; k < qp.n; ++k) ax += qp.rows[i * qp.n + k] * x[k];
    if (ax < qp.rhs[i] - tol) return false;
  }
  for (int k = 0; k < qp.n; ++k)
    if (x[k] < qp.lo[k] - tol || x[k] > qp.hi[k] + tol) return false;
  return true;
}

double BruteForce(const Qp& qp) {
  // Constraint list: rows, then x_k ≥ lo_k, then −x_k ≥ −hi_k.
  std::vector<Eigen::VectorXd> a;
  std::vector<double> b;
  for (int i = 0; i < qp.m; ++i) {
    a.push_back(Eigen::Map<const Eigen::VectorXd>(&qp.rows[i * qp.n], qp.n));
    b.push_back(qp.rhs[i]);
  }
  for (int k = 0; k < qp.n; ++k) {
    a.push_back(Eigen::VectorXd::Unit(qp.n, k));
    b.push_back(qp.lo[k]);
    a.push_back(-Eigen::VectorXd::Unit(qp.n, k));
    b.push_back(-qp.hi[k]);
  }
  const int c = static_cast<int>(a.size());
  Eigen::VectorXd winv(qp.n);
  for (int k = 0; k < qp.n; ++k) winv[k] = 1 / qp.w[k];
  double best = std::numeric_limits<double>::infinity();
  for (int mask = 0; mask < (1 << c); ++mask) {
    std::vector<int> act;
    for (int i = 0; i < c; ++i)
      if (mask >> i & 1) act.push_back(i);
    if (static_cast<int>(act.size()) > qp.n) continue;
    // x = W⁻¹ Aᵀ λ with A x = b on the active set.
    Eigen::MatrixXd A(act.size(), qp.n);
    Eigen::VectorXd bb(act.size());
    for (size_t r = 0; r < act.size(); ++r) A.row(r) = a[act[r]].transpose(), bb[r] = b[act[r]];
    Eigen::VectorXd xv = Eigen::VectorXd::Zero(qp.n);
    if (!act.empty()) {
      const Eigen::MatrixXd M = A * winv.asDiagonal() * A.transpose();
      Eigen::FullPivLU<Eigen::MatrixXd> lu(M);
      if (lu.rank() < static_cast<int>(act.size())) continue;
      xv = winv.asDiagonal() * A.transpose() * lu.solve(bb);
    }
    std::vector<double> x(xv.data(), xv.data() + qp.n);
    if (Feasible(qp, x, 1e-9)) best = std::min(best, Objective(qp, x));
  }
  return best;
}

TEST(SolveDiagonalQpTest, MatchesBruteForceOverActiveSets) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  int solved = 0;
  for (int trial = 0; trial < 300; ++trial) {
    Qp qp;
    qp.n = 2 + trial % 3;
    qp.m = 1 + trial % 3;
    for (int k = 0; k < qp.n; ++k) {
      qp.w.push_back(0.5 + 1.5 * (u(rng) + 1));
      qp.lo.push_back(-0.2 - (u(rng) + 1));
      qp.hi.push_back(0.2 + (u(rng) + 1));
    }
    for (int i = 0; i < qp.m * qp.n; ++i) qp.rows.push_back(u(rng));
    for (int i = 0; i < qp.m; ++i) qp.rhs.push_back(0.6 * u(rng));
    qp.soft.assign(qp.m, 0.0);
    const double truth = BruteForce(qp);
    if (!std::isfinite(truth)) continue;  // infeasible: not this test's case
    ++solved;
    std::vector<double> x(qp.n);
    SolveDiagonalQp(qp.w, qp.rows, qp.rhs, qp.soft, qp.lo, qp.hi, 20000, 1e-13, x);
    EXPECT_TRUE(Feasible(qp, x, 1e-6)) << "trial " << trial;
    EXPECT_NEAR(Objective(qp, x), truth, 1e-6 + 1e-5 * truth) << "trial " << trial;
  }
  EXPECT_GT(solved, 200);
}

TEST(SolveDiagonalQpTest, SoftRowsTradeViolationForChange) {
  // One variable, x ≥ 1 soft with compliance c: min ½x² + (1 − x)²/(2c) → x = 1/(1 + c).
  const std::vector<double> w = {1}, rows = {1}, rhs = {1}, soft = {0.25}, lo = {-5}, hi = {5};
  std::vector<double> x(1);
  SolveDiagonalQp(w, rows, rhs, soft, lo, hi, 1000, 1e-14, x);
  EXPECT_NEAR(x[0], 1 / 1.25, 1e-9);
  // A hard bound below the row wins.
  const std::vector<double> hi2 = {0.5};
  SolveDiagonalQp(w, rows, rhs, soft, lo, hi2, 1000, 1e-14, x);
  EXPECT_NEAR(x[0], 0.5, 1e-12);
}

// ---------------------------------------------------------------------------------------------
// The finger solve.

class LeastChangeTest : public testing::LeftTestHandTest {
 protected:
  // The finger's deepest penetration in a pose (the same capsules and palm fraction as the solver).
  double Depth(const std::vector<Quat>& q, std::span<const PlacedCollider> colliders,
               const CorrectionOptions& o) const {
    std::vector<Vec3> pts = ChainPositions(model_->chain(1), base_, q);
    std::vector<Capsule> caps;
    model_->FingerCapsules(1, pts, &caps);
    double d = 0;
    for (Capsule c : caps) {
      if (c.bone == 0) c.a += o.palm_fraction_of_first_bone * (c.b - c.a);
      d = std::max(d, DeepestPenetration(c, colliders, o.capsule).depth);
    }
    return d;
  }
};

// The index finger curled onto an analytic ball below the palm, sunk `depth` deep (the ball's
// height found by bisection). The abduction weight is made so large that only the three flexions
// move, so a grid over those three finds the least change.
struct BallCase {
  std::vector<Quat> pose;
  std::shared_ptr<const SphereGeometry> ball;
  std::vector<PlacedCollider> colliders;
  CorrectionOptions options;
};

TEST_F(LeastChangeTest, ClearsASphereWithTheLeastChangeAGridSearchFinds) {
  BallCase bc;
  bc.pose = IndexPose(35, 70, 40);
  const std::vector<Vec3> pts = ChainPositions(model_->chain(1), base_, bc.pose);
  const Vec3 mid = 0.5 * (pts[1] + pts[2]);
  const double r = 0.03;
  bc.ball = *SphereGeometry::Build(r);
  CorrectionOptions& o = bc.options;
  o.tolerance_m = 1e-4;
  o.contact_margin_m = 0;
  o.least_change.abduction_weight = 1e6;
  auto place = [&](double h) {
    const Vec3 centre = mid + Vec3(0, -1, 0) * (r + h);
    bc.colliders = {PlacedCollider::At(bc.ball.get(), Iso3(Eigen::Translation3d(centre)))};
  };
  double lo = 0, hi = 0.03;  // ball centre r + h below the middle phalanx: deeper for smaller h
  for (int i = 0; i < 60; ++i) {
    const double h = 0.5 * (lo + hi);
    place(h);
    (Depth(bc.pose, bc.colliders, o) > 0.006 ? lo : hi) = h;
  }
  place(hi);
  ASSERT_NEAR(Depth(bc.pose, bc.colliders, o), 0.006, 1e-5);

  LeastChangeResult lc;
  SolveLeastChange(*model_, 1, base_, bc.pose, bc.colliders, o.tolerance_m, o.contact_margin_m,
                   o.palm_fraction_of_first_bone, o.capsule, o.least_change, &lc);
  EXPECT_LE(lc.depth, o.tolerance_m);
  EXPECT_LT(lc.iterations, o.least_change.max_iterations);
  EXPECT_NEAR(lc.depth, Depth(lc.rotations, bc.colliders, o), 1e-12);
  const FingerChainModel& chain = model_->chain(1);
  auto flex = [&](const std::vector<Quat>& q, int j) {
    return DecomposeForLimit(chain.limits[j], q[j]).flex;
  };
  auto cost = [&](const std::vector<Quat>& q) {
    double c = 0;
    for (int j = 0; j < 3; ++j) c += std::pow(flex(q, j) - flex(bc.pose, j), 2);
    return c;
  };
  for (int j = 0; j < 3; ++j) EXPECT_TRUE(WithinLimit(chain.limits[j], lc.rotations[j], 1e-6));
  // Grid: every flexion change in [−40°, 20°] at 1°, then at 0.1° around the best; a grid pose
  // counts when clear (the solver aims at contact, depth 0; the tolerance only ends it).
  double grid_best = std::numeric_limits<double>::infinity();
  Vec3 best(0, 0, 0);
  auto scan = [&](const Vec3& centre, double half, double step) {
    const Vec3 c0 = centre;
    for (double a = c0.x() - half; a <= c0.x() + half + 1e-9; a += step) {
      for (double b = c0.y() - half; b <= c0.y() + half + 1e-9; b += step) {
        for (double c = c0.z() - half; c <= c0.z() + half + 1e-9; c += step) {
          const std::vector<Quat> q = IndexPose(35 + a, 70 + b, 40 + c);
          const double k = cost(q);
          if (k >= grid_best || Depth(q, bc.colliders, o) > 1e-6) continue;  // clear
          grid_best = k;
          best = Vec3(a, b, c);
        }
      }
    }
  };
  scan(Vec3(-10, -10, -10), 30, 1.0);
  ASSERT_TRUE(std::isfinite(grid_best));
  ASSERT_TRUE(best.cwiseAbs().maxCoeff() < 39) << "the grid's best is on its boundary";
  scan(best, 1.0, 0.1);
  const double solved = cost(lc.rotations);
  // Not worse than the grid's best, and not implausibly better (the grid is 0.1° fine).
  EXPECT_LE(std::sqrt(solved), std::sqrt(grid_best) * 1.01 + 1e-4)
      << std::sqrt(solved) / kDegToRad << "° vs grid " << std::sqrt(grid_best) / kDegToRad
      << "° at " << best.transpose();
  EXPECT_GE(std::sqrt(solved), std::sqrt(grid_best) - 0.2 * kDegToRad);
  // The greedy push-out of the same finger changes it more.
  CorrectionOptions greedy = o;
  greedy.solver = CorrectionSolver::kPushOut;
  const FingerCorrection fc = CorrectFinger(*model_, 1, base_, bc.pose, bc.colliders, greedy);
  EXPECT_LE(fc.depth_after, o.tolerance_m);
  EXPECT_LE(solved, cost(fc.rotations) + 1e-9);
}

TEST_F(LeastChangeTest, ConvergesOnAFingerThreadedThroughATorus) {
  // A handle: a torus whose hole the slightly bent index finger passes through at its middle
  // phalanx, the tube sunk 4 mm into the palm side of the bone. A push-out along the local normal
  // can meet the tube's other side; the solve must end clear and touching, without the opening
  // fallback, in few iterations, and must keep the finger threaded (its tip beyond the ring).
  const std::vector<Quat> pose = IndexPose(20, 25, 15);
  const std::vector<Vec3> pts = ChainPositions(model_->chain(1), base_, pose);
  const Vec3 mid = 0.5 * (pts[1] + pts[2]);
  const Vec3 along = (pts[2] - pts[1]).normalized();
  const double radius = model_->radius(1, 1);
  const double R = 0.02, r = 0.005;
  // The ring's inner edge on the palm side of the bone, 4 mm into the capsule: the point
  // mid + down·(radius − 4 mm) is the inner edge c + down·(R − r).
  const Vec3 palm = Vec3(0, -1, 0);
  const Vec3 down = (palm - palm.dot(along) * along).normalized();
  const Vec3 c = mid - down * (R - r - (radius - 0.004));
  TriangleMesh torus = testing::MakeTorusMesh(R, r, c, along);
  ASSERT_TRUE(FinalizeMesh(&torus, {}).ok());
  ASSERT_TRUE(torus.closed());
  const auto geometry = *MeshGeometry::Build(std::move(torus));
  const std::vector<PlacedCollider> colliders = {
      PlacedCollider::At(geometry.get(), Iso3::Identity())};
  CorrectionOptions o;
  o.tolerance_m = 2e-4;
  o.solver = CorrectionSolver::kLeastChange;
  o.opening_steps = 0;  // no fallback: the solver alone
  const double before = Depth(pose, colliders, o);
  ASSERT_GT(before, 0.003);
  ASSERT_LT(before, 0.006);
  const FingerCorrection fc = CorrectFinger(*model_, 1, base_, pose, colliders, o);
  EXPECT_LE(fc.depth_after, o.tolerance_m) << "passes " << fc.passes;
  EXPECT_LT(fc.passes, o.least_change.max_iterations);
  EXPECT_NEAR(fc.depth_after, Depth(fc.rotations, colliders, o), 1e-12);
  // Still threaded: the fingertip is on the far side of the ring's plane, within the ring.
  const std::vector<Vec3> out = ChainPositions(model_->chain(1), base_, fc.rotations);
  EXPECT_GT((out.back() - c).dot(along), 0);
  // Small change: a few degrees per joint, not an opened finger.
  double total = 0;
  for (double ch : fc.change) total += ch;
  EXPECT_GT(total, 0.005);
  EXPECT_LT(total, 0.6);
}

}  // namespace
}  // namespace fingersynth
