// v4l2_camera: a webcam through V4L2 mmap streaming (media/v4l2_device.hpp), MJPEG or YUYV decoded to
// BGR (media/frame_decode.hpp). Frames are stamped with the driver's monotonic capture time. open()
// allocates; process() decodes into pooled frames and allocates nothing in steady state.
#include <fmt/format.h>

#include <algorithm>
#include <memory>

#include "io/model/frame_decode.hpp"
#include "io/model/v4l2_device.hpp"
#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow {
namespace {

class V4l2Camera final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "A V4L2 camera (webcam) by mmap streaming: MJPEG or YUYV decoded to BGR, stamped with the driver's "
      "monotonic capture time; dropped frames counted from the driver's sequence numbers.";
  static constexpr NodeTraits kTraits{.clock = SourceClock::kDevice};
  static constexpr Out<VideoFrame> kFrames{
      "frames", "BGR frames; timestamp = capture time since the first frame (us), capture_ns = driver time"};
  static constexpr Param<Path> kDevice{"device", "/dev/video0", "V4L2 device node (`moodflow devices` lists them)"};
  static constexpr ChoiceParam kFormat{"format", io::CaptureFormat::kAuto,
                                       {{"auto", io::CaptureFormat::kAuto}, {"mjpeg", io::CaptureFormat::kMjpeg},
                                        {"yuyv", io::CaptureFormat::kYuyv}},
                                         "pixel format to capture (auto: MJPEG when offered, else YUYV)"};
  static constexpr Param<std::int64_t> kWidth{"width", 640, Range{0, 16384},
                                              "frame width to ask for (0: the driver's)"};
  static constexpr Param<std::int64_t> kHeight{"height", 480, Range{0, 16384},
                                               "frame height to ask for (0: the driver's)"};
  static constexpr Param<double> kFps{"fps", 30.0, Range{0, 1000}, "frame rate to ask for (0: the driver's)"};
  static constexpr Param<std::int64_t> kBuffers{
      "buffers", 4, Range{2, 32}, "mmap buffers (more absorb processing stalls; frames waiting in them add latency)"};
  static constexpr Param<std::int64_t> kTimeout{"timeout_ms", 3000, Range{1, 600000},
                                                "error when no frame arrives for this long (camera stalled)"};
  enum class Corrupt { kSkip, kError };
  static constexpr ChoiceParam kCorrupt{
      "corrupt", Corrupt::kSkip, {{"skip", Corrupt::kSkip}, {"error", Corrupt::kError}},
      "a frame that does not decode: skip it (counted as dropped) or stop with an error"};
  MOODFLOW_NODE_SPEC(kFrames, kDevice, kFormat, kWidth, kHeight, kFps, kBuffers, kTimeout, kCorrupt);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    timeout_ns_ = ctx.param(kTimeout) * 1'000'000;
    skip_corrupt_ = ctx.param(kCorrupt) == Corrupt::kSkip;
    auto dev = io::V4l2Device::open(ctx.param(kDevice));
    if (!dev) return dev.status();
    dev_ = std::move(*dev);
    io::V4l2Config cfg;
    cfg.format = ctx.param(kFormat);
    cfg.width = static_cast<int>(ctx.param(kWidth));
    cfg.height = static_cast<int>(ctx.param(kHeight));
    cfg.fps = ctx.param(kFps);
    cfg.buffers = static_cast<int>(ctx.param(kBuffers));
    Status st = dev_->start(cfg);
    if (!st) {
      dev_.reset();
      return st;
    }
    const io::V4l2Format& f = dev_->format();
    mjpeg_ = f.fourcc != io::kFourccYuyv;
    log_.info(fmt::format("{} ({}): {}", dev_->path(), dev_->info().card, f.describe()));
    last_frame_ns_ = monotonic_now_ns();
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    io::V4l2Capture cap;
    // A short wait, so that a stop request is seen within a few tens of ms even with no frames.
    const auto wait_ms = static_cast<int>(std::min<std::int64_t>(kPollMs, timeout_ns_ / 1'000'000));
    Status st = dev_->read_frame(wait_ms, cap);
    if (!st) {  // e.g. "/dev/video0: the camera went away (unplugged?) 12.345 s into streaming, after 370 frames"
      if (emitted_ == 0) return st;
      return Status(st.code(), fmt::format("{}; last frame at t = {:.3f} s", st.message(), ts::to_seconds(last_ts_)));
    }
    if (!cap) {
      if (ctx.stop_requested()) return Status::end_of_stream();
      const std::int64_t idle = monotonic_now_ns() - last_frame_ns_;
      if (idle > timeout_ns_) {
        return unavailable(fmt::format(
            "{}: no frame for {} ms ({} frames so far{}; the camera stalled?)", dev_->path(), idle / 1'000'000,
            emitted_, emitted_ > 0 ? fmt::format(", last at t = {:.3f} s", ts::to_seconds(last_ts_)) : ""));
      }
      return Status::ok();
    }
    last_frame_ns_ = monotonic_now_ns();
    lost_ += cap.dropped_before;
    if (first_ns_ < 0) first_ns_ = cap.capture_ns;
    const Timestamp t = std::max<Timestamp>((cap.capture_ns - first_ns_) / 1000, last_ts_ + (emitted_ > 0 ? 1 : 0));
    const std::int64_t index = next_index_ + cap.dropped_before;
    next_index_ = index + 1;

    auto w = pool_.acquire();
    Status d = cap.corrupt ? data_loss("the driver flagged the buffer as corrupt (V4L2_BUF_FLAG_ERROR)")
               : mjpeg_    ? jpeg_.decode(cap.data, cap.size, *w)
                           : io::yuyv_to_bgr(cap.data, cap.size, dev_->format().width, dev_->format().height,
                                             dev_->format().bytes_per_line, *w);
    if (!d) {
      ++corrupt_;
      if (skip_corrupt_) {
        ++lost_;  // the next frame says it was lost
        return Status::ok();
      }
      return data_loss(fmt::format("{}: frame {} (sequence {}, t = {:.3f} s): {}", dev_->path(), index, cap.sequence,
                                   ts::to_seconds(t), d.message()));
    }
    w->index = index;
    w->capture_ns = cap.capture_ns;
    w->dropped_before = static_cast<std::uint32_t>(std::min<std::uint64_t>(lost_, UINT32_MAX));
    lost_ = 0;
    ctx.set_entry_ns(cap.capture_ns);  // latency is measured from the glass, not from the dequeue
    ctx.emit_at(kFrames, std::move(w), t);
    last_ts_ = t;
    ++emitted_;
    return Status::ok();
  }

  Status close() override {
    if (dev_ == nullptr) return Status::ok();
    log_.info(fmt::format("{}: {} frames, {} dropped (sequence gaps), {} corrupt{}", dev_->path(), emitted_,
                          dev_->dropped(), corrupt_, skip_corrupt_ && corrupt_ > 0 ? " (skipped)" : ""));
    dev_.reset();  // STREAMOFF, munmap, close
    return Status::ok();
  }

 private:
  NodeLog log_;
  static constexpr std::int64_t kPollMs = 20;
  std::unique_ptr<io::V4l2Device> dev_;
  io::MjpegDecoder jpeg_;
  PacketPool<VideoFrame> pool_;
  bool mjpeg_ = true;
  bool skip_corrupt_ = true;
  std::int64_t timeout_ns_ = 0;
  std::int64_t last_frame_ns_ = 0;
  std::int64_t first_ns_ = -1;
  std::int64_t next_index_ = 0;
  std::uint64_t lost_ = 0;  // dropped or skipped since the last emitted frame
  std::uint64_t emitted_ = 0;
  std::uint64_t corrupt_ = 0;
  Timestamp last_ts_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(v4l2_camera, V4l2Camera);

}  // namespace moodflow
