// audio_file: WAV/FLAC/OGG/MP3 (libsndfile) as fixed-size AudioBlocks stamped by sample count, mixed
// down to mono and resampled to the graph's rate (libsamplerate) unless told otherwise.
// Buffers are reused: nothing is allocated per block in steady state.
#include <fmt/format.h>


#include "audio_blocks.hpp"
#include "io/model/audio_reader.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class AudioFile final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Audio blocks from a sound file (WAV, FLAC, OGG, MP3), resampled and mixed down, stamped by sample count.";
  static constexpr Out<AudioBlock> kAudio{"audio", "audio blocks"};
  static constexpr Param<Path> kPath{"path", Required{}, "the audio file"};
  static constexpr Param<std::int64_t> kRate{"sample_rate", 16000, Range{0, 384000}, "output rate (Hz; 0: the file's)"};
  static constexpr Param<bool> kResample{"resample", true, "convert other rates (false: a rate mismatch is an error)"};
  static constexpr Param<std::int64_t> kBlock{"block_frames", 320, Range{1, 1 << 20}, "samples per block"};
  static constexpr Param<bool> kMono{"mono", true, "mix down to one channel"};
  static constexpr Param<double> kStart{"start", 0.0, Range{0, 1e7}, "start at this time in the file (s)"};
  static constexpr Param<double> kStop{"stop", 0.0, Range{0, 1e7}, "end at this time (s); 0: the end"};
  MOODFLOW_NODE_SPEC(kAudio, kPath, kRate, kResample, kBlock, kMono, kStart, kStop);

  Status open(OpenContext& ctx) override {
    path_ = ctx.param(kPath);
    auto r = media::AudioReader::open(path_);
    if (!r) return r.status();
    reader_ = std::move(*r);
    if (!reader_->truncation_note().empty()) ctx.log().warn(reader_->truncation_note());
    in_rate_ = reader_->sample_rate();
    out_rate_ = ctx.param(kRate) > 0 ? static_cast<int>(ctx.param(kRate)) : in_rate_;
    mono_ = ctx.param(kMono);
    channels_ = mono_ ? 1 : reader_->channels();
    if (out_rate_ != in_rate_) {
      if (!ctx.param(kResample)) {
        return invalid_argument(fmt::format("{}: the file is {} Hz but the graph wants {} Hz (set resample = true "
                                            "to convert)",
                                            path_, in_rate_, out_rate_));
      }
      auto rs = media::Resampler::create(in_rate_, out_rate_, channels_);
      if (!rs) return rs.status();
      resampler_ = std::move(*rs);
    }
    const std::int64_t start = static_cast<std::int64_t>(ctx.param(kStart) * in_rate_);
    end_ = ctx.param(kStop) > 0 ? static_cast<std::int64_t>(ctx.param(kStop) * in_rate_) : reader_->frames();
    if (start > 0) {
      if (Status s = reader_->seek(start); !s.is_ok()) return s;
    }
    pos_ = start;
    chunker_.reset(out_rate_, channels_, ctx.param(kBlock), 0);
    read_.resize(static_cast<std::size_t>(kReadFrames) * static_cast<std::size_t>(reader_->channels()));
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const std::int64_t want = std::min<std::int64_t>(kReadFrames, end_ - pos_);
    std::int64_t got = 0;
    if (want > 0) {
      auto n = reader_->read(read_.data(), want);
      if (!n) return n.status();
      got = *n;
    }
    pos_ += got;
    const bool end = got == 0;
    chunk_.assign(read_.begin(), read_.begin() + static_cast<long>(got * reader_->channels()));
    if (mono_) media::mix_to_mono(chunk_, reader_->channels());
    if (resampler_) {
      out_.clear();
      if (Status s = resampler_->process(chunk_.data(), got, end, out_); !s.is_ok()) return s;
      chunker_.append(out_.data(), out_.size());
    } else {
      chunker_.append(chunk_.data(), chunk_.size());
    }
    chunker_.emit(ctx, kAudio, pool_, end);
    return end ? Status::end_of_stream() : Status::ok();
  }

 private:
  static constexpr std::int64_t kReadFrames = 4096;
  std::string path_;
  std::unique_ptr<media::AudioReader> reader_;
  std::unique_ptr<media::Resampler> resampler_;
  int in_rate_ = 0, out_rate_ = 0, channels_ = 1;
  bool mono_ = true;
  std::int64_t pos_ = 0, end_ = 0;
  std::vector<float> read_, chunk_, out_;
  io::BlockChunker chunker_;
  PacketPool<AudioBlock> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(audio_file, AudioFile);

}  // namespace moodflow
