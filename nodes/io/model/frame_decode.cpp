// MJPEG (libjpeg-turbo, TJPF_BGR) and YUYV (cv::cvtColor, COLOR_YUV2BGR_YUYV) decoding into reused
// VideoFrame buffers. No allocation once the frame is sized; errors allocate their message only.
#include "io/model/frame_decode.hpp"

#include <fmt/format.h>
#include <turbojpeg.h>

#include <cstring>
#include <opencv2/imgproc.hpp>
#include <string_view>

namespace moodflow::io {

namespace {

// Larger than any camera frame: a header claiming more is corrupt, not a frame to allocate for.
constexpr int kMaxSide = 16384;

void size_bgr(VideoFrame& out, int width, int height) {
  out.width = width;
  out.height = height;
  out.stride = width * 3;
  out.format = PixelFormat::kBgr8;
  out.pixels.resize(static_cast<std::size_t>(out.stride) * static_cast<std::size_t>(height));
}

// Whether a DHT segment comes before the start of scan (the header segments are walked, not the data).
bool has_huffman_tables(const std::uint8_t* data, std::size_t size) noexcept {
  std::size_t i = 2;  // after SOI
  while (i + 4 <= size) {
    if (data[i] != 0xFF) return false;  // not a marker: corrupt, libjpeg will say so
    const std::uint8_t marker = data[i + 1];
    if (marker == 0xFF) {  // fill byte
      ++i;
      continue;
    }
    if (marker == 0xC4) return true;
    if (marker == 0xDA || marker == 0xD9) return false;  // SOS / EOI: no tables before the data
    i += 2 + ((static_cast<std::size_t>(data[i + 2]) << 8) | data[i + 3]);
  }
  return false;
}

}  // namespace

MjpegDecoder::MjpegDecoder() : handle_(tjInitDecompress()) {}

MjpegDecoder::~MjpegDecoder() {
  if (handle_ != nullptr) tjDestroy(static_cast<tjhandle>(handle_));
}

Status MjpegDecoder::decode(const std::uint8_t* data, std::size_t size, VideoFrame& out) {
  auto* h = static_cast<tjhandle>(handle_);
  if (h == nullptr)
    return internal_error(fmt::format("libjpeg-turbo: cannot create a decompressor: {}", tjGetErrorStr2(nullptr)));
  if (data == nullptr || size < 4)
    return data_loss(fmt::format("truncated MJPEG frame ({} bytes): no JPEG data", size));
  if (data[0] != 0xFF || data[1] != 0xD8) {
    return data_loss(fmt::format("corrupt MJPEG frame ({} bytes): no JPEG start-of-image marker (starts {:02x} {:02x})",
                                 size, data[0], data[1]));
  }
  // libjpeg keeps Huffman tables across images, and uses the standard ones only where none were ever
  // loaded: a frame without tables after one with them would decode with the stale ones. Webcams send
  // no tables at all; on the rare switch, start from a fresh decompressor (allocates once).
  const bool has_tables = has_huffman_tables(data, size);
  if (!has_tables && loaded_tables_) {
    h = reset();
    if (h == nullptr)
      return internal_error(fmt::format("libjpeg-turbo: cannot create a decompressor: {}", tjGetErrorStr2(nullptr)));
  }
  loaded_tables_ = loaded_tables_ || has_tables;
  Status st = decode_with(h, data, size, out);
  // A frame that ends inside its header segments leaves the decompressor stuck mid-header (every later
  // frame then fails with "Bogus DQT index" and the like): after any error, start afresh.
  if (!st) reset();
  return st;
}

void* MjpegDecoder::reset() {
  if (handle_ != nullptr) tjDestroy(static_cast<tjhandle>(handle_));
  handle_ = tjInitDecompress();
  loaded_tables_ = false;
  return handle_;
}

Status MjpegDecoder::decode_with(void* handle, const std::uint8_t* data, std::size_t size, VideoFrame& out) {
  auto* h = static_cast<tjhandle>(handle);
  int width = 0, height = 0, subsamp = 0, colorspace = 0;
  if (tjDecompressHeader3(h, data, static_cast<unsigned long>(size), &width, &height, &subsamp, &colorspace) != 0) {
    return data_loss(fmt::format("corrupt or truncated MJPEG frame ({} bytes): {}", size, tjGetErrorStr2(h)));
  }
  if (width <= 0 || height <= 0) {  // the data ended before a frame header: libjpeg saw tables only
    return data_loss(fmt::format("corrupt or truncated MJPEG frame ({} bytes): no frame header (SOF marker)", size));
  }
  if (width > kMaxSide || height > kMaxSide) {
    return data_loss(fmt::format("corrupt MJPEG frame ({} bytes): implausible size {}x{}", size, width, height));
  }
  size_bgr(out, width, height);
  if (tjDecompress2(h, data, static_cast<unsigned long>(size), out.pixels.data(), width, out.stride, height, TJPF_BGR,
                    0) != 0) {
    const std::string_view why = tjGetErrorStr2(h);
    if (tjGetErrorCode(h) == TJERR_FATAL) {
      return data_loss(fmt::format("corrupt MJPEG frame ({} bytes, {}x{}): {}", size, width, height, why));
    }
    // A warning: the image was decoded as far as the data went. Running out of data (or of valid
    // entropy-coded data) leaves part of the frame grey, which downstream trackers must not see.
    if (why.find("Premature end") != std::string_view::npos) {
      return data_loss(fmt::format("truncated MJPEG frame ({} bytes, {}x{}): {}", size, width, height, why));
    }
    if (why.find("Corrupt JPEG data") != std::string_view::npos &&
        why.find("extraneous bytes") == std::string_view::npos) {
      return data_loss(fmt::format("corrupt MJPEG frame ({} bytes, {}x{}): {}", size, width, height, why));
    }
    ++warnings_;
  }
  return Status::ok();
}

Status yuyv_to_bgr(const std::uint8_t* data, std::size_t size, int width, int height, int bytes_per_line,
                   VideoFrame& out) {
  if (width <= 0 || height <= 0 || width > kMaxSide || height > kMaxSide) {
    return invalid_argument(fmt::format("YUYV frame size {}x{} is not usable", width, height));
  }
  if (width % 2 != 0) return invalid_argument(fmt::format("YUYV frame width {} is odd (pixels come in pairs)", width));
  if (bytes_per_line == 0) bytes_per_line = width * 2;
  if (bytes_per_line < width * 2) {
    return invalid_argument(
        fmt::format("YUYV rows of {} bytes are too short for width {} (need {})", bytes_per_line, width, width * 2));
  }
  const std::size_t need = static_cast<std::size_t>(bytes_per_line) * static_cast<std::size_t>(height);
  if (data == nullptr || size < need) {
    return data_loss(
        fmt::format("YUYV buffer of {} bytes is too short for {}x{} (needs {} = {} bytes per row x {} rows)", size,
                    width, height, need, bytes_per_line, height));
  }
  size_bgr(out, width, height);
  try {
    const cv::Mat src(height, width, CV_8UC2, const_cast<std::uint8_t*>(data),
                      static_cast<std::size_t>(bytes_per_line));
    cv::Mat dst(height, width, CV_8UC3, out.pixels.data(), static_cast<std::size_t>(out.stride));
    cv::cvtColor(src, dst, cv::COLOR_YUV2BGR_YUYV);  // dst has the right size and type: written in place
  } catch (const cv::Exception& e) {
    return internal_error(fmt::format("YUYV to BGR conversion failed: {}", e.what()));
  }
  return Status::ok();
}

}  // namespace moodflow::io
