// Audio + pose CSV into a MotionClip (see sources.hpp).
#include "headmotion/model/sources.hpp"

#include <sndfile.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cmath>
#include <fstream>
#include <sstream>

#include "headmotion/model/pitch.hpp"

namespace moodflow::headmotion {

Status read_pose_csv(const std::string& pose_csv, std::vector<double>& times, std::vector<Eigen::Matrix<double, 1, 6>>& poses) {
  std::ifstream in(pose_csv);
  if (!in) return not_found(pose_csv + ": cannot open");
  std::string line;
  std::getline(in, line);
  int lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.empty()) continue;
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> v;
    try {
      while (std::getline(ss, cell, ',')) v.push_back(std::stod(cell));
    } catch (const std::exception&) {
      return invalid_argument(pose_csv + ":" + std::to_string(lineno) + ": not a number in '" + line + "'");
    }
    if (v.size() < 8) return invalid_argument(pose_csv + ":" + std::to_string(lineno) + ": expected frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz");
    Eigen::Matrix<double, 1, 6> p;
    p << v[2], v[3], v[4], v[5], v[6], v[7];
    if (!p.allFinite() || !std::isfinite(v[1])) return invalid_argument(pose_csv + ":" + std::to_string(lineno) + ": non-finite value");
    if (!times.empty() && v[1] <= times.back()) return invalid_argument(pose_csv + ":" + std::to_string(lineno) + ": time does not increase");
    times.push_back(v[1]);
    poses.push_back(p);
  }
  return Status::ok();
}

Status read_pose_bvh(const std::string& path, std::vector<double>& times, std::vector<Eigen::Matrix<double, 1, 6>>& poses,
                     const BvhHeadOptions& o, std::string* used) {
  auto f = read_bvh(path);
  if (!f) return f.status();
  if (f->values.rows() < 2) return invalid_argument(path + ": needs at least 2 frames");
  auto h = head_pose_from_bvh(*f, o);
  if (!h) return h.status();
  times = std::move(h->times);
  poses = std::move(h->poses);
  if (used != nullptr)
    *used = h->torso.empty() ? "head '" + h->head + "' (the root)" : "head '" + h->head + "' relative to '" + h->torso + "'";
  if (used != nullptr) *used += "; forward " + h->forward + "; units " + h->units;
  return Status::ok();
}

Result<LoadedClip> load_motion_clip(const std::string& audio_path, const std::string& pose_csv, const BvhHeadOptions& bvh_options) {
  LoadedClip l;
  const auto slash = audio_path.find_last_of('/');
  l.clip.name = audio_path.substr(slash == std::string::npos ? 0 : slash + 1);
  if (const auto dot = l.clip.name.find_last_of('.'); dot != std::string::npos) l.clip.name.resize(dot);
  SF_INFO info{};
  SNDFILE* f = sf_open(audio_path.c_str(), SFM_READ, &info);
  if (f == nullptr) return not_found(audio_path + ": cannot read audio: " + sf_strerror(nullptr));
  std::vector<float> inter(static_cast<std::size_t>(info.frames * info.channels)), mono(static_cast<std::size_t>(info.frames));
  sf_readf_float(f, inter.data(), info.frames);
  sf_close(f);
  for (sf_count_t i = 0; i < info.frames; ++i) {
    float s = 0;
    for (int c = 0; c < info.channels; ++c) s += inter[static_cast<std::size_t>(i * info.channels + c)];
    mono[static_cast<std::size_t>(i)] = s / static_cast<float>(info.channels);
  }
  auto analysed = pitch_of_utterance(mono.data(), mono.size(), info.samplerate);
  if (!analysed) return invalid_argument(audio_path + ": " + analysed.status().message());
  const std::vector<PitchFrame>& frames = *analysed;
  if (frames.size() < 10) return invalid_argument(audio_path + ": too short for pitch analysis");

  std::vector<double> times;
  std::vector<Eigen::Matrix<double, 1, 6>> poses;
  const bool bvh = pose_csv.size() >= 4 && pose_csv.substr(pose_csv.size() - 4) == ".bvh";
  if (Status st = bvh ? read_pose_bvh(pose_csv, times, poses, bvh_options, &l.pose_source) : read_pose_csv(pose_csv, times, poses); !st.is_ok()) return st;
  if (times.size() < 2) return invalid_argument(pose_csv + ": needs at least 2 poses");
  l.clip.f0.resize(frames.size());
  l.clip.pose.resize(static_cast<Eigen::Index>(frames.size()), 6);
  std::size_t k = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const double tt = frames[i].time;
    while (k + 2 < times.size() && times[k + 1] < tt) ++k;
    const double u = std::clamp((tt - times[k]) / std::max(1e-9, times[k + 1] - times[k]), 0.0, 1.0);
    l.clip.pose.row(static_cast<Eigen::Index>(i)) = poses[k] + u * (poses[k + 1] - poses[k]);
    l.clip.f0[i] = frames[i].f0;
    l.intensity.push_back(frames[i].intensity);
  }
  return l;
}

}  // namespace moodflow::headmotion
