// pitch_tracker: f0 per 10 ms frame from streaming audio (Boersma's autocorrelation method with Praat's defaults,
// headmotion/model/pitch.hpp), decided by a fixed-lag path finder (`lag_frames`, default 20: a frame is emitted
// 200 ms plus half a 40 ms window after its centre). Packets are stamped at the frame's centre on the audio's time
// base. Multi-channel audio is mixed down. A change of sample rate mid-stream is an error naming the timestamp.
#include <fmt/format.h>

#include <optional>

#include "headmotion/model/pitch.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/prosody.hpp"

namespace moodflow {
namespace {

class PitchTrackerNode final : public Node {
 public:
  static constexpr std::string_view kDoc = "f0 per 10 ms (Boersma's autocorrelation method, Praat's defaults), streaming.";
  // Emits behind its input (the path finder's lag): it advances its output's bound itself.
  static constexpr NodeTraits kTraits{.holds_back = true};
  static constexpr In<AudioBlock> kAudio{"audio", "speech audio"};
  static constexpr Out<PitchSample> kPitch{"pitch", "f0 (0 = unvoiced), strength and intensity per 10 ms frame"};
  static constexpr Param<double> kFloor{"floor", 75.0, Range{20, 1000}, "pitch floor (Hz); the window is 3 periods of it"};
  static constexpr Param<double> kCeiling{"ceiling", 600.0, Range{50, 5000}, "pitch ceiling (Hz)"};
  static constexpr Param<double> kSilence{"silence_threshold", 0.03, Range{0, 1}, "Praat's silence threshold"};
  static constexpr Param<double> kVoicing{"voicing_threshold", 0.45, Range{0, 1}, "Praat's voicing threshold"};
  static constexpr Param<double> kOctave{"octave_cost", 0.01, Range{0, 1}, "Praat's octave cost"};
  static constexpr Param<double> kJump{"octave_jump_cost", 0.35, Range{0, 10}, "Praat's octave-jump cost"};
  static constexpr Param<double> kVuv{"voiced_unvoiced_cost", 0.14, Range{0, 10}, "Praat's voiced/unvoiced cost"};
  static constexpr Param<std::int64_t> kLag{"lag_frames", 20, Range{1, 1000}, "fixed-lag path finder: frames of look-ahead before a frame is decided"};
  MOODFLOW_NODE_SPEC(kAudio, kPitch, kFloor, kCeiling, kSilence, kVoicing, kOctave, kJump, kVuv, kLag);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    o_.floor = ctx.param(kFloor);
    o_.ceiling = ctx.param(kCeiling);
    o_.silence_threshold = ctx.param(kSilence);
    o_.voicing_threshold = ctx.param(kVoicing);
    o_.octave_cost = ctx.param(kOctave);
    o_.octave_jump_cost = ctx.param(kJump);
    o_.voiced_unvoiced_cost = ctx.param(kVuv);
    o_.lag_frames = static_cast<int>(ctx.param(kLag));
    if (o_.ceiling <= o_.floor) return invalid_argument("ceiling must be above floor");
    id_ = ctx.node_id();
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const AudioBlock* a = ctx.get(kAudio);
    if (a == nullptr) return Status::ok();
    if (!tracker_) {
      auto t = headmotion::PitchTracker::create(a->sample_rate, o_);
      if (!t) return t.status();
      tracker_.emplace(std::move(*t));
      rate_ = a->sample_rate;
      origin_ = ctx.timestamp() - ts::from_seconds(static_cast<double>(a->first_sample) / rate_);
      next_sample_ = a->first_sample;
    } else if (a->sample_rate != rate_) {
      return invalid_argument(fmt::format("audio at {:.3f} s has sample rate {} Hz, the stream started at {} Hz",
                                          ts::to_seconds(ctx.timestamp()), a->sample_rate, rate_));
    }
    out_.clear();
    if (a->first_sample != next_sample_) {
      const std::int64_t gap = a->first_sample - next_sample_;
      if (gap < 0 || gap > 60 * static_cast<std::int64_t>(rate_)) {
        return invalid_argument(fmt::format("{}: audio at {:.3f} s starts at sample {}, the last block ended at {}: not one stream", id_,
                                            ts::to_seconds(ctx.timestamp()), a->first_sample, next_sample_));
      }
      // Samples lost on the way (a device's input overflow): silence in their place keeps every pitch frame at its
      // time on the stream's clock.
      if (gaps_++ == 0)
        log_.warn(fmt::format("{} samples ({:.3f} s) missing before {:.3f} s: analysed as silence (counting further gaps)", static_cast<long long>(gap), static_cast<double>(gap) / rate_, ts::to_seconds(ctx.timestamp())));
      mono_.assign(static_cast<std::size_t>(gap), 0.0f);
      tracker_->push(mono_.data(), mono_.size(), out_);
    }
    const std::int64_t frames = a->frames();
    next_sample_ = a->first_sample + frames;
    mono_.resize(static_cast<std::size_t>(frames));
    for (std::int64_t i = 0; i < frames; ++i) {
      float s = 0;
      for (int c = 0; c < a->channels; ++c) s += a->samples[static_cast<std::size_t>(i * a->channels + c)];
      if (!std::isfinite(s)) {
        return invalid_argument(fmt::format("{}: a non-finite audio sample (NaN or inf) at {:.3f} s", id_,
                                            ts::to_seconds(ctx.timestamp()) + static_cast<double>(i) / rate_));
      }
      mono_[static_cast<std::size_t>(i)] = s / static_cast<float>(a->channels);
    }
    tracker_->push(mono_.data(), mono_.size(), out_);
    publish(ctx);
    return Status::ok();
  }

  Status finish(ProcessContext& ctx) override {
    if (tracker_) {
      out_.clear();
      tracker_->finish(out_);
      publish(ctx);
    }
    return Status::ok();
  }

 private:
  NodeLog log_;
  void publish(ProcessContext& ctx) {
    for (const auto& f : out_) {
      auto w = pool_.acquire();
      w->f0 = static_cast<float>(f.f0);
      w->strength = static_cast<float>(f.strength);
      w->intensity = static_cast<float>(f.intensity);
      w->frame = frame_++;
      ctx.emit_at(kPitch, std::move(w), origin_ + ts::from_seconds(f.time));
    }
    if (tracker_) ctx.advance(kPitch, origin_ + ts::from_seconds(tracker_->next_time()));
  }

  headmotion::PitchOptions o_;
  std::optional<headmotion::PitchTracker> tracker_;
  int rate_ = 0;
  std::string id_;
  std::int64_t next_sample_ = 0;  // the sample index the next block should start at
  int gaps_ = 0;                  // gaps in the sample indices (filled with silence)
  Timestamp origin_ = 0;
  std::int64_t frame_ = 0;
  std::vector<float> mono_;
  std::vector<headmotion::PitchFrame> out_;
  PacketPool<PitchSample> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(pitch_tracker, PitchTrackerNode);

}  // namespace moodflow
