// Nods and shakes in head motion: the groundwork for biasing the decoder toward them on affirmations and negations
// (the paper's named gap, §5: "nodding is used for confirmation and head shaking for negation").
//
// A stretch of motion (rows = frames at `frame_rate`, columns pitch, yaw, roll in degrees, as the database holds it)
// is a nod when its pitch oscillates and a shake when its yaw does. Each angle is detrended (its least-squares line
// removed, so a slow drift is no oscillation) and its swings are counted with hysteresis: a swing is a reversal of
// direction after an excursion of at least `min_swing_deg`, lasting `min_swing_s`-`max_swing_s` (two swings make a
// cycle: 0.08-0.6 s each is about 0.8-6 Hz; slower turns are looks, not gestures). A nod needs at least `min_swings` pitch swings
// and a pitch range at least `dominance` times the yaw range; a shake the same with the axes exchanged.
#pragma once

#include <Eigen/Core>

namespace moodflow::headmotion {

enum class Gesture { kNone, kNod, kShake };

struct GestureOptions {
  double min_swing_deg = 1.5;
  double min_swing_s = 0.08, max_swing_s = 0.6;
  int min_swings = 2;
  double dominance = 1.5;
  double frame_rate = 100;
};

struct GestureMeasure {
  int pitch_swings = 0, yaw_swings = 0;
  double pitch_range = 0, yaw_range = 0;  // detrended, degrees
};

GestureMeasure measure_gesture(const Eigen::MatrixXd& motion, const GestureOptions& o = {});
Gesture classify_gesture(const Eigen::MatrixXd& motion, const GestureOptions& o = {});
const char* gesture_name(Gesture g);

}  // namespace moodflow::headmotion
