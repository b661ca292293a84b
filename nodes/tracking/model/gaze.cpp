// Eye opening and pupil centres (see gaze.hpp).
#include "tracking/model/gaze.hpp"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace moodflow::face {

std::array<float, 12> eye_contour(const float* landmarks, Eye eye) {
  const int first = eye == Eye::kRight ? 36 : 42;
  std::array<float, 12> c{};
  for (int i = 0; i < 12; ++i) c[static_cast<std::size_t>(i)] = landmarks[2 * first + i];
  return c;
}

namespace {
double dist(const std::array<float, 12>& c, int a, int b) {
  const double dx = c[static_cast<std::size_t>(2 * a)] - c[static_cast<std::size_t>(2 * b)];
  const double dy = c[static_cast<std::size_t>(2 * a + 1)] - c[static_cast<std::size_t>(2 * b + 1)];
  return std::sqrt(dx * dx + dy * dy);
}
}  // namespace

double eye_opening(const std::array<float, 12>& c) {
  const double w = dist(c, 0, 3);
  if (!(w > 1e-6)) return 0;
  return (dist(c, 1, 5) + dist(c, 2, 4)) / (2 * w);
}

Pupil PupilLocator::locate(const cv::Mat& gray, const std::array<float, 12>& c) {
  Pupil out;
  if (gray.empty()) return out;
  for (float v : c) {
    if (!std::isfinite(v)) return out;
  }
  if (!(std::hypot(c[6] - c[0], c[7] - c[1]) > 2) || !(eye_opening(c) >= options_.min_opening)) return out;
  // Resample the eye so that its corners lie on a horizontal line, eye_width_px apart, the contour's centroid in
  // the middle of the patch.
  const double x0 = c[0], y0 = c[1], x3 = c[6], y3 = c[7];
  const double w_img = std::hypot(x3 - x0, y3 - y0);
  const double W = options_.eye_width_px;
  const double s = W / w_img;
  const double cs = (x3 - x0) / w_img * s, sn = (y3 - y0) / w_img * s;  // rotation by -θ, scaled
  double mx = 0, my = 0;
  for (int i = 0; i < 6; ++i) {
    mx += c[static_cast<std::size_t>(2 * i)];
    my += c[static_cast<std::size_t>(2 * i + 1)];
  }
  mx /= 6;
  my /= 6;
  const int pw = static_cast<int>(std::lround(1.3 * W)), ph = static_cast<int>(std::lround(0.8 * W));
  // patch = R·(p − m) + (pw/2, ph/2), R = s·[[cos, sin], [−sin, cos]]
  cv::Matx23d M(cs, sn, pw / 2.0 - (cs * mx + sn * my), -sn, cs, ph / 2.0 - (-sn * mx + cs * my));
  cv::warpAffine(gray, patch_, M, cv::Size(pw, ph), cv::INTER_LINEAR, cv::BORDER_REPLICATE);

  cv::Point poly[6];
  for (int i = 0; i < 6; ++i) {
    const double px = c[static_cast<std::size_t>(2 * i)], py = c[static_cast<std::size_t>(2 * i + 1)];
    poly[i] = cv::Point(static_cast<int>(std::lround(M(0, 0) * px + M(0, 1) * py + M(0, 2))),
                        static_cast<int>(std::lround(M(1, 0) * px + M(1, 1) * py + M(1, 2))));
  }
  centres_.create(ph, pw, CV_8U);
  centres_.setTo(0);
  cv::fillConvexPoly(centres_, poly, 6, 255);
  // Gradients come from the eye and a rim around it (the iris edge can sit just past the lids' points).
  if (disc_.empty()) disc_ = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(5, 5));
  cv::dilate(centres_, mask_, disc_);

  cv::GaussianBlur(patch_, blurred_, cv::Size(3, 3), 0.8);
  cv::Sobel(blurred_, gx_, CV_32F, 1, 0, 3);
  cv::Sobel(blurred_, gy_, CV_32F, 0, 1, 3);
  // The darkness prior: the pupil is the darkest part of the eye (Timm & Barth's weight w_c).
  const double sigma = 0.08 * W;
  cv::GaussianBlur(patch_, dark_, cv::Size(0, 0), sigma);

  // Strong gradients: magnitude above mean + 0.3 sd over the masked region (Timm & Barth's dynamic threshold), kept
  // as unit directions in separate arrays, for the search's inner loop to vectorise.
  gxs_.clear();
  gys_.clear();
  gdx_.clear();
  gdy_.clear();
  mags_.clear();
  for (int y = 0; y < ph; ++y) {
    const float* ax = gx_.ptr<float>(y);
    const float* ay = gy_.ptr<float>(y);
    const std::uint8_t* m = mask_.ptr<std::uint8_t>(y);
    for (int x = 0; x < pw; ++x) {
      if (m[x] == 0) continue;
      gxs_.push_back(static_cast<float>(x));
      gys_.push_back(static_cast<float>(y));
      gdx_.push_back(ax[x]);
      gdy_.push_back(ay[x]);
      mags_.push_back(std::hypot(ax[x], ay[x]));
    }
  }
  if (mags_.size() < 8) return out;
  double sum = 0, sum2 = 0;
  for (float g : mags_) {
    sum += g;
    sum2 += static_cast<double>(g) * g;
  }
  const double n = static_cast<double>(mags_.size());
  const double mean = sum / n, sd = std::sqrt(std::max(0.0, sum2 / n - mean * mean));
  const double thr = mean + 0.3 * sd;
  std::size_t kept = 0;
  for (std::size_t i = 0; i < mags_.size(); ++i) {
    const float g = mags_[i];
    if (g <= thr || g <= 0) continue;
    gxs_[kept] = gxs_[i];
    gys_[kept] = gys_[i];
    gdx_[kept] = gdx_[i] / g;
    gdy_[kept] = gdy_[i] / g;
    ++kept;
  }
  if (kept < 4) return out;
  const float* __restrict px = gxs_.data();
  const float* __restrict py = gys_.data();
  const float* __restrict pgx = gdx_.data();
  const float* __restrict pgy = gdy_.data();

  // The objective at a candidate centre inside the eye: the mean squared dot product of the displacement
  // direction with the gradient direction (only gradients pointing away from the centre: a dark disc on a
  // brighter ground), weighted by darkness.
  cv::Mat& obj = obj_;
  obj.create(ph, pw, CV_32F);
  obj.setTo(-1);  // not computed yet
  // A broad prior toward the eye's middle (sd 0.35 W sideways): where the objective is flat (a narrowed or downcast
  // eye, its iris mostly under the lids), the corners' shadows do not win; at a full sideways look (0.2 W) it costs
  // the true centre 15% of its score.
  const double mid_x = (M(0, 0) * (c[0] + c[6]) / 2 + M(0, 1) * (c[1] + c[7]) / 2 + M(0, 2));
  prior_.resize(static_cast<std::size_t>(pw));
  for (int x = 0; x < pw; ++x) {
    const double u = (x - mid_x) / (0.35 * W);
    prior_[static_cast<std::size_t>(x)] = std::exp(-0.5 * u * u);
  }
  auto score = [&](int x, int y) {
    float& o = obj.at<float>(y, x);
    if (o >= 0) return o;
    float acc = 0;
    const float fx = static_cast<float>(x), fy = static_cast<float>(y);
    for (std::size_t i = 0; i < kept; ++i) {
      const float dx = px[i] - fx, dy = py[i] - fy;
      const float t = std::max(0.0f, dx * pgx[i] + dy * pgy[i]);
      acc += t * t / (dx * dx + dy * dy + 1e-6f);  // a gradient at the centre itself adds nothing (t = 0)
    }
    o = static_cast<float>((255.0 - dark_.at<std::uint8_t>(y, x)) * acc * prior_[static_cast<std::size_t>(x)]);
    return o;
  };
  auto candidate = [&](int x, int y) { return x >= 0 && y >= 0 && x < pw && y < ph && centres_.at<std::uint8_t>(y, x) != 0; };
  // Coarse to fine: every other candidate first (the objective is smooth over a few pixels: the gradients come from
  // a blurred patch), then the full grid around the best until it stays put.
  float best = -1;
  int bx = -1, by = -1;
  for (int y = 0; y < ph; y += 2) {
    for (int x = 0; x < pw; x += 2) {
      if (!candidate(x, y)) continue;
      const float v = score(x, y);
      if (v > best) best = v, bx = x, by = y;
    }
  }
  if (bx < 0) {  // an eye too thin for the coarse grid: every candidate
    for (int y = 0; y < ph; ++y)
      for (int x = 0; x < pw; ++x)
        if (candidate(x, y) && score(x, y) > best) best = score(x, y), bx = x, by = y;
  }
  for (int round = 0; round < 4 && bx >= 0; ++round) {
    const int cx = bx, cy = by;
    for (int y = cy - 2; y <= cy + 2; ++y)
      for (int x = cx - 2; x <= cx + 2; ++x)
        if (candidate(x, y) && score(x, y) > best) best = score(x, y), bx = x, by = y;
    if (bx == cx && by == cy) break;
  }
  if (bx < 0 || best <= 0) return out;
  // Sub-pixel: a parabola through the maximum and its neighbours, on each axis where both are candidates.
  auto refine = [&](float lo, float mid, float hi) {
    const float den = lo - 2 * mid + hi;
    return den < 0 ? std::clamp(0.5f * (lo - hi) / den, -0.5f, 0.5f) : 0.0f;
  };
  double fx = bx, fy = by;
  if (bx > 0 && bx + 1 < pw && centres_.at<std::uint8_t>(by, bx - 1) && centres_.at<std::uint8_t>(by, bx + 1)) {
    fx += refine(score(bx - 1, by), best, score(bx + 1, by));
  }
  if (by > 0 && by + 1 < ph && centres_.at<std::uint8_t>(by - 1, bx) && centres_.at<std::uint8_t>(by + 1, bx)) {
    fy += refine(score(bx, by - 1), best, score(bx, by + 1));
  }
  // Back to the image: p = R⁻¹·(q − t), R⁻¹ = Rᵀ / s².
  const double qx = fx - M(0, 2), qy = fy - M(1, 2);
  const double s2 = s * s;
  out.x = static_cast<float>((cs * qx - sn * qy) / s2);
  out.y = static_cast<float>((sn * qx + cs * qy) / s2);
  out.found = true;
  return out;
}

}  // namespace moodflow::face
