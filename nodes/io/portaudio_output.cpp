// portaudio_output: plays AudioBlocks on an output device through PortAudio (media/pa_stream.hpp), for
// monitoring. The stream opens on the first block, at its rate and channel count; late data shows up as
// counted underflows. open() checks the device; process() allocates only when the first block opens it.
// `delay`: everything plays that many seconds late, through a delay line that starts silent — e.g. to keep the voice
// with vmc_sender's `delay` when head_motion drives the head. When the input ends the line plays out (the last
// `delay` seconds are not lost); after a stop (Ctrl-C) it is dropped, so the run ends at once.
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "io/model/pa_stream.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow {
namespace {

class PortaudioOutput final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Plays audio blocks on an output device through PortAudio (ALSA), for monitoring; counts underflows "
      "(and, with when_full = \"drop\", blocks dropped because the device buffer was full).";
  static constexpr In<AudioBlock> kAudio{"audio", "float blocks, one rate and channel count for the whole stream"};
  static constexpr Param<std::string> kDevice{
      "device", "", "output device: \"\" = default, an index, or (part of) its name (`moodflow devices` lists inputs)"};
  enum class Latency { kLow, kHigh };
  static constexpr ChoiceParam kLatency{"latency", Latency::kLow, {{"low", Latency::kLow}, {"high", Latency::kHigh}},
                                        "the device's suggested output latency"};
  enum class WhenFull { kBlock, kDrop };
  static constexpr ChoiceParam kWhenFull{
      "when_full", WhenFull::kBlock, {{"block", WhenFull::kBlock}, {"drop", WhenFull::kDrop}},
      "a block that does not fit in the device buffer: wait (paces a replay to real time) or drop it (counted)"};
  static constexpr Param<double> kDelay{"delay", 0.0, Range{0, 30}, "play everything this many seconds late (silence first); 0 = as it comes"};
  MOODFLOW_NODE_SPEC(kAudio, kDevice, kLatency, kWhenFull, kDelay);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    device_ = ctx.param(kDevice);
    low_latency_ = ctx.param(kLatency) == Latency::kLow;
    drop_ = ctx.param(kWhenFull) == WhenFull::kDrop;
    delay_s_ = ctx.param(kDelay);
    // Check the device now, so that a missing one fails before the graph runs (the stream itself opens
    // on the first block, whose rate and channels it takes).
    session_ = std::make_unique<io::PaSession>();
    if (!session_->ok()) return unavailable(session_->error());
    std::string error;
    if (io::find_device(session_->devices(), device_, io::AudioDirection::kOutput, error) < 0) return not_found(error);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const AudioBlock* b = ctx.get(kAudio);
    if (b == nullptr || b->frames() == 0) return Status::ok();
    std::string error;
    if (!stream_) {
      io::PlaybackConfig c;
      c.device = device_;
      c.sample_rate = b->sample_rate;
      c.channels = b->channels;
      c.block_frames = static_cast<int>(b->frames());
      c.low_latency = low_latency_;
      bool missing = false;
      stream_ = io::PlaybackStream::open(c, error, &missing);
      if (!stream_) return missing ? not_found(error) : unavailable(error);
      rate_ = b->sample_rate;
      channels_ = b->channels;
      delay_frames_ = static_cast<std::int64_t>(std::llround(delay_s_ * rate_));
      line_.assign(static_cast<std::size_t>(delay_frames_ * channels_), 0.0f);  // the delay's silence
      log_.info(fmt::format("[{}] {} ({}), {} Hz, {} channel(s), output latency {:.1f} ms", stream_->device().index, stream_->device().name, stream_->device().host_api, rate_, channels_, stream_->output_latency_s() * 1e3));
    }
    if (b->sample_rate != rate_ || b->channels != channels_) {
      return invalid_argument(fmt::format("block at t = {:.6f} s has {} Hz, {} channel(s); the output plays {} Hz, {} "
                                          "channel(s)",
                                          ts::to_seconds(ctx.timestamp()), b->sample_rate, b->channels, rate_, channels_));
    }
    if (delay_frames_ == 0) {
      if (!stream_->write(b->samples.data(), b->frames(), drop_, error)) return unavailable(error);
      return Status::ok();
    }
    if (!play_delayed(b->samples.data(), b->frames(), error)) return unavailable(error);
    return Status::ok();
  }

  // The input has ended: the delayed rest plays out (a stop, Ctrl-C, skips this and ends at once).
  Status finish(ProcessContext& ctx) override {
    if (!stream_ || delay_frames_ == 0 || ctx.stop_requested()) return Status::ok();
    std::string error;
    if (!play_line(error)) return unavailable(error);
    return Status::ok();
  }

  Status close() override {
    if (stream_) {
      stream_->drain();
      log_.info(fmt::format("{} underflows, {:.3f} s played, {} frames dropped{}", stream_->underflows(), static_cast<double>(stream_->frames_written()) / rate_, stream_->frames_dropped(), delay_frames_ > 0 ? fmt::format(" (the first {:.3f} s the delay's silence)", static_cast<double>(delay_frames_) / rate_) : ""));
    }
    stream_.reset();
    session_.reset();
    return Status::ok();
  }

 private:
  NodeLog log_;
  // The delay line holds the last delay_frames_ frames (interleaved), the oldest at pos_. A block plays the oldest
  // frames and takes their place; a block at least as long as the line plays all of it and the block's head, and
  // the line keeps the block's tail.
  bool play_delayed(const float* in, std::int64_t n, std::string& error) {
    const std::int64_t len = delay_frames_;
    if (n >= len) {
      if (!play_line(error) || !play(in, n - len, error)) return false;
      std::copy_n(in + (n - len) * channels_, len * channels_, at(0));
      pos_ = 0;
      return true;
    }
    const std::int64_t first = std::min(n, len - pos_);  // the oldest n frames, in at most two runs
    if (!play(at(pos_), first, error) || !play(at(0), n - first, error)) return false;
    std::copy_n(in, first * channels_, at(pos_));
    std::copy_n(in + first * channels_, (n - first) * channels_, at(0));
    pos_ = (pos_ + n) % len;
    return true;
  }
  // The whole line, oldest first.
  bool play_line(std::string& error) { return play(at(pos_), delay_frames_ - pos_, error) && play(at(0), pos_, error); }
  bool play(const float* p, std::int64_t frames, std::string& error) {
    return frames == 0 || stream_->write(p, frames, drop_, error);
  }
  float* at(std::int64_t frame) { return line_.data() + frame * channels_; }

  std::string device_;
  bool low_latency_ = true, drop_ = false;
  double delay_s_ = 0;
  std::vector<float> line_;
  std::int64_t pos_ = 0, delay_frames_ = 0;
  std::unique_ptr<io::PaSession> session_;
  std::unique_ptr<io::PlaybackStream> stream_;
  int rate_ = 0, channels_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(portaudio_output, PortaudioOutput);

}  // namespace moodflow
