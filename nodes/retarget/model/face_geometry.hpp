// Rig channels from the landmarks' geometry, before any training (docs/retargeting.md#geometric-channels): the
// jaw, lids, brows, lip corners, pucker, funnel, squint and cheeks (left and right apart) and the eight eyeLook
// channels from the pupils, each measured in the face's own frame (the eye line horizontal, the eye centres one
// unit apart, so a head tilt, a step back or another camera changes nothing) and relative to the performer's rest
// pose: the medians over the first steady second of the face (the 5th percentile for the mouth, which may be
// talking). Until then the eyes' rest opening is the median of the openings seen so far (blinks are rare), the
// mouth's and the pupils' population defaults. Engine-free; not thread-safe (one per stream).
#pragma once

#include <array>
#include <string>
#include <vector>

namespace moodflow::retarget {

// What one frame's 68 landmarks (x0, y0, … image pixels) and pupils (face.pupils: left x, y, right x, y; NaN for a
// closed eye) say, in units of the inter-ocular distance D (eye centre to eye centre, each eye's centre its corners'
// midpoint). "left"/"right" are the
// subject's. Heights grow upward.
struct FaceMeasures {
  enum Index : int {
    kEyeOpenL, kEyeOpenR,          // lid distance / corner distance (eye aspect ratio; not in D)
    kLowerLidL, kLowerLidR,        // lower lid's height above the eye's corner line
    kBrowInnerL, kBrowInnerR,      // inner brow point's height above the corner line
    kBrowOuterL, kBrowOuterR,      // outer brow point's height
    kMouthOpen,                    // inner lips' gap
    kMouthWidth,                   // corner to corner (outer lips)
    kCornerUpL, kCornerUpR,        // lip corner's height above the lips' mid line
    kCornerOutL, kCornerOutR,      // lip corner's distance from the face's mid line
    kGazeXL, kGazeYL, kGazeXR, kGazeYR,  // pupil from the eye's corner midpoint / the eye's width, x toward the
                                         // subject's left, y up; NaN for a closed eye
    kCount
  };
  std::array<double, kCount> v{};
  bool valid = false;  // a usable face (finite points, eyes apart)
};

FaceMeasures measure_face(const float* landmarks68, const std::array<float, 4>& pupils);

// The channels (ARKit names) in the order compute() fills them.
const std::vector<std::string>& geometric_channel_names();

struct GeometricOptions {
  // The rest pose: taken automatically from the first steady `calibrate_s` seconds of the face (kAuto), from the
  // window starting at media time `calibrate_at_s` (kAt), or never (kOff: population defaults).
  enum class Calibrate { kAuto, kAt, kOff };
  Calibrate calibrate = Calibrate::kAuto;
  double calibrate_at_s = 0;
  double calibrate_s = 1.0;
  // A window counts as steady while the head turns less than this (degrees, any axis, from its first frame).
  double steady_deg = 6.0;
};

class GeometricChannels {
 public:
  explicit GeometricChannels(GeometricOptions options = {});
  // One frame at media time t_s (a face that was tracked; pose angles in degrees, for the steadiness check).
  // Fills `out` (geometric_channel_names() order, each in [0, 1]). A closed eye keeps the last gaze.
  void update(double t_s, const FaceMeasures& m, double pitch_deg, double yaw_deg, double roll_deg,
              std::vector<float>& out);
  // The face was lost: a window being collected starts again (the rest pose, once taken, stays).
  void face_lost();
  // Forget the rest pose too (a new pass over the media, or a new performer).
  void reset();
  bool calibrated() const { return calibrated_; }
  double calibrated_at_s() const { return calibrated_at_; }  // media time the rest window started
  const FaceMeasures& rest() const { return rest_; }
  // Take the rest pose from these frames' measures now (medians; the mouth's 5th percentile).
  void set_rest(const std::vector<FaceMeasures>& frames);

 private:
  GeometricOptions options_;
  FaceMeasures rest_;
  bool calibrated_ = false;
  double calibrated_at_ = 0;
  std::vector<FaceMeasures> window_;
  double window_start_ = 0;
  std::array<double, 3> window_pose_{};
  std::array<double, 4> last_gaze_{};  // the last open eyes' gaze offsets from rest: xL, yL, xR, yR
  // Before the rest pose: the eye openings seen so far (the first kSeenMax frames), and scratch for their median.
  static constexpr std::size_t kSeenMax = 256;
  std::array<std::vector<double>, 2> seen_open_;
  std::vector<double> scratch_;
};

}  // namespace moodflow::retarget
