// The shape-free texture of paper Eq. 2: a piecewise-affine warp (Delaunay triangles over the mean shape) that
// samples the face into a fixed patch, gray-level normalisation, and the inverse (render a patch back onto a face).
// create() allocates; then all members are const and thread-safe; warp()/render() into sized outputs allocate nothing.
#pragma once

#include <cstdint>
#include <Eigen/Core>
#include <array>
#include <moodflow/status.hpp>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "tracking/model/procrustes.hpp"

namespace moodflow::face {

// Mean and standard deviation a normalisation removed (to undo it when rendering).
struct GrayStats {
  double mean = 0.0;
  double stddev = 0.0;
};

class ShapeFreeWarp {
 public:
  ShapeFreeWarp() = default;

  // Places `mean_shape` (any frame, e.g. procrustes_mean()'s unit-size one; y pointing down as in images) in a
  // width × height patch, scaled uniformly to fit inside a margin of `margin` × the patch size on each side,
  // triangulates it (Delaunay, cv::Subdiv2D) and precomputes, for every patch pixel inside the triangulation
  // (the convex hull of the mean shape), its triangle and barycentric coordinates.
  // Errors: fewer than 3 points, non-finite points, coincident points, patch < 8 × 8, margin outside [0, 0.45).
  static Result<ShapeFreeWarp> create(const Points2& mean_shape, int width, int height, double margin = 0.08);

  int width() const { return width_; }
  int height() const { return height_; }
  int point_count() const { return static_cast<int>(patch_shape_.rows()); }
  // The mean shape in patch pixel coordinates.
  const Points2& patch_shape() const { return patch_shape_; }
  // Triangles as point-index triples (ascending within each, sorted lexicographically: stable for a given shape).
  const std::vector<std::array<int, 3>>& triangles() const { return triangles_; }
  // CV_8UC1, 255 on pixels inside the hull, 0 elsewhere.
  const cv::Mat& mask() const { return mask_; }
  // Number of pixels inside the hull: the dimension of the texture vector g (Eq. 2).
  int pixel_count() const { return static_cast<int>(samples_.size()); }

  // Samples `image` (CV_8UC1, CV_8UC3 BGR, CV_8UC4 BGRA or CV_32FC1) at the piecewise-affine image of every
  // hull pixel: the barycentric mix of its triangle's corners taken from `landmarks` (image coordinates, same
  // point order as the mean shape). Bilinear, border replicated; colour is mixed to gray with the BT.601
  // weights (0.299 R + 0.587 G + 0.114 B, as cv::COLOR_BGR2GRAY) after interpolation, without rounding.
  // patch_f32 becomes height × width CV_32FC1 (created once, then reused), 0 outside the mask.
  // Allocation: none once patch_f32 has its size.
  Status warp(const cv::Mat& image, const Points2& landmarks, cv::Mat& patch_f32) const;

  // Triangles whose orientation in `landmarks` is opposite to (or degenerate against) the mean shape's: folds in
  // the mesh, e.g. the inner lips crossing when the mouth closes. The warp is still defined (it samples), but
  // render() is ambiguous there. A tracking-quality signal. Allocates nothing.
  int folded_triangles(const Points2& landmarks) const;

  // Zero mean and unit variance over the mask (CV_32FC1 patch, CV_8UC1 mask of the same size); 0 outside the
  // mask. A flat patch (stddev < 1e-6) becomes all 0. Returns what was removed. Allocates nothing.
  static GrayStats normalise_gray(cv::Mat& patch_f32, const cv::Mat& mask);

  // A normalised patch (CV_32FC1) as 8-bit gray for viewing: 128 + 42 × value, rounded and clamped to 0..255
  // (±3 standard deviations fill the range), row-major into `out` (width × height bytes). Allocates nothing.
  static void to_gray8(const cv::Mat& patch_f32, std::uint8_t* out);

  // The texture vector g of Eq. 2: the hull pixels of a CV_32FC1 patch in row-major order, and back (pixels
  // outside the mask set to 0). g must have pixel_count() entries. Allocate nothing (patch created once).
  void to_vector(const cv::Mat& patch_f32, Eigen::Ref<Eigen::VectorXd> g) const;
  void from_vector(const Eigen::Ref<const Eigen::VectorXd>& g, cv::Mat& patch_f32) const;

  // The inverse warp, for the expression shader: writes the patch (CV_32FC1, gray levels) into `image`
  // (CV_8UC1, CV_8UC3 — the same gray in every channel — or CV_32FC1) over the landmark triangles,
  // piecewise affine, bilinear in the patch using only hull pixels (no dark seam at the hull). Pixels outside
  // the landmark triangles are left alone. Allocates nothing.
  Status render(const cv::Mat& patch_f32, const Points2& landmarks, cv::Mat& image) const;

 private:
  struct Sample {
    int x = 0, y = 0;  // patch pixel
    int triangle = 0;
    double w0 = 0.0, w1 = 0.0, w2 = 0.0;  // barycentric weights of the triangle's corners
  };
  int width_ = 0;
  int height_ = 0;
  Points2 patch_shape_;
  std::vector<std::array<int, 3>> triangles_;
  std::vector<Sample> samples_;
  cv::Mat mask_;
};

}  // namespace moodflow::face
