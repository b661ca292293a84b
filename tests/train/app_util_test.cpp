// The training report's helpers: SVG plots (well-formed XML, data mapped onto the axes the tick labels describe,
// NaN gaps, bars from 0, nice ticks) and progress bars (the line's fields, silence when not a terminal, throttling).
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <string>
#include <vector>

#include "progress.hpp"
#include "svg_plot.hpp"

namespace moodflow::app {
namespace {

struct Tick {
  double pos, value;
};

// The x or y tick labels of an SVG: their pixel position and the value they print.
std::vector<Tick> ticks(const std::string& svg, const std::string& axis) {
  std::vector<Tick> out;
  const std::regex re("<text class=\"" + axis + "tick\" x=\"([-0-9.]+)\" y=\"([-0-9.]+)\"[^>]*>([^<]+)</text>");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), re); it != std::sregex_iterator(); ++it) {
    // y labels sit 4 px below their tick (baseline offset), see svg_plot.cpp.
    out.push_back({axis == "x" ? std::stod((*it)[1]) : std::stod((*it)[2]) - 4, std::stod((*it)[3])});
  }
  return out;
}

// Every polyline's points.
std::vector<std::vector<std::pair<double, double>>> polylines(const std::string& svg) {
  std::vector<std::vector<std::pair<double, double>>> out;
  const std::regex re("<polyline[^>]* points=\"([^\"]*)\"");
  const std::regex pt("([-0-9.]+),([-0-9.]+)");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), re); it != std::sregex_iterator(); ++it) {
    const std::string pts = (*it)[1];
    out.emplace_back();
    for (auto p = std::sregex_iterator(pts.begin(), pts.end(), pt); p != std::sregex_iterator(); ++p) {
      out.back().emplace_back(std::stod((*p)[1]), std::stod((*p)[2]));
    }
  }
  return out;
}

// The linear map pixel → value that the first and last tick labels define.
double value_at(const std::vector<Tick>& t, double pos) {
  return t.front().value + (pos - t.front().pos) / (t.back().pos - t.front().pos) * (t.back().value - t.front().value);
}

TEST(SvgPlot, IsWellFormedXml) {
  if (!std::filesystem::exists("/usr/bin/python3")) GTEST_SKIP() << "no /usr/bin/python3 to parse the XML with";
  SvgPlot p({.title = "α < β & \"γ\"", .x_label = "time (s)", .y_label = "f0 (Hz)"});
  p.line("a <b>", {0, 1, 2}, {1, 4, 9}).points("c & d", {0, 1}, {2, 3}).bars("e", {0.5, 1.5}, {1, 2}, 1).vline(1, "cut 'x'").hline(3, "<y>");
  const auto path = std::filesystem::temp_directory_path() / "moodflow_svg_plot_test.svg";
  ASSERT_TRUE(p.save(path.string()).is_ok());
  const std::string cmd = "/usr/bin/python3 -c \"import sys, xml.dom.minidom as m; d = m.parse(sys.argv[1]); "
                          "assert d.documentElement.tagName == 'svg'\" " + path.string();
  EXPECT_EQ(std::system(cmd.c_str()), 0) << p.svg();
  std::filesystem::remove(path);
}

TEST(SvgPlot, DataExtremesMapToTheTickedAxes) {
  // Data from 0.3 to 7.7 (x) and −0.4 to 1.3 (y): the axes widen to ticks; reading the polyline's extreme points back
  // through the tick labels must give the data's extremes.
  SvgPlot p({.width = 500, .height = 300});
  p.line("s", {0.3, 2, 5, 7.7}, {-0.4, 1.3, 0.2, 0.9});
  const std::string svg = p.svg();
  const auto xt = ticks(svg, "x"), yt = ticks(svg, "y");
  ASSERT_GE(xt.size(), 3u);
  ASSERT_GE(yt.size(), 3u);
  EXPECT_LE(xt.front().value, 0.3);
  EXPECT_GE(xt.back().value, 7.7);
  EXPECT_LE(yt.front().value, -0.4);
  EXPECT_GE(yt.back().value, 1.3);
  // The ticks are evenly spaced in value and in pixels (one linear map).
  for (const auto& t : xt) EXPECT_NEAR(value_at(xt, t.pos), t.value, 1e-6);
  for (const auto& t : yt) EXPECT_NEAR(value_at(yt, t.pos), t.value, 1e-6);
  const auto lines = polylines(svg);
  ASSERT_EQ(lines.size(), 1u);
  ASSERT_EQ(lines[0].size(), 4u);
  double xmin = 1e9, xmax = -1e9, ymin = 1e9, ymax = -1e9;
  for (const auto& [x, y] : lines[0]) xmin = std::min(xmin, x), xmax = std::max(xmax, x), ymin = std::min(ymin, y), ymax = std::max(ymax, y);
  const double xres = (xt.back().value - xt.front().value) / (xt.back().pos - xt.front().pos) * 0.01;  // one printed digit
  const double yres = std::abs((yt.back().value - yt.front().value) / (yt.back().pos - yt.front().pos)) * 0.01;
  EXPECT_NEAR(value_at(xt, xmin), 0.3, 2 * xres);
  EXPECT_NEAR(value_at(xt, xmax), 7.7, 2 * xres);
  EXPECT_NEAR(value_at(yt, ymax), -0.4, 2 * yres);  // SVG y grows downwards
  EXPECT_NEAR(value_at(yt, ymin), 1.3, 2 * yres);
  EXPECT_NEAR(value_at(xt, lines[0][2].first), 5.0, 2 * xres);
  EXPECT_NEAR(value_at(yt, lines[0][2].second), 0.2, 2 * yres);
}

TEST(SvgPlot, NiceDataFillsTheFrame) {
  // Data whose extremes are tick values: the line's extreme points are on the frame's edges.
  SvgPlot p({.width = 400, .height = 250});
  p.line("s", {0, 4, 10}, {-1, 1, 0});
  const std::string svg = p.svg();
  std::smatch m;
  ASSERT_TRUE(std::regex_search(svg, m, std::regex("<rect class=\"frame\" x=\"([-0-9.]+)\" y=\"([-0-9.]+)\" width=\"([-0-9.]+)\" height=\"([-0-9.]+)\"")));
  const double left = std::stod(m[1]), top = std::stod(m[2]), right = left + std::stod(m[3]), bottom = top + std::stod(m[4]);
  const auto lines = polylines(svg);
  ASSERT_EQ(lines.size(), 1u);
  ASSERT_EQ(lines[0].size(), 3u);
  EXPECT_NEAR(lines[0][0].first, left, 0.011);
  EXPECT_NEAR(lines[0][2].first, right, 0.011);
  EXPECT_NEAR(lines[0][0].second, bottom, 0.011);  // y = −1
  EXPECT_NEAR(lines[0][1].second, top, 0.011);     // y = 1
  EXPECT_NEAR(lines[0][2].second, (top + bottom) / 2, 0.011);
}

TEST(SvgPlot, NanBreaksALineAndBarsStartAtZero) {
  SvgPlot p({});
  p.line("s", {0, 1, 2, 3, 4}, {1, NAN, 2, 3, NAN});
  EXPECT_EQ(polylines(p.svg()).size(), 2u);
  SvgPlot b({});
  b.bars("h", {1, 2, 3}, {5, 7, 6}, 1);
  const auto yt = ticks(b.svg(), "y");
  ASSERT_FALSE(yt.empty());
  EXPECT_EQ(yt.front().value, 0);
}

TEST(SvgPlot, DegenerateRangesStayFinite) {
  // One value, and two values closer than the doubles around them can step: a few ticks, not a runaway loop.
  for (double d : {0.0, 1e-14, 1e-300}) {
    SvgPlot p({});
    p.line("s", {1, 2}, {95, 95 + d});
    const auto yt = ticks(p.svg(), "y");
    EXPECT_GE(yt.size(), 2u) << d;
    EXPECT_LE(yt.size(), 30u) << d;
  }
  SvgPlot empty({});
  EXPECT_EQ(ticks(empty.svg(), "x").size(), 6u);  // 0 .. 1 by 0.2
}

TEST(NiceTicks, StepsOfOneTwoOrFive) {
  const std::vector<std::pair<double, double>> ranges = {{0.3, 7.7}, {-0.4, 1.3}, {94.9, 95.1}, {0.0, 183.0}, {-2e6, 3e6}, {1.0, 2.0}};
  for (auto [lo, hi] : ranges) {
    const auto t = nice_ticks(lo, hi);
    ASSERT_GE(t.size(), 2u);
    EXPECT_LE(t.front(), lo);
    EXPECT_GE(t.back(), hi);
    EXPECT_LE(t.size(), 12u);
    const double step = t[1] - t[0];
    for (std::size_t i = 1; i < t.size(); ++i) EXPECT_NEAR(t[i] - t[i - 1], step, 1e-9 * step);
    const double mant = step / std::pow(10.0, std::floor(std::log10(step) + 1e-9));
    EXPECT_TRUE(std::abs(mant - 1) < 1e-6 || std::abs(mant - 2) < 1e-6 || std::abs(mant - 5) < 1e-6) << step;
  }
  const auto it = nice_ticks(1, 2, 6, 1.0);
  EXPECT_EQ(it, (std::vector<double>{1, 2}));
  EXPECT_EQ(tick_label(0.30000000000000004, 0.1), "0.3");
  EXPECT_EQ(tick_label(-1e-17, 0.5), "0.0");
  EXPECT_EQ(tick_label(120, 20), "120");
}

TEST(Progress, LineFields) {
  const std::string l = Progress::format("tracking happy", 30, 60, 2.0, 80);
  EXPECT_NE(l.find("tracking happy ["), std::string::npos) << l;
  EXPECT_NE(l.find("30/60"), std::string::npos) << l;
  EXPECT_NE(l.find(" 50%"), std::string::npos) << l;
  EXPECT_NE(l.find("15.0/s"), std::string::npos) << l;
  EXPECT_NE(l.find("ETA 0:02"), std::string::npos) << l;
  EXPECT_LE(l.size(), 80u);
  // Half the bar is filled.
  const auto open = l.find('['), close = l.find(']');
  const std::string bar = l.substr(open + 1, close - open - 1);
  EXPECT_EQ(std::count(bar.begin(), bar.end(), '#'), static_cast<long>(bar.size() / 2)) << l;
  EXPECT_NE(Progress::format("x", 60, 60, 4.0, 80).find("in 0:04"), std::string::npos);
  EXPECT_NE(Progress::format("x", 0, 60, 0.0, 80).find("ETA --:--"), std::string::npos);
  EXPECT_NE(Progress::format("x", 1, 7200, 1.0, 80).find("ETA 1:59:59"), std::string::npos);
  EXPECT_EQ(Progress::format("decoding", 31, 0, 1.0, 80), "decoding  31  31.0/s  0:01");  // unknown total
  EXPECT_NE(Progress::format("x", 500, 1000, 2.0, 80).find("250/s"), std::string::npos);
  EXPECT_LE(Progress::format("a very long label that does not fit in a narrow terminal", 3, 9, 1.0, 50).size(), 50u);
}

TEST(Progress, SilentWhenNotATerminal) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  {
    Progress p("x", 100, f, false, 80);
    for (int i = 0; i < 100; ++i) p.tick();
    EXPECT_FALSE(p.enabled());
    EXPECT_EQ(p.redraws(), 0);
  }
  EXPECT_EQ(std::ftell(f), 0);
  std::fclose(f);
}

TEST(Progress, ThrottledRedrawsAndErasedAtTheEnd) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  const int n = 200000;
  const auto t0 = std::chrono::steady_clock::now();
  int redraws = 0;
  {
    Progress p("x", n, f, true, 80);
    for (int i = 0; i < n; ++i) p.tick();
    redraws = p.redraws();
    p.finish();
    p.tick();  // after finish(): nothing
    EXPECT_EQ(p.redraws(), redraws);
  }
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  // The first draw, one per 0.1 s at most, and the last (full) one.
  EXPECT_GE(redraws, 2);
  EXPECT_LE(redraws, 2 + static_cast<int>(s / Progress::kMinRedrawSeconds) + 1) << s;
  std::fflush(f);
  std::rewind(f);
  std::string out;
  char buf[4096];
  for (std::size_t k; (k = std::fread(buf, 1, sizeof buf, f)) > 0;) out.append(buf, k);
  std::fclose(f);
  EXPECT_EQ(static_cast<int>(std::count(out.begin(), out.end(), '\r')), redraws + 1);
  EXPECT_NE(out.find("200000/200000"), std::string::npos);
  EXPECT_EQ(out.substr(out.size() - 4), "\r\x1b[K");
}

}  // namespace
}  // namespace moodflow::app
