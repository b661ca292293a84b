// video_file: frames of any container/codec FFmpeg reads, stamped with the file's presentation
// timestamps (µs from the container's start, so variable frame rates come out right and a media_file's
// audio of the same file shares the time base). Backends: FFmpeg's libraries directly (default; exact
// timestamps for every frame), or OpenCV videoio (its CAP_PROP_POS_MSEC, which is relative to the video
// stream's start and unreliable for the last frames a decoder flushes). Start/stop times, looping
// (timestamps keep increasing), resizing, colour format. Payloads come from a pool.
#include <filesystem>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "common/frame_mat.hpp"
#include "color_param.hpp"
#include "io/model/av_reader.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class VideoFile final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Video frames from a file (mp4, mkv, avi, flv, mpg, ...) via OpenCV/FFmpeg, at the file's timestamps.";
  static constexpr Out<VideoFrame> kFrames{"frames", "decoded frames, stamped with their presentation time"};
  static constexpr Param<Path> kPath{"path", Required{}, "the video file"};
  static constexpr Param<double> kStart{"start", 0.0, Range{0, 1e7}, "skip frames before this time (s)"};
  static constexpr Param<double> kStop{"stop", 0.0, Range{0, 1e7}, "end before this time (s); 0: the end"};
  static constexpr Param<bool> kLoop{"loop", false, "start again at the end (timestamps keep increasing)"};
  static constexpr Param<double> kDuration{"duration", 0.0, Range{0, 1e7}, "end once this much stream time (s) has been emitted; 0: no limit (with loop: a soak or a benchmark of fixed length)"};
  static constexpr Param<std::int64_t> kWidth{"width", 0, Range{0, 16384}, "resize to this width (0: keep)"};
  static constexpr Param<std::int64_t> kHeight{"height", 0, Range{0, 16384}, "resize to this height (0: keep)"};
  static constexpr const auto& kColor = io::kColorParam;
  enum class Backend { kFfmpeg, kOpenCv };
  static constexpr ChoiceParam kBackend{"backend", Backend::kFfmpeg, {{"ffmpeg", Backend::kFfmpeg}, {"opencv", Backend::kOpenCv}},
                                        "decoder: FFmpeg directly, or OpenCV videoio"};
  MOODFLOW_NODE_SPEC(kFrames, kPath, kStart, kStop, kLoop, kDuration, kWidth, kHeight, kColor, kBackend);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    path_ = ctx.param(kPath);
    start_ = ts::from_seconds(ctx.param(kStart));
    stop_ = ctx.param(kStop) > 0 ? ts::from_seconds(ctx.param(kStop)) : ts::kMax;
    loop_ = ctx.param(kLoop);
    duration_ = ctx.param(kDuration) > 0 ? ts::from_seconds(ctx.param(kDuration)) : ts::kMax;
    size_ = cv::Size(static_cast<int>(ctx.param(kWidth)), static_cast<int>(ctx.param(kHeight)));
    format_ = ctx.param(kColor);
    opencv_ = ctx.param(kBackend) == Backend::kOpenCv;
    if (stop_ <= start_) return invalid_argument(fmt::format("stop ({} s) must be after start", ctx.param(kStop)));
    return reopen();
  }

  Status process(ProcessContext& ctx) override {
    for (;;) {
      auto w = pool_.acquire();
      Timestamp pts = 0;
      auto got = read(*w, pts);
      if (!got) return got.status();
      if (!*got) {
        if (frames_this_pass_ == 0) {
          return frames_ == 0 ? data_loss(fmt::format("{}: no video frame could be decoded", path_))
                              : data_loss(fmt::format("{}: no frame between start and stop", path_));
        }
        if (!loop_) return Status::end_of_stream();
        offset_ = last_ + frame_period() - first_of_pass_;
        if (Status s = reopen(); !s.is_ok()) return s;
        continue;
      }
      if (pts < start_) continue;
      if (pts >= stop_) {
        if (!loop_) return Status::end_of_stream();
        offset_ = last_ + frame_period() - first_of_pass_;
        if (Status s = reopen(); !s.is_ok()) return s;
        continue;
      }
      if (frames_this_pass_ == 0) first_of_pass_ = pts - start_;
      Timestamp t = pts - start_ + offset_;
      if (t <= last_) t = last_ + 1;  // a file with repeated or decreasing timestamps stays monotonic
      if (t >= duration_) return Status::end_of_stream();
      last_ = t;
      w->index = frames_++;
      w->capture_ns = 0;
      w->dropped_before = 0;
      ctx.mark_restart(frames_this_pass_ == 0 && w->index > 0);  // a loop: the pass starts again
      ++frames_this_pass_;
      ctx.emit_at(kFrames, std::move(w), t);
      return Status::ok();
    }
  }

 private:
  NodeLog log_;
  // The next frame into `f` and its presentation time; false at the end of the file.
  Result<bool> read(VideoFrame& f, Timestamp& pts) {
    if (opencv_) {
      if (!cap_.read(mat_) || mat_.empty()) return false;
      pts = ts::from_seconds(cap_.get(cv::CAP_PROP_POS_MSEC) / 1000.0);
      convert(f);
      return true;
    }
    Timestamp ats = 0;
    std::int64_t first = 0;
    auto k = reader_->next(f, pts, scratch_, first, ats);
    if (!k) return k.status();
    if (*k == media::AvReader::Kind::kEnd && !warned_truncation_) {
      warned_truncation_ = true;  // once, not once per loop
      if (const std::string note = reader_->truncation_note(); !note.empty()) log_.warn(note);
    }
    return *k == media::AvReader::Kind::kVideo;
  }
  Status reopen() {
    if (!std::filesystem::exists(path_)) return not_found(fmt::format("{}: no such file", path_));
    if (!opencv_) {
      media::AvOptions o;
      o.audio = false;
      o.width = size_.width;
      o.height = size_.height;
      o.format = format_;
      auto r = media::AvReader::open(path_, o);
      if (!r) return r.status();
      reader_ = std::move(*r);
      fps_ = reader_->info().fps;
      frames_this_pass_ = 0;
      return Status::ok();
    }
    cap_.release();
    if (!cap_.open(path_, cv::CAP_FFMPEG) || !cap_.isOpened()) {
      return invalid_argument(fmt::format("{}: not a video file FFmpeg can read (or no video stream)", path_));
    }
    fps_ = cap_.get(cv::CAP_PROP_FPS);
    frames_this_pass_ = 0;
    return Status::ok();
  }
  Timestamp frame_period() const { return fps_ > 0 ? ts::from_seconds(1.0 / fps_) : 33'333; }
  void convert(VideoFrame& f) {
    const cv::Mat* m = &mat_;
    if (size_.width > 0 || size_.height > 0) {
      cv::Size s(size_.width > 0 ? size_.width : mat_.cols, size_.height > 0 ? size_.height : mat_.rows);
      cv::resize(mat_, resized_, s, 0, 0, cv::INTER_AREA);
      m = &resized_;
    }
    if (format_ == PixelFormat::kBgr8) {
      assign(f, *m, format_);
    } else {
      cv::cvtColor(*m, converted_, format_ == PixelFormat::kGray8 ? cv::COLOR_BGR2GRAY : cv::COLOR_BGR2RGB);
      assign(f, converted_, format_);
    }
  }

  std::string path_;
  Timestamp start_ = 0, stop_ = ts::kMax, offset_ = 0, last_ = ts::kMin, first_of_pass_ = 0, duration_ = ts::kMax;
  bool loop_ = false;
  cv::Size size_;
  PixelFormat format_ = PixelFormat::kBgr8;
  bool opencv_ = false;
  std::unique_ptr<media::AvReader> reader_;
  bool warned_truncation_ = false;
  std::vector<float> scratch_;
  cv::VideoCapture cap_;
  cv::Mat mat_, resized_, converted_;
  double fps_ = 0;
  std::int64_t frames_ = 0, frames_this_pass_ = 0;
  PacketPool<VideoFrame> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(video_file, VideoFile);

}  // namespace moodflow
