// keyword_spotter: spoken affirmations (yes, yeah, right, exactly → nod) and negations (no, not, never → shake) in
// speech, streaming, by CMU PocketSphinx's keyword spotting (headmotion::KeywordSpotter, model/keywords.hpp), for
// head_motion's `keywords` input. A word is reported 0.2-0.5 s after it starts; each is stamped at its start, and the
// output's bound trails the audio by `max_word_ms` (no word reported later starts before it), so a node that syncs
// on it (head_motion) waits that long behind the audio.
#include <fmt/format.h>

#include <cmath>
#include <cstring>

#include "headmotion/model/keywords.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/prosody.hpp"

namespace moodflow {
namespace {

class KeywordSpotterNode final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Spoken affirmations and negations (PocketSphinx keyword spotting) for head_motion's nods and shakes.";
  static constexpr NodeTraits kTraits{.holds_back = true};
  static constexpr In<AudioBlock> kAudio{"audio", "speech audio (any rate; channels mixed)"};
  static constexpr Out<SpokenKeyword> kWords{"keywords", "each keyword found, stamped at its start"};
  static constexpr Param<Path> kModel{"model", "/usr/share/pocketsphinx/model/en-us",
                                      "PocketSphinx model folder (en-us/ and cmudict-en-us.dict; Debian pocketsphinx-en-us)"};
  static constexpr Param<double> kMaxWord{"max_word_ms", 1000.0, Range{200, 5000},
                                          "longest keyword: how far the output's bound trails the audio"};
  static constexpr Param<double> kScale{"threshold_scale", 1.0, Range{1e-10, 1e20},
                                        "multiplies every keyword's PocketSphinx threshold: larger reports fewer words (docs/headmotion.md)"};
  MOODFLOW_NODE_SPEC(kAudio, kWords, kModel, kMaxWord, kScale);

  Status open(OpenContext& ctx) override {
    o_.model_dir = ctx.param(kModel);
    o_.max_word_s = ctx.param(kMaxWord) / 1000.0;
    for (auto& k : o_.keywords) k.threshold *= ctx.param(kScale);
    id_ = ctx.node_id();
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const AudioBlock* a = ctx.get(kAudio);
    if (a == nullptr) return Status::ok();
    if (!spotter_) {
      auto k = headmotion::KeywordSpotter::create(a->sample_rate, o_);
      if (!k) return Status(k.status().code(), id_ + ": " + k.status().message());
      spotter_ = std::move(*k);
      rate_ = a->sample_rate;
      origin_ = ctx.timestamp() - ts::from_seconds(static_cast<double>(a->first_sample) / rate_);
      next_sample_ = a->first_sample;
    } else if (a->sample_rate != rate_) {
      return invalid_argument(fmt::format("audio at {:.3f} s has sample rate {} Hz, the stream started at {} Hz",
                                          ts::to_seconds(ctx.timestamp()), a->sample_rate, rate_));
    }
    // Samples lost on the way are silence here too, so the words stay on the stream's clock.
    if (a->first_sample > next_sample_ && a->first_sample - next_sample_ < 60 * static_cast<std::int64_t>(rate_)) {
      mono_.assign(static_cast<std::size_t>(a->first_sample - next_sample_), 0.0f);
      if (Status st = spotter_->push(mono_.data(), mono_.size(), hits_); !st.is_ok()) return st;
    }
    const std::int64_t frames = a->frames();
    next_sample_ = a->first_sample + frames;
    mono_.resize(static_cast<std::size_t>(frames));
    for (std::int64_t i = 0; i < frames; ++i) {
      float s = 0;
      for (int c = 0; c < a->channels; ++c) s += a->samples[static_cast<std::size_t>(i * a->channels + c)];
      mono_[static_cast<std::size_t>(i)] = std::isfinite(s) ? s / static_cast<float>(a->channels) : 0.0f;
    }
    if (Status st = spotter_->push(mono_.data(), mono_.size(), hits_); !st.is_ok()) return st;
    publish(ctx);
    return Status::ok();
  }

  Status finish(ProcessContext& ctx) override {
    if (spotter_) {
      if (Status st = spotter_->finish(hits_); !st.is_ok()) return st;
      publish(ctx);
    }
    return Status::ok();
  }

 private:
  void publish(ProcessContext& ctx) {
    for (const auto& h : hits_) {
      SpokenKeyword k;
      std::strncpy(k.word, h.word.c_str(), sizeof k.word - 1);
      k.gesture = h.gesture == headmotion::Gesture::kNod ? 1 : h.gesture == headmotion::Gesture::kShake ? 2 : 0;
      k.start = origin_ + ts::from_seconds(h.start_s);
      k.end = origin_ + ts::from_seconds(h.end_s);
      // Stamps increase strictly on a stream: two words spotted at once (yes and yeah) go 1 µs apart.
      last_ = std::max(last_ == ts::kMin ? k.start : last_ + 1, k.start);
      ctx.emit_at(kWords, k, last_);
    }
    hits_.clear();
    if (spotter_) ctx.advance(kWords, std::max(last_ == ts::kMin ? ts::kMin : last_ + 1, origin_ + ts::from_seconds(spotter_->settled_s())));
  }

  headmotion::KeywordOptions o_;
  std::unique_ptr<headmotion::KeywordSpotter> spotter_;
  std::vector<headmotion::KeywordHit> hits_;
  std::vector<float> mono_;
  std::string id_;
  int rate_ = 0;
  std::int64_t next_sample_ = 0;
  Timestamp origin_ = 0, last_ = ts::kMin;
};

}  // namespace

MOODFLOW_REGISTER_NODE(keyword_spotter, KeywordSpotterNode);

}  // namespace moodflow
