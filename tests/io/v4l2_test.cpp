// v4l2_camera without a camera: the MJPEG/YUYV decoders on real camera-format buffers made from a GRID
// frame (tests/fixtures/v4l2, compared with ffmpeg's decode of the same bytes), the open/negotiation
// errors, listing, timestamps and dropped-frame accounting, and the streaming path (device class and
// node) against a scripted fake camera behind the V4l2Sys seam. Single-threaded; no real device used.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <linux/videodev2.h>
#include <poll.h>
#include <sys/stat.h>

#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <regex>
#include <thread>
#include <vector>

#include "common/data.hpp"
#include "io/model/devices.hpp"
#include "io/model/frame_decode.hpp"
#include "io/model/v4l2_device.hpp"
#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/testing/harness.hpp"

namespace moodflow {
namespace {

constexpr int kW = 180, kH = 144;  // the fixtures' frame size (GRID's 360x288, halved)

std::vector<std::uint8_t> read_fixture(const std::string& name) {
  const auto path = test::fixture("v4l2/" + name);
  std::ifstream in(path, std::ios::binary);
  EXPECT_TRUE(in) << "missing fixture " << path;
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

struct Diff {
  double mean = 1e9;
  int max = 1 << 30;
};
Diff compare(const VideoFrame& f, const std::vector<std::uint8_t>& ref) {
  EXPECT_EQ(f.pixels.size(), ref.size());
  if (f.pixels.size() != ref.size() || ref.empty()) return {};
  Diff d{0.0, 0};
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const int e = std::abs(static_cast<int>(f.pixels[i]) - static_cast<int>(ref[i]));
    d.mean += e;
    d.max = std::max(d.max, e);
  }
  d.mean /= static_cast<double>(ref.size());
  return d;
}

bool has_marker(const std::vector<std::uint8_t>& jpeg, std::uint8_t marker) {
  for (std::size_t i = 0; i + 1 < jpeg.size(); ++i) {
    if (jpeg[i] == 0xFF && jpeg[i + 1] == marker) return true;
  }
  return false;
}

// ---- decoders on real buffers ----------------------------------------------------------------------

TEST(V4l2Decode, MjpegMatchesFfmpeg) {
  const auto jpeg = read_fixture("grid_180x144.jpg");
  const auto ref = read_fixture("grid_180x144_jpg.bgr");
  io::MjpegDecoder dec;
  VideoFrame f;
  Status st = dec.decode(jpeg.data(), jpeg.size(), f);
  ASSERT_TRUE(st) << st.message();
  EXPECT_EQ(f.width, kW);
  EXPECT_EQ(f.height, kH);
  EXPECT_EQ(f.stride, kW * 3);
  EXPECT_EQ(f.format, PixelFormat::kBgr8);
  const Diff d = compare(f, ref);
  // libjpeg-turbo (islow IDCT, fancy 4:2:2 upsampling) vs ffmpeg (its own IDCT, swscale upsampling).
  EXPECT_LT(d.mean, 2.0);  // measured: 1.11
  EXPECT_LT(d.max, 40);    // measured: 25, at sharp edges
  EXPECT_EQ(dec.warnings(), 0u);
}

TEST(V4l2Decode, MjpegWithoutHuffmanTablesAsWebcamsSendIt) {
  const auto with = read_fixture("grid_180x144.jpg");
  const auto without = read_fixture("grid_180x144_nodht.jpg");
  ASSERT_TRUE(has_marker(with, 0xC4));
  ASSERT_FALSE(has_marker(without, 0xC4)) << "the fixture must have no DHT segment, as UVC MJPEG frames";
  io::MjpegDecoder dec;
  VideoFrame a, b, c;
  Status st = dec.decode(without.data(), without.size(), a);  // a fresh decoder: the standard tables
  ASSERT_TRUE(st) << st.message();
  ASSERT_TRUE(dec.decode(with.data(), with.size(), b));  // optimised tables, loaded from the file
  // Without tables again: libjpeg would keep the last image's tables, the decoder must not.
  st = dec.decode(without.data(), without.size(), c);
  ASSERT_TRUE(st) << st.message();
  // Same coefficients, different entropy coding: the decoded pixels are identical.
  EXPECT_EQ(a.pixels, b.pixels);
  EXPECT_EQ(a.pixels, c.pixels);
  const Diff d = compare(b, read_fixture("grid_180x144_jpg.bgr"));
  EXPECT_LT(d.mean, 2.0);
}

TEST(V4l2Decode, YuyvMatchesFfmpeg) {
  const auto yuyv = read_fixture("grid_180x144.yuyv");
  ASSERT_EQ(yuyv.size(), static_cast<std::size_t>(kW * kH * 2));
  VideoFrame f;
  Status st = io::yuyv_to_bgr(yuyv.data(), yuyv.size(), kW, kH, 0, f);
  ASSERT_TRUE(st) << st.message();
  EXPECT_EQ(f.width, kW);
  EXPECT_EQ(f.height, kH);
  EXPECT_EQ(f.stride, kW * 3);
  const Diff d = compare(f, read_fixture("grid_180x144_yuyv.bgr"));
  EXPECT_LT(d.mean, 2.0);  // measured: 1.05 (OpenCV and swscale round BT.601 differently)
  EXPECT_LT(d.max, 20);    // measured: 3
}

TEST(V4l2Decode, YuyvHonoursBytesPerLine) {
  const auto yuyv = read_fixture("grid_180x144.yuyv");
  const int bpl = kW * 2 + 24;  // drivers may pad rows
  std::vector<std::uint8_t> padded(static_cast<std::size_t>(bpl) * kH, 0x5A);
  for (int y = 0; y < kH; ++y) {
    std::copy_n(yuyv.begin() + y * kW * 2, kW * 2, padded.begin() + y * bpl);
  }
  VideoFrame a, b;
  ASSERT_TRUE(io::yuyv_to_bgr(yuyv.data(), yuyv.size(), kW, kH, 0, a));
  ASSERT_TRUE(io::yuyv_to_bgr(padded.data(), padded.size(), kW, kH, bpl, b));
  EXPECT_EQ(b.stride, kW * 3);
  EXPECT_EQ(a.pixels, b.pixels);
}

TEST(V4l2Decode, ReusesTheFrameBuffer) {
  const auto jpeg = read_fixture("grid_180x144.jpg");
  const auto yuyv = read_fixture("grid_180x144.yuyv");
  io::MjpegDecoder dec;
  VideoFrame f;
  ASSERT_TRUE(dec.decode(jpeg.data(), jpeg.size(), f));
  const std::uint8_t* buffer = f.pixels.data();
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(dec.decode(jpeg.data(), jpeg.size(), f));
    ASSERT_TRUE(io::yuyv_to_bgr(yuyv.data(), yuyv.size(), kW, kH, 0, f));
  }
  EXPECT_EQ(f.pixels.data(), buffer);  // same size: no reallocation
}

TEST(V4l2Decode, TruncatedMjpegIsAClearError) {
  const auto jpeg = read_fixture("grid_180x144.jpg");
  io::MjpegDecoder dec;
  VideoFrame f;
  const std::size_t half = jpeg.size() / 2;  // inside the entropy-coded data: the headers are intact
  Status st = dec.decode(jpeg.data(), half, f);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(), fmt::format("truncated MJPEG frame ({} bytes, 180x144): Premature end of JPEG file", half));

  st = dec.decode(jpeg.data(), 100, f);  // inside the quantisation tables: no frame header at all
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message().rfind("corrupt or truncated MJPEG frame (100 bytes): ", 0), 0u) << st.message();

  st = dec.decode(jpeg.data(), 0, f);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(), "truncated MJPEG frame (0 bytes): no JPEG data");

  // The decoder is still usable afterwards.
  EXPECT_TRUE(dec.decode(jpeg.data(), jpeg.size(), f));
}

TEST(V4l2Decode, EveryTruncationIsAnErrorAndTheNextFrameStillDecodes) {
  // A frame cut inside its header segments used to leave libjpeg stuck mid-header, failing every later
  // frame ("Bogus DQT index 15"). Each prefix of a real frame: an error, then the whole frame decodes.
  const auto jpeg = read_fixture("grid_180x144.jpg");
  io::MjpegDecoder dec;
  VideoFrame good, f;
  ASSERT_TRUE(dec.decode(jpeg.data(), jpeg.size(), good));
  for (std::size_t n = 0; n < jpeg.size(); n += (n < 700 ? 1 : 13)) {  // every byte of the headers
    Status st = dec.decode(jpeg.data(), n, f);
    ASSERT_EQ(st.code(), StatusCode::kDataLoss) << n << " bytes: " << st.message();
    st = dec.decode(jpeg.data(), jpeg.size(), f);
    ASSERT_TRUE(st) << "after a " << n << "-byte frame: " << st.message();
    ASSERT_EQ(f.pixels, good.pixels) << "after a " << n << "-byte frame";
  }
}

TEST(V4l2Decode, CorruptMjpegIsAClearError) {
  const auto jpeg = read_fixture("grid_180x144.jpg");
  io::MjpegDecoder dec;
  VideoFrame f;
  const auto yuyv = read_fixture("grid_180x144.yuyv");  // e.g. a format mix-up
  Status st = dec.decode(yuyv.data(), yuyv.size(), f);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(),
            fmt::format("corrupt MJPEG frame (51840 bytes): no JPEG start-of-image marker (starts {:02x} {:02x})",
                        yuyv[0], yuyv[1]));

  // An end-of-image marker in the middle of the scan, as a USB transfer error can leave: the rest of the
  // frame would be grey.
  auto broken = jpeg;
  const std::size_t at = broken.size() * 2 / 3;
  broken[at] = 0xFF;
  broken[at + 1] = 0xD9;
  st = dec.decode(broken.data(), broken.size(), f);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_NE(st.message().find("MJPEG frame (4813 bytes, 180x144): "), std::string::npos) << st.message();
}

TEST(V4l2Decode, WrongSizeYuyvIsAClearError) {
  const auto yuyv = read_fixture("grid_180x144.yuyv");
  VideoFrame f;
  Status st = io::yuyv_to_bgr(yuyv.data(), yuyv.size() - 1, kW, kH, 0, f);
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(),
            "YUYV buffer of 51839 bytes is too short for 180x144 (needs 51840 = 360 bytes per row x 144 rows)");
  st = io::yuyv_to_bgr(yuyv.data(), yuyv.size(), 320, 240, 0, f);  // the format the caller thought it asked for
  EXPECT_EQ(st.code(), StatusCode::kDataLoss);
  EXPECT_EQ(st.message(),
            "YUYV buffer of 51840 bytes is too short for 320x240 (needs 153600 = 640 bytes per row x 240 rows)");
  st = io::yuyv_to_bgr(yuyv.data(), yuyv.size(), 179, kH, 0, f);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "YUYV frame width 179 is odd (pixels come in pairs)");
  st = io::yuyv_to_bgr(yuyv.data(), yuyv.size(), kW, kH, 100, f);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "YUYV rows of 100 bytes are too short for width 180 (need 360)");
  st = io::yuyv_to_bgr(nullptr, 0, 0, 0, 0, f);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
}

// ---- open / negotiation errors ---------------------------------------------------------------------

std::string absent_device() { return (std::filesystem::path(::testing::TempDir()) / "moodflow-no-video0").string(); }

TEST(V4l2Device, MissingDeviceNamesThePath) {
  const std::string path = absent_device();
  auto dev = io::V4l2Device::open(path);
  ASSERT_FALSE(dev);
  EXPECT_EQ(dev.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(dev.status().message(),
            path + ": no such device (is a camera plugged in? `moodflow devices` lists cameras)");
}

TEST(V4l2Device, DevNullIsNotAV4l2Device) {
  auto dev = io::V4l2Device::open("/dev/null");
  ASSERT_FALSE(dev);
  EXPECT_EQ(dev.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(dev.status().message(), "/dev/null: not a V4L2 device (VIDIOC_QUERYCAP: Inappropriate ioctl for device)");
}

TEST(V4l2Device, RegularFileAndDirectoryAreNotV4l2Devices) {
  const std::string file = test::fixture("v4l2/grid_180x144.jpg").string();
  auto dev = io::V4l2Device::open(file);
  ASSERT_FALSE(dev);
  EXPECT_EQ(dev.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(dev.status().message(),
            file + ": not a V4L2 device (not a character device; cameras are /dev/video0, /dev/video1, ...)");
  dev = io::V4l2Device::open("/dev");
  ASSERT_FALSE(dev);
  EXPECT_EQ(dev.status().message(),
            "/dev: is a directory, not a V4L2 device (cameras are /dev/video0, /dev/video1, ...)");
}

TEST(V4l2Device, ListCamerasSaysThereAreNone) {
  for (const auto& e : std::filesystem::directory_iterator("/dev")) {
    if (e.path().filename().string().rfind("video", 0) == 0) GTEST_SKIP() << "this machine has " << e.path();
  }
  EXPECT_EQ(io::list_cameras(), "no V4L2 cameras found (/dev/video* absent)\n");
}

TEST(V4l2Format, FourccNamesAndDecodableFormats) {
  EXPECT_EQ(io::fourcc_to_string(io::kFourccMjpeg), "MJPG");
  EXPECT_EQ(io::fourcc_to_string(io::kFourccYuyv), "YUYV");
  EXPECT_EQ(io::fourcc_to_string(io::make_fourcc('Y', '1', '6', ' ')), "Y16");
  EXPECT_EQ(io::fourcc_to_string(0x01020304u), "????");
  EXPECT_TRUE(io::decodable(io::kFourccMjpeg));
  EXPECT_TRUE(io::decodable(io::kFourccJpeg));
  EXPECT_TRUE(io::decodable(io::kFourccYuyv));
  EXPECT_FALSE(io::decodable(io::make_fourcc('H', '2', '6', '4')));
  io::V4l2Format f;
  f.fourcc = io::kFourccMjpeg;
  f.width = 640;
  f.height = 480;
  f.fps = 30;
  f.buffers = 4;
  EXPECT_EQ(f.describe(), "MJPG 640x480 @ 30 fps, 4 buffers");
  f.fps = 30000.0 / 1001.0;
  EXPECT_EQ(f.describe(), "MJPG 640x480 @ 29.97 fps, 4 buffers");
  f.fps = 0;
  EXPECT_EQ(f.describe(), "MJPG 640x480 (rate not reported), 4 buffers");
}

// ---- capture timestamps and dropped frames ---------------------------------------------------------

TEST(V4l2Sequence, GapsCountLostFramesAcrossWraparound) {
  EXPECT_EQ(io::sequence_gap(5, 6), 0u);
  EXPECT_EQ(io::sequence_gap(5, 8), 2u);
  EXPECT_EQ(io::sequence_gap(0xFFFFFFFFu, 0), 0u);  // 32-bit wraparound is not a loss
  EXPECT_EQ(io::sequence_gap(0xFFFFFFFEu, 1), 2u);  // ...FFFF and 0 were lost
  EXPECT_EQ(io::sequence_gap(7, 7), 0u);            // a driver that does not count
  EXPECT_EQ(io::sequence_gap(1000, 3), 0u);         // the counter restarted
  EXPECT_EQ(io::sequence_gap(0, 0x80000000u), 0x7FFFFFFFu);
}

TEST(V4l2Sequence, TrackerTreatsTheFirstFrameAsNoLoss) {
  io::SequenceTracker t;
  EXPECT_EQ(t.next(1000), 0u);  // streams need not start at 0: nothing was lost before the first frame
  EXPECT_EQ(t.next(1001), 0u);
  EXPECT_EQ(t.next(1005), 3u);
  EXPECT_EQ(t.next(1006), 0u);
  EXPECT_EQ(t.total(), 3u);
  io::SequenceTracker w;
  EXPECT_EQ(w.next(0xFFFFFFFDu), 0u);
  EXPECT_EQ(w.next(0xFFFFFFFEu), 0u);
  EXPECT_EQ(w.next(1), 2u);
  EXPECT_EQ(w.next(2), 0u);
  EXPECT_EQ(w.total(), 2u);
  w.reset();
  EXPECT_EQ(w.next(50), 0u);
  EXPECT_EQ(w.total(), 0u);
}

TEST(V4l2Timestamps, MonotonicDriverTimeElseDequeueTime) {
  constexpr std::uint32_t kMonotonic = 0x2000, kCopy = 0x4000, kUnknown = 0;  // V4L2_BUF_FLAG_TIMESTAMP_*
  const std::int64_t dequeue = 5'000'000'000'000;
  bool driver = false;
  EXPECT_EQ(io::capture_time_ns(kMonotonic | 0x1 /* MAPPED */, 4999, 987'654, dequeue, &driver), 4'999'987'654'000);
  EXPECT_TRUE(driver);
  EXPECT_EQ(io::capture_time_ns(kCopy, 4999, 987'654, dequeue, &driver), dequeue);  // not our clock
  EXPECT_FALSE(driver);
  EXPECT_EQ(io::capture_time_ns(kUnknown, 4999, 987'654, dequeue, &driver), dequeue);
  EXPECT_FALSE(driver);
  EXPECT_EQ(io::capture_time_ns(kMonotonic, 0, 0, dequeue, &driver), dequeue);  // never stamped
  EXPECT_FALSE(driver);
  EXPECT_EQ(io::capture_time_ns(kMonotonic, 5001, 0, dequeue, &driver), dequeue);  // after its own dequeue
  EXPECT_FALSE(driver);
}

// ---- the node ----------------------------------------------------------------------------------------

TEST(V4l2Camera, DeclaresADeviceClockAndItsParameters) {
  const NodeSpec* spec = Registry::instance().find("v4l2_camera");
  ASSERT_NE(spec, nullptr);
  EXPECT_TRUE(spec->is_source());
  EXPECT_EQ(spec->traits.clock, SourceClock::kDevice);
  ASSERT_EQ(spec->outputs.size(), 1u);
  EXPECT_EQ(spec->outputs[0].name, "frames");
  EXPECT_EQ(spec->outputs[0].type, "VideoFrame");
  for (const char* p : {"device", "format", "width", "height", "fps", "buffers", "timeout_ms"}) {
    EXPECT_GE(spec->find_param(p), 0) << p;
  }
  EXPECT_EQ(spec->params[static_cast<std::size_t>(spec->find_param("device"))].default_text(), "\"/dev/video0\"");
  EXPECT_EQ(spec->params[static_cast<std::size_t>(spec->find_param("format"))].constraint(), "auto|mjpeg|yuyv");
  EXPECT_EQ(spec->params[static_cast<std::size_t>(spec->find_param("buffers"))].default_text(), "4");
}

TEST(V4l2Camera, OpenOnAMissingDeviceReturnsTheError) {
  const std::string path = absent_device();
  auto h = testing::NodeHarness::create("v4l2_camera", "device = \"" + path + "\"\nformat = \"mjpeg\"", RunMode::kLive);
  ASSERT_TRUE(h) << h.status().message();
  Status st = (*h)->open();
  EXPECT_EQ(st.code(), StatusCode::kNotFound);
  EXPECT_EQ(st.message(), path + ": no such device (is a camera plugged in? `moodflow devices` lists cameras)");
  EXPECT_TRUE((*h)->close());  // close after a failed open releases nothing and does not crash
}

TEST(V4l2Camera, OpenOnSomethingElseReturnsTheError) {
  auto h = testing::NodeHarness::create("v4l2_camera", "device = \"/dev/null\"", RunMode::kLive);
  ASSERT_TRUE(h) << h.status().message();
  Status st = (*h)->open();
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(), "/dev/null: not a V4L2 device (VIDIOC_QUERYCAP: Inappropriate ioctl for device)");
  EXPECT_TRUE((*h)->close());
}

TEST(V4l2Camera, RejectsBadParametersBeforeOpening) {
  auto h = testing::NodeHarness::create("v4l2_camera", "format = \"h264\"\nbuffers = 1");
  ASSERT_FALSE(h);
  EXPECT_NE(h.status().message().find("h264"), std::string::npos) << h.status().message();
  EXPECT_NE(h.status().message().find("'buffers'"), std::string::npos) << h.status().message();
}

// ---- the streaming path, against a scripted camera ---------------------------------------------------
// No camera exists here, so the V4l2Sys seam serves a fake one that answers the ioctls as a UVC webcam
// does (enumeration, S_FMT choosing the nearest size, S_PARM the nearest rate, REQBUFS/QUERYBUF/mmap,
// QBUF/DQBUF in queue order, ENODEV once unplugged). The buffers it fills are the real fixture frames.

class FakeCamera final : public io::V4l2Sys {
 public:
  struct Frame {
    std::vector<std::uint8_t> bytes;
    std::uint32_t sequence = 0;
    std::int64_t ts_ns = 0;
    std::uint32_t flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC;
  };
  static constexpr int kFd = 1000;
  static constexpr std::size_t kBufferSize = 640 * 480 * 2;

  // What the camera is.
  std::string path = "/dev/video7";
  std::uint32_t caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
  std::vector<std::uint32_t> formats = {io::kFourccMjpeg, io::kFourccYuyv};
  std::vector<std::pair<std::uint32_t, std::uint32_t>> sizes = {{640, 480}, {320, 240}, {180, 144}};
  int grant_buffers = -1;  // -1: as many as asked
  int s_fmt_errno = 0, streamon_errno = 0;
  bool eintr_next_dqbuf = false;
  bool unplugged = false;
  std::deque<Frame> script;

  // What it saw.
  int opens = 0, closes = 0, maps = 0, unmaps = 0, streamons = 0, streamoffs = 0, frees = 0;
  std::size_t max_dequeued = 0;
  std::vector<std::string> calls;

  // Frames captured in the past, on whole microseconds (a timeval's resolution).
  std::int64_t base_ns = (monotonic_now_ns() - 10'000'000'000) / 1000 * 1000;
  void add(const std::vector<std::uint8_t>& bytes, std::uint32_t seq, double at_s,
           std::uint32_t flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) {
    script.push_back({bytes, seq, base_ns + std::llround(at_s * 1e6) * 1000, flags});
  }
  bool released() const { return opens == closes && maps == unmaps && streamons == streamoffs; }

  int stat_mode(const char* p, unsigned* mode) override {
    if (path != p) return errno = ENOENT, -1;
    *mode = S_IFCHR | 0660;
    return 0;
  }
  int open(const char* p, int) override {
    if (path != p) return errno = ENOENT, -1;
    ++opens;
    return kFd;
  }
  int close(int fd) override {
    EXPECT_EQ(fd, kFd);
    ++closes;
    return 0;
  }
  void* mmap(std::size_t length, int fd, std::int64_t offset) override {
    const auto i = static_cast<std::size_t>(offset) / kBufferSize;
    if (fd != kFd || length != kBufferSize || i >= buffers_.size()) return errno = EINVAL, nullptr;
    ++maps;
    return buffers_[i].data();
  }
  int munmap(void*, std::size_t) override {
    ++unmaps;
    return 0;
  }
  int poll(int, int, short* revents) override {
    if (unplugged) return *revents = POLLERR | POLLHUP, 1;
    if (!streaming_ || queued_.empty()) return *revents = POLLERR, 1;  // as vb2 does
    if (script.empty()) return *revents = 0, 0;                        // "timed out"
    return *revents = POLLIN, 1;
  }
  int ioctl(int fd, unsigned long req, void* arg) override {
    EXPECT_EQ(fd, kFd);
    if (unplugged) {
      if (req == VIDIOC_STREAMOFF) ++streamoffs;  // attempted (and failing, as the kernel's does)
      return errno = ENODEV, -1;
    }
    switch (req) {
      case VIDIOC_QUERYCAP: {
        auto* c = static_cast<v4l2_capability*>(arg);
        *c = {};
        std::strcpy(reinterpret_cast<char*>(c->card), "Fake Cam");
        std::strcpy(reinterpret_cast<char*>(c->driver), "uvcvideo");
        std::strcpy(reinterpret_cast<char*>(c->bus_info), "usb-fake-1");
        c->capabilities = caps | V4L2_CAP_DEVICE_CAPS;
        c->device_caps = caps;
        return 0;
      }
      case VIDIOC_ENUM_FMT: {
        auto* d = static_cast<v4l2_fmtdesc*>(arg);
        if (d->index >= formats.size()) return errno = EINVAL, -1;
        d->pixelformat = formats[d->index];
        const bool mjpeg = d->pixelformat == io::kFourccMjpeg;
        d->flags = mjpeg ? V4L2_FMT_FLAG_COMPRESSED : 0;
        std::strcpy(reinterpret_cast<char*>(d->description), mjpeg                               ? "Motion-JPEG"
                                                             : d->pixelformat == io::kFourccYuyv ? "YUYV 4:2:2"
                                                                                                 : "H.264");
        return 0;
      }
      case VIDIOC_ENUM_FRAMESIZES: {
        auto* s = static_cast<v4l2_frmsizeenum*>(arg);
        if (s->index >= sizes.size()) return errno = EINVAL, -1;
        s->type = V4L2_FRMSIZE_TYPE_DISCRETE;
        s->discrete = {sizes[s->index].first, sizes[s->index].second};
        return 0;
      }
      case VIDIOC_ENUM_FRAMEINTERVALS: {
        auto* v = static_cast<v4l2_frmivalenum*>(arg);
        if (v->index >= 2) return errno = EINVAL, -1;
        v->type = V4L2_FRMIVAL_TYPE_DISCRETE;
        v->discrete = {1, v->index == 0 ? 30u : 15u};
        return 0;
      }
      case VIDIOC_G_FMT:
      case VIDIOC_S_FMT: {
        auto* f = static_cast<v4l2_format*>(arg);
        if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return errno = EINVAL, -1;
        if (req == VIDIOC_S_FMT) {
          if (s_fmt_errno != 0) return errno = s_fmt_errno, -1;
          if (std::find(formats.begin(), formats.end(), f->fmt.pix.pixelformat) == formats.end()) {
            f->fmt.pix.pixelformat = formats[0];  // drivers substitute, they do not fail
          }
          fourcc_ = f->fmt.pix.pixelformat;
          auto best = sizes[0];
          for (auto s : sizes) {
            const auto d = [&](std::pair<std::uint32_t, std::uint32_t> z) {
              return std::abs(static_cast<long>(z.first * z.second) -
                              static_cast<long>(f->fmt.pix.width * f->fmt.pix.height));
            };
            if (d(s) < d(best)) best = s;
          }
          size_ = best;
          calls.push_back(fmt::format("S_FMT {} {}x{}", io::fourcc_to_string(fourcc_), size_.first, size_.second));
        }
        f->fmt.pix.pixelformat = fourcc_;
        f->fmt.pix.width = size_.first;
        f->fmt.pix.height = size_.second;
        f->fmt.pix.field = V4L2_FIELD_NONE;
        f->fmt.pix.bytesperline = fourcc_ == io::kFourccYuyv ? size_.first * 2 : 0;
        f->fmt.pix.sizeimage = size_.first * size_.second * 2;
        return 0;
      }
      case VIDIOC_G_PARM:
      case VIDIOC_S_PARM: {
        auto* p = static_cast<v4l2_streamparm*>(arg);
        if (req == VIDIOC_S_PARM) {
          const v4l2_fract t = p->parm.capture.timeperframe;
          const double asked = t.numerator == 0 ? 30 : static_cast<double>(t.denominator) / t.numerator;
          rate_ = asked > 22.5 ? 30 : 15;
          calls.push_back(fmt::format("S_PARM {}/{}", t.numerator, t.denominator));
        }
        p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
        p->parm.capture.timeperframe = {1, rate_};
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->memory != V4L2_MEMORY_MMAP) return errno = EINVAL, -1;
        if (r->count == 0) {
          if (maps != unmaps) return errno = EBUSY, -1;  // still mapped
          buffers_.clear();
          queued_.clear();
          ++frees;
          return 0;
        }
        r->count = grant_buffers >= 0 ? static_cast<std::uint32_t>(grant_buffers) : r->count;
        buffers_.assign(r->count, std::vector<std::uint8_t>(kBufferSize));
        queued_.clear();
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= buffers_.size()) return errno = EINVAL, -1;
        b->length = kBufferSize;
        b->m.offset = static_cast<std::uint32_t>(b->index * kBufferSize);
        return 0;
      }
      case VIDIOC_QBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= buffers_.size() || std::find(queued_.begin(), queued_.end(), b->index) != queued_.end()) {
          return errno = EINVAL, -1;
        }
        queued_.push_back(b->index);
        return 0;
      }
      case VIDIOC_DQBUF: {
        if (eintr_next_dqbuf) return eintr_next_dqbuf = false, errno = EINTR, -1;
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (!streaming_) return errno = EINVAL, -1;
        if (script.empty() || queued_.empty()) return errno = EAGAIN, -1;
        const Frame f = std::move(script.front());
        script.pop_front();
        b->index = queued_.front();
        queued_.pop_front();
        std::copy(f.bytes.begin(), f.bytes.end(), buffers_[b->index].begin());
        b->bytesused = static_cast<std::uint32_t>(f.bytes.size());
        b->sequence = f.sequence;
        b->flags = f.flags;
        b->timestamp.tv_sec = f.ts_ns / 1'000'000'000;
        b->timestamp.tv_usec = (f.ts_ns % 1'000'000'000) / 1000;
        max_dequeued = std::max(max_dequeued, buffers_.size() - queued_.size());
        return 0;
      }
      case VIDIOC_STREAMON:
        if (streamon_errno != 0) return errno = streamon_errno, -1;
        streaming_ = true;
        ++streamons;
        return 0;
      case VIDIOC_STREAMOFF:
        streaming_ = false;
        queued_.clear();
        ++streamoffs;
        return 0;
      default:
        return errno = ENOTTY, -1;
    }
  }

 private:
  std::uint32_t fourcc_ = io::kFourccYuyv;
  std::pair<std::uint32_t, std::uint32_t> size_{640, 480};
  std::uint32_t rate_ = 30;
  std::vector<std::vector<std::uint8_t>> buffers_;
  std::deque<std::uint32_t> queued_;
  bool streaming_ = false;
};

io::V4l2Config config(io::CaptureFormat format, int w, int h, double fps) {
  io::V4l2Config c;
  c.format = format;
  c.width = w;
  c.height = h;
  c.fps = fps;
  return c;
}

TEST(V4l2FakeCamera, StreamsRealMjpegFramesWithTimestampsAndGaps) {
  const auto jpeg = read_fixture("grid_180x144.jpg");
  FakeCamera cam;
  {
    auto dev = io::V4l2Device::open(cam.path, cam);
    ASSERT_TRUE(dev) << dev.status().message();
    io::V4l2Device& d = **dev;
    ASSERT_TRUE(d.start(config(io::CaptureFormat::kAuto, 180, 144, 30)));
    EXPECT_EQ(d.format().describe(), "MJPG 180x144 @ 30 fps, 4 buffers");
    EXPECT_EQ(cam.calls, (std::vector<std::string>{"S_FMT MJPG 180x144", "S_PARM 1/30"}));
    EXPECT_EQ(cam.maps, 4);

    cam.add(jpeg, 100, 0.0);
    cam.add(jpeg, 101, 0.0333);
    cam.add(jpeg, 104, 0.1333);   // 102 and 103 were lost in the driver
    cam.eintr_next_dqbuf = true;  // a signal during DQBUF is retried, not an error
    io::MjpegDecoder dec;
    VideoFrame reference, f;
    ASSERT_TRUE(dec.decode(jpeg.data(), jpeg.size(), reference));
    const std::uint32_t expected_drops[] = {0, 0, 2};
    const double at[] = {0.0, 0.0333, 0.1333};
    for (int i = 0; i < 3; ++i) {
      io::V4l2Capture cap;
      Status st = d.read_frame(20, cap);
      ASSERT_TRUE(st) << st.message();
      ASSERT_TRUE(cap);
      ASSERT_EQ(cap.size, jpeg.size());
      EXPECT_TRUE(std::equal(jpeg.begin(), jpeg.end(), cap.data));
      EXPECT_TRUE(cap.driver_timestamp);
      EXPECT_EQ(cap.capture_ns, cam.base_ns + std::llround(at[i] * 1e6) * 1000);
      EXPECT_EQ(cap.dropped_before, expected_drops[i]);
      EXPECT_FALSE(cap.corrupt);
      ASSERT_TRUE(dec.decode(cap.data, cap.size, f));
      EXPECT_EQ(f.pixels, reference.pixels);
    }
    io::V4l2Capture none;
    EXPECT_TRUE(d.read_frame(20, none));  // nothing more: ok, no frame
    EXPECT_FALSE(none);
    EXPECT_EQ(d.frames(), 3u);
    EXPECT_EQ(d.dropped(), 2u);
    EXPECT_EQ(cam.max_dequeued, 1u);  // each buffer goes back before the next is taken
  }
  EXPECT_TRUE(cam.released());  // STREAMOFF, every buffer unmapped, the fd closed
  EXPECT_EQ(cam.frees, 1);
}

TEST(V4l2FakeCamera, NegotiationReportsWhatTheDriverChose) {
  FakeCamera cam;
  auto dev = io::V4l2Device::open(cam.path, cam);
  ASSERT_TRUE(dev);
  // 1280x720 at 60 fps is not offered: the driver picks the nearest, and that is what is reported.
  ASSERT_TRUE((*dev)->start(config(io::CaptureFormat::kYuyv, 1280, 720, 60)));
  EXPECT_EQ((*dev)->format().describe(), "YUYV 640x480 @ 30 fps, 4 buffers");
  EXPECT_EQ((*dev)->format().bytes_per_line, 1280);
  ASSERT_TRUE((*dev)->start(config(io::CaptureFormat::kAuto, 320, 240, 14.985)));  // restarting releases the old buffers
  EXPECT_EQ((*dev)->format().describe(), "MJPG 320x240 @ 15 fps, 4 buffers");
  EXPECT_EQ(cam.calls.back(), "S_PARM 1001/15000");
  EXPECT_EQ(cam.maps, 8);
  EXPECT_EQ(cam.unmaps, 4);
  dev = io::V4l2Device::open(cam.path, cam);  // the first device is destroyed here
  EXPECT_EQ(cam.unmaps, 8);

  cam.formats = {io::kFourccYuyv};
  dev = io::V4l2Device::open(cam.path, cam);
  Status st = (*dev)->start(config(io::CaptureFormat::kMjpeg, 640, 480, 30));
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message(),
            "/dev/video7: 'Fake Cam' offers YUYV but not MJPG (moodflow decodes MJPG and YUYV; "
            "`moodflow devices` lists each format's sizes)");
  ASSERT_TRUE((*dev)->start(config(io::CaptureFormat::kAuto, 640, 480, 30)));
  EXPECT_EQ((*dev)->format().fourcc, io::kFourccYuyv);

  cam.formats = {io::make_fourcc('H', '2', '6', '4')};
  dev = io::V4l2Device::open(cam.path, cam);
  st = (*dev)->start(config(io::CaptureFormat::kAuto, 640, 480, 30));
  EXPECT_EQ(st.message(),
            "/dev/video7: 'Fake Cam' offers H264 but not MJPG or YUYV (moodflow decodes MJPG and YUYV; "
            "`moodflow devices` lists each format's sizes)");
  dev = io::V4l2Device::open("/dev/video8", cam);
  EXPECT_TRUE(cam.released());
}

TEST(V4l2FakeCamera, FailuresReleaseEverythingTakenSoFar) {
  FakeCamera cam;
  cam.s_fmt_errno = EBUSY;
  {
    auto dev = io::V4l2Device::open(cam.path, cam);
    Status st = (*dev)->start(config(io::CaptureFormat::kAuto, 640, 480, 30));
    EXPECT_EQ(st.code(), StatusCode::kUnavailable);
    EXPECT_EQ(st.message(),
              "/dev/video7: VIDIOC_S_FMT MJPG 640x480 failed: Device or resource busy "
              "(is another program streaming from the camera?)");
  }
  cam.s_fmt_errno = 0;
  cam.grant_buffers = 1;
  {
    auto dev = io::V4l2Device::open(cam.path, cam);
    Status st = (*dev)->start(config(io::CaptureFormat::kAuto, 640, 480, 30));
    EXPECT_EQ(st.message(), "/dev/video7: the driver granted 1 buffer(s); streaming needs at least 2");
    EXPECT_FALSE((*dev)->streaming());
  }
  cam.grant_buffers = -1;
  cam.streamon_errno = ENOSPC;
  {
    auto dev = io::V4l2Device::open(cam.path, cam);
    Status st = (*dev)->start(config(io::CaptureFormat::kYuyv, 640, 480, 30));
    EXPECT_EQ(st.message(),
              "/dev/video7: VIDIOC_STREAMON (YUYV 640x480 @ 30 fps, 4 buffers) failed: No space left on "
              "device (not enough USB bandwidth: another camera on the same controller? try MJPEG, a "
              "smaller size or a lower rate)");
    EXPECT_EQ(cam.maps, 4);
    EXPECT_EQ(cam.unmaps, 4);  // unmapped at once, not at destruction
  }
  EXPECT_TRUE(cam.released());
}

TEST(V4l2FakeCamera, ACameraThatGoesAwayMidStreamIsAClearError) {
  const auto yuyv = read_fixture("grid_180x144.yuyv");
  FakeCamera cam;
  {
    auto dev = io::V4l2Device::open(cam.path, cam);
    ASSERT_TRUE((*dev)->start(config(io::CaptureFormat::kYuyv, 180, 144, 30)));
    cam.add(yuyv, 0, 0.0);
    cam.add(yuyv, 1, 0.033);
    io::V4l2Capture cap;
    ASSERT_TRUE((*dev)->read_frame(20, cap));
    ASSERT_TRUE((*dev)->read_frame(20, cap));
    cam.unplugged = true;
    Status st = (*dev)->read_frame(20, cap);
    EXPECT_EQ(st.code(), StatusCode::kUnavailable);
    EXPECT_TRUE(std::regex_match(
        st.message(), std::regex(R"(/dev/video7: the camera went away \(unplugged\?\) [0-9]+\.[0-9]{3} s into )"
                                 R"(streaming, after 2 frames \(VIDIOC_QBUF: No such device\))")))
        << st.message();
    EXPECT_FALSE(cap);
  }
  EXPECT_TRUE(cam.released());  // STREAMOFF tried, unmapped and closed although every ioctl now fails
}

TEST(V4l2FakeCamera, RejectsNodesThatAreNotStreamingCaptureDevices) {
  FakeCamera cam;
  cam.caps = V4L2_CAP_META_CAPTURE | V4L2_CAP_STREAMING;  // a UVC camera's second /dev/video node
  auto dev = io::V4l2Device::open(cam.path, cam);
  ASSERT_FALSE(dev);
  EXPECT_EQ(dev.status().message(),
            "/dev/video7: 'Fake Cam' (uvcvideo) is a metadata node, not a video-capture device "
            "(UVC cameras have two /dev/video nodes; `moodflow devices` lists the capture one)");
  cam.caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_READWRITE;
  dev = io::V4l2Device::open(cam.path, cam);
  ASSERT_FALSE(dev);
  EXPECT_EQ(dev.status().message(),
            "/dev/video7: 'Fake Cam' (uvcvideo) does not support streaming I/O (mmap), which moodflow needs");
  EXPECT_EQ(cam.opens, cam.closes);
}

TEST(V4l2FakeCamera, DescribesFormatsSizesAndRatesForListing) {
  FakeCamera cam;
  cam.formats = {io::kFourccMjpeg, io::make_fourcc('H', '2', '6', '4')};
  cam.sizes = {{640, 480}, {320, 240}};
  auto dev = io::V4l2Device::open(cam.path, cam);
  ASSERT_TRUE(dev);
  EXPECT_EQ(io::describe_camera(**dev),
            "/dev/video7: Fake Cam (driver uvcvideo, bus usb-fake-1)\n"
            "  MJPG (Motion-JPEG)\n"
            "    640x480 @ 30, 15 fps\n"
            "    320x240 @ 30, 15 fps\n"
            "  H264 (H.264) - not decoded by moodflow\n"
            "    640x480 @ 30, 15 fps\n"
            "    320x240 @ 30, 15 fps\n");
}

// The node, driven through the harness over the fake camera.
struct FakeCameraAsDefault {
  explicit FakeCameraAsDefault(FakeCamera& c) { io::V4l2Sys::set_default(&c); }
  ~FakeCameraAsDefault() { io::V4l2Sys::set_default(nullptr); }
};

TEST(V4l2Camera, EmitsDecodedFramesStampedWithCaptureTimeAndCountsLosses) {
  const auto jpeg = read_fixture("grid_180x144.jpg");
  FakeCamera cam;
  FakeCameraAsDefault use(cam);
  auto h = testing::NodeHarness::create("v4l2_camera", "device = \"/dev/video7\"\nwidth = 180\nheight = 144",
                                        RunMode::kLive);
  ASSERT_TRUE(h) << h.status().message();
  auto& n = **h;
  ASSERT_TRUE(n.open());
  ASSERT_TRUE(n.run());  // no frame yet: ok, nothing emitted
  EXPECT_TRUE(n.output("frames").empty());

  cam.add(jpeg, 10, 1.0);
  cam.add(jpeg, 11, 1.0333);
  cam.add(std::vector<std::uint8_t>(jpeg.begin(), jpeg.begin() + jpeg.size() / 2), 13, 1.1);  // cut short: skipped
  cam.add(jpeg, 14, 1.1333);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(n.run());
  const auto& out = n.output("frames");
  ASSERT_EQ(out.size(), 3u);
  io::MjpegDecoder dec;
  VideoFrame reference;
  ASSERT_TRUE(dec.decode(jpeg.data(), jpeg.size(), reference));
  const Timestamp ts[] = {0, 33'300, 133'300};
  const std::int64_t index[] = {0, 1, 4};
  const std::uint32_t dropped[] = {0, 0, 2};  // 12 lost by the driver, 13 corrupt
  for (std::size_t i = 0; i < 3; ++i) {
    const VideoFrame& f = out[i].get<VideoFrame>();
    EXPECT_EQ(out[i].timestamp(), ts[i]) << i;
    EXPECT_EQ(f.index, index[i]) << i;
    EXPECT_EQ(f.dropped_before, dropped[i]) << i;
    EXPECT_EQ(f.capture_ns, cam.base_ns + 1'000'000'000 + ts[i] * 1000) << i;
    EXPECT_EQ(out[i].entry_ns(), f.capture_ns) << "latency counts from the capture";
    EXPECT_EQ(f.pixels, reference.pixels);
  }

  cam.unplugged = true;
  Status st = n.run();
  EXPECT_EQ(st.code(), StatusCode::kUnavailable);
  EXPECT_NE(st.message().find("/dev/video7: the camera went away (unplugged?)"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("after 4 frames (VIDIOC_QBUF: No such device); last frame at t = 0.133 s"),
            std::string::npos)
      << st.message();
  EXPECT_TRUE(n.close());
  EXPECT_TRUE(cam.released());
}

TEST(V4l2Camera, YuyvFramesAndAStalledCamera) {
  const auto yuyv = read_fixture("grid_180x144.yuyv");
  FakeCamera cam;
  FakeCameraAsDefault use(cam);
  auto h = testing::NodeHarness::create(
      "v4l2_camera", "device = \"/dev/video7\"\nformat = \"yuyv\"\nwidth = 180\nheight = 144\ntimeout_ms = 30",
      RunMode::kLive);
  ASSERT_TRUE(h) << h.status().message();
  auto& n = **h;
  ASSERT_TRUE(n.open());
  cam.add(yuyv, 0, 0.0);
  ASSERT_TRUE(n.run());
  ASSERT_EQ(n.output("frames").size(), 1u);
  VideoFrame reference;
  ASSERT_TRUE(io::yuyv_to_bgr(yuyv.data(), yuyv.size(), 180, 144, 0, reference));
  EXPECT_EQ(n.output("frames")[0].get<VideoFrame>().pixels, reference.pixels);

  Status st;  // then nothing: after timeout_ms without a frame, an error
  const std::int64_t t0 = monotonic_now_ns();
  while (st.is_ok() && monotonic_now_ns() - t0 < 2'000'000'000) {
    st = n.run();
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(st.code(), StatusCode::kUnavailable);
  EXPECT_TRUE(std::regex_match(st.message(), std::regex(R"(/dev/video7: no frame for [0-9]+ ms \(1 frames so far, )"
                                                        R"(last at t = 0\.000 s; the camera stalled\?\))")))
      << st.message();
  EXPECT_TRUE(n.close());
  EXPECT_TRUE(cam.released());
}

}  // namespace
}  // namespace moodflow
