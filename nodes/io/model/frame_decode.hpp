// Camera buffers to BGR frames: MJPEG through libjpeg-turbo, YUYV (packed 4:2:2, BT.601 limited range,
// as UVC cameras send it) through OpenCV. Both write into the frame's existing pixel buffer, so once a
// frame has been sized, decoding allocates nothing. An MjpegDecoder is used by one thread at a time.
#pragma once

#include <cstddef>
#include <cstdint>

#include "moodflow/status.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow::io {

// One libjpeg-turbo decompressor, kept across frames (creating one per frame would allocate).
class MjpegDecoder {
 public:
  MjpegDecoder();
  ~MjpegDecoder();
  MjpegDecoder(const MjpegDecoder&) = delete;
  MjpegDecoder& operator=(const MjpegDecoder&) = delete;

  // Decodes one JPEG image, e.g. a V4L2 MJPEG buffer (whose Huffman tables are often absent: the
  // standard tables apply), into `out` as 8-bit BGR (stride = 3 × width). Missing or corrupt data is
  // kDataLoss: "truncated MJPEG frame (N bytes): Premature end of JPEG file". Harmless libjpeg warnings
  // (e.g. extraneous bytes before a marker, which some webcams produce) decode and count in warnings().
  // On error `out` keeps its buffer but its contents are unspecified, and the decompressor is recreated
  // (allocates; errors are not the steady state), so that one bad frame cannot spoil the next ones.
  Status decode(const std::uint8_t* data, std::size_t size, VideoFrame& out);

  std::uint64_t warnings() const noexcept { return warnings_; }

 private:
  void* reset();  // a fresh decompressor (allocates); nullptr when libjpeg-turbo cannot make one
  Status decode_with(void* handle, const std::uint8_t* data, std::size_t size, VideoFrame& out);

  void* handle_ = nullptr;  // tjhandle (turbojpeg.h stays inside the .cpp)
  std::uint64_t warnings_ = 0;
  bool loaded_tables_ = false;  // the decompressor holds Huffman tables from an earlier image
};

// Converts a YUYV buffer (Y0 U Y1 V per two pixels; BT.601 limited range) of width × height with
// `bytes_per_line` bytes per row (0: 2 × width) into `out` as 8-bit BGR. A buffer shorter than
// bytes_per_line × height is kDataLoss naming both sizes; a bad geometry (odd width, zero size, a row
// shorter than 2 × width) is kInvalidArgument. Longer buffers are accepted (drivers pad sizeimage).
Status yuyv_to_bgr(const std::uint8_t* data, std::size_t size, int width, int height, int bytes_per_line,
                   VideoFrame& out);

}  // namespace moodflow::io
