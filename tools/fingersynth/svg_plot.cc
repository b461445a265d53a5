#include "tools/fingersynth/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace fingersynth::cli {

namespace {

std::string Escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    if (c == '<')
      o += "&lt;";
    else if (c == '>')
      o += "&gt;";
    else if (c == '&')
      o += "&amp;";
    else
      o += c;
  }
  return o;
}

std::string Num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", v);
  return b;
}

// A "nice" tick step for a range.
double TickStep(double range) {
  if (!(range > 0)) return 1;
  const double raw = range / 5;
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (raw <= m * p) return m * p;
  }
  return 10 * p;
}

}  // namespace

std::string SvgPlot(const std::string& title, const std::vector<PlotPanel>& panels, double dx) {
  const double width = 1000, panel_h = 220, left = 70, right = 160, top = 40, gap = 50;
  const double height = top + panels.size() * (panel_h + gap);
  std::string svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" + Num(width) +
                    "\" height=\"" + Num(height) +
                    "\" font-family=\"sans-serif\" font-size=\"12\">\n";
  svg += "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg += "<text x=\"" + Num(width / 2) + "\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">" +
         Escape(title) + "</text>\n";
  const double plot_w = width - left - right;
  for (size_t p = 0; p < panels.size(); ++p) {
    const PlotPanel& panel = panels[p];
    const double y0 = top + p * (panel_h + gap);
    size_t n = 0;
    double ymax = panel.y_min;
    for (const PlotSeries& s : panel.series) {
      n = std::max(n, s.values.size());
      for (double v : s.values) {
        if (std::isfinite(v)) ymax = std::max(ymax, v);
      }
    }
    if (panel.reference > ymax) ymax = panel.reference;
    if (!(ymax > panel.y_min)) ymax = panel.y_min + 1;
    ymax *= 1.05;
    const double xmax = std::max<double>(1, n - 1) * dx;
    auto X = [&](double x) { return left + plot_w * x / xmax; };
    auto Y = [&](double y) {
      return y0 + panel_h - panel_h * (y - panel.y_min) / (ymax - panel.y_min);
    };
    svg += "<text x=\"" + Num(left) + "\" y=\"" + Num(y0 - 8) + "\" font-size=\"13\">" +
           Escape(panel.title) + "</text>\n";
    svg += "<rect x=\"" + Num(left) + "\" y=\"" + Num(y0) + "\" width=\"" + Num(plot_w) +
           "\" height=\"" + Num(panel_h) + "\" fill=\"none\" stroke=\"#888\"/>\n";
    const double ys = TickStep(ymax - panel.y_min);
    for (double y = panel.y_min; y <= ymax; y += ys) {
      svg += "<line x1=\"" + Num(left) + "\" x2=\"" + Num(left + plot_w) + "\" y1=\"" + Num(Y(y)) +
             "\" y2=\"" + Num(Y(y)) + "\" stroke=\"#eee\"/>\n";
      svg += "<text x=\"" + Num(left - 6) + "\" y=\"" + Num(Y(y) + 4) + "\" text-anchor=\"end\">" +
             Escape(Num(y)) + "</text>\n";
    }
    const double xs = TickStep(xmax);
    for (double x = 0; x <= xmax; x += xs) {
      svg += "<text x=\"" + Num(X(x)) + "\" y=\"" + Num(y0 + panel_h + 16) +
             "\" text-anchor=\"middle\">" + Escape(Num(x)) + "</text>\n";
    }
    svg += "<text x=\"" + Num(left + plot_w / 2) + "\" y=\"" + Num(y0 + panel_h + 32) +
           "\" text-anchor=\"middle\">time (s)</text>\n";
    svg += "<text transform=\"translate(" + Num(18) + "," + Num(y0 + panel_h / 2) +
           ") rotate(-90)\" text-anchor=\"middle\">" + Escape(panel.y_label) + "</text>\n";
    if (panel.reference >= 0) {
      svg += "<line x1=\"" + Num(left) + "\" x2=\"" + Num(left + plot_w) + "\" y1=\"" +
             Num(Y(panel.reference)) + "\" y2=\"" + Num(Y(panel.reference)) +
             "\" stroke=\"#c00\" stroke-dasharray=\"5,4\"/>\n";
    }
    for (size_t si = 0; si < panel.series.size(); ++si) {
      const PlotSeries& s = panel.series[si];
      const size_t m = s.values.size();
      const size_t bucket = std::max<size_t>(1, (m + 1499) / 1500);
      std::string pts;
      for (size_t i = 0; i < m; i += bucket) {
        double v = s.values[i];
        for (size_t k = i; k < std::min(m, i + bucket); ++k) v = std::max(v, s.values[k]);
        if (!std::isfinite(v)) continue;
        pts += Num(X(i * dx)) + "," + Num(Y(std::max(v, panel.y_min))) + " ";
      }
      svg += "<polyline fill=\"none\" stroke=\"" + s.colour + "\" stroke-width=\"1.2\" points=\"" +
             pts + "\"/>\n";
      const double ly = y0 + 14 + 18 * si;
      svg += "<line x1=\"" + Num(left + plot_w + 10) + "\" x2=\"" + Num(left + plot_w + 30) +
             "\" y1=\"" + Num(ly - 4) + "\" y2=\"" + Num(ly - 4) + "\" stroke=\"" + s.colour +
             "\" stroke-width=\"2\"/>\n";
      svg += "<text x=\"" + Num(left + plot_w + 35) + "\" y=\"" + Num(ly) + "\">" +
             Escape(s.label) + "</text>\n";
    }
  }
  svg += "</svg>\n";
  return svg;
}

}  // namespace fingersynth::cli
