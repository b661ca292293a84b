// portaudio_output: plays AudioBlocks on an output device through PortAudio (media/pa_stream.hpp), for
// monitoring. The stream opens on the first block, at its rate and channel count; late data shows up as
// counted underflows. open() checks the device; process() allocates only when the first block opens it.
#include <fmt/format.h>

#include <cstdio>
#include <memory>

#include "media/pa_stream.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow {

class PortaudioOutput final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Plays audio blocks on an output device through PortAudio (ALSA), for monitoring; counts underflows "
      "(and, with when_full = \"drop\", blocks dropped because the device buffer was full).";
  static constexpr In<AudioBlock> kAudio{"audio", "float blocks, one rate and channel count for the whole stream"};
  static constexpr Param<std::string> kDevice{
      "device", "", "output device: \"\" = default, an index, or (part of) its name (`moodflow devices` lists inputs)"};
  static constexpr Param<Choice> kLatency{"latency", "low", "low|high", "the device's suggested output latency"};
  static constexpr Param<Choice> kWhenFull{
      "when_full", "block", "block|drop",
      "a block that does not fit in the device buffer: wait (paces a replay to real time) or drop it (counted)"};
  MOODFLOW_NODE_SPEC(kAudio, kDevice, kLatency, kWhenFull);

  Status open(OpenContext& ctx) override {
    id_ = ctx.node_id();
    device_ = ctx.param(kDevice);
    low_latency_ = ctx.param(kLatency) == "low";
    drop_ = ctx.param(kWhenFull) == "drop";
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
      std::fprintf(stderr, "%s\n",
                   fmt::format("portaudio_output '{}': [{}] {} ({}), {} Hz, {} channel(s), output latency {:.1f} ms",
                               id_, stream_->device().index, stream_->device().name, stream_->device().host_api, rate_,
                               channels_, stream_->output_latency_s() * 1e3)
                       .c_str());
    }
    if (b->sample_rate != rate_ || b->channels != channels_) {
      return invalid_argument(fmt::format("block at t = {:.6f} s has {} Hz, {} channel(s); the output plays {} Hz, {} "
                                          "channel(s)",
                                          ts::to_seconds(ctx.timestamp()), b->sample_rate, b->channels, rate_, channels_));
    }
    if (!stream_->write(b->samples.data(), b->frames(), drop_, error)) return unavailable(error);
    return Status::ok();
  }

  Status close() override {
    if (stream_) {
      stream_->drain();
      std::fprintf(stderr, "%s\n",
                   fmt::format("portaudio_output '{}': {} underflows, {:.3f} s played, {} frames dropped", id_,
                               stream_->underflows(), static_cast<double>(stream_->frames_written()) / rate_,
                               stream_->frames_dropped())
                       .c_str());
    }
    stream_.reset();
    session_.reset();
    return Status::ok();
  }

 private:
  std::string id_, device_;
  bool low_latency_ = true, drop_ = false;
  std::unique_ptr<io::PaSession> session_;
  std::unique_ptr<io::PlaybackStream> stream_;
  int rate_ = 0, channels_ = 0;
};

MOODFLOW_REGISTER_NODE(portaudio_output, PortaudioOutput);

}  // namespace moodflow
