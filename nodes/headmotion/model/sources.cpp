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

// BVH (Biovision hierarchy): the rotation channels of the joint named Head (else Neck), in degrees: Xrotation is
// pitch, Yrotation yaw, Zrotation roll; the root's position channels give the translation. Frame i is at
// i × Frame Time.
Status read_pose_bvh(const std::string& path, std::vector<double>& times, std::vector<Eigen::Matrix<double, 1, 6>>& poses) {
  std::ifstream in(path);
  if (!in) return not_found(path + ": cannot open");
  std::string tok;
  int channel = 0, lineno = 1;
  int head = -1, neck = -1, root_pos = -1;
  std::vector<std::string> head_order, neck_order, root_order;
  std::string joint;
  bool in_motion = false;
  std::string line;
  int frames = -1;
  double dt = 0;
  while (!in_motion && std::getline(in, line)) {
    std::stringstream ss(line);
    ss >> tok;
    if (tok == "ROOT" || tok == "JOINT") {
      ss >> joint;
    } else if (tok == "CHANNELS") {
      int n = 0;
      // A joint has at most 6 channels; a count beyond that is a broken file, not an allocation.
      if (!(ss >> n) || n < 0 || n > 6) return invalid_argument(path + ":" + std::to_string(lineno) + ": CHANNELS needs a count from 0 to 6");
      if (channel + n > 60000) return invalid_argument(path + ":" + std::to_string(lineno) + ": more than 60000 channels");
      std::vector<std::string> order(static_cast<std::size_t>(n));
      for (auto& o : order) ss >> o;
      std::string lower = joint;
      for (auto& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      if (root_pos < 0 && n == 6) root_pos = channel, root_order = order;
      if (head < 0 && lower.find("head") != std::string::npos) head = channel, head_order = order;
      if (neck < 0 && lower.find("neck") != std::string::npos) neck = channel, neck_order = order;
      channel += n;
    } else if (tok == "MOTION") {
      in_motion = true;
    }
    ++lineno;
  }
  if (!in_motion) return invalid_argument(path + ": no MOTION section (not a BVH file?)");
  if (head < 0) head = neck, head_order = neck_order;
  if (head < 0) return invalid_argument(path + ": no joint named Head or Neck");
  while (std::getline(in, line)) {
    ++lineno;
    if (line.rfind("Frames:", 0) == 0) frames = std::atoi(line.c_str() + 7);
    if (line.rfind("Frame Time:", 0) == 0) {
      dt = std::atof(line.c_str() + 11);
      break;
    }
  }
  if (frames < 2 || !(dt > 0)) return invalid_argument(path + ":" + std::to_string(lineno) + ": needs 'Frames:' ≥ 2 and a positive 'Frame Time:'");
  for (int f = 0; f < frames; ++f) {
    if (!std::getline(in, line)) return invalid_argument(path + ": " + std::to_string(frames) + " frames announced, " + std::to_string(f) + " present");
    ++lineno;
    std::stringstream ss(line);
    std::vector<double> v;
    double x;
    while (ss >> x) v.push_back(x);
    if (static_cast<int>(v.size()) < channel) return invalid_argument(path + ":" + std::to_string(lineno) + ": " + std::to_string(v.size()) + " values, the hierarchy has " + std::to_string(channel) + " channels");
    Eigen::Matrix<double, 1, 6> p = Eigen::Matrix<double, 1, 6>::Zero();
    for (std::size_t k = 0; k < head_order.size(); ++k) {
      const double a = v[static_cast<std::size_t>(head) + k];
      if (head_order[k] == "Xrotation") p[0] = a;
      if (head_order[k] == "Yrotation") p[1] = a;
      if (head_order[k] == "Zrotation") p[2] = a;
    }
    for (std::size_t k = 0; root_pos >= 0 && k < root_order.size(); ++k) {
      const double a = v[static_cast<std::size_t>(root_pos) + k];
      if (root_order[k] == "Xposition") p[3] = a;
      if (root_order[k] == "Yposition") p[4] = a;
      if (root_order[k] == "Zposition") p[5] = a;
    }
    if (!p.allFinite()) return invalid_argument(path + ":" + std::to_string(lineno) + ": non-finite value");
    times.push_back(f * dt);
    poses.push_back(p);
  }
  return Status::ok();
}

Result<LoadedClip> load_motion_clip(const std::string& audio_path, const std::string& pose_csv) {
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
  if (Status st = bvh ? read_pose_bvh(pose_csv, times, poses) : read_pose_csv(pose_csv, times, poses); !st.is_ok()) return st;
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
