// Building a head-motion database from files: speech audio (WAV/FLAC/OGG, any rate; mixed to mono) and its head
// pose as CSV `frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz` (the format of face_tracker-derived and HDTF
// pose files) or as BVH (`.bvh`: the Head joint's rotations, else the Neck's; the root's position), the pose
// interpolated linearly at the pitch frames' times. Errors name the file and line.
#pragma once

#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "headmotion/model/motion.hpp"

namespace moodflow::headmotion {

struct LoadedClip {
  MotionClip clip;
  std::vector<double> intensity;  // per pitch frame
};

// The pose files alone: times (s) and rows pitch, yaw, roll (degrees), tx, ty, tz. Errors name the file and line.
Status read_pose_csv(const std::string& path, std::vector<double>& times, std::vector<Eigen::Matrix<double, 1, 6>>& poses);
Status read_pose_bvh(const std::string& path, std::vector<double>& times, std::vector<Eigen::Matrix<double, 1, 6>>& poses);

Result<LoadedClip> load_motion_clip(const std::string& audio_path, const std::string& pose_csv);

}  // namespace moodflow::headmotion
