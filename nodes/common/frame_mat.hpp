// VideoFrame <-> cv::Mat without copying where possible. For node files that use OpenCV (include it
// only in .cpp files: OpenCV headers are heavy). Not thread-safe per frame; frames are immutable once
// emitted, so as_mat() of an emitted frame must only be read.
#pragma once

#include <cstring>
#include <opencv2/core.hpp>

#include "moodflow/types/media.hpp"

namespace moodflow {

// A cv::Mat header over the frame's pixels (no copy).
inline cv::Mat as_mat(const VideoFrame& f) {
  const int type = f.format == PixelFormat::kGray8 ? CV_8UC1 : CV_8UC3;
  return cv::Mat(f.height, f.width, type, const_cast<std::uint8_t*>(f.pixels.data()), static_cast<std::size_t>(f.stride));
}

// Copies `m` (CV_8UC3 or CV_8UC1) into `f`, reusing f's buffer when it is large enough.
inline void assign(VideoFrame& f, const cv::Mat& m, PixelFormat format) {
  f.width = m.cols;
  f.height = m.rows;
  f.format = format;
  f.stride = m.cols * static_cast<int>(m.elemSize());
  f.pixels.resize(static_cast<std::size_t>(f.stride) * static_cast<std::size_t>(f.height));
  if (m.isContinuous() && static_cast<int>(m.step) == f.stride) {
    std::memcpy(f.pixels.data(), m.data, f.pixels.size());
  } else {
    for (int y = 0; y < m.rows; ++y) std::memcpy(f.pixels.data() + static_cast<std::size_t>(y) * f.stride, m.ptr(y), static_cast<std::size_t>(f.stride));
  }
}

}  // namespace moodflow
