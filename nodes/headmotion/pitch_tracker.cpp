// pitch_tracker: f0 per 10 ms frame from streaming audio (Boersma's autocorrelation method with Praat's defaults,
// headmotion/model/pitch.hpp), decided by a fixed-lag path finder (`lag_frames`, default 20: a frame is emitted
// 200 ms plus half a 40 ms window after its centre). Packets are stamped at the frame's centre on the audio's time
// base. Multi-channel audio is mixed down. A change of sample rate mid-stream is an error naming the timestamp.
#include <fmt/format.h>

#include <optional>

#include "headmotion/model/pitch.hpp"
#include "headmotion/mono_audio_input.hpp"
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
    if (Status st = input_.take(*a, ctx.timestamp(), id_, gap_, mono_); !st.is_ok()) return st;
    if (!tracker_) {
      auto t = headmotion::PitchTracker::create(input_.rate(), o_);
      if (!t) return t.status();
      tracker_.emplace(std::move(*t));
    }
    out_.clear();
    if (!gap_.empty()) {
      // Samples lost on the way (a device's input overflow): silence in their place keeps every pitch frame at its
      // time on the stream's clock.
      if (input_.gaps() == 1)
        log_.warn(fmt::format("{} samples ({:.3f} s) missing before {:.3f} s: analysed as silence (counting further gaps)",
                              gap_.size(), static_cast<double>(gap_.size()) / input_.rate(), ts::to_seconds(ctx.timestamp())));
      tracker_->push(gap_.data(), gap_.size(), out_);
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
      ctx.emit_at(kPitch, std::move(w), input_.origin() + ts::from_seconds(f.time));
    }
    if (tracker_) ctx.advance(kPitch, input_.origin() + ts::from_seconds(tracker_->next_time()));
  }

  headmotion::PitchOptions o_;
  std::optional<headmotion::PitchTracker> tracker_;
  std::string id_;
  MonoAudioInput input_;
  std::int64_t frame_ = 0;
  std::vector<float> mono_, gap_;
  std::vector<headmotion::PitchFrame> out_;
  PacketPool<PitchSample> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(pitch_tracker, PitchTrackerNode);

}  // namespace moodflow
