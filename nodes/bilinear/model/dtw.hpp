// Dynamic time warping between two feature sequences (one frame per row), for aligning the same script
// spoken in different expressions (paper §3.2: the bilinear model needs frames that correspond).
//
// Constraints, both documented in the README:
//  - slope: the symmetric Sakoe–Chiba P = 1/2 step pattern — steps (1,1), (1,2), (2,1) only, so the path's
//    local slope stays within [1/2, 2]: one clip may be locally at most twice as fast as the other, and
//    neither can stall (no horizontal or vertical runs). Step costs weight the skipped frame too
//    (d(i,j) for (1,1); d(i,j−1) + d(i,j) for (1,2), and so on), so every frame pays.
//  - band: |i/(n−1) − j/(m−1)| ≤ band (a Sakoe–Chiba band on normalised time; 1 = unconstrained).
// Both sequences must be at least 2 frames, and their lengths within a factor 2 (else no path exists).
// Allocates O(n·m).
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <utility>
#include <vector>

namespace moodflow::bilinear {

struct DtwOptions {
  double band = 0.25;
};

struct DtwPath {
  std::vector<std::pair<int, int>> pairs;  // (i in a, j in b), from (0, 0) to (n−1, m−1), both non-decreasing
  double cost = 0;                          // total accumulated cost
  double mean_cost = 0;                     // cost / (n + m): per frame of both sequences
};

// `cost(i, j)` of matching a's frame i with b's frame j is given (n × m).
Result<DtwPath> dtw(const Eigen::MatrixXd& cost, const DtwOptions& options = {});

// Euclidean distances between every row of a and every row of b (same number of columns).
Eigen::MatrixXd pairwise_distances(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b);

// For each frame i of a, the mean of the b frames the path pairs with it: b resampled onto a's timeline.
Eigen::MatrixXd warp_onto_first(const DtwPath& path, const Eigen::MatrixXd& b, int n);

}  // namespace moodflow::bilinear
