// Landmark files from other trackers: OpenFace 2.x CSV (`frame, face_id, timestamp, confidence, success,
// ..., x_0..x_67, y_0..y_67, ...`) and face-api style CSV (`frame,score,x0,y0,...,x67,y67,...`), detected
// from the header. Every value is checked: a row with a non-finite or missing coordinate is an error
// naming file:line (never silent garbage downstream). Engine-free.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "moodflow/status.hpp"

namespace moodflow::face {

struct LandmarkRow {
  std::int64_t frame = 0;
  double timestamp_s = -1;  // from the file (OpenFace); -1 when the format has none (face-api)
  bool success = false;
  float confidence = 0;
  std::array<float, 136> points{};  // x0, y0, ..., x67, y67
};

enum class LandmarkFormat { kOpenFace, kFaceApi };

struct LandmarkFile {
  LandmarkFormat format = LandmarkFormat::kFaceApi;
  std::vector<LandmarkRow> rows;
};

Result<LandmarkFile> read_landmark_csv(const std::string& path);

}  // namespace moodflow::face
