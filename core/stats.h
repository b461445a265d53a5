// Summary statistics for reports: mean, percentiles, maximum, fraction above a threshold.
#pragma once

#include <span>
#include <vector>

namespace fingersynth {

struct Summary {
  int count = 0;
  double mean = 0, p50 = 0, p95 = 0, max = 0;
};

// Percentiles by linear interpolation between order statistics; an empty input gives all zeros.
Summary Summarize(std::span<const double> values);
double Percentile(std::vector<double> values, double p);  // p in [0, 100]
double FractionAbove(std::span<const double> values, double threshold);

}  // namespace fingersynth
