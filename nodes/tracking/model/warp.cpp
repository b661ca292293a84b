// Shape-free texture (paper Eq. 2): piecewise-affine warp over the mean shape's Delaunay triangles, sampled
// bilinearly into a fixed patch; gray normalisation; the inverse render. warp()/render() allocate nothing once sized.
#include "tracking/model/warp.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>  // cv::Subdiv2D
#include <string>

namespace moodflow::face {
namespace {

constexpr double kInsideEps = 1e-9;

// Bilinear sample with the border replicated (coordinates clamped to the pixel centres' range). With 3 or 4
// channels (BGR/BGRA) the interpolated colour is mixed to gray with BT.601 weights.
template <class T, int kChannels>
double sample_bilinear(const cv::Mat& img, double x, double y) {
  const int w = img.cols, h = img.rows;
  x = std::clamp(x, 0.0, static_cast<double>(w - 1));
  y = std::clamp(y, 0.0, static_cast<double>(h - 1));
  const int x0 = std::min(static_cast<int>(x), std::max(w - 2, 0));
  const int y0 = std::min(static_cast<int>(y), std::max(h - 2, 0));
  const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
  const double fx = x - x0, fy = y - y0;
  const T* r0 = img.ptr<T>(y0);
  const T* r1 = img.ptr<T>(y1);
  auto at = [](const T* row, int xi) {
    if constexpr (kChannels == 1) {
      return static_cast<double>(row[xi]);
    } else {
      const T* p = row + kChannels * xi;
      return 0.114 * p[0] + 0.587 * p[1] + 0.299 * p[2];
    }
  };
  const double top = at(r0, x0) + fx * (at(r0, x1) - at(r0, x0));
  const double bottom = at(r1, x0) + fx * (at(r1, x1) - at(r1, x0));
  return top + fy * (bottom - top);
}

bool points_finite(const Points2& p) { return p.allFinite(); }

// Mat::setTo allocates a temporary in OpenCV 4.6; a plain loop does not.
void fill_zero(cv::Mat& m) {
  for (int y = 0; y < m.rows; ++y) {
    float* row = m.ptr<float>(y);
    std::fill(row, row + m.cols, 0.0f);
  }
}

}  // namespace

Result<ShapeFreeWarp> ShapeFreeWarp::create(const Points2& mean_shape, int width, int height, double margin) {
  const Eigen::Index n = mean_shape.rows();
  if (n < 3)
    return invalid_argument("shape-free warp: the mean shape needs at least 3 points, got " + std::to_string(n));
  if (!points_finite(mean_shape)) return invalid_argument("shape-free warp: the mean shape has non-finite points");
  if (width < 8 || height < 8) {
    return invalid_argument("shape-free warp: patch must be at least 8 × 8, got " + std::to_string(width) + " × " +
                            std::to_string(height));
  }
  if (!(margin >= 0.0 && margin < 0.45)) {
    return invalid_argument("shape-free warp: margin must be in [0, 0.45), got " + std::to_string(margin));
  }
  const Eigen::Vector2d lo = mean_shape.colwise().minCoeff().transpose();
  const Eigen::Vector2d hi = mean_shape.colwise().maxCoeff().transpose();
  const Eigen::Vector2d extent = hi - lo;
  if (!(extent.x() > 0.0 && extent.y() > 0.0)) {
    return invalid_argument("shape-free warp: the mean shape has no extent in x or y");
  }
  const double avail_w = (width - 1) - 2.0 * margin * width;
  const double avail_h = (height - 1) - 2.0 * margin * height;
  const double scale = std::min(avail_w / extent.x(), avail_h / extent.y());
  const Eigen::Vector2d mid = 0.5 * (lo + hi);
  const Eigen::Vector2d centre(0.5 * (width - 1), 0.5 * (height - 1));

  ShapeFreeWarp w;
  w.width_ = width;
  w.height_ = height;
  w.patch_shape_.resize(n, 2);
  for (Eigen::Index i = 0; i < n; ++i) {
    w.patch_shape_.row(i) = (scale * (mean_shape.row(i).transpose() - mid) + centre).transpose();
  }

  // Delaunay triangulation of the placed shape; triangles touching Subdiv2D's virtual outer vertices are
  // dropped by getTriangleList (they lie outside the rectangle).
  cv::Subdiv2D subdiv(cv::Rect(0, 0, width, height));
  std::vector<cv::Point2f> pts(static_cast<std::size_t>(n));
  std::vector<int> ids;
  ids.reserve(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    pts[static_cast<std::size_t>(i)] =
        cv::Point2f(static_cast<float>(w.patch_shape_(i, 0)), static_cast<float>(w.patch_shape_(i, 1)));
    const int id = subdiv.insert(pts[static_cast<std::size_t>(i)]);
    if (std::find(ids.begin(), ids.end(), id) != ids.end()) {
      return invalid_argument("shape-free warp: mean-shape point " + std::to_string(i) +
                              " coincides with an earlier point in the patch");
    }
    ids.push_back(id);
  }
  std::vector<cv::Vec6f> tri_list;
  subdiv.getTriangleList(tri_list);
  auto index_of = [&pts](float x, float y) {
    for (std::size_t i = 0; i < pts.size(); ++i) {
      if (std::abs(pts[i].x - x) < 1e-3f && std::abs(pts[i].y - y) < 1e-3f) return static_cast<int>(i);
    }
    return -1;
  };
  for (const cv::Vec6f& t : tri_list) {
    std::array<int, 3> tri{index_of(t[0], t[1]), index_of(t[2], t[3]), index_of(t[4], t[5])};
    if (tri[0] < 0 || tri[1] < 0 || tri[2] < 0) continue;
    std::sort(tri.begin(), tri.end());
    const Eigen::Vector2d a = w.patch_shape_.row(tri[0]).transpose();
    const Eigen::Vector2d b = w.patch_shape_.row(tri[1]).transpose();
    const Eigen::Vector2d c = w.patch_shape_.row(tri[2]).transpose();
    const double area2 = (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
    if (std::abs(area2) < 1e-9) continue;  // collinear hull points give slivers
    w.triangles_.push_back(tri);
  }
  std::sort(w.triangles_.begin(), w.triangles_.end());
  w.triangles_.erase(std::unique(w.triangles_.begin(), w.triangles_.end()), w.triangles_.end());
  if (w.triangles_.empty()) return invalid_argument("shape-free warp: the mean shape triangulates to nothing");

  // Per triangle, the inverse of [b − a, c − a] gives barycentric coordinates of a patch pixel.
  std::vector<Eigen::Matrix2d> inverse(w.triangles_.size());
  for (std::size_t t = 0; t < w.triangles_.size(); ++t) {
    const auto& tri = w.triangles_[t];
    Eigen::Matrix2d m;
    m.col(0) = (w.patch_shape_.row(tri[1]) - w.patch_shape_.row(tri[0])).transpose();
    m.col(1) = (w.patch_shape_.row(tri[2]) - w.patch_shape_.row(tri[0])).transpose();
    inverse[t] = m.inverse();
  }
  w.mask_ = cv::Mat::zeros(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      for (std::size_t t = 0; t < w.triangles_.size(); ++t) {
        const Eigen::Vector2d l =
            inverse[t] * (Eigen::Vector2d(x, y) - w.patch_shape_.row(w.triangles_[t][0]).transpose());
        if (l.x() >= -kInsideEps && l.y() >= -kInsideEps && l.x() + l.y() <= 1.0 + kInsideEps) {
          w.samples_.push_back({x, y, static_cast<int>(t), 1.0 - l.x() - l.y(), l.x(), l.y()});
          w.mask_.at<unsigned char>(y, x) = 255;
          break;
        }
      }
    }
  }
  return w;
}

Status ShapeFreeWarp::warp(const cv::Mat& image, const Points2& landmarks, cv::Mat& patch_f32) const {
  if (samples_.empty()) return invalid_argument("shape-free warp: not created");
  if (landmarks.rows() != patch_shape_.rows()) {
    return invalid_argument("shape-free warp: expected " + std::to_string(patch_shape_.rows()) + " landmarks, got " +
                            std::to_string(landmarks.rows()));
  }
  if (!points_finite(landmarks)) return invalid_argument("shape-free warp: landmarks are not finite");
  if (image.empty() || image.dims != 2) return invalid_argument("shape-free warp: empty image");
  const int type = image.type();
  if (type != CV_8UC1 && type != CV_8UC3 && type != CV_8UC4 && type != CV_32FC1) {
    return invalid_argument("shape-free warp: image type must be CV_8UC1, CV_8UC3, CV_8UC4 or CV_32FC1");
  }
  patch_f32.create(height_, width_, CV_32FC1);  // no-op once sized
  fill_zero(patch_f32);
  for (const Sample& s : samples_) {
    const auto& tri = triangles_[static_cast<std::size_t>(s.triangle)];
    const double x = s.w0 * landmarks(tri[0], 0) + s.w1 * landmarks(tri[1], 0) + s.w2 * landmarks(tri[2], 0);
    const double y = s.w0 * landmarks(tri[0], 1) + s.w1 * landmarks(tri[1], 1) + s.w2 * landmarks(tri[2], 1);
    double v = 0.0;
    switch (type) {
      case CV_8UC1:
        v = sample_bilinear<unsigned char, 1>(image, x, y);
        break;
      case CV_32FC1:
        v = sample_bilinear<float, 1>(image, x, y);
        break;
      case CV_8UC3:
        v = sample_bilinear<unsigned char, 3>(image, x, y);
        break;
      default:
        v = sample_bilinear<unsigned char, 4>(image, x, y);
        break;
    }
    patch_f32.at<float>(s.y, s.x) = static_cast<float>(v);
  }
  return Status::ok();
}

int ShapeFreeWarp::folded_triangles(const Points2& landmarks) const {
  if (landmarks.rows() != patch_shape_.rows()) return static_cast<int>(triangles_.size());
  auto signed_area2 = [](const Points2& p, const std::array<int, 3>& t) {
    const double ax = p(t[1], 0) - p(t[0], 0), ay = p(t[1], 1) - p(t[0], 1);
    const double bx = p(t[2], 0) - p(t[0], 0), by = p(t[2], 1) - p(t[0], 1);
    return ax * by - ay * bx;
  };
  int folded = 0;
  for (const auto& t : triangles_) {
    if (!(signed_area2(patch_shape_, t) * signed_area2(landmarks, t) > 0.0)) ++folded;
  }
  return folded;
}

GrayStats ShapeFreeWarp::normalise_gray(cv::Mat& patch_f32, const cv::Mat& mask) {
  GrayStats stats;
  if (patch_f32.type() != CV_32FC1 || mask.type() != CV_8UC1 || patch_f32.size() != mask.size()) return stats;
  double sum = 0.0, sum2 = 0.0;
  std::size_t count = 0;
  for (int y = 0; y < patch_f32.rows; ++y) {
    const float* p = patch_f32.ptr<float>(y);
    const unsigned char* m = mask.ptr<unsigned char>(y);
    for (int x = 0; x < patch_f32.cols; ++x) {
      if (m[x] != 0) {
        sum += p[x];
        sum2 += static_cast<double>(p[x]) * p[x];
        ++count;
      }
    }
  }
  if (count > 0) {
    stats.mean = sum / static_cast<double>(count);
    stats.stddev = std::sqrt(std::max(0.0, sum2 / static_cast<double>(count) - stats.mean * stats.mean));
  }
  const double inv = stats.stddev >= 1e-6 ? 1.0 / stats.stddev : 0.0;
  for (int y = 0; y < patch_f32.rows; ++y) {
    float* p = patch_f32.ptr<float>(y);
    const unsigned char* m = mask.ptr<unsigned char>(y);
    for (int x = 0; x < patch_f32.cols; ++x) {
      p[x] = m[x] != 0 ? static_cast<float>((p[x] - stats.mean) * inv) : 0.0f;
    }
  }
  return stats;
}

void ShapeFreeWarp::to_vector(const cv::Mat& patch_f32, Eigen::Ref<Eigen::VectorXd> g) const {
  for (std::size_t i = 0; i < samples_.size(); ++i) {
    g[static_cast<Eigen::Index>(i)] = patch_f32.at<float>(samples_[i].y, samples_[i].x);
  }
}

void ShapeFreeWarp::from_vector(const Eigen::Ref<const Eigen::VectorXd>& g, cv::Mat& patch_f32) const {
  patch_f32.create(height_, width_, CV_32FC1);
  fill_zero(patch_f32);
  for (std::size_t i = 0; i < samples_.size(); ++i) {
    patch_f32.at<float>(samples_[i].y, samples_[i].x) = static_cast<float>(g[static_cast<Eigen::Index>(i)]);
  }
}

Status ShapeFreeWarp::render(const cv::Mat& patch_f32, const Points2& landmarks, cv::Mat& image) const {
  if (samples_.empty()) return invalid_argument("shape-free render: not created");
  if (patch_f32.type() != CV_32FC1 || patch_f32.rows != height_ || patch_f32.cols != width_) {
    return invalid_argument("shape-free render: patch must be a " + std::to_string(height_) + " × " +
                            std::to_string(width_) + " CV_32FC1 matrix");
  }
  if (landmarks.rows() != patch_shape_.rows() || !points_finite(landmarks)) {
    return invalid_argument("shape-free render: expected " + std::to_string(patch_shape_.rows()) +
                            " finite landmarks, got " + std::to_string(landmarks.rows()));
  }
  const int type = image.type();
  if (image.empty() || (type != CV_8UC1 && type != CV_8UC3 && type != CV_32FC1)) {
    return invalid_argument("shape-free render: image must be a non-empty CV_8UC1, CV_8UC3 or CV_32FC1 matrix");
  }
  // Bilinear in the patch over hull pixels only, renormalised, so the hull edge does not fade to 0.
  auto sample_patch = [&](double x, double y, double& v) {
    x = std::clamp(x, 0.0, static_cast<double>(width_ - 1));
    y = std::clamp(y, 0.0, static_cast<double>(height_ - 1));
    const int x0 = std::min(static_cast<int>(x), width_ - 2), y0 = std::min(static_cast<int>(y), height_ - 2);
    const double fx = x - x0, fy = y - y0;
    double acc = 0.0, wsum = 0.0;
    const double wts[4] = {(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy};
    const int xs[4] = {x0, x0 + 1, x0, x0 + 1}, ys[4] = {y0, y0, y0 + 1, y0 + 1};
    for (int k = 0; k < 4; ++k) {
      if (wts[k] > 0.0 && mask_.at<unsigned char>(ys[k], xs[k]) != 0) {
        acc += wts[k] * patch_f32.at<float>(ys[k], xs[k]);
        wsum += wts[k];
      }
    }
    if (wsum <= 0.0) return false;
    v = acc / wsum;
    return true;
  };
  for (const auto& tri : triangles_) {
    const Eigen::Vector2d pa = landmarks.row(tri[0]).transpose();
    const Eigen::Vector2d pb = landmarks.row(tri[1]).transpose();
    const Eigen::Vector2d pc = landmarks.row(tri[2]).transpose();
    Eigen::Matrix2d m;
    m.col(0) = pb - pa;
    m.col(1) = pc - pa;
    const double det = m.determinant();
    if (std::abs(det) < 1e-12) continue;
    const Eigen::Matrix2d inv = m.inverse();
    const Eigen::Vector2d qa = patch_shape_.row(tri[0]).transpose();
    const Eigen::Vector2d qb = patch_shape_.row(tri[1]).transpose();
    const Eigen::Vector2d qc = patch_shape_.row(tri[2]).transpose();
    const int x_lo = std::max(0, static_cast<int>(std::ceil(std::min({pa.x(), pb.x(), pc.x()}))));
    const int x_hi = std::min(image.cols - 1, static_cast<int>(std::floor(std::max({pa.x(), pb.x(), pc.x()}))));
    const int y_lo = std::max(0, static_cast<int>(std::ceil(std::min({pa.y(), pb.y(), pc.y()}))));
    const int y_hi = std::min(image.rows - 1, static_cast<int>(std::floor(std::max({pa.y(), pb.y(), pc.y()}))));
    for (int y = y_lo; y <= y_hi; ++y) {
      for (int x = x_lo; x <= x_hi; ++x) {
        const Eigen::Vector2d l = inv * (Eigen::Vector2d(x, y) - pa);
        if (l.x() < -kInsideEps || l.y() < -kInsideEps || l.x() + l.y() > 1.0 + kInsideEps) continue;
        const Eigen::Vector2d q = qa + l.x() * (qb - qa) + l.y() * (qc - qa);
        double v = 0.0;
        if (!sample_patch(q.x(), q.y(), v)) continue;
        if (type == CV_32FC1) {
          image.at<float>(y, x) = static_cast<float>(v);
        } else if (type == CV_8UC1) {
          image.at<unsigned char>(y, x) = cv::saturate_cast<unsigned char>(v);
        } else {
          const unsigned char u = cv::saturate_cast<unsigned char>(v);
          image.at<cv::Vec3b>(y, x) = cv::Vec3b(u, u, u);
        }
      }
    }
  }
  return Status::ok();
}

void ShapeFreeWarp::to_gray8(const cv::Mat& patch_f32, std::uint8_t* out) {
  for (int y = 0; y < patch_f32.rows; ++y) {
    const float* src = patch_f32.ptr<float>(y);
    for (int x = 0; x < patch_f32.cols; ++x) {
      const float v = 128.0f + 42.0f * src[x];
      *out++ = static_cast<std::uint8_t>(std::clamp(v, 0.0f, 255.0f) + 0.5f);
    }
  }
}

}  // namespace moodflow::face
