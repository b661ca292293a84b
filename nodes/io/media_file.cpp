// media_file: video and audio of one media file through FFmpeg (libavformat/libavcodec/libswresample),
// on one time base: µs from the container's start. Video frames carry their presentation timestamps;
// audio comes as fixed-size blocks stamped by sample count from the first audio frame's time.
// Payloads come from pools: nothing is allocated per frame or block in steady state.
#include <fmt/format.h>

#include "audio_blocks.hpp"
#include "color_param.hpp"
#include "io/model/av_reader.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class MediaFile final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Video frames and audio blocks of one media file (FFmpeg), sharing one time base.";
  static constexpr Out<VideoFrame> kFrames{"frames", "decoded video frames at their presentation time"};
  static constexpr Out<AudioBlock> kAudio{"audio", "audio blocks stamped by sample count"};
  static constexpr Param<Path> kPath{"path", Required{}, "the media file"};
  static constexpr Param<bool> kVideo{"decode_video", true, "decode the video stream"};
  static constexpr Param<bool> kAudioOn{"decode_audio", true, "decode the audio stream"};
  static constexpr Param<std::int64_t> kRate{"sample_rate", 16000, Range{0, 384000}, "audio rate (Hz; 0: the file's)"};
  static constexpr Param<std::int64_t> kBlock{"block_frames", 320, Range{1, 1 << 20}, "samples per audio block"};
  static constexpr Param<bool> kMono{"mono", true, "mix audio down to one channel"};
  static constexpr Param<std::int64_t> kWidth{"width", 0, Range{0, 16384}, "resize video to this width (0: keep)"};
  static constexpr Param<std::int64_t> kHeight{"height", 0, Range{0, 16384}, "resize video to this height (0: keep)"};
  static constexpr const auto& kColor = io::kColorParam;
  MOODFLOW_NODE_SPEC(kFrames, kAudio, kPath, kVideo, kAudioOn, kRate, kBlock, kMono, kWidth, kHeight, kColor);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    media::AvOptions o;
    o.video = ctx.param(kVideo);
    o.audio = ctx.param(kAudioOn);
    if (!o.video && !o.audio) return invalid_argument("nothing to decode: decode_video and decode_audio are both false");
    o.audio_rate = static_cast<int>(ctx.param(kRate));
    o.audio_channels = ctx.param(kMono) ? 1 : 0;
    o.width = static_cast<int>(ctx.param(kWidth));
    o.height = static_cast<int>(ctx.param(kHeight));
    o.format = ctx.param(kColor);
    block_ = ctx.param(kBlock);
    rate_ = o.audio_rate;
    mono_ = ctx.param(kMono);
    auto r = media::AvReader::open(ctx.param(kPath), o);
    if (!r) return r.status();
    reader_ = std::move(*r);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    Timestamp vts = 0, ats = 0;
    std::int64_t first = 0;
    auto w = frame_pool_.acquire();
    auto k = reader_->next(*w, vts, samples_, first, ats);
    if (!k) return k.status();
    switch (*k) {
      case media::AvReader::Kind::kVideo:
        w->index = frames_++;
        w->capture_ns = 0;
        w->dropped_before = 0;
        ctx.emit_at(kFrames, std::move(w), vts);
        break;
      case media::AvReader::Kind::kAudio: {
        if (!audio_started_) {
          const int rate = reader_->info().audio_rate;
          const int out_rate = rate_ > 0 ? rate_ : rate;
          chunker_.reset(out_rate, channels(), block_,
                         ats - static_cast<Timestamp>(std::llround(static_cast<double>(first) * 1e6 / out_rate)));
          audio_started_ = true;
        }
        chunker_.append(samples_.data(), samples_.size());
        chunker_.emit(ctx, kAudio, audio_pool_, false);
        break;
      }
      case media::AvReader::Kind::kEnd:
        if (const std::string note = reader_->truncation_note(); !note.empty())
          log_.warn(note);
        if (audio_started_) chunker_.emit(ctx, kAudio, audio_pool_, true);
        return Status::end_of_stream();
    }
    return Status::ok();
  }

 private:
  NodeLog log_;
  int channels() const { return mono_ ? 1 : reader_->info().audio_channels; }
  std::unique_ptr<media::AvReader> reader_;
  std::int64_t block_ = 320, frames_ = 0;
  int rate_ = 0;
  bool mono_ = true, audio_started_ = false;
  std::vector<float> samples_;
  io::BlockChunker chunker_;
  PacketPool<VideoFrame> frame_pool_;
  PacketPool<AudioBlock> audio_pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(media_file, MediaFile);

}  // namespace moodflow
