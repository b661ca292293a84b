// Rig channels from the landmarks' geometry (see face_geometry.hpp).
#include "retarget/model/face_geometry.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace moodflow::retarget {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Vec {
  double x, y;
};
Vec pt(const float* l, int i) { return {l[2 * i], l[2 * i + 1]}; }
double dist(Vec a, Vec b) { return std::hypot(a.x - b.x, a.y - b.y); }

double ear(const float* l, int first) {
  const double w = dist(pt(l, first), pt(l, first + 3));
  if (!(w > 1e-6)) return 0;
  return (dist(pt(l, first + 1), pt(l, first + 5)) + dist(pt(l, first + 2), pt(l, first + 4))) / (2 * w);
}

double clamp01(double v) { return std::isfinite(v) ? std::clamp(v, 0.0, 1.0) : 0.0; }

// The measures with a population default, usable before the performer's rest pose is known; the others give 0
// until then. (Dlib's points on an open eye: opening about 0.28; a closed mouth: a gap near 0; a pupil looking ahead
// sits about 0.12 of the eye's width above the corners' line, 0.07-0.22 over two actors' 14 clips.)
constexpr std::array<std::pair<int, double>, 7> kDefaults = {{{FaceMeasures::kEyeOpenL, 0.28},
                                                              {FaceMeasures::kEyeOpenR, 0.28},
                                                              {FaceMeasures::kMouthOpen, 0.02},
                                                              {FaceMeasures::kGazeXL, 0.0},
                                                              {FaceMeasures::kGazeYL, 0.12},
                                                              {FaceMeasures::kGazeXR, 0.0},
                                                              {FaceMeasures::kGazeYR, 0.12}}};

// Before the rest pose, the population's eye opening weighs as much as this many frames of the performer's.
constexpr std::size_t kPriorFrames = 8;

}  // namespace

FaceMeasures measure_face(const float* l, const std::array<float, 4>& pupils) {
  FaceMeasures m;
  for (int i = 0; i < 2 * 68; ++i) {
    if (!std::isfinite(l[i])) return m;
  }
  // The eyes' centres as their corners' midpoints (the lids move, the corners hardly): the subject's left eye is
  // 42..47.
  const Vec cl{(l[2 * 42] + l[2 * 45]) / 2.0, (l[2 * 42 + 1] + l[2 * 45 + 1]) / 2.0};
  const Vec cr{(l[2 * 36] + l[2 * 39]) / 2.0, (l[2 * 36 + 1] + l[2 * 39 + 1]) / 2.0};
  const double d = dist(cl, cr);
  if (!(d > 1.0)) return m;
  const Vec ex{(cl.x - cr.x) / d, (cl.y - cr.y) / d};  // toward the subject's left
  const Vec up{ex.y, -ex.x};                            // image y grows downward
  const Vec o{(cl.x + cr.x) / 2, (cl.y + cr.y) / 2};
  auto X = [&](Vec p) { return ((p.x - o.x) * ex.x + (p.y - o.y) * ex.y) / d; };
  auto Y = [&](Vec p) { return ((p.x - o.x) * up.x + (p.y - o.y) * up.y) / d; };
  auto Yi = [&](int i) { return Y(pt(l, i)); };
  auto Xi = [&](int i) { return X(pt(l, i)); };
  auto& v = m.v;
  v[FaceMeasures::kEyeOpenL] = ear(l, 42);
  v[FaceMeasures::kEyeOpenR] = ear(l, 36);
  const double line_l = (Yi(42) + Yi(45)) / 2, line_r = (Yi(36) + Yi(39)) / 2;
  v[FaceMeasures::kLowerLidL] = (Yi(46) + Yi(47)) / 2 - line_l;
  v[FaceMeasures::kLowerLidR] = (Yi(40) + Yi(41)) / 2 - line_r;
  v[FaceMeasures::kBrowInnerL] = Yi(22) - line_l;
  v[FaceMeasures::kBrowInnerR] = Yi(21) - line_r;
  v[FaceMeasures::kBrowOuterL] = Yi(26) - line_l;
  v[FaceMeasures::kBrowOuterR] = Yi(17) - line_r;
  v[FaceMeasures::kMouthOpen] = ((Yi(61) - Yi(67)) + (Yi(62) - Yi(66)) + (Yi(63) - Yi(65))) / 3;
  v[FaceMeasures::kMouthWidth] = dist(pt(l, 48), pt(l, 54)) / d;
  const double mid = (Yi(51) + Yi(57)) / 2;
  v[FaceMeasures::kCornerUpL] = Yi(54) - mid;
  v[FaceMeasures::kCornerUpR] = Yi(48) - mid;
  v[FaceMeasures::kCornerOutL] = Xi(54);
  v[FaceMeasures::kCornerOutR] = -Xi(48);
  // Gaze: the pupil from the corners' midpoint, over the eye's width, in the face's axes.
  auto gaze = [&](int a, int b, float px, float py, int ix, int iy) {
    const Vec pa = pt(l, a), pb = pt(l, b);
    const double w = dist(pa, pb);
    if (!std::isfinite(px) || !std::isfinite(py) || !(w > 1e-6)) {
      v[ix] = v[iy] = kNaN;
      return;
    }
    const Vec c{(pa.x + pb.x) / 2, (pa.y + pb.y) / 2};
    v[ix] = ((px - c.x) * ex.x + (py - c.y) * ex.y) / w;
    v[iy] = ((px - c.x) * up.x + (py - c.y) * up.y) / w;
  };
  gaze(42, 45, pupils[0], pupils[1], FaceMeasures::kGazeXL, FaceMeasures::kGazeYL);
  gaze(36, 39, pupils[2], pupils[3], FaceMeasures::kGazeXR, FaceMeasures::kGazeYR);
  m.valid = true;
  return m;
}

const std::vector<std::string>& geometric_channel_names() {
  static const std::vector<std::string> names = {
      "eyeBlinkLeft",     "eyeBlinkRight",     "eyeWideLeft",      "eyeWideRight",     "eyeSquintLeft",
      "eyeSquintRight",   "eyeLookUpLeft",     "eyeLookDownLeft",  "eyeLookInLeft",    "eyeLookOutLeft",
      "eyeLookUpRight",   "eyeLookDownRight",  "eyeLookInRight",   "eyeLookOutRight",  "browInnerUp",
      "browOuterUpLeft",  "browOuterUpRight",  "browDownLeft",     "browDownRight",    "jawOpen",
      "mouthSmileLeft",   "mouthSmileRight",   "mouthFrownLeft",   "mouthFrownRight",  "mouthStretchLeft",
      "mouthStretchRight", "mouthPucker",      "mouthFunnel",      "cheekSquintLeft",  "cheekSquintRight"};
  return names;
}

GeometricChannels::GeometricChannels(GeometricOptions options) : options_(options) {
  for (auto& s : seen_open_) s.reserve(kSeenMax);
  scratch_.reserve(kSeenMax + 16);
  reset();
}

void GeometricChannels::reset() {
  rest_ = FaceMeasures{};
  rest_.v.fill(kNaN);
  for (const auto& [i, value] : kDefaults) rest_.v[static_cast<std::size_t>(i)] = value;
  calibrated_ = false;
  calibrated_at_ = 0;
  window_.clear();
  last_gaze_.fill(0);
  for (auto& s : seen_open_) s.clear();
}

void GeometricChannels::face_lost() { window_.clear(); }

void GeometricChannels::set_rest(const std::vector<FaceMeasures>& frames) {
  std::vector<double> xs;
  for (int k = 0; k < FaceMeasures::kCount; ++k) {
    xs.clear();
    for (const auto& f : frames) {
      const double x = f.v[static_cast<std::size_t>(k)];
      if (f.valid && std::isfinite(x)) xs.push_back(x);
    }
    if (xs.empty()) continue;  // keeps the default (a pupil never seen: the eyes stayed closed)
    // The median; for the mouth, which may be talking while the rest is taken, its 5th percentile (a talking mouth
    // closes now and then: the consonants p, b, m).
    const double q = k == FaceMeasures::kMouthOpen ? 0.05 : 0.5;
    const auto nth = xs.begin() + static_cast<std::ptrdiff_t>(q * static_cast<double>(xs.size() - 1) + 0.5);
    std::nth_element(xs.begin(), nth, xs.end());
    rest_.v[static_cast<std::size_t>(k)] = *nth;
  }
  rest_.valid = true;
  calibrated_ = true;
}

void GeometricChannels::update(double t, const FaceMeasures& m, double pitch, double yaw, double roll,
                               std::vector<float>& out) {
  out.assign(geometric_channel_names().size(), 0.0f);
  if (!m.valid) return;
  if (!calibrated_ && options_.calibrate != GeometricOptions::Calibrate::kOff &&
      (options_.calibrate == GeometricOptions::Calibrate::kAuto || t >= options_.calibrate_at_s)) {
    const std::array<double, 3> pose{pitch, yaw, roll};
    bool steady = !window_.empty();
    for (int a = 0; a < 3 && steady; ++a) {
      steady = std::isfinite(pose[static_cast<std::size_t>(a)]) &&
               std::fabs(pose[static_cast<std::size_t>(a)] - window_pose_[static_cast<std::size_t>(a)]) <= options_.steady_deg;
    }
    if (!steady) {
      window_.clear();
      window_start_ = t;
      window_pose_ = pose;
    }
    window_.push_back(m);
    if (t - window_start_ >= options_.calibrate_s && window_.size() >= 5) {
      set_rest(window_);
      calibrated_at_ = window_start_;
      window_.clear();
    }
  }
  // Until the rest pose is taken, each eye's rest opening is the median of those seen so far: the population's
  // 0.28 read a narrower eye as a third closed (MEAD M030 angry's first second).
  if (!calibrated_ && options_.calibrate != GeometricOptions::Calibrate::kOff) {
    for (int e = 0; e < 2; ++e) {
      const int k = e == 0 ? FaceMeasures::kEyeOpenL : FaceMeasures::kEyeOpenR;
      auto& seen = seen_open_[static_cast<std::size_t>(e)];
      const double x = m.v[static_cast<std::size_t>(k)];
      if (std::isfinite(x) && x > 0 && seen.size() < kSeenMax) seen.push_back(x);
      if (seen.empty()) continue;
      // The population's opening counts as kPriorFrames frames, so a clip that starts in a blink keeps it.
      scratch_.assign(kPriorFrames, kDefaults[static_cast<std::size_t>(e)].second);
      scratch_.insert(scratch_.end(), seen.begin(), seen.end());
      const auto mid = scratch_.begin() + static_cast<std::ptrdiff_t>(scratch_.size() / 2);
      std::nth_element(scratch_.begin(), mid, scratch_.end());
      rest_.v[static_cast<std::size_t>(k)] = *mid;
    }
  }
  const auto& v = m.v;
  const auto& r = rest_.v;
  auto delta = [&](int k) {
    const double d = v[static_cast<std::size_t>(k)] - r[static_cast<std::size_t>(k)];
    return std::isfinite(d) ? d : 0.0;  // no rest value yet (person-specific): no movement
  };
  // Gaze: a closed eye (no pupil) keeps the last open one's.
  for (int e = 0; e < 2; ++e) {
    const int ix = e == 0 ? FaceMeasures::kGazeXL : FaceMeasures::kGazeXR;
    if (std::isfinite(v[static_cast<std::size_t>(ix)]) && std::isfinite(v[static_cast<std::size_t>(ix + 1)])) {
      last_gaze_[static_cast<std::size_t>(2 * e)] = delta(ix);
      last_gaze_[static_cast<std::size_t>(2 * e + 1)] = delta(ix + 1);
    }
  }
  const double open_l = r[FaceMeasures::kEyeOpenL], open_r = r[FaceMeasures::kEyeOpenR];
  const double blink_l = clamp01(-delta(FaceMeasures::kEyeOpenL) / (0.7 * open_l));
  const double blink_r = clamp01(-delta(FaceMeasures::kEyeOpenR) / (0.7 * open_r));
  const double squint_l = clamp01(delta(FaceMeasures::kLowerLidL) / 0.04);
  const double squint_r = clamp01(delta(FaceMeasures::kLowerLidR) / 0.04);
  const double smile_l = clamp01(delta(FaceMeasures::kCornerUpL) / 0.06);
  const double smile_r = clamp01(delta(FaceMeasures::kCornerUpR) / 0.06);
  const double opening = delta(FaceMeasures::kMouthOpen);
  const double width = r[FaceMeasures::kMouthWidth];
  const double narrow = std::isfinite(width) ? clamp01(-delta(FaceMeasures::kMouthWidth) / (0.25 * width)) : 0.0;
  const double open_k = clamp01(opening / 0.15);
  const double gx_l = last_gaze_[0], gy_l = last_gaze_[1], gx_r = last_gaze_[2], gy_r = last_gaze_[3];
  constexpr double kLookX = 0.15, kLookY = 0.10;  // eye widths of pupil travel for a full look
  const double values[] = {
      blink_l,
      blink_r,
      clamp01(delta(FaceMeasures::kEyeOpenL) / (0.5 * open_l)),
      clamp01(delta(FaceMeasures::kEyeOpenR) / (0.5 * open_r)),
      squint_l,
      squint_r,
      clamp01(gy_l / kLookY),   // eyeLookUpLeft
      clamp01(-gy_l / kLookY),  // eyeLookDownLeft
      clamp01(-gx_l / kLookX),  // eyeLookInLeft: the left eye toward the nose (the subject's right)
      clamp01(gx_l / kLookX),   // eyeLookOutLeft
      clamp01(gy_r / kLookY),
      clamp01(-gy_r / kLookY),
      clamp01(gx_r / kLookX),   // eyeLookInRight: the right eye toward the subject's left
      clamp01(-gx_r / kLookX),  // eyeLookOutRight
      clamp01((delta(FaceMeasures::kBrowInnerL) + delta(FaceMeasures::kBrowInnerR)) / 2 / 0.08),
      clamp01(delta(FaceMeasures::kBrowOuterL) / 0.08),
      clamp01(delta(FaceMeasures::kBrowOuterR) / 0.08),
      clamp01(-delta(FaceMeasures::kBrowInnerL) / 0.05),
      clamp01(-delta(FaceMeasures::kBrowInnerR) / 0.05),
      clamp01(opening / 0.35),  // jawOpen
      smile_l,
      smile_r,
      clamp01(-delta(FaceMeasures::kCornerUpL) / 0.05),
      clamp01(-delta(FaceMeasures::kCornerUpR) / 0.05),
      clamp01(delta(FaceMeasures::kCornerOutL) / 0.08),
      clamp01(delta(FaceMeasures::kCornerOutR) / 0.08),
      narrow * (1 - open_k),  // mouthPucker: narrow, closed
      narrow * open_k,        // mouthFunnel: narrow, open
      clamp01(0.6 * smile_l + 0.6 * squint_l),
      clamp01(0.6 * smile_r + 0.6 * squint_r)};
  static_assert(std::size(values) == 30);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<float>(values[i]);
}

}  // namespace moodflow::retarget
