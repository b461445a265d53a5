#include "core/stats.h"

#include <algorithm>
#include <cmath>

namespace fingersynth {

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = std::clamp(p, 0.0, 100.0) / 100.0 * (v.size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(pos));
  const size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (pos - lo) * (v[hi] - v[lo]);
}

Summary Summarize(std::span<const double> values) {
  Summary s;
  s.count = static_cast<int>(values.size());
  if (values.empty()) return s;
  std::vector<double> v(values.begin(), values.end());
  double sum = 0;
  for (double x : v) sum += x;
  s.mean = sum / v.size();
  s.max = *std::max_element(v.begin(), v.end());
  s.p50 = Percentile(v, 50);
  s.p95 = Percentile(std::move(v), 95);
  return s;
}

double FractionAbove(std::span<const double> values, double threshold) {
  if (values.empty()) return 0;
  size_t n = 0;
  for (double x : values) n += x > threshold;
  return static_cast<double>(n) / values.size();
}

}  // namespace fingersynth
