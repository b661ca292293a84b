// SVG plots (see svg_plot.hpp).
#include "svg_plot.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>

namespace moodflow::app {
namespace {

constexpr const char* kPalette[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
                                    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"};
constexpr double kCharWidth = 6.2;  // px per character of the 11 px sans-serif text, for layout estimates

struct Range {
  double lo = std::numeric_limits<double>::infinity(), hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
  }
};

// The SVG text being written.
struct Out {
  std::string text;
  template <class... A>
  void operator()(fmt::format_string<A...> f, A&&... a) {
    fmt::format_to(std::back_inserter(text), f, std::forward<A>(a)...);
  }
};

// Data range → tick values (the first and last are the axis' ends).
std::vector<double> axis_ticks(Range r, std::optional<double> fixed_lo, std::optional<double> fixed_hi, bool integer) {
  if (fixed_lo) r.lo = *fixed_lo;
  if (fixed_hi) r.hi = *fixed_hi;
  if (!(r.lo <= r.hi)) r.lo = 0, r.hi = 1;
  if (r.hi - r.lo <= 1e-9 * std::max(std::abs(r.lo), std::abs(r.hi))) {  // (numerically) one value
    const double pad = r.lo == 0 ? 1.0 : 0.1 * std::abs(r.lo);
    r.lo -= pad, r.hi += pad;
  }
  return nice_ticks(r.lo, r.hi, 6, integer ? 1.0 : 0.0);
}

}  // namespace

std::vector<double> nice_ticks(double lo, double hi, int target, double min_step) {
  const double raw = (hi - lo) / std::max(1, target - 1);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double step = std::max(min_step, (f < 1.5 ? 1.0 : f < 3.0 ? 2.0 : f < 7.0 ? 5.0 : 10.0) * mag);
  const double first = std::floor(lo / step + 1e-9), last = std::ceil(hi / step - 1e-9);
  std::vector<double> ticks;
  // (At most 1000: a range too narrow for its magnitude cannot make the loop run away.)
  for (double k = first; k <= last + 0.5 && ticks.size() < 1000; k += 1) ticks.push_back(k * step);
  if (ticks.size() < 2) ticks.push_back(ticks.empty() ? hi : ticks.back() + step);
  return ticks;
}

std::string tick_label(double value, double step) {
  const int decimals = std::clamp(static_cast<int>(-std::floor(std::log10(std::abs(step)) + 1e-9)), 0, 10);
  std::string s = fmt::format("{:.{}f}", value, decimals);
  if (s.find_first_not_of("-0.") == std::string::npos) s = decimals == 0 ? "0" : fmt::format("{:.{}f}", 0.0, decimals);  // no "-0"
  return s;
}

std::string xml_escape(std::string_view s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

SvgPlot& SvgPlot::add(Kind kind, std::string name, std::vector<double> x, std::vector<double> y, std::string color, double size) {
  const std::size_t n = std::min(x.size(), y.size());
  x.resize(n), y.resize(n);
  if (color.empty()) color = kPalette[series_.size() % std::size(kPalette)];
  series_.push_back({kind, std::move(name), std::move(color), std::move(x), std::move(y), size});
  return *this;
}

SvgPlot& SvgPlot::line(std::string name, std::vector<double> x, std::vector<double> y, std::string color, double width) {
  return add(Kind::kLine, std::move(name), std::move(x), std::move(y), std::move(color), width);
}
SvgPlot& SvgPlot::points(std::string name, std::vector<double> x, std::vector<double> y, std::string color, double radius) {
  return add(Kind::kPoints, std::move(name), std::move(x), std::move(y), std::move(color), radius);
}
SvgPlot& SvgPlot::bars(std::string name, std::vector<double> x, std::vector<double> y, double bar_width, std::string color) {
  return add(Kind::kBars, std::move(name), std::move(x), std::move(y), std::move(color), bar_width);
}
SvgPlot& SvgPlot::vline(double x, std::string label, std::string color, bool dashed) {
  markers_.push_back({true, x, std::move(label), std::move(color), dashed});
  return *this;
}
SvgPlot& SvgPlot::hline(double y, std::string label, std::string color, bool dashed) {
  markers_.push_back({false, y, std::move(label), std::move(color), dashed});
  return *this;
}

std::string SvgPlot::svg() const {
  // Ranges.
  Range xr, yr;
  for (const Series& s : series_) {
    for (std::size_t i = 0; i < s.x.size(); ++i) {
      if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
      if (s.kind == Kind::kBars) {
        xr.add(s.x[i] - s.size / 2), xr.add(s.x[i] + s.size / 2), yr.add(0);
      } else {
        xr.add(s.x[i]);
      }
      yr.add(s.y[i]);
    }
  }
  for (const Marker& m : markers_) (m.vertical ? xr : yr).add(m.at);
  const std::vector<double> xt = axis_ticks(xr, o_.x_min, o_.x_max, o_.x_integer), yt = axis_ticks(yr, o_.y_min, o_.y_max, o_.y_integer);
  const double x0 = xt.front(), x1 = xt.back(), y0 = yt.front(), y1 = yt.back();

  // Legend layout: rows of (swatch, name) items under the title.
  struct Item {
    const Series* s;
    double x;
    int row;
  };
  std::vector<Item> legend;
  const double w = o_.width, h = o_.height;
  const double left = 64, right = 18;
  {
    double cx = left;
    int row = 0;
    for (const Series& s : series_) {
      if (!o_.legend || s.name.empty()) continue;
      const double iw = 24 + kCharWidth * static_cast<double>(s.name.size()) + 14;
      if (cx + iw > w - right && cx > left) cx = left, ++row;
      legend.push_back({&s, cx, row});
      cx += iw;
    }
  }
  const int legend_rows = legend.empty() ? 0 : legend.back().row + 1;
  const double title_h = o_.title.empty() ? 10 : 26;
  const double top = title_h + 16.0 * legend_rows + 6, bottom = o_.x_label.empty() ? 26 : 42;
  const double pw = std::max(10.0, w - left - right), ph = std::max(10.0, h - top - bottom);
  auto px = [&](double x) { return left + (x - x0) / (x1 - x0) * pw; };
  auto py = [&](double y) { return top + ph - (y - y0) / (y1 - y0) * ph; };

  Out app;
  std::string& out = app.text;
  app(R"(<svg xmlns="http://www.w3.org/2000/svg" width="{}" height="{}" viewBox="0 0 {} {}" font-family="sans-serif" font-size="11">)"
      "\n",
      o_.width, o_.height, o_.width, o_.height);
  app(R"(<rect width="{}" height="{}" fill="white"/>)"
      "\n",
      o_.width, o_.height);
  if (!o_.title.empty()) {
    app(R"(<text class="title" x="{:.2f}" y="17" text-anchor="middle" font-size="13" font-weight="bold">{}</text>)"
        "\n",
        w / 2, xml_escape(o_.title));
  }
  app(R"(<defs><clipPath id="area"><rect x="{:.2f}" y="{:.2f}" width="{:.2f}" height="{:.2f}"/></clipPath></defs>)"
      "\n",
      left, top, pw, ph);
  // Grid, ticks and their labels.
  const double xstep = xt[1] - xt[0], ystep = yt[1] - yt[0];
  app("<g class=\"xticks\" stroke-width=\"1\">\n");
  for (double t : xt) {
    const double x = px(t);
    app(R"(<line x1="{0:.2f}" y1="{1:.2f}" x2="{0:.2f}" y2="{2:.2f}" stroke="#e6e6e6"/><line x1="{0:.2f}" y1="{2:.2f}" x2="{0:.2f}" y2="{3:.2f}" stroke="#333"/>)",
        x, top, top + ph, top + ph + 4);
    app(R"(<text class="xtick" x="{:.2f}" y="{:.2f}" text-anchor="middle">{}</text>)"
        "\n",
        x, top + ph + 16, tick_label(t, xstep));
  }
  app("</g>\n<g class=\"yticks\" stroke-width=\"1\">\n");
  for (double t : yt) {
    const double y = py(t);
    app(R"(<line x1="{0:.2f}" y1="{1:.2f}" x2="{2:.2f}" y2="{1:.2f}" stroke="#e6e6e6"/><line x1="{3:.2f}" y1="{1:.2f}" x2="{0:.2f}" y2="{1:.2f}" stroke="#333"/>)",
        left, y, left + pw, left - 4);
    app(R"(<text class="ytick" x="{:.2f}" y="{:.2f}" text-anchor="end">{}</text>)"
        "\n",
        left - 7, y + 4, tick_label(t, ystep));
  }
  app("</g>\n");
  // Series and markers, clipped to the frame.
  app("<g clip-path=\"url(#area)\">\n");
  for (const Series& s : series_) {
    const std::string name = xml_escape(s.name);
    if (s.kind == Kind::kLine) {
      std::string pts;
      auto flush = [&] {
        if (!pts.empty()) {
          pts.pop_back();
          app(R"(<polyline class="series" data-name="{}" fill="none" stroke="{}" stroke-width="{}" stroke-linejoin="round" points="{}"/>)"
              "\n",
              name, s.color, s.size, pts);
        }
        pts.clear();
      };
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
          flush();
          continue;
        }
        fmt::format_to(std::back_inserter(pts), "{:.2f},{:.2f} ", px(s.x[i]), py(s.y[i]));
      }
      flush();
    } else if (s.kind == Kind::kPoints) {
      app(R"(<g class="series" data-name="{}" fill="{}" fill-opacity="0.75">)", name, s.color);
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (std::isfinite(s.x[i]) && std::isfinite(s.y[i])) app(R"(<circle cx="{:.2f}" cy="{:.2f}" r="{}"/>)", px(s.x[i]), py(s.y[i]), s.size);
      }
      app("</g>\n");
    } else {
      app(R"(<g class="series" data-name="{}" fill="{}" fill-opacity="0.8" stroke="white" stroke-width="0.5">)", name, s.color);
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
        const double xa = px(s.x[i] - s.size / 2), xb = px(s.x[i] + s.size / 2), ya = py(std::max(0.0, s.y[i])), yb = py(std::min(0.0, s.y[i]));
        app(R"(<rect x="{:.2f}" y="{:.2f}" width="{:.2f}" height="{:.2f}"/>)", xa, ya, std::max(0.0, xb - xa), std::max(0.0, yb - ya));
      }
      app("</g>\n");
    }
  }
  for (const Marker& m : markers_) {
    const char* dash = m.dashed ? R"( stroke-dasharray="4 3")" : "";
    if (m.vertical) {
      const double x = px(m.at);
      app(R"(<line class="marker" x1="{0:.2f}" y1="{1:.2f}" x2="{0:.2f}" y2="{2:.2f}" stroke="{3}"{4}/>)"
          "\n",
          x, top, top + ph, m.color, dash);
      if (!m.label.empty()) {
        app(R"(<text x="{:.2f}" y="{:.2f}" font-size="10" fill="{}">{}</text>)"
            "\n",
            x + 3, top + ph - 5, m.color, xml_escape(m.label));
      }
    } else {
      const double y = py(m.at);
      app(R"(<line class="marker" x1="{1:.2f}" y1="{0:.2f}" x2="{2:.2f}" y2="{0:.2f}" stroke="{3}"{4}/>)"
          "\n",
          y, left, left + pw, m.color, dash);
      if (!m.label.empty()) {
        app(R"(<text x="{:.2f}" y="{:.2f}" font-size="10" text-anchor="end" fill="{}">{}</text>)"
            "\n",
            left + pw - 3, y - 3, m.color, xml_escape(m.label));
      }
    }
  }
  app("</g>\n");
  app(R"(<rect class="frame" x="{:.2f}" y="{:.2f}" width="{:.2f}" height="{:.2f}" fill="none" stroke="#333"/>)"
      "\n",
      left, top, pw, ph);
  // Legend.
  for (const Item& it : legend) {
    const double y = title_h + 16.0 * it.row + 8;
    if (it.s->kind == Kind::kLine) {
      app(R"(<line x1="{:.2f}" y1="{:.2f}" x2="{:.2f}" y2="{:.2f}" stroke="{}" stroke-width="2"/>)", it.x, y, it.x + 18, y, it.s->color);
    } else if (it.s->kind == Kind::kPoints) {
      app(R"(<circle cx="{:.2f}" cy="{:.2f}" r="3.5" fill="{}"/>)", it.x + 9, y, it.s->color);
    } else {
      app(R"(<rect x="{:.2f}" y="{:.2f}" width="14" height="9" fill="{}"/>)", it.x + 2, y - 4.5, it.s->color);
    }
    app(R"(<text class="legend" x="{:.2f}" y="{:.2f}">{}</text>)"
        "\n",
        it.x + 24, y + 4, xml_escape(it.s->name));
  }
  // Axis labels.
  if (!o_.x_label.empty()) {
    app(R"(<text class="xlabel" x="{:.2f}" y="{:.2f}" text-anchor="middle">{}</text>)"
        "\n",
        left + pw / 2, h - 8, xml_escape(o_.x_label));
  }
  if (!o_.y_label.empty()) {
    const double cx = 14, cy = top + ph / 2;
    app(R"svg(<text class="ylabel" x="{0:.2f}" y="{1:.2f}" text-anchor="middle" transform="rotate(-90 {0:.2f} {1:.2f})">{2}</text>)svg"
        "\n",
        cx, cy, xml_escape(o_.y_label));
  }
  out += "</svg>\n";
  return out;
}

Status SvgPlot::save(const std::string& path) const {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  if (!f) return io_error(path + ": cannot write");
  const std::string s = svg();
  f.write(s.data(), static_cast<std::streamsize>(s.size()));
  f.close();
  if (!f) return io_error(path + ": cannot write");
  return Status::ok();
}

}  // namespace moodflow::app
