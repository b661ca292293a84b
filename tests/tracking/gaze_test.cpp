// The pupil locator (tracking/model/gaze.hpp) against rendered eyes whose pupil centre is known: an almond of sclera
// between two lid curves, an iris disc with a darker pupil at a chosen place (partly under the lids), skin around it,
// blur and sensor noise, at several eye sizes and head tilts. The six contour points given to the locator are the
// rendered lids' own. Also the blink guard and the eye opening's value on a known contour.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include <opencv2/imgproc.hpp>

#include "tracking/model/gaze.hpp"

namespace moodflow::face {
namespace {

struct RenderedEye {
  cv::Mat gray;
  std::array<float, 12> contour;
  double pupil_x, pupil_y;  // image pixels
  double width;
};

// An eye `w` px wide (corner to corner), opening `open` (lid distance / width at the lids' thirds), centred at
// (cx, cy), tilted by `tilt_deg`; the iris centre offset (dx, dy) in eye widths from the corners' midpoint (x toward
// the image right, y down, before the tilt).
RenderedEye render_eye(double w, double open, double dx, double dy, double tilt_deg, unsigned seed, double cx = 160,
                       double cy = 120) {
  RenderedEye e;
  e.width = w;
  const int W = 320, H = 240;
  cv::Mat img(H, W, CV_32F, cv::Scalar(150));  // skin
  const double a = tilt_deg * std::numbers::pi / 180, ca = std::cos(a), sa = std::sin(a);
  auto to_img = [&](double u, double v) {  // eye frame (px, origin at the corners' midpoint) → image
    return cv::Point2d(cx + ca * u - sa * v, cy + sa * u + ca * v);
  };
  // The lids: v = ∓ h·(1 − (2u/w)²)·k, with the upper lid higher than the lower; at u = ±w/6 the distance between
  // them is open·w, as the 68-point layout places its lid points at about the thirds.
  const double up_k = 0.6, lo_k = 0.4;
  const double at_third = 1 - (1.0 / 3) * (1.0 / 3);
  const double h = open * w / at_third;
  auto upper = [&](double u) { return -up_k * h * (1 - 4 * u * u / (w * w)); };
  auto lower = [&](double u) { return lo_k * h * (1 - 4 * u * u / (w * w)); };
  const double iris_r = 0.2 * w, pupil_r = 0.08 * w;
  const double iu = dx * w, iv = dy * w;
  for (int y = 0; y < H; ++y) {
    for (int x = 0; x < W; ++x) {
      const double px = x - cx, py = y - cy;
      const double u = ca * px + sa * py, v = -sa * px + ca * py;  // image → eye frame
      if (std::fabs(u) >= w / 2 || v < upper(u) || v > lower(u)) continue;
      const double r = std::hypot(u - iu, v - iv);
      float value = 225;                // sclera
      if (r < iris_r) value = 85;        // iris
      if (r < pupil_r) value = 25;       // pupil
      img.at<float>(y, x) = value;
    }
  }
  // Lid shadow line, lashes: a dark rim along the upper lid.
  for (double u = -w / 2; u <= w / 2; u += 0.25) {
    const cv::Point2d p = to_img(u, upper(u) - 0.5);
    cv::circle(img, p, std::max(1, static_cast<int>(std::lround(0.02 * w))), cv::Scalar(60), -1, cv::LINE_AA);
  }
  cv::GaussianBlur(img, img, cv::Size(0, 0), std::max(0.6, 0.02 * w));
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0, 4);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) img.at<float>(y, x) += noise(rng);
  img.convertTo(e.gray, CV_8U);
  // The contour in the 68-point order: image-left corner, two upper-lid points, image-right corner, two lower.
  const cv::Point2d pts[6] = {to_img(-w / 2, 0),        to_img(-w / 6, upper(-w / 6)), to_img(w / 6, upper(w / 6)),
                              to_img(w / 2, 0),         to_img(w / 6, lower(w / 6)),   to_img(-w / 6, lower(-w / 6))};
  for (int i = 0; i < 6; ++i) {
    e.contour[static_cast<std::size_t>(2 * i)] = static_cast<float>(pts[i].x);
    e.contour[static_cast<std::size_t>(2 * i + 1)] = static_cast<float>(pts[i].y);
  }
  const cv::Point2d c = to_img(iu, iv);
  e.pupil_x = c.x;
  e.pupil_y = c.y;
  return e;
}

TEST(EyeOpening, IsTheLidDistanceOverTheCornerDistance) {
  // A 30 px eye whose lid points are 9 px apart at both thirds: 0.3.
  const std::array<float, 12> c = {100, 50, 110, 45, 120, 45, 130, 50, 120, 54, 110, 54};
  EXPECT_NEAR(eye_opening(c), 9.0 / 30.0, 1e-6);
  const std::array<float, 12> flat{};
  EXPECT_EQ(eye_opening(flat), 0.0);
}

TEST(PupilLocator, FindsARenderedPupilWithinAFewPercentOfTheEyeWidth) {
  PupilLocator loc;
  double sum = 0, worst = 0;
  int n = 0;
  unsigned seed = 1;
  for (double w : {18.0, 30.0, 60.0}) {
    for (double tilt : {0.0, -12.0, 20.0}) {
      for (double dx : {-0.18, -0.09, 0.0, 0.09, 0.18}) {
        for (double dy : {-0.04, 0.0, 0.04}) {
          const RenderedEye e = render_eye(w, 0.32, dx, dy, tilt, seed++);
          const Pupil p = loc.locate(e.gray, e.contour);
          ASSERT_TRUE(p.found) << "w " << w << " tilt " << tilt << " dx " << dx << " dy " << dy;
          const double err = std::hypot(p.x - e.pupil_x, p.y - e.pupil_y) / w;
          sum += err;
          worst = std::max(worst, err);
          ++n;
          // An 18 px eye (a face 100 px across) has a 3.6 px iris: a pixel off is 0.06.
          EXPECT_LT(err, w < 20 ? 0.2 : 0.08) << "w " << w << " tilt " << tilt << " dx " << dx << " dy " << dy << ": found (" << p.x
                               << ", " << p.y << "), rendered (" << e.pupil_x << ", " << e.pupil_y << ")";
        }
      }
    }
  }
  std::printf("pupil error over %d rendered eyes: mean %.3f, worst %.3f of the eye width\n", n, sum / n, worst);
  EXPECT_LT(sum / n, 0.035);
}

TEST(PupilLocator, TellsWhereTheEyeLooksInTheRightOrder) {
  // Left to right across the eye: the found x increases with the rendered one (what eyeLook* is made of).
  PupilLocator loc;
  double last = -1e9;
  for (double dx = -0.2; dx <= 0.2001; dx += 0.05) {
    const RenderedEye e = render_eye(30, 0.32, dx, 0, 0, 7);
    const Pupil p = loc.locate(e.gray, e.contour);
    ASSERT_TRUE(p.found);
    EXPECT_GT(p.x, last) << "dx " << dx;
    last = p.x;
  }
}

TEST(PupilLocator, AClosedEyeHasNoPupil) {
  PupilLocator loc;
  const RenderedEye shut = render_eye(30, 0.06, 0, 0, 0, 3);
  EXPECT_LT(eye_opening(shut.contour), 0.12);
  EXPECT_FALSE(loc.locate(shut.gray, shut.contour).found);
  // Non-finite points or an empty image: none either, and no crash.
  RenderedEye e = render_eye(30, 0.32, 0, 0, 0, 4);
  std::array<float, 12> bad = e.contour;
  bad[4] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_FALSE(loc.locate(e.gray, bad).found);
  EXPECT_FALSE(loc.locate(cv::Mat(), e.contour).found);
  // An eye at the image's edge (part of its patch outside the frame) still works.
  const RenderedEye edge = render_eye(30, 0.32, 0.1, 0, 0, 5, 12, 8);
  const Pupil p = loc.locate(edge.gray, edge.contour);
  ASSERT_TRUE(p.found);
  EXPECT_LT(std::hypot(p.x - edge.pupil_x, p.y - edge.pupil_y) / 30, 0.1);
}

}  // namespace
}  // namespace moodflow::face
