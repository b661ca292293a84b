// recorder: writes a session to a directory — video.mkv (FFV1, lossless; or MJPEG in video.avi), audio.wav
// (libsndfile) and timeline.csv, a sidecar with every frame's and block's timestamp and capture time in
// arrival order — so the `recording` source can replay it through any graph, fast or at its original
// pace. The timeline and the WAV header are flushed as it goes, and close() finalises every file, also
// after an error or an interrupt.
#include <cstdio>
#include <filesystem>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "common/frame_mat.hpp"
#include "io/model/audio_reader.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class Recorder final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Records video (FFV1/MJPEG), audio (WAV) and a timeline of every packet's timestamps to a directory.";
  static constexpr In<VideoFrame> kVideo{"video", "frames to record", PortFlags::kOptional};
  static constexpr In<AudioBlock> kAudio{"audio", "audio blocks to record", PortFlags::kOptional};
  static constexpr Param<Path> kDir{"dir", Required{}, "output directory (created; existing files are replaced)"};
  enum class Codec { kFfv1, kMjpeg };
  static constexpr ChoiceParam kCodec{"codec", Codec::kFfv1, {{"ffv1", Codec::kFfv1}, {"mjpeg", Codec::kMjpeg}},
                                      "ffv1: lossless in MKV; mjpeg: in AVI"};
  static constexpr Param<double> kFps{"fps", 30.0, Range{1, 1000}, "nominal frame rate written in the container"};
  enum class Samples { kFloat, kPcm16 };
  static constexpr ChoiceParam kSamples{"audio_format", Samples::kFloat,
                                        {{"float", Samples::kFloat}, {"pcm16", Samples::kPcm16}}, "WAV sample format"};
  MOODFLOW_NODE_SPEC(kVideo, kAudio, kDir, kCodec, kFps, kSamples);

  Status open(OpenContext& ctx) override {
    dir_ = ctx.param(kDir);
    std::error_code ec;
    std::filesystem::create_directories(dir_, ec);
    if (ec) return io_error(fmt::format("{}: cannot create the directory: {}", dir_, ec.message()));
    mjpeg_ = ctx.param(kCodec) == Codec::kMjpeg;
    fps_ = ctx.param(kFps);
    float_ = ctx.param(kSamples) == Samples::kFloat;
    has_video_ = ctx.connected(kVideo);
    has_audio_ = ctx.connected(kAudio);
    const std::string tl = dir_ + "/timeline.csv";
    timeline_ = std::fopen(tl.c_str(), "w");
    if (timeline_ == nullptr) return io_error(fmt::format("{}: cannot write", tl));
    std::fputs("# moodflow recording 1\nstream,index,timestamp_us,capture_ns,frames\n", timeline_);
    std::filesystem::remove(dir_ + "/video.mkv", ec);
    std::filesystem::remove(dir_ + "/video.avi", ec);
    std::filesystem::remove(dir_ + "/audio.wav", ec);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    if (const VideoFrame* f = ctx.get(kVideo)) {
      if (Status s = write_video(*f); !s.is_ok()) return s;
      row("video", video_frames_++, ctx.timestamp(), f->capture_ns, 1);
    }
    if (const AudioBlock* b = ctx.get(kAudio)) {
      if (Status s = write_audio(*b); !s.is_ok()) return s;
      row("audio", audio_blocks_++, ctx.timestamp(), b->capture_ns, b->frames());
    }
    if (++rows_since_flush_ >= 30) return flush();
    return Status::ok();
  }

  Status close() override {
    Status st = flush();
    if (writer_.isOpened()) {
      writer_.release();
      // OpenCV's writer reports no write errors (disk full): the finished video must open and hold the frames the
      // timeline lists.
      const std::string path = dir_ + (mjpeg_ ? "/video.avi" : "/video.mkv");
      cv::VideoCapture check(path, cv::CAP_FFMPEG);
      const double n = check.isOpened() ? check.get(cv::CAP_PROP_FRAME_COUNT) : 0;
      if (st.is_ok() && (!check.isOpened() || (n > 0 && n < 0.9 * static_cast<double>(video_frames_))))
        st = io_error(fmt::format("{}: write failed: the file holds {:.0f} of the {} frames recorded (disk full?)", path, n, video_frames_));
    }
    if (wav_) {
      Status w = wav_->close();
      if (st.is_ok()) st = w;
    }
    if (timeline_ != nullptr) {
      if (std::fclose(timeline_) != 0 && st.is_ok()) st = io_error(fmt::format("{}/timeline.csv: write failed", dir_));
      timeline_ = nullptr;
    }
    return st;
  }

 private:
  Status write_video(const VideoFrame& f) {
    cv::Mat m = as_mat(f);
    if (f.format == PixelFormat::kRgb8) cv::cvtColor(m, bgr_, cv::COLOR_RGB2BGR), m = bgr_;  // the file holds BGR, as OpenCV writes
    if (!writer_.isOpened()) {
      const std::string path = dir_ + (mjpeg_ ? "/video.avi" : "/video.mkv");
      const int fourcc = mjpeg_ ? cv::VideoWriter::fourcc('M', 'J', 'P', 'G') : cv::VideoWriter::fourcc('F', 'F', 'V', '1');
      if (!writer_.open(path, cv::CAP_FFMPEG, fourcc, fps_, m.size(), f.format != PixelFormat::kGray8)) {
        return io_error(fmt::format("{}: cannot open the video writer", path));
      }
      size_ = m.size();
      format_ = f.format;
    }
    if (m.size() != size_ || f.format != format_) {
      return invalid_argument(fmt::format("frame {}x{} differs from the recording's {}x{}", m.cols, m.rows, size_.width,
                                          size_.height));
    }
    writer_.write(m);
    return Status::ok();
  }
  Status write_audio(const AudioBlock& b) {
    if (!wav_) {
      auto w = media::WavWriter::open(dir_ + "/audio.wav", b.sample_rate, b.channels, float_);
      if (!w) return w.status();
      wav_ = std::move(*w);
      rate_ = b.sample_rate;
      channels_ = b.channels;
    }
    if (b.sample_rate != rate_ || b.channels != channels_) {
      return invalid_argument(fmt::format("audio block at {} Hz x{} differs from the recording's {} Hz x{}", b.sample_rate,
                                          b.channels, rate_, channels_));
    }
    return wav_->write(b.samples.data(), b.frames());
  }
  void row(const char* stream, std::int64_t index, Timestamp t, std::int64_t capture, std::int64_t frames) {
    std::fprintf(timeline_, "%s,%lld,%lld,%lld,%lld\n", stream, static_cast<long long>(index), static_cast<long long>(t),
                 static_cast<long long>(capture), static_cast<long long>(frames));
  }
  Status flush() {
    rows_since_flush_ = 0;
    if (timeline_ != nullptr && std::fflush(timeline_) != 0) {
      return io_error(fmt::format("{}/timeline.csv: write failed (disk full?)", dir_));
    }
    return wav_ ? wav_->flush() : Status::ok();
  }

  std::string dir_;
  bool mjpeg_ = false, float_ = true, has_video_ = false, has_audio_ = false;
  double fps_ = 30;
  std::FILE* timeline_ = nullptr;
  cv::VideoWriter writer_;
  cv::Mat bgr_;  // an RGB frame converted for the writer
  cv::Size size_;
  PixelFormat format_ = PixelFormat::kBgr8;
  std::unique_ptr<media::WavWriter> wav_;
  int rate_ = 0, channels_ = 0, rows_since_flush_ = 0;
  std::int64_t video_frames_ = 0, audio_blocks_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(recorder, Recorder);

}  // namespace moodflow
