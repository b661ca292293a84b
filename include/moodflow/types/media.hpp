// Media packet types that cross capabilities: video frames and audio blocks. Plain structs (std types
// only); nodes that use OpenCV wrap a frame's pixels without copying (nodes/common/frame_mat.hpp).
// Timestamps are the packets' own (µs of media time); these fields describe the content.
#pragma once

#include <cstdint>
#include <vector>

#include "moodflow/packet.hpp"

namespace moodflow {

enum class PixelFormat : std::uint8_t { kBgr8 = 0, kRgb8 = 1, kGray8 = 2 };

inline int channels_of(PixelFormat f) noexcept { return f == PixelFormat::kGray8 ? 1 : 3; }

struct VideoFrame {
  int width = 0;
  int height = 0;
  int stride = 0;  // bytes per row
  PixelFormat format = PixelFormat::kBgr8;
  std::vector<std::uint8_t> pixels;  // height × stride bytes
  std::int64_t index = 0;            // frame number in its source (0, 1, 2, ...)
  std::int64_t capture_ns = 0;       // devices: CLOCK_MONOTONIC capture time (driver timestamp); files: 0
  std::uint32_t dropped_before = 0;  // devices: frames lost just before this one (sequence-number gap)
};

// Audio as float samples in [-1, 1], interleaved when channels > 1. The packet timestamp is
// first_sample / sample_rate (+ the stream's start), so blocks are stamped by sample count.
struct AudioBlock {
  int sample_rate = 0;
  int channels = 1;
  std::int64_t first_sample = 0;  // index of the block's first sample frame in its stream
  std::vector<float> samples;     // channels × frames()
  std::int64_t capture_ns = 0;    // devices: CLOCK_MONOTONIC time of the first sample; files: 0
  std::uint32_t overflows = 0;    // devices: input overflows reported just before this block
  std::int64_t frames() const noexcept {
    return channels > 0 ? static_cast<std::int64_t>(samples.size()) / channels : 0;
  }
};

}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::VideoFrame, "VideoFrame");
MOODFLOW_PACKET_TYPE(moodflow::AudioBlock, "AudioBlock");
