// Shared fixtures of the face-math tests: real landmark shapes (tests/fixtures/landmarks, CREMA-D actor 1001)
// and helpers for known similarity transforms.
#pragma once

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "common/data.hpp"
#include "tracking/model/procrustes.hpp"

namespace moodflow::face::test_fixtures {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kDeg = 180.0 / kPi;

// Reads a face-api landmark CSV (`frame,score,x0,y0,...,x67,y67,...`): one Points2 per row.
inline std::vector<Points2> read_faceapi_csv(const std::filesystem::path& path) {
  std::ifstream in(path);
  std::vector<Points2> shapes;
  std::string line;
  if (!std::getline(in, line)) return shapes;
  // Locate the x0 column from the header rather than assuming it.
  std::vector<std::string> header;
  {
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) header.push_back(cell);
  }
  const auto x0 = std::find(header.begin(), header.end(), "x0");
  if (x0 == header.end()) return shapes;
  const std::size_t first = static_cast<std::size_t>(x0 - header.begin());
  while (std::getline(in, line)) {
    std::vector<double> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell.empty() ? NAN : std::stod(cell));
    if (cells.size() < first + 136) continue;
    Points2 p(68, 2);
    for (int i = 0; i < 68; ++i) {
      p(i, 0) = cells[first + 2 * static_cast<std::size_t>(i)];
      p(i, 1) = cells[first + 2 * static_cast<std::size_t>(i) + 1];
    }
    if (p.allFinite()) shapes.push_back(p);
  }
  return shapes;
}

inline const std::vector<Points2>& fixture_shapes() {
  static const std::vector<Points2> shapes =
      read_faceapi_csv(test::fixture("landmarks/crema1001_neu_faceapi_rows.csv"));
  return shapes;
}

inline Similarity make_similarity(double scale, double angle_deg, double tx, double ty) {
  Similarity s;
  s.scale = scale;
  const double a = angle_deg / kDeg;
  s.rotation << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  s.translation = {tx, ty};
  return s;
}

inline double angle_diff_deg(double a, double b) {
  double d = std::fmod(a - b + 540.0, 360.0) - 180.0;
  return std::abs(d);
}

}  // namespace moodflow::face::test_fixtures
