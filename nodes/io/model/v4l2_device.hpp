// A V4L2 video-capture device driven directly: capability check, format/size/rate negotiation, mmap
// streaming (REQBUFS/QUERYBUF/QBUF, STREAMON, poll + DQBUF), driver timestamps and dropped-frame counts
// from sequence numbers, and enumeration for listing. Engine-free. One V4l2Device is used by one thread
// at a time; start() allocates and maps, read_frame() allocates nothing; the destructor releases all.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "moodflow/status.hpp"

namespace moodflow::io {

constexpr std::uint32_t make_fourcc(char a, char b, char c, char d) noexcept {
  return static_cast<std::uint32_t>(static_cast<unsigned char>(a)) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(b)) << 8) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(c)) << 16) |
         (static_cast<std::uint32_t>(static_cast<unsigned char>(d)) << 24);
}
inline constexpr std::uint32_t kFourccMjpeg = make_fourcc('M', 'J', 'P', 'G');
inline constexpr std::uint32_t kFourccJpeg = make_fourcc('J', 'P', 'E', 'G');  // some cameras call MJPEG this
inline constexpr std::uint32_t kFourccYuyv = make_fourcc('Y', 'U', 'Y', 'V');

// "MJPG"; non-printable bytes as '?'.
std::string fourcc_to_string(std::uint32_t fourcc);
// Whether moodflow decodes this pixel format (MJPG/JPEG, YUYV).
bool decodable(std::uint32_t fourcc) noexcept;

// Frames lost between two consecutive dequeued buffers with sequence numbers `previous` and `current`
// (modulo 2^32, so 0xFFFFFFFF → 0 is no loss). A repeated number (drivers that do not count) and a
// backwards jump of up to 2^31 (a counter restart) are taken as no loss rather than billions.
constexpr std::uint32_t sequence_gap(std::uint32_t previous, std::uint32_t current) noexcept {
  const std::uint32_t d = current - previous;
  return (d == 0 || d > 0x80000000u) ? 0 : d - 1;
}

// Dropped-frame accounting over a stream: the first frame has lost nothing before it.
class SequenceTracker {
 public:
  // Frames lost just before the frame with sequence number `seq`; adds them to total().
  std::uint32_t next(std::uint32_t seq) noexcept {
    const std::uint32_t gap = started_ ? sequence_gap(last_, seq) : 0;
    started_ = true;
    last_ = seq;
    total_ += gap;
    return gap;
  }
  std::uint64_t total() const noexcept { return total_; }
  void reset() noexcept { *this = SequenceTracker{}; }

 private:
  bool started_ = false;
  std::uint32_t last_ = 0;
  std::uint64_t total_ = 0;
};

// A buffer's capture time on CLOCK_MONOTONIC in ns, from v4l2_buffer.flags and .timestamp: the driver's
// time when it says the timestamp is monotonic (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) and non-zero, else
// `dequeue_ns` (the time the buffer was dequeued, later than the capture by the queueing delay).
// `from_driver` says which.
std::int64_t capture_time_ns(std::uint32_t flags, std::int64_t tv_sec, std::int64_t tv_usec, std::int64_t dequeue_ns,
                             bool* from_driver = nullptr) noexcept;

// The pixel format to capture: MJPEG when offered, else YUYV (auto); or one of them.
enum class CaptureFormat { kAuto, kMjpeg, kYuyv };

// What to ask the driver for.
struct V4l2Config {
  CaptureFormat format = CaptureFormat::kAuto;
  int width = 640;              // 0: keep the driver's current size (both width and height)
  int height = 480;
  double fps = 30.0;  // 0: keep the driver's current rate
  int buffers = 4;    // mmap buffers to request (the driver may grant more or fewer, at least 2 are needed)
};

// What the driver chose.
struct V4l2Format {
  std::uint32_t fourcc = 0;
  int width = 0;
  int height = 0;
  int bytes_per_line = 0;
  std::uint32_t size_image = 0;
  double fps = 0.0;  // 0: the driver does not say
  int buffers = 0;
  std::string describe() const;  // "MJPG 640x480 @ 30 fps, 4 buffers"
};

// One dequeued frame. `data` stays valid (and the buffer stays with us) until the next read_frame(),
// stop() or the device's destruction; the driver does not write it meanwhile.
struct V4l2Capture {
  const std::uint8_t* data = nullptr;
  std::size_t size = 0;              // bytesused
  std::int64_t capture_ns = 0;       // CLOCK_MONOTONIC (see capture_time_ns)
  bool driver_timestamp = false;     // false: the dequeue time stood in for the capture time
  std::uint32_t sequence = 0;        // the driver's frame counter
  std::uint32_t dropped_before = 0;  // frames lost since the previous dequeued one (sequence gap)
  bool corrupt = false;              // the driver flagged the buffer (V4L2_BUF_FLAG_ERROR)
  explicit operator bool() const noexcept { return data != nullptr; }
};

// Enumeration, for `moodflow devices` and for choosing a format.
struct V4l2FrameSize {
  bool discrete = true;
  int width = 0, height = 0;          // discrete; the minimum for a range
  int max_width = 0, max_height = 0;  // ranges (stepwise/continuous)
  int step_width = 0, step_height = 0;
  std::vector<double> fps;              // discrete rates, highest first
  double min_fps = 0.0, max_fps = 0.0;  // a rate range (fps empty), 0 when unknown
};
struct V4l2FormatInfo {
  std::uint32_t fourcc = 0;
  std::string description;  // the driver's, e.g. "Motion-JPEG"
  bool compressed = false;
  bool emulated = false;  // converted in software by libv4l, not native
  std::vector<V4l2FrameSize> sizes;
};
struct V4l2DeviceInfo {
  std::string path, card, driver, bus;
  std::uint32_t capabilities = 0;  // the device node's (device_caps when reported)
};

// The system calls a V4l2Device makes. real() is the kernel; tests substitute a scripted fake camera (a
// machine without one can still run the streaming code). Failures return -1 (mmap: nullptr) with errno.
class V4l2Sys {
 public:
  virtual ~V4l2Sys() = default;
  virtual int stat_mode(const char* path, unsigned* mode);  // st_mode of `path`
  virtual int open(const char* path, int flags);
  virtual int close(int fd);
  virtual int ioctl(int fd, unsigned long request, void* arg);
  virtual void* mmap(std::size_t length, int fd, std::int64_t offset);  // shared, read/write
  virtual int munmap(void* addr, std::size_t length);
  virtual int poll(int fd, int timeout_ms, short* revents);  // POLLIN wait: > 0 ready, 0 timed out
  // The real system calls. set_default() swaps what open() uses when given no V4l2Sys (tests only: not
  // thread-safe against a concurrent open); nullptr restores the real ones.
  static V4l2Sys& real();
  static V4l2Sys& current();
  static void set_default(V4l2Sys* sys) noexcept;
};

class V4l2Device {
 public:
  // Opens `path` (non-blocking, close-on-exec) and checks that it is a V4L2 single-planar video-capture
  // device with streaming I/O. Errors name the path and the reason: kNotFound for a missing device
  // ("/dev/video0: no such device (is a camera plugged in? `moodflow devices` lists cameras)"),
  // kInvalidArgument for something that is not a capture device, kUnavailable for busy or forbidden.
  static Result<std::unique_ptr<V4l2Device>> open(const std::string& path, V4l2Sys& sys = V4l2Sys::current());
  ~V4l2Device();  // stop() and close
  V4l2Device(const V4l2Device&) = delete;
  V4l2Device& operator=(const V4l2Device&) = delete;

  const V4l2DeviceInfo& info() const noexcept { return info_; }
  const std::string& path() const noexcept { return info_.path; }
  // Every capture format with its frame sizes and rates (ENUM_FMT / ENUM_FRAMESIZES / ENUM_FRAMEINTERVALS).
  std::vector<V4l2FormatInfo> formats() const;

  // Negotiates format, size and rate (S_FMT, S_PARM; what the driver chose is in format()), requests and
  // maps the buffers, queues them and starts streaming. On error everything taken so far is released.
  Status start(const V4l2Config& config);
  const V4l2Format& format() const noexcept { return format_; }
  bool streaming() const noexcept { return streaming_; }

  // Gives back the previously returned buffer, then waits up to `timeout_ms` for the next frame. No frame
  // in time (or a signal) is ok with `out` empty. A device that goes away mid-stream (ENODEV, POLLERR)
  // is kUnavailable naming the device and how long it had been streaming. Allocates nothing.
  Status read_frame(int timeout_ms, V4l2Capture& out);

  // STREAMOFF, munmap, free the buffers (REQBUFS 0). Safe to call twice, and after errors.
  void stop() noexcept;

  std::uint64_t frames() const noexcept { return frames_; }        // dequeued since start()
  std::uint64_t dropped() const noexcept { return seq_.total(); }  // lost per sequence gaps

 private:
  struct Buffer {
    void* start = nullptr;
    std::size_t length = 0;
  };
  V4l2Device(V4l2Sys& sys, int fd, V4l2DeviceInfo info) : sys_(sys), fd_(fd), info_(std::move(info)) {}
  Status negotiate(const V4l2Config& config);
  Status map_buffers(int count);
  Status stream_error(const char* what, int err) const;

  V4l2Sys& sys_;
  int fd_ = -1;
  V4l2DeviceInfo info_;
  V4l2Format format_;
  std::vector<Buffer> buffers_;
  bool streaming_ = false;
  int held_ = -1;  // index of the buffer given out by the last read_frame(), -1 when none
  std::int64_t stream_start_ns_ = 0;
  std::int64_t last_capture_ns_ = 0;
  std::uint64_t frames_ = 0;
  SequenceTracker seq_;
};

// The text `moodflow devices` prints for one opened camera: card, driver, bus, then each format with its
// frame sizes and rates (allocates; enumerates through the device's ioctls).
std::string describe_camera(const V4l2Device& device);

}  // namespace moodflow::io
