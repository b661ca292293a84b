// The shape-free warp (paper Eq. 2): a stable triangulation of the mean shape, a known patch rendered and warped back,
// folded triangles, invariance to affine motion, gray normalisation, colour against gray, no allocation once sized.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "alloc_counter.hpp"
#include "face_fixtures.hpp"
#include "common/data.hpp"
#include "tracking/model/procrustes.hpp"
#include "tracking/model/warp.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;

const Points2& mean_shape() {
  static const Points2 m = procrustes_mean(fixture_shapes(), 30);
  return m;
}

// A smooth texture: sums of sines, gray levels around 128 (values up to ±90).
cv::Mat smooth_pattern(int w, int h) {
  cv::Mat p(h, w, CV_32FC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      p.at<float>(y, x) =
          static_cast<float>(128.0 + 50.0 * std::sin(2 * kPi * x / 23.0) * std::cos(2 * kPi * y / 17.0) +
                             40.0 * std::sin(2 * kPi * (x + 2 * y) / 41.0));
    }
  }
  return p;
}

// Blurred noise: a random texture with structure at ~10 px, 8-bit BGR.
cv::Mat random_texture(int w, int h, unsigned seed) {
  cv::RNG rng(seed);
  cv::Mat noise(h, w, CV_32FC3);
  rng.fill(noise, cv::RNG::NORMAL, cv::Scalar::all(0.0), cv::Scalar::all(1.0));
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 3.0);
  cv::Scalar mean, stddev;
  cv::meanStdDev(noise, mean, stddev);
  cv::Mat out;
  noise.convertTo(out, CV_8UC3, 40.0 / stddev[0], 128.0);
  return out;
}

double masked_rms(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask, double* max_abs = nullptr) {
  double sum2 = 0.0, worst = 0.0;
  int n = 0;
  for (int y = 0; y < a.rows; ++y) {
    for (int x = 0; x < a.cols; ++x) {
      if (mask.at<unsigned char>(y, x) == 0) continue;
      const double d = static_cast<double>(a.at<float>(y, x)) - b.at<float>(y, x);
      sum2 += d * d;
      worst = std::max(worst, std::abs(d));
      ++n;
    }
  }
  if (max_abs != nullptr) *max_abs = worst;
  return n > 0 ? std::sqrt(sum2 / n) : INFINITY;
}

cv::Mat eroded(const cv::Mat& mask, int px) {
  cv::Mat out;
  cv::erode(mask, out, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * px + 1, 2 * px + 1)));
  return out;
}

TEST(ShapeFreeWarp, TriangulatesTheMeanShapeStably) {
  const Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok()) << w.status().message();
  // A valid triangulation of a disc: every edge in one or two triangles, the single-use edges forming one closed
  // boundary loop of b edges, and T = 2n − 2 − b (Euler); together the triangles tile the convex hull.
  std::vector<cv::Point2f> pts;
  for (int i = 0; i < 68; ++i)
    pts.emplace_back(static_cast<float>(w->patch_shape()(i, 0)), static_cast<float>(w->patch_shape()(i, 1)));
  std::vector<cv::Point2f> hull;
  cv::convexHull(pts, hull);
  std::map<std::pair<int, int>, int> edges;
  double area = 0.0;
  for (const auto& t : w->triangles()) {
    EXPECT_TRUE(t[0] < t[1] && t[1] < t[2]);
    for (int e = 0; e < 3; ++e) ++edges[{std::min(t[e], t[(e + 1) % 3]), std::max(t[e], t[(e + 1) % 3])}];
    area += std::abs((pts[t[1]] - pts[t[0]]).cross(pts[t[2]] - pts[t[0]])) / 2.0;
  }
  std::map<int, int> boundary_degree;
  int boundary = 0;
  for (const auto& [e, uses] : edges) {
    EXPECT_LE(uses, 2);
    if (uses == 1) {
      ++boundary;
      ++boundary_degree[e.first];
      ++boundary_degree[e.second];
    }
  }
  for (const auto& [v, degree] : boundary_degree) EXPECT_EQ(degree, 2) << "point " << v;
  EXPECT_GE(boundary, static_cast<int>(hull.size()));
  EXPECT_EQ(static_cast<int>(w->triangles().size()), 2 * 68 - 2 - boundary);
  const double hull_area = cv::contourArea(hull);
  EXPECT_NEAR(area, hull_area, 1e-3 * hull_area);
  EXPECT_TRUE(std::is_sorted(w->triangles().begin(), w->triangles().end()));
  // Mask = pixels inside the hull (checked away from its edge, where rounding decides).
  int disagreements = 0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      const double dist = cv::pointPolygonTest(hull, cv::Point2f(static_cast<float>(x), static_cast<float>(y)), true);
      const bool inside = w->mask().at<unsigned char>(y, x) != 0;
      if ((dist > 0.01 && !inside) || (dist < -0.01 && inside)) ++disagreements;
    }
  }
  EXPECT_EQ(disagreements, 0);
  EXPECT_EQ(w->pixel_count(), cv::countNonZero(w->mask()));
  // The shape fits inside the margin.
  EXPECT_GE(w->patch_shape().minCoeff(), 0.08 * 64 - 1e-9);
  EXPECT_LE(w->patch_shape().maxCoeff(), 63 - 0.08 * 64 + 1e-9);
  // Same input, same triangles.
  const Result<ShapeFreeWarp> again = ShapeFreeWarp::create(mean_shape(), 64, 64);
  EXPECT_EQ(again->triangles(), w->triangles());
  std::printf(
      "  warp 64x64: %zu triangles (%d boundary edges, %zu hull vertices), %d hull pixels, area %.2f of %.2f px²\n",
      w->triangles().size(), boundary, hull.size(), w->pixel_count(), area, hull_area);
}

TEST(ShapeFreeWarp, RenderingAKnownPatchAndWarpingBackRecoversIt) {
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  cv::Mat known = smooth_pattern(64, 64);
  known.setTo(0.0f, w->mask() == 0);
  const cv::Mat inner = eroded(w->mask(), 2);
  for (std::size_t i : {0u, 7u, 12u}) {  // real faces, each a different piecewise (not global) affine map
    const Points2& target = fixture_shapes()[i];
    ASSERT_EQ(w->folded_triangles(target), 0) << "render is only invertible on an unfolded mesh";
    cv::Mat image(360, 480, CV_32FC1, cv::Scalar(0.0));
    ASSERT_TRUE(w->render(known, target, image).is_ok());
    cv::Mat back;
    ASSERT_TRUE(w->warp(image, target, back).is_ok());
    double worst = 0.0;
    const double rms = masked_rms(back, known, inner, &worst);
    std::printf("  render→warp, frame %zu: RMS %.3f, max %.3f gray levels (pattern std ~45)\n", i, rms, worst);
    EXPECT_LT(rms, 1.0);
    EXPECT_LT(worst, 5.0);
  }
}

TEST(ShapeFreeWarp, CountsFoldedTriangles) {
  // Frames 48–57 of the clip close the mouth so that the inner lips cross (61–63 below 65–67 by ~0.4 px):
  // triangles there flip orientation. Independent count: signed areas computed here.
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  auto area2 = [](const Points2& p, const std::array<int, 3>& t) {
    const Eigen::Vector2d a = p.row(t[0]).transpose(), b = p.row(t[1]).transpose(), c = p.row(t[2]).transpose();
    return (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
  };
  int frames_with_folds = 0;
  for (const Points2& s : fixture_shapes()) {
    int expected = 0;
    for (const auto& t : w->triangles()) expected += area2(w->patch_shape(), t) * area2(s, t) > 0.0 ? 0 : 1;
    EXPECT_EQ(w->folded_triangles(s), expected);
    frames_with_folds += expected > 0 ? 1 : 0;
  }
  std::printf("  %d of %zu fixture frames have folded (inner-lip) triangles\n", frames_with_folds,
              fixture_shapes().size());
  EXPECT_GT(frames_with_folds, 0);
  EXPECT_EQ(w->folded_triangles(w->patch_shape()), 0);
  Points2 mirrored = w->patch_shape();
  mirrored.col(0) *= -1.0;
  EXPECT_EQ(w->folded_triangles(mirrored), static_cast<int>(w->triangles().size()));
}

TEST(ShapeFreeWarp, AffineMotionOfImageAndLandmarksLeavesThePatchUnchanged) {
  // Piecewise affine maps compose exactly with an affine map, so warping A(image) at A(landmarks) samples the
  // same points as warping image at landmarks: only interpolation (and 8-bit rounding) differ.
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat image = random_texture(480, 360, 17);
  const Points2& lm = fixture_shapes()[10];
  cv::Mat p1;
  ASSERT_TRUE(w->warp(image, lm, p1).is_ok());

  const Eigen::Vector2d c = centroid(lm);
  struct Motion {
    double angle_deg, sx, sy, shear, tx, ty;
  };
  for (const Motion m :
       {Motion{25, 1.2, 1.2, 0.0, 10, -5}, Motion{-40, 1.1, 0.85, 0.15, -20, 12}, Motion{170, 0.9, 1.0, -0.1, 0, 0}}) {
    const double a = m.angle_deg / kDeg;
    Eigen::Matrix2d rot, sh;
    rot << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
    sh << m.sx, m.shear, 0.0, m.sy;
    const Eigen::Matrix2d lin = rot * sh;
    const Eigen::Vector2d t = c - lin * c + Eigen::Vector2d(m.tx, m.ty);  // about the face centre
    cv::Mat a23 = (cv::Mat_<double>(2, 3) << lin(0, 0), lin(0, 1), t.x(), lin(1, 0), lin(1, 1), t.y());
    cv::Mat moved;
    cv::warpAffine(image, moved, a23, image.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    Points2 lm2(68, 2);
    for (int i = 0; i < 68; ++i) lm2.row(i) = (lin * lm.row(i).transpose() + t).transpose();
    cv::Mat p2;
    ASSERT_TRUE(w->warp(moved, lm2, p2).is_ok());
    double worst = 0.0;
    const double rms = masked_rms(p1, p2, w->mask(), &worst);
    // Sensitivity control: the same comparison with the moved landmarks off by 1.5 px must be clearly worse.
    Points2 off = lm2;
    off.col(0).array() += 1.5;
    cv::Mat p3;
    ASSERT_TRUE(w->warp(moved, off, p3).is_ok());
    const double rms_off = masked_rms(p1, p3, w->mask());
    std::printf(
        "  affine invariance (rot %.0f, scale %.2f/%.2f, shear %.2f): RMS %.3f, max %.2f; 1.5 px off: RMS %.2f\n",
        m.angle_deg, m.sx, m.sy, m.shear, rms, worst, rms_off);
    EXPECT_LT(rms, 1.5);  // texture std 40 gray levels
    EXPECT_GT(rms_off, 3.0 * rms);
  }
}

TEST(ShapeFreeWarp, GrayNormalisationAndTextureVector) {
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 48, 40);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat image = random_texture(480, 360, 5);
  cv::Mat patch;
  ASSERT_TRUE(w->warp(image, fixture_shapes()[3], patch).is_ok());
  EXPECT_EQ(patch.rows, 40);
  EXPECT_EQ(patch.cols, 48);
  const GrayStats stats = ShapeFreeWarp::normalise_gray(patch, w->mask());
  EXPECT_GT(stats.stddev, 5.0);
  Eigen::VectorXd g(w->pixel_count());
  w->to_vector(patch, g);
  EXPECT_NEAR(g.mean(), 0.0, 1e-5);
  EXPECT_NEAR((g.array() - g.mean()).square().mean(), 1.0, 1e-4);
  EXPECT_EQ(cv::countNonZero((patch != 0) & (w->mask() == 0)), 0);
  cv::Mat back;
  w->from_vector(g, back);
  EXPECT_EQ(cv::norm(back, patch, cv::NORM_INF), 0.0);
  // A flat patch normalises to zeros instead of dividing by 0.
  cv::Mat flat(40, 48, CV_32FC1, cv::Scalar(7.0));
  EXPECT_LT(ShapeFreeWarp::normalise_gray(flat, w->mask()).stddev, 1e-6);
  EXPECT_EQ(cv::countNonZero(flat), 0);
}

TEST(ShapeFreeWarp, ColourAndGrayInputAgreeAndBadInputIsAnError) {
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat bgr = random_texture(480, 360, 9);
  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  cv::Mat a, b;
  ASSERT_TRUE(w->warp(bgr, fixture_shapes()[0], a).is_ok());
  ASSERT_TRUE(w->warp(gray, fixture_shapes()[0], b).is_ok());
  // cvtColor rounds gray to integers; the warp mixes colour after interpolation, unrounded.
  EXPECT_LE(cv::norm(a, b, cv::NORM_INF), 0.5 + 1e-3);
  EXPECT_EQ(w->warp(bgr, fixture_shapes()[0].topRows(60), a).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(w->warp(cv::Mat(), fixture_shapes()[0], a).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(w->warp(cv::Mat(10, 10, CV_16UC1), fixture_shapes()[0], a).code(), StatusCode::kInvalidArgument);
  Points2 coincident = mean_shape();
  coincident.row(5) = coincident.row(4);
  EXPECT_FALSE(ShapeFreeWarp::create(coincident, 64, 64).is_ok());
  EXPECT_FALSE(ShapeFreeWarp::create(mean_shape(), 4, 64).is_ok());
}

TEST(ShapeFreeWarp, WarpAllocatesNothingOnceSized) {
  if (!test::alloc_counting_available()) GTEST_SKIP() << "allocation counting unavailable (sanitizer build)";
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat bgr = random_texture(480, 360, 3);
  cv::Mat patch;
  Eigen::VectorXd g(w->pixel_count());
  ASSERT_TRUE(w->warp(bgr, fixture_shapes()[0], patch).is_ok());  // sizes the patch
  cv::Mat canvas(360, 480, CV_8UC3, cv::Scalar::all(0));
  test::AllocScope scope;
  for (std::size_t i = 0; i < fixture_shapes().size(); ++i) {
    const Status s = w->warp(bgr, fixture_shapes()[i], patch);
    ShapeFreeWarp::normalise_gray(patch, w->mask());
    w->to_vector(patch, g);
    const Status r = w->render(patch, fixture_shapes()[i], canvas);
    EXPECT_TRUE(s.is_ok() && r.is_ok());
  }
  EXPECT_EQ(scope.count(), 0);
}

}  // namespace
}  // namespace moodflow::face
