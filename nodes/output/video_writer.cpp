// video_writer: any frame stream to a video file through FFmpeg (OpenCV videoio): H.264 in .mp4 (what every player
// and browser plays; MPEG-4 Part 2 when this FFmpeg has no H.264 encoder, said once on stderr), FFV1 (lossless) in
// .mkv, MJPEG in .avi. The file's size is the first frame's; a frame of another size is an error naming the node and
// the timestamp. Timing: `timestamps` (default) keeps each frame at its time on a constant-rate timeline (a gap
// repeats the last frame — up to 10 s; a longer jump is reported and the timeline goes on from there — a frame early
// for its slot is dropped; both counted), `frames` writes one per frame. The container is finalised at close, also
// after an error or Ctrl-C; since OpenCV's writer reports no write errors, the path is tried for writing at open and
// the finished file is checked at close (it must open and hold at least 90% of the frames written), else an error
// naming the file.
#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class VideoWriter final : public Node {
 public:
  static constexpr std::string_view kDoc = "Encodes a frame stream to .mp4 (H.264), .mkv (FFV1) or .avi (MJPEG).";
  static constexpr In<VideoFrame> kFrames{"frames", "frames to encode"};
  static constexpr Param<Path> kPath{"path", Required{}, "output file: .mp4, .mkv or .avi (replaced)"};
  enum class Codec { kAuto, kH264, kMpeg4, kFfv1, kMjpeg };
  static constexpr ChoiceParam kCodec{"codec", Codec::kAuto,
                                      {{"auto", Codec::kAuto}, {"h264", Codec::kH264}, {"mpeg4", Codec::kMpeg4},
                                       {"ffv1", Codec::kFfv1}, {"mjpeg", Codec::kMjpeg}},
                                      "auto: by the file's extension"};
  static constexpr Param<double> kFps{"fps", 0.0, Range{0, 1000}, "the file's frame rate; 0: the stream's (its first two frames' interval)"};
  enum class Timing { kTimestamps, kFrames };
  static constexpr ChoiceParam kTiming{"timing", Timing::kTimestamps,
                                       {{"timestamps", Timing::kTimestamps}, {"frames", Timing::kFrames}},
                                       "timestamps: frames at their time (gaps repeat the last); frames: one per frame"};
  MOODFLOW_NODE_SPEC(kFrames, kPath, kCodec, kFps, kTiming);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    path_ = ctx.param(kPath);
    id_ = ctx.node_id();
    fps_ = ctx.param(kFps);
    by_time_ = ctx.param(kTiming) == Timing::kTimestamps;
    codec_ = ctx.param(kCodec);
    const std::string ext = path_.size() >= 4 ? path_.substr(path_.size() - 4) : "";
    if (codec_ == Codec::kAuto) codec_ = ext == ".mkv" ? Codec::kFfv1 : ext == ".avi" ? Codec::kMjpeg : Codec::kH264;
    // OpenCV's writer reports no write errors: find a path that cannot be written (read-only, /dev/full) now, by
    // writing a byte, and check the finished file at close.
    {
      // A character device (/dev/full) is tried itself; a regular file by one beside it, so that an existing file is
      // left as it is; a pipe is not tried (a byte would go into the stream).
      std::error_code ec;
      const bool device = std::filesystem::is_character_file(path_, ec);
      const bool pipe = std::filesystem::is_fifo(path_, ec);
      const std::string probe_path = device ? path_ : path_ + ".probe";
      bool ok = pipe;
      if (!pipe) {
        std::ofstream probe(probe_path, std::ios::binary | std::ios::app);
        probe.put('\0');
        probe.flush();
        ok = static_cast<bool>(probe);
      }
      if (!device && !pipe) std::filesystem::remove(probe_path, ec);
      if (!ok) return io_error(fmt::format("{}: {}: cannot write (read-only, or disk full?)", id_, path_));
    }
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const VideoFrame* f = ctx.get(kFrames);
    if (f == nullptr) return Status::ok();
    cv::Mat m = as_mat(*f);
    if (f->format == PixelFormat::kGray8) cv::cvtColor(m, bgr_, cv::COLOR_GRAY2BGR), m = bgr_;
    if (f->format == PixelFormat::kRgb8) cv::cvtColor(m, bgr_, cv::COLOR_RGB2BGR), m = bgr_;  // OpenCV writes BGR
    if (!writer_.isOpened()) {
      // The first frame waits for the second when the rate comes from the stream.
      if (fps_ <= 0 && first_.empty()) {
        m.copyTo(first_);
        t0_ = ctx.timestamp();
        return Status::ok();
      }
      if (fps_ <= 0) fps_ = rate_from(ctx.timestamp() - t0_, log_);
      if (first_.empty()) t0_ = ctx.timestamp();
      if (Status s = start(first_.empty() ? m.size() : first_.size()); !s.is_ok()) return s;
      if (!first_.empty()) {
        if (first_.size() != m.size()) return size_error(*f, m, ctx.timestamp());
        writer_.write(first_), ++written_;
        first_.copyTo(last_);
        first_.release();
      }
    }
    if (m.size() != size_) return size_error(*f, m, ctx.timestamp());
    if (!by_time_) {
      writer_.write(m), ++written_;
      return Status::ok();
    }
    const long long slot = std::llround(ts::to_seconds(ctx.timestamp() - t0_) * fps_);
    if (slot < written_) {
      ++dropped_;
      return Status::ok();
    }
    if (slot - written_ > static_cast<long long>(kMaxGapS * fps_)) {
      // A jump in the timestamps (a file's broken time stamps, a long pause): not kMaxGapS of frozen frames;
      // the timeline goes on from here.
      log_.warn(fmt::format("{}: a gap of {:.1f} s before {:.3f} s is not filled (more than {:.0f} s); the video goes on from there", path_, static_cast<double>(slot - written_) / fps_, ts::to_seconds(ctx.timestamp()), kMaxGapS));
      t0_ += ts::from_seconds(static_cast<double>(slot - written_) / fps_);
      ++skipped_gaps_;
    } else {
      while (written_ < slot) writer_.write(last_), ++written_, ++repeated_;
    }
    writer_.write(m), ++written_;
    m.copyTo(last_);
    return Status::ok();
  }

  Status close() override {
    if (!writer_.isOpened() && !first_.empty()) {  // one frame only
      if (fps_ <= 0) fps_ = 30;
      if (start(first_.size()).is_ok()) writer_.write(first_), ++written_;
    }
    if (!writer_.isOpened()) return Status::ok();
    writer_.release();
    if (repeated_ + dropped_ > 0)
      log_.info(fmt::format("{}: {} frames written ({} repeated for gaps, {} dropped as early)", path_, written_, repeated_, dropped_));
    return verify();
  }

 private:
  NodeLog log_;
  // A frame interval as a rate, snapped to the nearest common one (29.97 = 30000/1001) within 3%: containers with
  // millisecond timestamps (FLV) give 33 or 34 ms for 30 fps, and a rate off by 1-2% would repeat a frame every
  // 50-100 on the timestamp timeline.
  static double rate_from(Timestamp dt, const NodeLog& log_) {
    double r = dt > 0 ? 1.0 / ts::to_seconds(dt) : 30.0;
    if (r < 1 || r > 240) {  // two frames with (nearly) the same time stamp, or far apart: not a frame rate
      log_.warn(fmt::format("the first two frames are {:.6f} s apart; writing 30 fps (set 'fps' to choose)", ts::to_seconds(dt)));
      r = 30.0;
    }
    double best = r, err = 0.03;
    for (double c : {24000.0 / 1001, 24.0, 25.0, 30000.0 / 1001, 30.0, 50.0, 60000.0 / 1001, 60.0})
      if (std::abs(r - c) / c < err) best = c, err = std::abs(r - c) / c;
    return best;
  }

  // The finished file must open as a video and hold (nearly) every frame written: OpenCV's writer does not report
  // a failed write (disk full, a file size limit), FFmpeg only leaves a file that does not open or ends early.
  Status verify() const {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path_, ec)) return Status::ok();  // /dev/null, a pipe: nothing to reopen
    cv::VideoCapture check(path_, cv::CAP_FFMPEG);
    if (!check.isOpened()) return io_error(fmt::format("{}: {}: write failed: the finished file does not open as a video (disk full?)", id_, path_));
    const double n = check.get(cv::CAP_PROP_FRAME_COUNT);
    if (n > 0 && n < 0.9 * static_cast<double>(written_))
      return io_error(fmt::format("{}: {}: write failed: the file holds {:.0f} of {} frames (disk full?)", id_, path_, n, written_));
    return Status::ok();
  }

  Status size_error(const VideoFrame& f, const cv::Mat& m, Timestamp t) const {
    return invalid_argument(fmt::format("{}: frame {} at {:.3f} s is {}x{}, the video is {}x{}", id_, f.index, ts::to_seconds(t), m.cols, m.rows,
                                        size_.width, size_.height));
  }

  Status start(cv::Size size) {
    size_ = size;
    auto open = [&](Codec c) {
      return writer_.open(path_, cv::CAP_FFMPEG, fourcc(c), fps_, size, true);
    };
    if (open(codec_)) return Status::ok();
    if (codec_ == Codec::kH264 && open(Codec::kMpeg4)) {
      log_.warn(fmt::format("no H.264 encoder in this FFmpeg: {} is MPEG-4 Part 2", path_));
      return Status::ok();
    }
    return io_error(fmt::format("{}: {}: cannot open a {} writer for {}x{} frames", id_, path_, kCodec.word(codec_),
                                size.width, size.height));
  }

  static int fourcc(Codec c) {
    switch (c) {
      case Codec::kH264: return cv::VideoWriter::fourcc('a', 'v', 'c', '1');
      case Codec::kMpeg4: return cv::VideoWriter::fourcc('m', 'p', '4', 'v');
      case Codec::kFfv1: return cv::VideoWriter::fourcc('F', 'F', 'V', '1');
      case Codec::kMjpeg:
      case Codec::kAuto: break;
    }
    return cv::VideoWriter::fourcc('M', 'J', 'P', 'G');
  }

  std::string path_, id_;
  Codec codec_ = Codec::kAuto;
  double fps_ = 30;
  bool by_time_ = true;
  cv::VideoWriter writer_;
  cv::Size size_;
  cv::Mat bgr_, last_, first_;
  Timestamp t0_ = 0;
  long long written_ = 0, repeated_ = 0, dropped_ = 0, skipped_gaps_ = 0;
  static constexpr double kMaxGapS = 10.0;  // longer gaps in the timestamps are not filled with repeats
};

}  // namespace

MOODFLOW_REGISTER_NODE(video_writer, VideoWriter);

}  // namespace moodflow
