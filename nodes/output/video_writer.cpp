// video_writer: any frame stream to a video file through FFmpeg (OpenCV videoio): H.264 in .mp4 (what every player
// and browser plays; MPEG-4 Part 2 when this FFmpeg has no H.264 encoder, said once on stderr), FFV1 (lossless) in
// .mkv, MJPEG in .avi. The file's size is the first frame's; a frame of another size is an error naming the node and
// the timestamp. Timing: `timestamps` (default) keeps each frame at its time on a constant-rate timeline (a gap
// repeats the last frame — up to 10 s; a longer jump is reported and the timeline goes on from there — a frame early
// for its slot is dropped; both counted), `frames` writes one per frame. The container is finalised at close, also
// after an error or Ctrl-C; since OpenCV's writer reports no write errors, the path is tried for writing at open and
// the finished file is checked at close (it must open and hold at least 90% of the frames written), else an error
// naming the file.
// Sound: the optional `audio` is muxed in, AAC in .mp4, FLAC in .mkv, 16-bit PCM in .avi. OpenCV then writes the video
// alone beside the target (PATH.video.EXT), the sound is encoded as it comes (io/model/av_mux.hpp), and close() copies
// the video's packets and the sound into PATH and removes the other file; if that fails, the video alone goes to PATH.
// A block plays at its timestamp's place on the video's timeline (the first frame's time is 0): sound before the
// first frame is cut, a gap is filled with silence, a late start is padded, and the track ends with the video. So a
// sound plays within half a frame (a frame's rounding to its slot) plus 2 ms (AudioTrack::kJoinUs) of the frame
// with its timestamp. That holds on the `timestamps` timeline; with `frames` the sound keeps its own time. A block
// waits until a frame at or after its time has been placed, so a jump in the frames' time cuts the sound with them.
// A change of rate or channels and a non-finite sample are errors naming the node and the time (what came before
// is kept); sound without a frame writes no file and says so.
#include <fmt/format.h>

#include <cmath>
#include <deque>
#include <filesystem>
#include <fstream>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "common/frame_mat.hpp"
#include "io/model/av_mux.hpp"
#include "moodflow/registry.hpp"
#include "common/binary_file.hpp"

namespace moodflow {
namespace {

class VideoWriter final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Encodes a frame stream to .mp4 (H.264), .mkv (FFV1) or .avi (MJPEG), with the sound in sync (AAC, FLAC, PCM).";
  static constexpr In<VideoFrame> kFrames{"frames", "frames to encode"};
  static constexpr In<AudioBlock> kAudio{"audio", "sound to mux in at its time: AAC in .mp4, FLAC in .mkv, PCM in .avi", PortFlags::kOptional};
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
  MOODFLOW_NODE_SPEC(kFrames, kAudio, kPath, kCodec, kFps, kTiming);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    path_ = ctx.param(kPath);
    id_ = ctx.node_id();
    fps_ = ctx.param(kFps);
    by_time_ = ctx.param(kTiming) == Timing::kTimestamps;
    codec_ = ctx.param(kCodec);
    const std::string ext = path_.size() >= 4 ? path_.substr(path_.size() - 4) : "";
    if (codec_ == Codec::kAuto) codec_ = ext == ".mkv" ? Codec::kFfv1 : ext == ".avi" ? Codec::kMjpeg : Codec::kH264;
    has_audio_ = ctx.connected(kAudio);
    audio_codec_ = ext == ".mkv" ? media::AudioCodec::kFlac : ext == ".avi" ? media::AudioCodec::kPcm16 : media::AudioCodec::kAac;
    video_path_ = has_audio_ ? path_ + ".video" + std::filesystem::path(path_).extension().string() : path_;
    if (Status s = create_parent_folders(path_); !s.is_ok()) return s;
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
      // The sound is muxed into a new file at close, which a device or a pipe cannot be (and the video's file goes
      // beside it).
      if (has_audio_ && (device || pipe)) return invalid_argument(fmt::format("{}: {}: a file with sound must be a regular file", id_, path_));
    }
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    if (Packet a = ctx.take(kAudio); !a.empty()) {
      if (Status s = hold_audio(std::move(a)); !s.is_ok()) return s;
    }
    const VideoFrame* f = ctx.get(kFrames);
    if (f == nullptr) return Status::ok();
    Status s = write_frame(*f, ctx.timestamp());
    last_frame_ = ctx.timestamp();
    if (s.is_ok() && track_) s = place_audio(ctx.timestamp());
    return s;
  }

  Status close() override {
    if (!writer_.isOpened() && !first_.empty()) {  // one frame only
      if (fps_ <= 0) fps_ = 30;
      if (start(first_.size()).is_ok()) writer_.write(first_), ++written_;
    }
    if (!writer_.isOpened()) {
      if (audio_blocks_ > 0) log_.warn(fmt::format("{}: sound but no video frames: no file written", path_));
      return Status::ok();
    }
    writer_.release();
    if (repeated_ + dropped_ > 0)
      log_.info(fmt::format("{}: {} frames written ({} repeated for gaps, {} dropped as early)", path_, written_, repeated_, dropped_));
    if (has_audio_) {
      if (Status s = mux_sound(); !s.is_ok()) return s;
    }
    return verify();
  }

 private:
  Status write_frame(const VideoFrame& f, Timestamp t) {
    cv::Mat m = as_mat(f);
    if (f.format == PixelFormat::kGray8) cv::cvtColor(m, bgr_, cv::COLOR_GRAY2BGR), m = bgr_;
    if (f.format == PixelFormat::kRgb8) cv::cvtColor(m, bgr_, cv::COLOR_RGB2BGR), m = bgr_;  // OpenCV writes BGR
    if (!writer_.isOpened()) {
      // The first frame waits for the second when the rate comes from the stream.
      if (fps_ <= 0 && first_.empty()) {
        m.copyTo(first_);
        t0_ = t;
        return Status::ok();
      }
      if (fps_ <= 0) fps_ = rate_from(t - t0_, log_);
      if (first_.empty()) t0_ = t;
      if (Status s = start(first_.empty() ? m.size() : first_.size()); !s.is_ok()) return s;
      if (!first_.empty()) {
        if (first_.size() != m.size()) return size_error(f, m, t);
        writer_.write(first_), ++written_;
        first_.copyTo(last_);
        first_.release();
      }
    }
    if (m.size() != size_) return size_error(f, m, t);
    if (!by_time_) {
      writer_.write(m), ++written_;
      return Status::ok();
    }
    const long long slot = std::llround(ts::to_seconds(t - t0_) * fps_);
    if (slot < written_) {
      ++dropped_;
      return Status::ok();
    }
    if (slot - written_ > static_cast<long long>(kMaxGapS * fps_)) {
      // A jump in the timestamps (a file's broken time stamps, a long pause): not kMaxGapS of frozen frames;
      // the timeline goes on from here.
      log_.warn(fmt::format("{}: a gap of {:.1f} s before {:.3f} s is not filled (more than {:.0f} s); the video goes on from there", path_, static_cast<double>(slot - written_) / fps_, ts::to_seconds(t), kMaxGapS));
      t0_ += ts::from_seconds(static_cast<double>(slot - written_) / fps_);
      ++skipped_gaps_;
    } else {
      while (written_ < slot) writer_.write(last_), ++written_, ++repeated_;
    }
    writer_.write(m), ++written_;
    m.copyTo(last_);
    return Status::ok();
  }

  // A block waits in `pending_` (shared, not copied) until a frame at or after its time has found its place, since
  // that frame may move the timeline (t0_ after a jump). The track opens with the first block, which sets its rate.
  Status hold_audio(Packet p) {
    const AudioBlock& b = p.get<AudioBlock>();
    const Timestamp t = p.timestamp();
    if (!track_) {
      auto track = media::AudioTrack::open(audio_codec_, b.sample_rate, b.channels);
      if (!track) return Status(track.status().code(), fmt::format("{}: audio at {:.3f} s: {}", id_, ts::to_seconds(t), track.status().message()));
      track_ = std::move(*track);
    } else if (b.sample_rate != track_->sample_rate() || b.channels != track_->channels()) {
      return invalid_argument(fmt::format("{}: audio at {:.3f} s is {} Hz x{}, the sound track is {} Hz x{}", id_, ts::to_seconds(t),
                                          b.sample_rate, b.channels, track_->sample_rate(), track_->channels()));
    }
    const auto channels = static_cast<std::size_t>(b.channels);
    for (std::size_t i = 0; i < b.samples.size(); ++i) {
      if (!std::isfinite(b.samples[i])) {
        return invalid_argument(fmt::format("{}: audio at {:.3f} s: sample {} of channel {} is {}", id_, ts::to_seconds(t), i / channels,
                                            i % channels, b.samples[i]));
      }
    }
    ++audio_blocks_;
    pending_.push_back(std::move(p));
    // Blocks that can reach no frame any more are let go, so memory stays flat when the frames stop and the sound
    // goes on: before the first frame, those that end by now (the first frame comes now or later and cuts them);
    // once no frame has come for longer than a gap is filled, those that end a frame before now (the timeline jumps
    // to the next frame and cuts them).
    const double period = 1.0 / (fps_ > 0 ? fps_ : 30.0);
    Timestamp horizon = ts::kMin;
    if (t0_ == ts::kUnset) horizon = t;
    else if (ts::to_seconds(t - last_frame_) > kMaxGapS + 2 * period) horizon = t - ts::from_seconds(period);
    while (!pending_.empty() && end_of(pending_.front()) <= horizon) {
      unplaced_ += pending_.front().get<AudioBlock>().frames();
      pending_.pop_front();
    }
    return Status::ok();
  }

  static Timestamp end_of(const Packet& p) {
    const AudioBlock& b = p.get<AudioBlock>();
    return p.timestamp() + static_cast<Timestamp>(std::llround(static_cast<double>(b.frames()) * 1e6 / b.sample_rate));
  }

  // After the frame at `t`: the blocks up to its time go onto the track, at their place from the first frame.
  Status place_audio(Timestamp t) {
    if (Status s = track_->encode_until(t - t0_); !s.is_ok()) return s;
    return place_pending(t);
  }
  Status place_pending(Timestamp up_to) {
    while (!pending_.empty() && pending_.front().timestamp() <= up_to) {
      const Packet p = std::move(pending_.front());
      pending_.pop_front();
      const AudioBlock& b = p.get<AudioBlock>();
      if (Status s = track_->add(p.timestamp() - t0_, b.samples.data(), b.frames()); !s.is_ok()) {
        return Status(s.code(), fmt::format("{}: audio at {:.3f} s: {}", id_, ts::to_seconds(p.timestamp()), s.message()));
      }
    }
    return Status::ok();
  }

  // The finished video and the sound into `path_`: what is held is placed, the track ends where the video does.
  // Should that fail, the video alone goes to `path_`, so nothing already written is lost.
  Status mux_sound() {
    Status st;
    if (track_) {
      st = place_pending(ts::kMax);
      if (st.is_ok()) st = track_->finish(ts::from_seconds(static_cast<double>(written_) / fps_));
    } else {
      log_.warn(fmt::format("{}: `audio` is connected but no sound went in (none arrived, or it was refused): the file has none", path_));
    }
    if (st.is_ok()) st = media::mux(video_path_, path_, track_.get());
    std::error_code ec;
    if (st.is_ok()) {
      std::filesystem::remove(video_path_, ec);
      if (!track_) return Status::ok();
      const double rate = track_->sample_rate();
      const double filled = static_cast<double>(track_->silence_frames()) / rate;
      const double cut = static_cast<double>(track_->cut_frames() + unplaced_) / rate;
      if (filled + cut > 1 / fps_) {
        log_.info(fmt::format("{}: sound: {:.2f} s of silence filled in (gaps, a late start, to the end), {:.2f} s cut (before the first frame, "
                              "overlaps, in jumps, after the last)", path_, filled, cut));
      }
      return Status::ok();
    }
    std::filesystem::rename(video_path_, path_, ec);
    return Status(st.code(), fmt::format("{}: {}: muxing the sound failed: {}; {}", id_, path_, st.message(),
                                         ec ? fmt::format("the video alone is in {}", video_path_) : "the file holds the video alone"));
  }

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
      return writer_.open(video_path_, cv::CAP_FFMPEG, fourcc(c), fps_, size, true);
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
  std::string video_path_;  // where OpenCV writes: `path_`, or beside it when the sound is muxed in at close
  Codec codec_ = Codec::kAuto;
  double fps_ = 30;
  bool by_time_ = true;
  cv::VideoWriter writer_;
  cv::Size size_;
  cv::Mat bgr_, last_, first_;
  Timestamp t0_ = ts::kUnset, last_frame_ = ts::kUnset;
  long long written_ = 0, repeated_ = 0, dropped_ = 0, skipped_gaps_ = 0;
  bool has_audio_ = false;
  media::AudioCodec audio_codec_ = media::AudioCodec::kAac;
  std::unique_ptr<media::AudioTrack> track_;
  std::deque<Packet> pending_;  // audio blocks after the last frame's time
  long long audio_blocks_ = 0;
  std::int64_t unplaced_ = 0;  // sample frames of blocks let go before they were placed (they could reach no frame)
  static constexpr double kMaxGapS = 10.0;  // longer gaps in the timestamps are not filled with repeats
};

}  // namespace

MOODFLOW_REGISTER_NODE(video_writer, VideoWriter);

}  // namespace moodflow
