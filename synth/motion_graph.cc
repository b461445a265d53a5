#include "synth/motion_graph.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/check.h"

namespace fingersynth::synth {

double SegmentCost(const WristTrajectory& input, const WristTrajectory& candidate,
                   std::span<const float> change, const CostWeights& weights) {
  const int n = input.size(), m = candidate.size();
  if (n == 0 || m == 0) return std::numeric_limits<double>::infinity();
  double total = 0;
  for (int t = 0; t < n; ++t) {
    const double u = n == 1 ? 0.0 : static_cast<double>(t) * (m - 1) / (n - 1);
    const int i0 = std::min(static_cast<int>(std::floor(u)), m - 1);
    const int i1 = std::min(i0 + 1, m - 1);
    const double a = u - i0;
    const Vec3 p = (1 - a) * candidate.positions[i0] + a * candidate.positions[i1];
    const Quat q = candidate.rotations[i0].slerp(a, candidate.rotations[i1]);
    double term =
        weights.position * (input.positions[t] - p).norm() +
        weights.rotation * (input.rotations[t].toRotationMatrix() - q.toRotationMatrix()).norm();
    if (!change.empty()) {
      term += weights.correction * ((1 - a) * change[i0] + a * change[i1]);
    }
    total += term;
  }
  return total / n;
}

double SensorDifference(std::span<const float> input, std::span<const int> at, int n,
                        std::span<const float> candidate, int m, int q) {
  if (at.empty() || q <= 0 || m <= 0) return 0;
  FS_DCHECK(input.size() == at.size() * static_cast<size_t>(q) &&
            candidate.size() == static_cast<size_t>(m) * q);
  double total = 0;
  for (size_t p = 0; p < at.size(); ++p) {
    const double u = n <= 1 ? 0.0 : static_cast<double>(at[p]) * (m - 1) / (n - 1);
    const int i0 = std::clamp(static_cast<int>(std::floor(u)), 0, m - 1);
    const int i1 = std::min(i0 + 1, m - 1);
    const double a = u - i0;
    const float* x = &input[p * q];
    const float* c0 = &candidate[static_cast<size_t>(i0) * q];
    const float* c1 = &candidate[static_cast<size_t>(i1) * q];
    double sq = 0;
    for (int k = 0; k < q; ++k) {
      const double d = x[k] - ((1 - a) * c0[k] + a * c1[k]);
      sq += d * d;
    }
    total += std::sqrt(sq / q);
  }
  return total / static_cast<double>(at.size());
}

double TransitionCost(const JoinState& a, const JoinState& b, bool consecutive,
                      const TransitionWeights& weights) {
  const size_t n = a.rotations.size();
  if (n == 0 || b.rotations.size() != n || a.velocities.size() != n || b.velocities.size() != n) {
    return std::numeric_limits<double>::infinity();
  }
  double pose = 0, velocity = 0;
  for (size_t j = 0; j < n; ++j) {
    pose += (a.rotations[j].toRotationMatrix() - b.rotations[j].toRotationMatrix()).norm();
    velocity += (a.velocities[j] - b.velocities[j]).norm();
  }
  const double cost = (weights.pose * pose + weights.velocity * velocity) / static_cast<double>(n);
  return consecutive ? weights.consecutive_factor * cost : cost;
}

absl::StatusOr<GraphPath> ShortestPath(const std::vector<std::vector<double>>& unary,
                                       const std::function<double(int, int, int)>& transition) {
  GraphPath path;
  if (unary.empty()) return path;
  const int layers = static_cast<int>(unary.size());
  for (int l = 0; l < layers; ++l) {
    if (unary[l].empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("motion graph layer ", l, " has no candidates"));
    }
  }
  for (int l = 0; l < layers; ++l) {
    for (double c : unary[l]) {
      if (!std::isfinite(c)) {
        return absl::InvalidArgumentError(
            absl::StrCat("segment cost in layer ", l, " is not finite"));
      }
    }
  }
  // best[l][j]: cheapest cost of a path ending in candidate j of layer l; from[l][j]: its parent.
  std::vector<std::vector<double>> best(layers);
  std::vector<std::vector<int>> from(layers);
  // table[l][i * k + j]: transition(l, i, j), evaluated once for both passes.
  std::vector<std::vector<double>> table(layers);
  best[0] = unary[0];
  from[0].assign(unary[0].size(), -1);
  for (int l = 1; l < layers; ++l) {
    const size_t k = unary[l].size();
    best[l].assign(k, std::numeric_limits<double>::infinity());
    from[l].assign(k, -1);
    table[l].resize(unary[l - 1].size() * k);
    for (size_t j = 0; j < k; ++j) {
      for (size_t i = 0; i < unary[l - 1].size(); ++i) {
        const double t = transition(l, static_cast<int>(i), static_cast<int>(j));
        if (!std::isfinite(t)) {
          return absl::InvalidArgumentError(
              absl::StrCat("transition cost ", l, ":", i, "→", j, " is not finite"));
        }
        table[l][i * k + j] = t;
        const double c = best[l - 1][i] + t;
        if (c < best[l][j]) {
          best[l][j] = c;
          from[l][j] = static_cast<int>(i);
        }
      }
      best[l][j] += unary[l][j];
    }
  }
  const auto& last = best[layers - 1];
  int j = static_cast<int>(std::min_element(last.begin(), last.end()) - last.begin());
  path.cost = last[j];
  path.choice.assign(layers, -1);
  for (int l = layers - 1; l >= 0; --l) {
    path.choice[l] = j;
    j = from[l][j];
  }
  // Backward pass: rest[i] = cheapest cost of the layers after l given candidate i of layer l.
  path.through.resize(layers);
  std::vector<double> rest(unary[layers - 1].size(), 0.0), prev_rest;
  for (int l = layers - 1; l >= 0; --l) {
    path.through[l].resize(unary[l].size());
    for (size_t i = 0; i < unary[l].size(); ++i) path.through[l][i] = best[l][i] + rest[i];
    if (l == 0) break;
    const size_t k = unary[l].size();
    prev_rest.assign(unary[l - 1].size(), std::numeric_limits<double>::infinity());
    for (size_t i = 0; i < unary[l - 1].size(); ++i) {
      for (size_t jj = 0; jj < k; ++jj) {
        prev_rest[i] = std::min(prev_rest[i], table[l][i * k + jj] + unary[l][jj] + rest[jj]);
      }
    }
    rest.swap(prev_rest);
  }
  return path;
}

}  // namespace fingersynth::synth
