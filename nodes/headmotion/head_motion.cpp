// head_motion: head pose synthesised from speech (paper §5) by matching the pitch of each segment against the
// performer's head-motion database (bundle [headmotion]) and decoding the trellis with the streaming beam/Viterbi
// decoder, segment by segment as the pitch arrives (headmotion::StreamingSynthesizer, model/synthesizer.hpp).
// Committed motion is fitted to its segment's length (at its own speed when the lengths are within
// `natural_within`, else resampled) and joined to what came before by an offset that decays with time constant
// `settle_ms`, so the pose returns to the database's own positions instead of drifting (the streaming form of the
// paper's per-phrase linear warp). Poses are emitted at `fps` on the audio's time base, as soon as the motion under
// them is committed.
#include <fmt/format.h>

#include <cmath>
#include <optional>

#include "headmotion/model/synthesizer.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/prosody.hpp"

namespace moodflow {
namespace {

class HeadMotionNode final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Head pose from speech: pitch segments matched against the performer's motion database, streaming beam/Viterbi "
      "(paper Eq. 10-15).";
  static constexpr NodeTraits kTraits{.holds_back = true};
  static constexpr In<PitchSample> kPitch{"pitch", "pitch_tracker's frames (10 ms)"};
  static constexpr In<SpokenKeyword> kKeywords{"keywords", "keyword_spotter's affirmations and negations (optional)", PortFlags::kOptional};
  static constexpr Out<HeadPose> kPose{"pose",
                                       "synthesised head pose (degrees; translation in the database's units) at fps"};
  static constexpr Param<Path> kPerformer{"performer", Required{}, "performer bundle with a [headmotion] database"};
  static constexpr Param<double> kFps{"fps", 30.0, Range{1, 1000}, "output pose rate"};
  static constexpr Param<std::int64_t> kPhrases{"phrases", 10, Range{1, 10000},
                                                "M: database phrases kept by the sentence-level match"};
  static constexpr Param<std::int64_t> kCandidates{"candidates", 10, Range{1, 1000},
                                                   "K: candidate segments per test segment"};
  static constexpr Param<std::int64_t> kBeam{"beam", 10, Range{1, 1000}, "B: decoder beam width"};
  static constexpr Param<std::int64_t> kLag{"lag", headmotion::kDefaultDecoderLag, Range{0, 100},
                                            "L: segments after which a choice is forced"};
  static constexpr Param<double> kB{"b", 0.05, Range{0, 1}, "weight of the geometric distance Gd (Eq. 12)"};
  static constexpr Param<double> kC{"c", 0.3, Range{0, 1}, "weight of the contour distance Pd (Eq. 12)"};
  static constexpr Param<double> kSettle{"settle_ms", 1000.0, Range{1, 60000},
                                         "time constant of the join offset's decay"};
  static constexpr Param<double> kNatural{
      "natural_within", 0.2, Range{0, 10},
      "a segment this close in relative length plays at its own speed (0: always resample)"};
  static constexpr Param<double> kGestureBias{"gesture_bias", 0.7, Range{0, 1},
                                              "with keywords: how strongly a segment under one takes a nod or a shake (0: not at all)"};
  MOODFLOW_NODE_SPEC(kPitch, kKeywords, kPose, kPerformer, kFps, kPhrases, kCandidates, kBeam, kLag, kB, kC, kSettle, kNatural,
                     kGestureBias);

  Status open(OpenContext& ctx) override {
    auto db = headmotion::MotionDatabase::load(ctx.param(kPerformer));
    if (!db) return db.status();
    db_.emplace(std::move(*db));
    headmotion::SynthesisOptions o;
    o.match.phrases = static_cast<int>(ctx.param(kPhrases));
    o.match.candidates = static_cast<int>(ctx.param(kCandidates));
    o.match.b = ctx.param(kB);
    o.match.c = ctx.param(kC);
    if (o.match.b + o.match.c > 1) return invalid_argument("b + c must not exceed 1 (Eq. 12)");
    o.beam = static_cast<int>(ctx.param(kBeam));
    o.lag = static_cast<int>(ctx.param(kLag));
    o.fps = ctx.param(kFps);
    o.blend.settle_s = ctx.param(kSettle) / 1000.0;
    o.blend.natural_within = ctx.param(kNatural);
    o.gesture_bias = ctx.param(kGestureBias);
    fps_ = o.fps;
    synth_.emplace(*db_, o);
    keywords_.reserve(16);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    // Input sets come in time order (exact sync): a keyword at its word's start, before the pitch frames that end
    // the segment it falls in, so the segment's match sees it.
    if (const SpokenKeyword* k = ctx.get(kKeywords)) keywords_.push_back(*k);
    const PitchSample* p = ctx.get(kPitch);
    if (p == nullptr) return Status::ok();
    if (!have_origin_) {
      origin_ = ctx.timestamp();
      have_origin_ = true;
    }
    for (const SpokenKeyword& k : keywords_) {
      auto frame = [&](Timestamp t) { return static_cast<std::int64_t>(std::floor(ts::to_seconds(t - origin_) * 100.0)); };
      const auto g = k.gesture == 1 || k.gesture == 2 ? static_cast<headmotion::Gesture>(k.gesture) : headmotion::Gesture::kNone;
      synth_->keyword(frame(k.start), frame(k.end), g);
    }
    keywords_.clear();
    synth_->push(p->f0, poses_);
    emit(ctx);
    return Status::ok();
  }

  Status finish(ProcessContext& ctx) override {
    synth_->finish(poses_);
    emit(ctx);
    return Status::ok();
  }

 private:
  Timestamp pose_time(std::int64_t k) const { return origin_ + ts::from_seconds(static_cast<double>(k) / fps_); }

  // The poses the synthesizer made ready, at their times; the bound moves to the next pose's time.
  void emit(ProcessContext& ctx) {
    std::int64_t k = synth_->next_pose() - static_cast<std::int64_t>(poses_.size());
    for (const headmotion::PoseRow& v : poses_) {
      auto w = pool_.acquire();
      *w = HeadPose{true, v[0], v[1], v[2], v[3], v[4], v[5]};
      ctx.emit_at(kPose, std::move(w), pose_time(k++));
    }
    poses_.clear();
    ctx.advance(kPose, pose_time(synth_->next_pose()));
  }

  std::optional<headmotion::MotionDatabase> db_;
  std::optional<headmotion::StreamingSynthesizer> synth_;
  std::vector<headmotion::PoseRow> poses_;  // made ready by the last call (reused)
  std::vector<SpokenKeyword> keywords_;     // arrived, not yet given to the synthesizer
  double fps_ = 30;
  Timestamp origin_ = 0;
  bool have_origin_ = false;
  PacketPool<HeadPose> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(head_motion, HeadMotionNode);

}  // namespace moodflow
