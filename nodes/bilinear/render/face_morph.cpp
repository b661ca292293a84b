// Piecewise-affine face morph with an anchor ring and a feathered texture change (see face_morph.hpp).
#include "bilinear/render/face_morph.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace moodflow::shader {
namespace {

template <int kCh>
void sample(const cv::Mat& img, double x, double y, unsigned char* px) {
  x = std::clamp(x, 0.0, img.cols - 1.0);
  y = std::clamp(y, 0.0, img.rows - 1.0);
  const int x0 = std::min(static_cast<int>(x), img.cols - 2 < 0 ? 0 : img.cols - 2);
  const int y0 = std::min(static_cast<int>(y), img.rows - 2 < 0 ? 0 : img.rows - 2);
  const int x1 = std::min(x0 + 1, img.cols - 1), y1 = std::min(y0 + 1, img.rows - 1);
  const double fx = x - x0, fy = y - y0;
  const unsigned char* a = img.ptr<unsigned char>(y0) + kCh * x0;
  const unsigned char* b = img.ptr<unsigned char>(y0) + kCh * x1;
  const unsigned char* c = img.ptr<unsigned char>(y1) + kCh * x0;
  const unsigned char* d = img.ptr<unsigned char>(y1) + kCh * x1;
  for (int ch = 0; ch < kCh; ++ch) {
    const double top = a[ch] + fx * (b[ch] - a[ch]);
    const double bot = c[ch] + fx * (d[ch] - c[ch]);
    px[ch] = static_cast<unsigned char>(std::clamp(top + fy * (bot - top), 0.0, 255.0) + 0.5);
  }
}

// Fills `tri` of `dst_pts` in out by sampling `src` through the affine map dst → src of the triangle.
template <int kCh>
void morph_triangle(const cv::Mat& src, const face::Points2& sp, const face::Points2& dp, const std::array<int, 3>& t,
                    cv::Mat& out) {
  Eigen::Matrix3d d, s;
  for (int k = 0; k < 3; ++k) {
    d.col(k) << dp(t[static_cast<std::size_t>(k)], 0), dp(t[static_cast<std::size_t>(k)], 1), 1.0;
    s.col(k) << sp(t[static_cast<std::size_t>(k)], 0), sp(t[static_cast<std::size_t>(k)], 1), 1.0;
  }
  if (std::abs(d.determinant()) < 1e-9) return;
  const Eigen::Matrix3d dinv = d.inverse();  // image point → barycentric
  const Eigen::Matrix3d a = s * dinv;         // dst → src
  const double minx = std::floor(d.row(0).minCoeff()), maxx = std::ceil(d.row(0).maxCoeff());
  const double miny = std::floor(d.row(1).minCoeff()), maxy = std::ceil(d.row(1).maxCoeff());
  const int x0 = std::max(0, static_cast<int>(minx)), x1 = std::min(out.cols - 1, static_cast<int>(maxx));
  const int y0 = std::max(0, static_cast<int>(miny)), y1 = std::min(out.rows - 1, static_cast<int>(maxy));
  for (int y = y0; y <= y1; ++y) {
    unsigned char* row = out.ptr<unsigned char>(y);
    for (int x = x0; x <= x1; ++x) {
      const Eigen::Vector3d b = dinv * Eigen::Vector3d(x, y, 1.0);
      if (b.minCoeff() < -1e-9) continue;
      const Eigen::Vector3d q = a * Eigen::Vector3d(x, y, 1.0);
      sample<kCh>(src, q.x(), q.y(), row + kCh * x);
    }
  }
}

}  // namespace

FaceMorph::FaceMorph(const face::PerformerModel& model) : m_(model) {
  const face::Points2& ref = m_.reference_shape();
  const int n = static_cast<int>(ref.rows());
  const Eigen::Vector2d lo = ref.colwise().minCoeff().transpose(), hi = ref.colwise().maxCoeff().transpose();
  const Eigen::Vector2d mid = 0.5 * (lo + hi), half = 0.75 * (hi - lo);
  ring_model_.resize(8, 2);
  int r = 0;
  for (int iy = -1; iy <= 1; ++iy)
    for (int ix = -1; ix <= 1; ++ix) {
      if (ix == 0 && iy == 0) continue;
      ring_model_.row(r++) << mid.x() + ix * half.x(), mid.y() + iy * half.y();
    }
  // Delaunay over the reference + ring (fixed topology), in a scaled copy so Subdiv2D's float grid is fine.
  face::Points2 all(n + 8, 2);
  all.topRows(n) = ref;
  all.bottomRows(8) = ring_model_;
  const Eigen::Vector2d alo = all.colwise().minCoeff().transpose();
  const double scale = 1000.0 / std::max((all.colwise().maxCoeff().transpose() - alo).maxCoeff(), 1e-9);
  cv::Subdiv2D sub(cv::Rect(-10, -10, 1020, 1020));
  std::vector<cv::Point2f> pts;
  for (int i = 0; i < n + 8; ++i) {
    pts.emplace_back(static_cast<float>((all(i, 0) - alo.x()) * scale), static_cast<float>((all(i, 1) - alo.y()) * scale));
    sub.insert(pts.back());
  }
  std::vector<cv::Vec6f> list;
  sub.getTriangleList(list);
  auto index_of = [&](float x, float y) {
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (std::abs(pts[i].x - x) < 1e-2f && std::abs(pts[i].y - y) < 1e-2f) return static_cast<int>(i);
    return -1;
  };
  for (const cv::Vec6f& t : list) {
    std::array<int, 3> tri{index_of(t[0], t[1]), index_of(t[2], t[3]), index_of(t[4], t[5])};
    if (tri[0] >= 0 && tri[1] >= 0 && tri[2] >= 0) tris_.push_back(tri);
  }
}

Status FaceMorph::render(const cv::Mat& frame, const face::Points2& from, const face::Points2& to,
                         const face::Similarity& model_to_image, const cv::Mat& delta_patch, cv::Mat& out) {
  const int n = m_.landmarks();
  if (from.rows() != n || to.rows() != n) return invalid_argument("expression shader: wrong landmark count");
  if (!from.allFinite() || !to.allFinite()) return invalid_argument("expression shader: non-finite landmarks");
  if (frame.type() != CV_8UC3 && frame.type() != CV_8UC1) return invalid_argument("expression shader: frame must be 8-bit BGR or gray");
  frame.copyTo(out);
  src_.resize(n + 8, 2);
  dst_.resize(n + 8, 2);
  src_.topRows(n) = from;
  dst_.topRows(n) = to;
  for (int r = 0; r < 8; ++r) {
    const Eigen::Vector2d p = model_to_image.apply(Eigen::Vector2d(ring_model_.row(r).transpose()));
    src_.row(n + r) = p.transpose();
    dst_.row(n + r) = p.transpose();
  }
  for (const auto& t : tris_) {
    if (frame.channels() == 3) {
      morph_triangle<3>(frame, src_, dst_, t, out);
    } else {
      morph_triangle<1>(frame, src_, dst_, t, out);
    }
  }
  if (delta_patch.empty()) return Status::ok();
  delta_.create(frame.size(), CV_32FC1);
  delta_.setTo(0);
  if (Status st = m_.warp().render(delta_patch, to, delta_); !st.is_ok()) return st;
  // Feather: the hull of the new shape, blurred by ~4% of the face's size.
  mask_.create(frame.size(), CV_8UC1);
  mask_.setTo(0);
  poly_.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) poly_[static_cast<std::size_t>(i)] = cv::Point(static_cast<int>(std::lround(to(i, 0))), static_cast<int>(std::lround(to(i, 1))));
  cv::convexHull(poly_, hull_);
  cv::fillConvexPoly(mask_, hull_, cv::Scalar(255));
  const double size = (to.colwise().maxCoeff() - to.colwise().minCoeff()).maxCoeff();
  const double sigma = std::max(1.0, 0.04 * size);
  cv::erode(mask_, mask_, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * static_cast<int>(sigma) + 1, 2 * static_cast<int>(sigma) + 1)));
  mask_.convertTo(feather_, CV_32F, 1.0 / 255);
  cv::GaussianBlur(feather_, feather_, cv::Size(0, 0), sigma);
  for (int y = 0; y < out.rows; ++y) {
    unsigned char* row = out.ptr<unsigned char>(y);
    const float* d = delta_.ptr<float>(y);
    const float* a = feather_.ptr<float>(y);
    for (int x = 0; x < out.cols; ++x) {
      const float v = a[x] * d[x];
      if (v == 0.0f) continue;
      for (int ch = 0; ch < out.channels(); ++ch) {
        unsigned char& p = row[out.channels() * x + ch];
        p = static_cast<unsigned char>(std::clamp(p + v, 0.0f, 255.0f) + 0.5f);
      }
    }
  }
  return Status::ok();
}

}  // namespace moodflow::shader
