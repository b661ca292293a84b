// The eyes from the 68 iBUG landmarks and the image: each eye's opening (the lids' distance over the corners'),
// and each pupil's centre by Timm & Barth's means of gradients ("Accurate eye centre localisation by means of
// gradients", VISAPP 2011) inside the eye the landmarks outline, with a blink guard (a closed eye has no pupil).
// No model is learnt: the method needs only the eye's contour. Not thread-safe (one locator per stream);
// locate() allocates nothing once its scratch images are sized (the first call).
#pragma once

#include <array>
#include <vector>

#include <opencv2/core.hpp>

namespace moodflow::face {

// The six contour points of one eye in the 68-point layout, x then y, in its order: the image-left corner, two
// upper-lid points, the image-right corner, two lower-lid points (36..41 the subject's right eye, 42..47 the left;
// the subject's right eye is on the image's left in unmirrored video). `landmarks` is the 136-float array x0, y0,
// x1, y1, ...
enum class Eye { kRight = 0, kLeft = 1 };
std::array<float, 12> eye_contour(const float* landmarks, Eye eye);

// The eye's opening: the mean lid distance over the corner distance (Soukupová & Čech's eye aspect ratio):
// about 0.25-0.35 for an open eye in dlib's points, under 0.12 for a closed one. 0 for a degenerate contour.
double eye_opening(const std::array<float, 12>& contour);

struct PupilOptions {
  // A contour whose opening is below this is a closed eye: no pupil.
  double min_opening = 0.12;
  // The eye is resampled so that its corners lie this many pixels apart (the work is then the same for any face
  // size: about 24 × 7 candidate centres). 24 was chosen on the rendered eyes of tests/tracking/gaze_test.cpp: 20 and
  // 30 gave larger errors there.
  int eye_width_px = 24;
};

struct Pupil {
  bool found = false;
  float x = 0, y = 0;  // image pixels
};

class PupilLocator {
 public:
  explicit PupilLocator(PupilOptions options = {}) : options_(options) {}
  // The pupil's centre in `gray` (8-bit, one channel) for the eye with this contour.
  Pupil locate(const cv::Mat& gray, const std::array<float, 12>& contour);

 private:
  PupilOptions options_;
  std::vector<double> prior_;
  std::vector<float> gxs_, gys_, gdx_, gdy_, mags_;  // the strong gradients: positions, unit directions
  cv::Mat patch_, blurred_, dark_, gx_, gy_, mask_, centres_, obj_, disc_;
};

}  // namespace moodflow::face
