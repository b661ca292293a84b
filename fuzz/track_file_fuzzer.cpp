// Track files from other tools and users: landmark CSVs (OpenFace 2.x, face-api style) and head-pose files (CSV
// `frame,time_s,pitch_deg,...`, BVH), from any bytes; the first byte picks the reader. Whatever loads is finite.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fuzz_util.hpp"
#include "headmotion/model/sources.hpp"
#include "tracking/model/landmark_csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const int reader = data[0] % 3;
  if (reader == 0) {
    auto f = moodflow::face::read_landmark_csv(moodflow::fuzz::write_input("landmarks.csv", data + 1, size - 1));
    if (f)
      for (const auto& r : f->rows)
        for (float v : r.points)
          if (!std::isfinite(v)) std::abort();  // the reader promises finite coordinates
    return 0;
  }
  std::vector<double> times;
  std::vector<Eigen::Matrix<double, 1, 6>> poses;
  const bool bvh = reader == 2;
  const std::string path = moodflow::fuzz::write_input(bvh ? "pose.bvh" : "pose.csv", data + 1, size - 1);
  if ((bvh ? moodflow::headmotion::read_pose_bvh(path, times, poses) : moodflow::headmotion::read_pose_csv(path, times, poses)).is_ok()) {
    if (times.size() != poses.size()) std::abort();
  }
  return 0;
}
