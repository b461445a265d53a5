// A small SVG line-plot writer for the evaluation's per-take figures (no plotting dependency).
#pragma once

#include <string>
#include <vector>

namespace fingersynth::cli {

struct PlotSeries {
  std::string label;
  std::string colour;          // CSS colour
  std::vector<double> values;  // one per x sample
};

struct PlotPanel {
  std::string title;
  std::string y_label;
  std::vector<PlotSeries> series;
  double y_min = 0;       // the y axis starts here
  double reference = -1;  // a dashed horizontal line at this value (< 0: none)
};

// Panels stacked vertically over a shared x axis of `n` samples spaced dx (seconds). Long series
// are reduced to at most 1500 points per line by taking each bucket's maximum (spikes
// stay visible).
std::string SvgPlot(const std::string& title, const std::vector<PlotPanel>& panels, double dx);

}  // namespace fingersynth::cli
