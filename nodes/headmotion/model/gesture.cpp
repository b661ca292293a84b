// Nods and shakes (see gesture.hpp).
#include "headmotion/model/gesture.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <vector>

namespace moodflow::headmotion {
namespace {

Eigen::VectorXd detrended(const Eigen::VectorXd& v) {
  const Eigen::Index n = v.size();
  if (n < 3) return v.array() - v.mean();
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(n, 0, static_cast<double>(n - 1));
  const double tm = t.mean(), vm = v.mean();
  const double slope = ((t.array() - tm) * (v.array() - vm)).sum() / (t.array() - tm).square().sum();
  return (v.array() - vm - slope * (t.array() - tm)).matrix();
}

// Turning points with hysteresis h: an extremum counts once the angle has come back from it by h. The first turn
// is the start of the first excursion of h; the last extremum counts when it was reached by an excursion of h.
// Swings: consecutive turns whose spacing is within the duration limits.
int swings(const Eigen::VectorXd& v, const GestureOptions& o) {
  const double h = o.min_swing_deg;
  std::vector<Eigen::Index> turns;
  Eigen::Index mn = 0, mx = 0, ext = 0;
  int dir = 0;
  for (Eigen::Index i = 1; i < v.size(); ++i) {
    if (dir == 0) {
      if (v[i] > v[mx]) mx = i;
      if (v[i] < v[mn]) mn = i;
      if (v[mx] - v[mn] >= h) {
        dir = mx > mn ? 1 : -1;
        turns.push_back(mx > mn ? mn : mx);
        ext = mx > mn ? mx : mn;
      }
      continue;
    }
    if (dir == 1) {
      if (v[i] > v[ext]) ext = i;
      else if (v[ext] - v[i] >= h) turns.push_back(ext), dir = -1, ext = i;
    } else {
      if (v[i] < v[ext]) ext = i;
      else if (v[i] - v[ext] >= h) turns.push_back(ext), dir = 1, ext = i;
    }
  }
  if (dir != 0 && std::abs(v[ext] - v[turns.back()]) >= h) turns.push_back(ext);
  const double min_len = o.min_swing_s * o.frame_rate, max_len = o.max_swing_s * o.frame_rate;
  int count = 0;
  for (std::size_t k = 1; k < turns.size(); ++k) {
    const auto len = static_cast<double>(turns[k] - turns[k - 1]);
    count += len >= min_len && len <= max_len;
  }
  return count;
}

}  // namespace

GestureMeasure measure_gesture(const Eigen::MatrixXd& motion, const GestureOptions& o) {
  GestureMeasure m;
  if (motion.rows() < 3 || motion.cols() < 2) return m;
  const Eigen::VectorXd p = detrended(motion.col(0)), y = detrended(motion.col(1));
  m.pitch_range = p.maxCoeff() - p.minCoeff();
  m.yaw_range = y.maxCoeff() - y.minCoeff();
  m.pitch_swings = swings(p, o);
  m.yaw_swings = swings(y, o);
  return m;
}

Gesture classify_gesture(const Eigen::MatrixXd& motion, const GestureOptions& o) {
  const GestureMeasure m = measure_gesture(motion, o);
  if (m.pitch_swings >= o.min_swings && m.pitch_range >= o.dominance * m.yaw_range) return Gesture::kNod;
  if (m.yaw_swings >= o.min_swings && m.yaw_range >= o.dominance * m.pitch_range) return Gesture::kShake;
  return Gesture::kNone;
}

const char* gesture_name(Gesture g) { return g == Gesture::kNod ? "nod" : g == Gesture::kShake ? "shake" : "none"; }

}  // namespace moodflow::headmotion
