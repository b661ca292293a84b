// portaudio_input: a live microphone through PortAudio/ALSA (media/pa_stream.hpp). Blocks are stamped by
// sample count and carry the CLOCK_MONOTONIC time of their first sample (anchor + sample count). open()
// allocates; process() fills pooled blocks (no allocation in steady state), waiting at most one block.
#include <fmt/format.h>

#include <cmath>
#include <memory>

#include "io/model/pa_stream.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow {
namespace {

class PortaudioInput final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "A live microphone through PortAudio (ALSA): float blocks stamped by sample count, with the monotonic "
      "capture time of their first sample; input overflows counted and reported.";
  static constexpr NodeTraits kTraits{.clock = SourceClock::kDevice};
  static constexpr Out<AudioBlock> kAudio{
      "audio", "float blocks; timestamp = first_sample / sample_rate (us), capture_ns = monotonic time of sample 0"};
  static constexpr Param<std::string> kDevice{
      "device", "", "input device: \"\" = default, an index, or (part of) its name (`moodflow devices` lists them)"};
  static constexpr Param<double> kRate{"sample_rate", 16000.0, Range{1000, 384000}, "sample rate (Hz, whole)"};
  static constexpr Param<std::int64_t> kChannels{"channels", 1, Range{1, 32}, "channels (interleaved in a block)"};
  static constexpr Param<std::int64_t> kBlock{"block_frames", 320, Range{16, 1 << 20},
                                              "frames per block (320 at 16 kHz = 20 ms)"};
  enum class Latency { kLow, kHigh };
  static constexpr ChoiceParam kLatency{"latency", Latency::kLow, {{"low", Latency::kLow}, {"high", Latency::kHigh}},
                                          "the device's suggested input latency: low, or high (fewer overflows)"};
  MOODFLOW_NODE_SPEC(kAudio, kDevice, kRate, kChannels, kBlock, kLatency);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    const double rate = ctx.param(kRate);
    if (rate != std::floor(rate)) {
      return invalid_argument(fmt::format("sample_rate must be a whole number of Hz, not {}", rate));
    }
    io::CaptureConfig c;
    c.device = ctx.param(kDevice);
    c.sample_rate = static_cast<int>(rate);
    c.channels = static_cast<int>(ctx.param(kChannels));
    c.block_frames = static_cast<int>(ctx.param(kBlock));
    c.low_latency = ctx.param(kLatency) == Latency::kLow;
    std::string error;
    bool missing = false;
    stream_ = io::CaptureStream::open(c, error, &missing);
    if (!stream_) return missing ? not_found(error) : unavailable(error);
    log_.info(fmt::format("[{}] {} ({}), {} Hz, {} channel(s), {} frames per block, input latency {:.1f} ms", stream_->device().index, stream_->device().name, stream_->device().host_api, c.sample_rate, c.channels, c.block_frames, stream_->input_latency_s() * 1e3));
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    if (ctx.stop_requested()) return Status::end_of_stream();
    auto w = pool_.acquire();
    w->samples.resize(static_cast<std::size_t>(stream_->block_frames()) * static_cast<std::size_t>(stream_->channels()));
    io::CaptureBlock b;
    std::string error;
    switch (stream_->read_block(w->samples.data(), b, error)) {
      case io::ReadStatus::kNotYet:
        return ctx.stop_requested() ? Status::end_of_stream() : Status::ok();
      case io::ReadStatus::kError:
        return unavailable(error);
      case io::ReadStatus::kBlock:
        break;
    }
    w->sample_rate = stream_->sample_rate();
    w->channels = stream_->channels();
    w->first_sample = b.first_sample;
    w->capture_ns = b.capture_ns;
    w->overflows = b.overflows;
    ctx.set_entry_ns(b.capture_ns);
    ctx.emit_at(kAudio, std::move(w), io::sample_time_us(b.first_sample, stream_->sample_rate()));
    ++blocks_;
    return Status::ok();
  }

  Status close() override {
    if (!stream_) return Status::ok();
    stream_->stop();
    const double seconds =
        static_cast<double>(blocks_ * stream_->block_frames()) / static_cast<double>(stream_->sample_rate());
    log_.info(fmt::format("{} overflows, {} blocks ({:.3f} s){}", stream_->overflows(), blocks_, seconds, stream_->frames_lost() > 0
                                 ? fmt::format(", {} frames lost in overflows (skipped in the timestamps)",
                                               stream_->frames_lost())
                                 : ""));
    stream_.reset();
    return Status::ok();
  }

 private:
  NodeLog log_;
  std::unique_ptr<io::CaptureStream> stream_;
  PacketPool<AudioBlock> pool_;
  std::int64_t blocks_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(portaudio_input, PortaudioInput);

}  // namespace moodflow
