// V4L2 capture through ioctl + mmap streaming (see v4l2_device.hpp), and moodflow::io::list_cameras().
// Every system call goes through V4l2Sys (tests script a fake camera), every ioctl through xioctl()
// (retried on EINTR); errors name the device path and the errno text. read_frame() allocates nothing.
#include "io/model/v4l2_device.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <numeric>
#include <system_error>

#include "io/model/devices.hpp"
#include "moodflow/clock.hpp"

namespace moodflow::io {

namespace {

// Enumeration ends at the driver's EINVAL; this bound only guards against a driver that never says so.
constexpr std::uint32_t kMaxEnum = 1024;

int xioctl(V4l2Sys& sys, int fd, unsigned long request, void* arg) noexcept {
  int r;
  do {
    r = sys.ioctl(fd, request, arg);
  } while (r == -1 && errno == EINTR);
  return r;
}

// strerror() is not thread-safe; the category's message is.
std::string errno_text(int err) { return std::generic_category().message(err); }

std::string c_string(const unsigned char* s, std::size_t n) {
  const auto* c = reinterpret_cast<const char*>(s);
  return std::string(c, strnlen(c, n));
}

std::string no_such_device(const std::string& path) {
  return fmt::format("{}: no such device (is a camera plugged in? `moodflow devices` lists cameras)", path);
}

std::string format_fps(double fps) {
  std::string s = fmt::format("{:.2f}", fps);  // 30, 29.97, 7.5
  while (s.back() == '0') s.pop_back();
  if (s.back() == '.') s.pop_back();
  return s;
}

// fps → a frame interval the driver can round to its nearest: 1/30, 1001/30000 for 29.97, 2/15 for 7.5.
v4l2_fract frame_interval(double fps) {
  if (std::abs(fps - std::round(fps)) < 1e-9) return {1, static_cast<std::uint32_t>(std::llround(fps))};
  const double ntsc = fps * 1.001;
  if (std::abs(ntsc - std::round(ntsc)) < 1e-3) return {1001, static_cast<std::uint32_t>(std::llround(ntsc)) * 1000};
  const std::uint32_t num = 1000, den = static_cast<std::uint32_t>(std::llround(fps * 1000.0));
  const std::uint32_t g = std::gcd(num, den);
  return {num / g, den / g};
}

double fps_of(const v4l2_fract& interval) {
  return interval.numerator == 0 ? 0.0 : static_cast<double>(interval.denominator) / interval.numerator;
}

std::vector<std::uint32_t> capture_fourccs(V4l2Sys& sys, int fd) {
  std::vector<std::uint32_t> out;
  for (std::uint32_t i = 0; i < kMaxEnum; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(sys, fd, VIDIOC_ENUM_FMT, &d) != 0) break;
    out.push_back(d.pixelformat);
  }
  return out;
}

void enumerate_rates(V4l2Sys& sys, int fd, std::uint32_t fourcc, std::uint32_t w, std::uint32_t h,
                     V4l2FrameSize& size) {
  for (std::uint32_t i = 0; i < kMaxEnum; ++i) {
    v4l2_frmivalenum v{};
    v.index = i;
    v.pixel_format = fourcc;
    v.width = w;
    v.height = h;
    if (xioctl(sys, fd, VIDIOC_ENUM_FRAMEINTERVALS, &v) != 0) break;
    if (v.type == V4L2_FRMIVAL_TYPE_DISCRETE) {
      const double f = fps_of(v.discrete);
      if (f > 0) size.fps.push_back(f);
    } else {                                  // stepwise or continuous: one entry describes the whole range
      size.min_fps = fps_of(v.stepwise.max);  // the longest interval is the lowest rate
      size.max_fps = fps_of(v.stepwise.min);
      break;
    }
  }
  std::sort(size.fps.begin(), size.fps.end(), std::greater<>());
  size.fps.erase(std::unique(size.fps.begin(), size.fps.end()), size.fps.end());
}

std::string offered_list(const std::vector<std::uint32_t>& fourccs) {
  std::string s;
  for (auto f : fourccs) s += (s.empty() ? "" : ", ") + fourcc_to_string(f);
  return s.empty() ? "none listed" : s;
}

V4l2Sys* g_default_sys = nullptr;

}  // namespace

int V4l2Sys::stat_mode(const char* path, unsigned* mode) {
  struct stat st {};
  if (::stat(path, &st) != 0) return -1;
  *mode = st.st_mode;
  return 0;
}
int V4l2Sys::open(const char* path, int flags) { return ::open(path, flags); }
int V4l2Sys::close(int fd) { return ::close(fd); }
int V4l2Sys::ioctl(int fd, unsigned long request, void* arg) { return ::ioctl(fd, request, arg); }
void* V4l2Sys::mmap(std::size_t length, int fd, std::int64_t offset) {
  void* p = ::mmap(nullptr, length, PROT_READ | PROT_WRITE, MAP_SHARED, fd, static_cast<off_t>(offset));
  return p == MAP_FAILED ? nullptr : p;
}
int V4l2Sys::munmap(void* addr, std::size_t length) { return ::munmap(addr, length); }
int V4l2Sys::poll(int fd, int timeout_ms, short* revents) {
  pollfd p{fd, POLLIN, 0};
  const int r = ::poll(&p, 1, timeout_ms);
  *revents = p.revents;
  return r;
}
V4l2Sys& V4l2Sys::real() {
  static V4l2Sys sys;
  return sys;
}
V4l2Sys& V4l2Sys::current() { return g_default_sys != nullptr ? *g_default_sys : real(); }
void V4l2Sys::set_default(V4l2Sys* sys) noexcept { g_default_sys = sys; }

std::string fourcc_to_string(std::uint32_t fourcc) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xFF);
    s[static_cast<std::size_t>(i)] = (c >= 0x20 && c < 0x7F) ? c : '?';
  }
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

bool decodable(std::uint32_t fourcc) noexcept {
  return fourcc == kFourccMjpeg || fourcc == kFourccJpeg || fourcc == kFourccYuyv;
}

std::int64_t capture_time_ns(std::uint32_t flags, std::int64_t tv_sec, std::int64_t tv_usec, std::int64_t dequeue_ns,
                             bool* from_driver) noexcept {
  const bool monotonic = (flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
  const std::int64_t t = tv_sec * 1'000'000'000 + tv_usec * 1'000;
  // A zero stamp, or one after the buffer was dequeued, is not a capture time on this clock.
  const bool usable = monotonic && t > 0 && t <= dequeue_ns;
  if (from_driver != nullptr) *from_driver = usable;
  return usable ? t : dequeue_ns;
}

std::string V4l2Format::describe() const {
  return fmt::format("{} {}x{}{}, {} buffers", fourcc_to_string(fourcc), width, height,
                     fps > 0 ? fmt::format(" @ {} fps", format_fps(fps)) : std::string(" (rate not reported)"),
                     buffers);
}

Result<std::unique_ptr<V4l2Device>> V4l2Device::open(const std::string& path, V4l2Sys& sys) {
  unsigned mode = 0;
  if (sys.stat_mode(path.c_str(), &mode) != 0) {
    const int e = errno;
    if (e == ENOENT || e == ENOTDIR) return not_found(no_such_device(path));
    return unavailable(fmt::format("{}: cannot open: {}", path, errno_text(e)));
  }
  if (S_ISDIR(mode)) {
    return invalid_argument(
        fmt::format("{}: is a directory, not a V4L2 device (cameras are /dev/video0, /dev/video1, ...)", path));
  }
  if (!S_ISCHR(mode)) {
    return invalid_argument(
        fmt::format("{}: not a V4L2 device (not a character device; cameras are /dev/video0, /dev/video1, ...)", path));
  }
  const int fd = sys.open(path.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    switch (e) {
      case ENOENT:
      case ENODEV:
      case ENXIO:
        return not_found(no_such_device(path));
      case EACCES:
      case EPERM:
        return unavailable(
            fmt::format("{}: permission denied (is your user in the 'video' group? "
                        "`sudo usermod -aG video $USER`, then log in again)",
                        path));
      case EBUSY:
        return unavailable(fmt::format("{}: device busy (is another program using the camera?)", path));
      default:
        return unavailable(fmt::format("{}: cannot open: {}", path, errno_text(e)));
    }
  }
  v4l2_capability cap{};
  if (xioctl(sys, fd, VIDIOC_QUERYCAP, &cap) != 0) {
    const int e = errno;
    sys.close(fd);
    if (e == ENODEV || e == ENXIO) return not_found(no_such_device(path));
    if (e == ENOTTY || e == EINVAL) {
      return invalid_argument(fmt::format("{}: not a V4L2 device (VIDIOC_QUERYCAP: {})", path, errno_text(e)));
    }
    return unavailable(fmt::format("{}: VIDIOC_QUERYCAP failed: {}", path, errno_text(e)));
  }
  V4l2DeviceInfo info;
  info.path = path;
  info.card = c_string(cap.card, sizeof cap.card);
  info.driver = c_string(cap.driver, sizeof cap.driver);
  info.bus = c_string(cap.bus_info, sizeof cap.bus_info);
  info.capabilities = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  const std::uint32_t caps = info.capabilities;
  const std::string who = fmt::format("{}: '{}' ({})", path, info.card, info.driver);
  if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0) {
    sys.close(fd);
    if ((caps & V4L2_CAP_VIDEO_CAPTURE_MPLANE) != 0) {
      return invalid_argument(who +
                              " is a multi-planar capture device; only single-planar capture (webcams) is supported");
    }
    if ((caps & V4L2_CAP_META_CAPTURE) != 0) {
      return invalid_argument(who +
                              " is a metadata node, not a video-capture device (UVC cameras have two "
                              "/dev/video nodes; `moodflow devices` lists the capture one)");
    }
    return invalid_argument(who + " is not a video-capture device");
  }
  if ((caps & V4L2_CAP_STREAMING) == 0) {
    sys.close(fd);
    return invalid_argument(who + " does not support streaming I/O (mmap), which moodflow needs");
  }
  return std::unique_ptr<V4l2Device>(new V4l2Device(sys, fd, std::move(info)));
}

V4l2Device::~V4l2Device() {
  stop();
  if (fd_ >= 0) sys_.close(fd_);
}

std::vector<V4l2FormatInfo> V4l2Device::formats() const {
  std::vector<V4l2FormatInfo> out;
  for (std::uint32_t i = 0; i < kMaxEnum; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(sys_, fd_, VIDIOC_ENUM_FMT, &d) != 0) break;
    V4l2FormatInfo f;
    f.fourcc = d.pixelformat;
    f.description = c_string(d.description, sizeof d.description);
    f.compressed = (d.flags & V4L2_FMT_FLAG_COMPRESSED) != 0;
    f.emulated = (d.flags & V4L2_FMT_FLAG_EMULATED) != 0;
    for (std::uint32_t k = 0; k < kMaxEnum; ++k) {
      v4l2_frmsizeenum s{};
      s.index = k;
      s.pixel_format = f.fourcc;
      if (xioctl(sys_, fd_, VIDIOC_ENUM_FRAMESIZES, &s) != 0) break;
      V4l2FrameSize size;
      if (s.type == V4L2_FRMSIZE_TYPE_DISCRETE) {
        size.width = static_cast<int>(s.discrete.width);
        size.height = static_cast<int>(s.discrete.height);
        enumerate_rates(sys_, fd_, f.fourcc, s.discrete.width, s.discrete.height, size);
        f.sizes.push_back(std::move(size));
      } else {  // one entry describes the whole range
        size.discrete = false;
        size.width = static_cast<int>(s.stepwise.min_width);
        size.height = static_cast<int>(s.stepwise.min_height);
        size.max_width = static_cast<int>(s.stepwise.max_width);
        size.max_height = static_cast<int>(s.stepwise.max_height);
        size.step_width = static_cast<int>(s.stepwise.step_width);
        size.step_height = static_cast<int>(s.stepwise.step_height);
        enumerate_rates(sys_, fd_, f.fourcc, s.stepwise.max_width, s.stepwise.max_height, size);
        f.sizes.push_back(std::move(size));
        break;
      }
    }
    out.push_back(std::move(f));
  }
  return out;
}

Status V4l2Device::negotiate(const V4l2Config& config) {
  const std::vector<std::uint32_t> offered = capture_fourccs(sys_, fd_);
  const auto has = [&](std::uint32_t f) { return std::find(offered.begin(), offered.end(), f) != offered.end(); };
  std::vector<std::uint32_t> wanted;
  switch (config.format) {
    case CaptureFormat::kMjpeg: wanted = {kFourccMjpeg, kFourccJpeg}; break;
    case CaptureFormat::kYuyv: wanted = {kFourccYuyv}; break;
    case CaptureFormat::kAuto: wanted = {kFourccMjpeg, kFourccJpeg, kFourccYuyv}; break;  // MJPEG: more frames per USB bandwidth
  }
  std::uint32_t want = 0;
  for (auto f : wanted) {
    if (has(f)) {
      want = f;
      break;
    }
  }
  if (want == 0 && !offered.empty()) {
    return invalid_argument(
        fmt::format("{}: '{}' offers {} but not {} (moodflow decodes MJPG and YUYV; "
                    "`moodflow devices` lists each format's sizes)",
                    path(), info_.card, offered_list(offered),
                    config.format == CaptureFormat::kAuto ? std::string("MJPG or YUYV") : fourcc_to_string(wanted[0])));
  }
  if (want == 0) want = wanted[0];  // the driver enumerates nothing: ask, and see what it says

  v4l2_format vf{};
  vf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(sys_, fd_, VIDIOC_G_FMT, &vf) != 0) {
    return unavailable(fmt::format("{}: VIDIOC_G_FMT failed: {}", path(), errno_text(errno)));
  }
  vf.fmt.pix.pixelformat = want;
  if (config.width > 0 && config.height > 0) {
    vf.fmt.pix.width = static_cast<std::uint32_t>(config.width);
    vf.fmt.pix.height = static_cast<std::uint32_t>(config.height);
  }
  vf.fmt.pix.field = V4L2_FIELD_ANY;
  vf.fmt.pix.bytesperline = 0;  // let the driver choose
  vf.fmt.pix.sizeimage = 0;
  if (xioctl(sys_, fd_, VIDIOC_S_FMT, &vf) != 0) {
    const int e = errno;
    return unavailable(fmt::format("{}: VIDIOC_S_FMT {} {}x{} failed: {}{}", path(), fourcc_to_string(want),
                                   vf.fmt.pix.width, vf.fmt.pix.height, errno_text(e),
                                   e == EBUSY ? " (is another program streaming from the camera?)" : ""));
  }
  if (vf.fmt.pix.pixelformat != want) {
    return invalid_argument(fmt::format("{}: asked for {}, the driver chose {} instead", path(), fourcc_to_string(want),
                                        fourcc_to_string(vf.fmt.pix.pixelformat)));
  }
  format_ = V4l2Format{};
  format_.fourcc = vf.fmt.pix.pixelformat;
  format_.width = static_cast<int>(vf.fmt.pix.width);
  format_.height = static_cast<int>(vf.fmt.pix.height);
  format_.bytes_per_line = static_cast<int>(vf.fmt.pix.bytesperline);
  format_.size_image = vf.fmt.pix.sizeimage;
  if (format_.width <= 0 || format_.height <= 0) {
    return invalid_argument(
        fmt::format("{}: the driver chose an empty frame size {}x{}", path(), format_.width, format_.height));
  }

  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(sys_, fd_, VIDIOC_G_PARM, &parm) == 0) {
    if (config.fps > 0 && (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME) != 0) {
      parm.parm.capture.timeperframe = frame_interval(config.fps);
      if (xioctl(sys_, fd_, VIDIOC_S_PARM, &parm) != 0) {
        return unavailable(
            fmt::format("{}: VIDIOC_S_PARM {} fps failed: {}", path(), format_fps(config.fps), errno_text(errno)));
      }
    }
    format_.fps = fps_of(parm.parm.capture.timeperframe);  // S_PARM writes back what the driver chose
  }
  return Status::ok();
}

Status V4l2Device::map_buffers(int count) {
  v4l2_requestbuffers req{};
  req.count = static_cast<std::uint32_t>(std::max(count, 2));
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (xioctl(sys_, fd_, VIDIOC_REQBUFS, &req) != 0) {
    const int e = errno;
    if (e == EINVAL)
      return invalid_argument(
          fmt::format("{}: does not support mmap streaming (VIDIOC_REQBUFS: {})", path(), errno_text(e)));
    return unavailable(fmt::format("{}: VIDIOC_REQBUFS {} failed: {}{}", path(), req.count, errno_text(e),
                                   e == EBUSY ? " (is another program streaming from the camera?)" : ""));
  }
  if (req.count < 2) {
    return unavailable(
        fmt::format("{}: the driver granted {} buffer(s); streaming needs at least 2", path(), req.count));
  }
  buffers_.assign(req.count, Buffer{});
  for (std::uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (xioctl(sys_, fd_, VIDIOC_QUERYBUF, &b) != 0) {
      return unavailable(fmt::format("{}: VIDIOC_QUERYBUF {} failed: {}", path(), i, errno_text(errno)));
    }
    void* p = sys_.mmap(b.length, fd_, b.m.offset);
    if (p == nullptr) {
      return unavailable(
          fmt::format("{}: mmap of buffer {} ({} bytes) failed: {}", path(), i, b.length, errno_text(errno)));
    }
    buffers_[i] = Buffer{p, b.length};
  }
  for (std::uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (xioctl(sys_, fd_, VIDIOC_QBUF, &b) != 0) {
      return unavailable(fmt::format("{}: VIDIOC_QBUF {} failed: {}", path(), i, errno_text(errno)));
    }
  }
  format_.buffers = static_cast<int>(req.count);
  return Status::ok();
}

Status V4l2Device::start(const V4l2Config& config) {
  stop();
  Status st = negotiate(config);
  if (st) st = map_buffers(config.buffers);
  if (st) {
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(sys_, fd_, VIDIOC_STREAMON, &type) != 0) {
      const int e = errno;
      st = unavailable(fmt::format("{}: VIDIOC_STREAMON ({}) failed: {}{}", path(), format_.describe(), errno_text(e),
                                   e == ENOSPC ? " (not enough USB bandwidth: another camera on the same controller? "
                                                 "try MJPEG, a smaller size or a lower rate)"
                                               : ""));
    }
  }
  if (!st) {
    stop();
    return st;
  }
  streaming_ = true;
  stream_start_ns_ = monotonic_now_ns();
  last_capture_ns_ = 0;
  frames_ = 0;
  held_ = -1;
  seq_.reset();
  return Status::ok();
}

void V4l2Device::stop() noexcept {
  if (fd_ < 0) return;
  if (streaming_) {
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    (void)xioctl(sys_, fd_, VIDIOC_STREAMOFF, &type);  // fails harmlessly on a device that has gone away
    streaming_ = false;
  }
  held_ = -1;
  if (buffers_.empty()) return;
  for (const Buffer& b : buffers_) {
    if (b.start != nullptr) sys_.munmap(b.start, b.length);
  }
  buffers_.clear();
  v4l2_requestbuffers req{};  // count 0: free the driver's buffers (they must be unmapped first)
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  (void)xioctl(sys_, fd_, VIDIOC_REQBUFS, &req);
}

Status V4l2Device::stream_error(const char* what, int err) const {
  const double secs = static_cast<double>(monotonic_now_ns() - stream_start_ns_) * 1e-9;
  if (err == ENODEV || err == ENXIO) {
    return unavailable(
        fmt::format("{}: the camera went away (unplugged?) {:.3f} s into streaming, after {} frames ({}: {})", path(),
                    secs, frames_, what, errno_text(err)));
  }
  return unavailable(fmt::format("{}: capture failed {:.3f} s into streaming, after {} frames ({}: {})", path(), secs,
                                 frames_, what, errno_text(err)));
}

Status V4l2Device::read_frame(int timeout_ms, V4l2Capture& out) {
  out = V4l2Capture{};
  if (!streaming_) return internal_error(fmt::format("{}: read_frame() while not streaming", path()));
  if (held_ >= 0) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = static_cast<std::uint32_t>(held_);
    if (xioctl(sys_, fd_, VIDIOC_QBUF, &b) != 0) return stream_error("VIDIOC_QBUF", errno);
    held_ = -1;
  }
  short revents = 0;
  const int r = sys_.poll(fd_, timeout_ms, &revents);
  if (r < 0) return errno == EINTR ? Status::ok() : stream_error("poll", errno);
  if (r == 0) return Status::ok();
  const bool poll_error = (revents & (POLLERR | POLLHUP | POLLNVAL)) != 0;
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  if (xioctl(sys_, fd_, VIDIOC_DQBUF, &b) != 0) {
    const int e = errno;
    if (e == EAGAIN && !poll_error) return Status::ok();  // woken without a filled buffer
    if (e == EAGAIN) return stream_error("poll", (revents & POLLHUP) != 0 ? ENODEV : EIO);
    return stream_error("VIDIOC_DQBUF", e);
  }
  if (b.index >= buffers_.size()) {
    return internal_error(fmt::format("{}: VIDIOC_DQBUF returned buffer {} of {}", path(), b.index, buffers_.size()));
  }
  held_ = static_cast<int>(b.index);
  const Buffer& buf = buffers_[b.index];
  out.data = static_cast<const std::uint8_t*>(buf.start);
  out.size = std::min<std::size_t>(b.bytesused, buf.length);
  out.capture_ns =
      capture_time_ns(b.flags, b.timestamp.tv_sec, b.timestamp.tv_usec, monotonic_now_ns(), &out.driver_timestamp);
  out.sequence = b.sequence;
  out.dropped_before = seq_.next(b.sequence);
  out.corrupt = (b.flags & V4L2_BUF_FLAG_ERROR) != 0;
  ++frames_;
  last_capture_ns_ = out.capture_ns;
  return Status::ok();
}

namespace {

std::string describe_size(const V4l2FrameSize& s) {
  std::string line = s.discrete ? fmt::format("{}x{}", s.width, s.height)
                                : fmt::format("{}x{} .. {}x{} (step {}x{})", s.width, s.height, s.max_width,
                                              s.max_height, s.step_width, s.step_height);
  if (!s.fps.empty()) {
    std::string rates;
    for (double f : s.fps) rates += (rates.empty() ? "" : ", ") + format_fps(f);
    line += fmt::format(" @ {} fps", rates);
  } else if (s.max_fps > 0) {
    line += fmt::format(" @ {} .. {} fps", format_fps(s.min_fps), format_fps(s.max_fps));
  }
  return line;
}

int video_number(const std::string& name) {  // "video12" → 12, -1 when not /dev/videoN
  if (name.rfind("video", 0) != 0 || name.size() == 5) return -1;
  int n = 0;
  for (std::size_t i = 5; i < name.size(); ++i) {
    if (name[i] < '0' || name[i] > '9') return -1;
    n = n * 10 + (name[i] - '0');
  }
  return n;
}

}  // namespace

std::string describe_camera(const V4l2Device& device) {
  const V4l2DeviceInfo& info = device.info();
  std::string out = fmt::format("{}: {} (driver {}, bus {})\n", info.path, info.card, info.driver, info.bus);
  const auto formats = device.formats();
  if (formats.empty()) out += "  no capture formats listed by the driver\n";
  for (const auto& f : formats) {
    out +=
        fmt::format("  {} ({}{}){}\n", fourcc_to_string(f.fourcc), f.description,
                    f.emulated ? ", emulated by libv4l" : "", decodable(f.fourcc) ? "" : " - not decoded by moodflow");
    for (const auto& sz : f.sizes) out += "    " + describe_size(sz) + "\n";
  }
  return out;
}

std::string list_cameras() {
  std::vector<std::pair<int, std::string>> nodes;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev", ec)) {
    const int n = video_number(e.path().filename().string());
    if (n >= 0) nodes.emplace_back(n, e.path().string());
  }
  if (nodes.empty()) return "no V4L2 cameras found (/dev/video* absent)\n";
  std::sort(nodes.begin(), nodes.end());
  std::string out;
  int cameras = 0;
  for (const auto& [n, path] : nodes) {
    auto dev = V4l2Device::open(path);
    if (!dev) {
      out += dev.status().message() + "\n";
      continue;
    }
    ++cameras;
    out += describe_camera(**dev);
  }
  if (cameras == 0) {
    out += fmt::format("no V4L2 cameras found ({} /dev/video* node{}, none a usable video-capture device)\n",
                       nodes.size(), nodes.size() == 1 ? "" : "s");
  }
  return out;
}

}  // namespace moodflow::io
