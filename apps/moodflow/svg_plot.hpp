// Small SVG plots for the training report (`moodflow train`, report.hpp): line, point and bar series on linear
// axes with "nice" ticks (1, 2 or 5 × 10^k), tick labels, axis labels, a title, a legend, and labelled vertical or
// horizontal marker lines. A NaN y breaks a line (unvoiced frames in a pitch contour, say). Text in, text out, no
// dependencies: what a report needs, not a plotting library.
//
// Axis range: the finite data (and markers) of every series, or the limits given; bars include 0; then widened to
// the nearest ticks, so the frame's edges are tick values. Everything outside the frame is clipped.
#pragma once

#include <moodflow/status.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace moodflow::app {

struct PlotOptions {
  std::string title, x_label, y_label;
  int width = 640, height = 300;                     // pixels, the whole image
  std::optional<double> x_min, x_max, y_min, y_max;  // fixed limits (before widening to ticks)
  bool legend = true;                                // of the series that have a name
  bool x_integer = false, y_integer = false;         // ticks at whole numbers only (counts, iterations)
};

class SvgPlot {
 public:
  explicit SvgPlot(PlotOptions options) : o_(std::move(options)) {}

  // Each adds a series; an empty colour takes the next of a 10-colour palette. x and y must have equal sizes
  // (the shorter length is used otherwise).
  SvgPlot& line(std::string name, std::vector<double> x, std::vector<double> y, std::string color = "", double width = 1.5);
  SvgPlot& points(std::string name, std::vector<double> x, std::vector<double> y, std::string color = "", double radius = 2.5);
  // Bars from 0 to y, centred on x, `bar_width` wide in data units (a histogram: bin centres and the bin width).
  SvgPlot& bars(std::string name, std::vector<double> x, std::vector<double> y, double bar_width, std::string color = "");
  // A marker line across the plot at x (vertical) or y (horizontal), with an optional label at its bottom / right end.
  SvgPlot& vline(double x, std::string label = "", std::string color = "#777", bool dashed = true);
  SvgPlot& hline(double y, std::string label = "", std::string color = "#777", bool dashed = true);

  std::string svg() const;
  // Writes svg() to `path`; the error names the file.
  Status save(const std::string& path) const;

 private:
  enum class Kind { kLine, kPoints, kBars };
  struct Series {
    Kind kind;
    std::string name, color;
    std::vector<double> x, y;
    double size;  // line width, point radius or bar width
  };
  struct Marker {
    bool vertical;
    double at;
    std::string label, color;
    bool dashed;
  };
  SvgPlot& add(Kind kind, std::string name, std::vector<double> x, std::vector<double> y, std::string color, double size);

  PlotOptions o_;
  std::vector<Series> series_;
  std::vector<Marker> markers_;
};

// About `target` tick values at 1, 2 or 5 × 10^k steps (at least `min_step`) whose first is ≤ lo and last ≥ hi
// (lo < hi, finite).
std::vector<double> nice_ticks(double lo, double hi, int target = 6, double min_step = 0);
// The tick label: as many decimals as the step needs.
std::string tick_label(double value, double step);
// &, <, >, " and ' as XML entities.
std::string xml_escape(std::string_view s);

}  // namespace moodflow::app
