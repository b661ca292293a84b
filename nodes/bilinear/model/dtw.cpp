// Dynamic time warping with the symmetric P = 1/2 step pattern and a band (see dtw.hpp).
#include "bilinear/model/dtw.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace moodflow::bilinear {

Eigen::MatrixXd pairwise_distances(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  Eigen::MatrixXd d(a.rows(), b.rows());
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    for (Eigen::Index j = 0; j < b.rows(); ++j) d(i, j) = (a.row(i) - b.row(j)).norm();
  }
  return d;
}

Result<DtwPath> dtw(const Eigen::MatrixXd& cost, const DtwOptions& options) {
  const int n = static_cast<int>(cost.rows()), m = static_cast<int>(cost.cols());
  if (n < 2 || m < 2) return invalid_argument("dtw: both sequences need at least 2 frames");
  if (!cost.allFinite()) return invalid_argument("dtw: the cost matrix has non-finite values");
  if (2 * (n - 1) < m - 1 || 2 * (m - 1) < n - 1) {
    return invalid_argument("dtw: lengths " + std::to_string(n) + " and " + std::to_string(m) +
                            " differ by more than a factor 2 (the slope constraint allows no path)");
  }
  const double inf = std::numeric_limits<double>::infinity();
  auto inside = [&](int i, int j) {
    return std::abs(static_cast<double>(i) / (n - 1) - static_cast<double>(j) / (m - 1)) <= options.band + 1e-12;
  };
  Eigen::MatrixXd acc = Eigen::MatrixXd::Constant(n, m, inf);
  Eigen::MatrixXi from = Eigen::MatrixXi::Constant(n, m, -1);  // 0: (1,1), 1: (1,2) [j−2], 2: (2,1) [i−2]
  acc(0, 0) = cost(0, 0);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < m; ++j) {
      if ((i == 0 && j == 0) || !inside(i, j)) continue;
      double best = inf;
      int step = -1;
      if (i >= 1 && j >= 1 && acc(i - 1, j - 1) < inf) {
        const double c = acc(i - 1, j - 1) + 2 * cost(i, j);
        if (c < best) best = c, step = 0;
      }
      if (i >= 1 && j >= 2 && acc(i - 1, j - 2) < inf) {
        const double c = acc(i - 1, j - 2) + 2 * cost(i, j - 1) + cost(i, j);
        if (c < best) best = c, step = 1;
      }
      if (i >= 2 && j >= 1 && acc(i - 2, j - 1) < inf) {
        const double c = acc(i - 2, j - 1) + 2 * cost(i - 1, j) + cost(i, j);
        if (c < best) best = c, step = 2;
      }
      acc(i, j) = best;
      from(i, j) = step;
    }
  }
  if (!(acc(n - 1, m - 1) < inf)) {
    return invalid_argument("dtw: no path within the band (band " + std::to_string(options.band) +
                            " is too narrow for lengths " + std::to_string(n) + " and " + std::to_string(m) + ")");
  }
  DtwPath p;
  p.cost = acc(n - 1, m - 1);
  p.mean_cost = p.cost / (n + m);
  int i = n - 1, j = m - 1;
  p.pairs.emplace_back(i, j);
  while (i > 0 || j > 0) {
    switch (from(i, j)) {
      case 0:
        --i, --j;
        break;
      case 1:
        p.pairs.emplace_back(i, j - 1);
        --i, j -= 2;
        break;
      default:
        p.pairs.emplace_back(i - 1, j);
        i -= 2, --j;
        break;
    }
    p.pairs.emplace_back(i, j);
  }
  std::reverse(p.pairs.begin(), p.pairs.end());
  return p;
}

Eigen::MatrixXd warp_onto_first(const DtwPath& path, const Eigen::MatrixXd& b, int n) {
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, b.cols());
  Eigen::VectorXd count = Eigen::VectorXd::Zero(n);
  for (const auto& [i, j] : path.pairs) {
    out.row(i) += b.row(j);
    count[i] += 1;
  }
  for (int i = 0; i < n; ++i) {
    if (count[i] > 0) out.row(i) /= count[i];
  }
  return out;
}

}  // namespace moodflow::bilinear
