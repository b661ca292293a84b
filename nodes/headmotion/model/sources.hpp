// Building a head-motion database from files: speech audio (WAV/FLAC/OGG, any rate; mixed to mono) and its head
// pose as CSV `frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz` (the format of face_tracker-derived and HDTF
// pose files) or as BVH (`.bvh`: the head relative to the torso, in the body frame, bvh.hpp), the pose interpolated
// linearly at the pitch frames' times (any pose frame rate is resampled to the database's 100 Hz). Errors name the
// file and line.
#pragma once

#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "headmotion/model/bvh.hpp"
#include "headmotion/model/motion.hpp"

namespace moodflow::headmotion {

struct LoadedClip {
  MotionClip clip;
  std::vector<double> intensity;  // per pitch frame
  std::string pose_source;        // BVH: which joints, forward axis and units were used
};

// The pose files alone: times (s) and rows pitch, yaw, roll (degrees), tx, ty, tz. Errors name the file and line.
Status read_pose_csv(const std::string& path, std::vector<double>& times, std::vector<Eigen::Matrix<double, 1, 6>>& poses);
Status read_pose_bvh(const std::string& path, std::vector<double>& times, std::vector<Eigen::Matrix<double, 1, 6>>& poses,
                     const BvhHeadOptions& o = {}, std::string* used = nullptr);

Result<LoadedClip> load_motion_clip(const std::string& audio_path, const std::string& pose_csv, const BvhHeadOptions& bvh_options = {});

}  // namespace moodflow::headmotion
