// Face packet types that cross capabilities: what the tracker sees in one frame, and head pose. Plain
// structs (std types only). Landmarks are the 68 iBUG/dlib points in image pixels, x then y per point.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "moodflow/packet.hpp"

namespace moodflow {

inline constexpr int kLandmarks = 68;
inline constexpr float kNoPupil = std::numeric_limits<float>::quiet_NaN();

struct HeadPose {
  bool valid = false;
  double pitch_deg = 0, yaw_deg = 0, roll_deg = 0;  // about x (nod), y (turn), z (tilt)
  double tx = 0, ty = 0, tz = 0;                    // translation (mm, camera frame)
};

struct FaceObservation {
  bool success = false;      // a face was found and tracked in this frame
  float confidence = 0;      // 0..1
  std::array<float, 2 * kLandmarks> landmarks{};  // x0, y0, x1, y1, ... (image pixels)
  std::array<float, 4> box{};                     // x, y, width, height of the face (pixels)
  HeadPose pose;
  // The pupils' centres in image pixels, the subject's left eye then the right: left x, left y, right x, right y
  // (face_tracker's gaze: Timm & Barth's means of gradients inside the eye the landmarks outline). NaN for an eye
  // judged closed, and without a face.
  std::array<float, 4> pupils{kNoPupil, kNoPupil, kNoPupil, kNoPupil};
  std::int64_t frame_index = 0;  // the source frame it came from
  bool detected = false;         // true: found by the detector this frame; false: tracked from the last one
  // With a performer bundle: RMS residual of the face's shape-normalised texture against the performer's texture
  // model (normalised gray units; ~0.1 on the performer, ~0.8 on somebody else), and whether the tracker judged the
  // face not to be the performer (face_tracker `mismatch`): then y, b_s and b_g are left empty.
  float texture_residual = 0;
  bool not_performer = false;
  // The facial configuration of the paper (§3.1): shape parameters b_s, texture parameters b_g and
  // y = [B_s b_s ; b_g]; empty until a performer model is loaded.
  std::vector<float> b_s, b_g, y;
};

}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::FaceObservation, "FaceObservation");
MOODFLOW_PACKET_TYPE(moodflow::HeadPose, "HeadPose");
