// keyword_spotter: spoken affirmations (yes, yeah, right, exactly → nod) and negations (no, not, never → shake) in
// speech, streaming, by CMU PocketSphinx's keyword spotting (headmotion::KeywordSpotter, model/keywords.hpp), for
// head_motion's `keywords` input. A word is reported 0.2-0.5 s after it starts; each is stamped at its start, and the
// output's bound trails the audio by `max_word_ms` (no word reported later starts before it), so a node that syncs
// on it (head_motion) waits that long behind the audio.

#include <cstring>

#include "headmotion/model/keywords.hpp"
#include "headmotion/mono_audio_input.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/prosody.hpp"

namespace moodflow {
namespace {

static_assert(static_cast<int>(headmotion::Gesture::kNod) == 1 && static_cast<int>(headmotion::Gesture::kShake) == 2,
              "SpokenKeyword::gesture numbers gestures as headmotion::Gesture does");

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
    if (Status st = input_.take(*a, ctx.timestamp(), id_, gap_, mono_); !st.is_ok()) return st;
    if (!spotter_) {
      auto k = headmotion::KeywordSpotter::create(input_.rate(), o_);
      if (!k) return Status(k.status().code(), id_ + ": " + k.status().message());
      spotter_ = std::move(*k);
    }
    // Lost samples are silence here too, so the words stay on the stream's clock.
    if (!gap_.empty())
      if (Status st = spotter_->push(gap_.data(), gap_.size(), hits_); !st.is_ok()) return st;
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
      k.gesture = static_cast<int>(h.gesture);  // SpokenKeyword's numbering is Gesture's
      k.start = input_.origin() + ts::from_seconds(h.start_s);
      k.end = input_.origin() + ts::from_seconds(h.end_s);
      // Stamps increase strictly on a stream: two words spotted at once (yes and yeah) go 1 µs apart.
      last_ = std::max(last_ == ts::kMin ? k.start : last_ + 1, k.start);
      ctx.emit_at(kWords, k, last_);
    }
    hits_.clear();
    if (spotter_) ctx.advance(kWords, std::max(last_ == ts::kMin ? ts::kMin : last_ + 1, input_.origin() + ts::from_seconds(spotter_->settled_s())));
  }

  headmotion::KeywordOptions o_;
  std::unique_ptr<headmotion::KeywordSpotter> spotter_;
  std::vector<headmotion::KeywordHit> hits_;
  std::vector<float> mono_, gap_;
  std::string id_;
  MonoAudioInput input_;
  Timestamp last_ = ts::kMin;
};

}  // namespace

MOODFLOW_REGISTER_NODE(keyword_spotter, KeywordSpotterNode);

}  // namespace moodflow
