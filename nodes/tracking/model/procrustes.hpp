// Similarity Procrustes for 2-D landmark sets: least-squares alignment (Umeyama 1991, no reflection) and the
// generalised Procrustes mean, so that the shape vector x of paper Eq. 1 describes expression, not head position.
// Pure functions: thread-safe; align_similarity() allocates nothing, the Points2-returning helpers allocate.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace moodflow::face {

// Landmarks, one point per row (x, y); image coordinates have pixel centres at integers (OpenCV's convention).
using Points2 = Eigen::Matrix<double, Eigen::Dynamic, 2>;

// p ↦ scale · rotation · p + translation, with rotation a proper rotation (det = +1: never a reflection).
struct Similarity {
  double scale = 1.0;
  Eigen::Matrix2d rotation = Eigen::Matrix2d::Identity();
  Eigen::Vector2d translation = Eigen::Vector2d::Zero();

  Eigen::Vector2d apply(const Eigen::Vector2d& p) const { return scale * (rotation * p) + translation; }
  // Allocates the result.
  Points2 apply(const Points2& points) const;
  // Writes into out (resized only if its size differs: no allocation once sized). out may alias points.
  void apply(const Points2& points, Points2& out) const;
  Similarity inverse() const;
  // Counter-clockwise angle in a y-up frame; in image coordinates (y down) a positive angle turns clockwise.
  double angle_rad() const;
  // [s·R | t] as a 2×3 matrix (the layout cv::warpAffine takes).
  Eigen::Matrix<double, 2, 3> matrix() const;
};

// The similarity T minimising Σ_i ||T(from_i) − to_i||² (Umeyama's closed form, reflection excluded).
// from and to must have the same number of rows (≥ 2 for a defined rotation). If `from` has no spread
// (all points equal) the result is the translation between the centroids with scale 1, rotation I.
// Allocates nothing.
Similarity align_similarity(const Points2& from, const Points2& to);

// Centroid (mean of the rows).
Eigen::Vector2d centroid(const Points2& points);
// RMS distance of the points from their centroid: sqrt(Σ ||p_i − c||² / n). The "size" normalise() fixes.
double rms_size(const Points2& points);
// The shape translated so its centroid is 0 and scaled to unit RMS size. A shape with no spread is only centred.
Points2 normalise(const Points2& points);

// Generalised Procrustes analysis: iteratively aligns every shape (by similarity) to the current mean and
// re-averages, for at most `iterations` rounds or until the mean moves by less than `tolerance` (RMS per
// point). The returned mean is centred at 0 with unit RMS size; its orientation is that of the first shape
// (the mean is rotated back to it after every round, so it cannot drift). All shapes need the same number
// of points; an empty list gives an empty result.
Points2 procrustes_mean(const std::vector<Points2>& shapes, int iterations = 20, double tolerance = 1e-10);

// The shape vector of paper Eq. 1, x = [x1, y1, ..., xn, yn]' (interleaved), and back. Allocate.
Eigen::VectorXd to_shape_vector(const Points2& points);
Points2 from_shape_vector(const Eigen::VectorXd& x);
// Non-allocating forms: out must already have 2·rows entries / x.size()/2 rows.
void to_shape_vector(const Points2& points, Eigen::Ref<Eigen::VectorXd> out);
void from_shape_vector(const Eigen::Ref<const Eigen::VectorXd>& x, Points2& out);

}  // namespace moodflow::face
