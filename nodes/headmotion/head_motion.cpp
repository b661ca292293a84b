// head_motion: head pose synthesised from speech (paper §5) by matching the pitch of each segment against the
// performer's head-motion database (bundle [headmotion]) and decoding the trellis with the streaming beam/Viterbi
// decoder, segment by segment as the pitch arrives. A segment is matched once the next voiced onset has been seen
// (and a few frames more, so the pitch cleaning around it has settled); the decoder commits a prefix as soon as all
// its survivors agree, at the latest `lag` segments later. Committed motion is fitted to its segment's length
// (headmotion::segment_motion: at its own speed when the lengths are within `natural_within`, else resampled) and
// joined to what came before: the offset that makes the join continuous decays with time constant `settle_ms`, so
// the pose returns to the database's own positions instead of drifting (the streaming form of the paper's per-phrase
// linear warp). A pause of `breath_ms` or more ends a phrase (the decoder is flushed there). Poses are emitted at
// `fps` on the audio's time base, as soon as the motion under them is committed.
#include <fmt/format.h>

#include <cmath>
#include <deque>
#include <optional>

#include "headmotion/model/motion.hpp"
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
  static constexpr Out<HeadPose> kPose{"pose", "synthesised head pose (degrees; translation in the database's units) at fps"};
  static constexpr Param<Path> kPerformer{"performer", Required{}, "performer bundle with a [headmotion] database"};
  static constexpr Param<double> kFps{"fps", 30.0, Range{1, 1000}, "output pose rate"};
  static constexpr Param<std::int64_t> kPhrases{"phrases", 10, Range{1, 10000}, "M: database phrases kept by the sentence-level match"};
  static constexpr Param<std::int64_t> kCandidates{"candidates", 10, Range{1, 1000}, "K: candidate segments per test segment"};
  static constexpr Param<std::int64_t> kBeam{"beam", 10, Range{1, 1000}, "B: decoder beam width"};
  static constexpr Param<std::int64_t> kLag{"lag", headmotion::kDefaultDecoderLag, Range{0, 100}, "L: segments after which a choice is forced"};
  static constexpr Param<double> kB{"b", 0.05, Range{0, 1}, "weight of the geometric distance Gd (Eq. 12)"};
  static constexpr Param<double> kC{"c", 0.3, Range{0, 1}, "weight of the contour distance Pd (Eq. 12)"};
  static constexpr Param<double> kSettle{"settle_ms", 1000.0, Range{1, 60000}, "time constant of the join offset's decay"};
  static constexpr Param<double> kNatural{"natural_within", 0.2, Range{0, 10},
                                          "a segment this close in relative length plays at its own speed (0: always resample)"};
  MOODFLOW_NODE_SPEC(kPitch, kPose, kPerformer, kFps, kPhrases, kCandidates, kBeam, kLag, kB, kC, kSettle, kNatural);

  Status open(OpenContext& ctx) override {
    const std::string& b = ctx.param(kPerformer);
    auto db = headmotion::MotionDatabase::load(b);
    if (!db) return db.status();
    db_.emplace(std::move(*db));
    o_.phrases = static_cast<int>(ctx.param(kPhrases));
    o_.candidates = static_cast<int>(ctx.param(kCandidates));
    o_.b = ctx.param(kB);
    o_.c = ctx.param(kC);
    if (o_.b + o_.c > 1) return invalid_argument("b + c must not exceed 1 (Eq. 12)");
    beam_ = static_cast<int>(ctx.param(kBeam));
    lag_ = static_cast<int>(ctx.param(kLag));
    fps_ = ctx.param(kFps);
    blend_.settle_s = ctx.param(kSettle) / 1000.0;
    blend_.natural_within = ctx.param(kNatural);
    so_ = db_->segment_options();
    new_phrase();
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const PitchSample* p = ctx.get(kPitch);
    if (p == nullptr) return Status::ok();
    if (!have_origin_) {
      origin_ = ctx.timestamp();
      have_origin_ = true;
    }
    f0_.push_back(p->f0);
    ++frames_;
    // Segmentation only changes at a voiced onset (a segment is complete once the onset after it is max_gap + 2
    // frames old, when cleaning around it has settled) and when a pause grows into a breath; re-segment then only.
    const bool voiced = p->f0 >= so_.min_f0 && p->f0 <= so_.max_f0;
    if (voiced && !last_voiced_) due_.push_back(frames_ - 1 + so_.max_gap + 2);
    trailing_ = voiced ? 0 : trailing_ + 1;
    last_voiced_ = voiced;
    bool due = trailing_ == so_.breath;
    while (!due_.empty() && due_.front() <= frames_) due_.pop_front(), due = true;
    if (due) step(ctx, false);
    return Status::ok();
  }

  Status finish(ProcessContext& ctx) override {
    step(ctx, true);
    return Status::ok();
  }

 private:
  void new_phrase() {
    phrase_start_ = frames_;
    f0_.clear();
    trailing_ = 0;
    last_voiced_ = false;
    pushed_ = 0;
    pending_.clear();
    decoder_.emplace(*db_, o_, beam_, lag_);
  }

  // Re-segments the current phrase's pitch; matches newly completed segments; blends committed ones; emits poses.
  void step(ProcessContext& ctx, bool end) {
    const auto cleaned = headmotion::clean_pitch(f0_, so_);
    const auto seg = headmotion::segment_pitch(cleaned, 100.0, so_);
    const int n = static_cast<int>(f0_.size());
    // The phrase ends at a breath (the trailing unvoiced run) or at the end of the stream.
    int trailing = 0;
    while (trailing < n && cleaned[static_cast<std::size_t>(n - 1 - trailing)] <= 0) ++trailing;
    const bool phrase_end = end || (trailing >= so_.breath && !seg.segments.empty());
    const int complete = phrase_end ? static_cast<int>(seg.segments.size())
                                    : std::max(0, static_cast<int>(seg.segments.size()) - 1);
    for (int k = pushed_; k < complete; ++k) {
      const headmotion::Segment& s = seg.segments[static_cast<std::size_t>(k)];
      if (!phrase_end && s.end > n - so_.max_gap - 2) break;  // cleaning may still change around its end
      // Stage: candidates from the top M phrases of the phrase so far.
      const headmotion::Stage stage = headmotion::match_segment(*db_, s, seg.phrases.back().features, o_);
      if (stage.db.empty()) break;
      pending_.push_back({phrase_start_ + s.begin, s.length()});
      append(decoder_->push(stage));
      pushed_ = k + 1;
    }
    if (phrase_end && pushed_ == complete) {
      append(decoder_->finish());
      // Frames of the breath (no segment) hold the last pose.
      const std::int64_t phrase_end_frame = phrase_start_ + n;
      while (static_cast<std::int64_t>(track_.size()) < phrase_end_frame) track_.push_back(track_.empty() ? Eigen::Matrix<double, 1, 6>::Zero() : track_.back());
      new_phrase();
    }
    emit(ctx, end);
  }

  void append(const std::vector<int>& committed) {
    for (int dbi : committed) {
      const auto [begin, len] = pending_.front();
      pending_.pop_front();
      const Eigen::MatrixXd& m = db_->segments()[static_cast<std::size_t>(dbi)].motion;
      while (static_cast<std::int64_t>(track_.size()) < begin) track_.push_back(track_.empty() ? Eigen::Matrix<double, 1, 6>(m.row(0)) : track_.back());
      Eigen::MatrixXd r = headmotion::segment_motion(*db_, dbi, len, blend_);
      if (!track_.empty()) headmotion::join_to(track_.back(), r, blend_);
      for (int i = 0; i < len; ++i) track_.push_back(r.row(i));
    }
  }

  void emit(ProcessContext& ctx, bool end) {
    // Output frame k is at k / fps from the first pitch frame; it needs the track at 100 k / fps.
    for (;;) {
      const double x = 100.0 * static_cast<double>(next_out_) / fps_;
      const std::int64_t need = static_cast<std::int64_t>(std::floor(x)) + 1;
      if (need >= static_cast<std::int64_t>(track_.size()) && !(end && need <= frames_ && !track_.empty())) break;
      if (need > frames_) break;
      const std::size_t a = std::min(track_.size() - 1, static_cast<std::size_t>(std::floor(x)));
      const std::size_t b = std::min(track_.size() - 1, a + 1);
      const double u = x - std::floor(x);
      const Eigen::Matrix<double, 1, 6> v = track_[a] + u * (track_[b] - track_[a]);
      auto w = pool_.acquire();
      *w = HeadPose{true, v[0], v[1], v[2], v[3], v[4], v[5]};
      ctx.emit_at(kPose, std::move(w), origin_ + ts::from_seconds(static_cast<double>(next_out_) / fps_));
      ++next_out_;
    }
    ctx.advance(kPose, origin_ + ts::from_seconds(static_cast<double>(next_out_) / fps_));
  }

  std::optional<headmotion::MotionDatabase> db_;
  headmotion::MatchOptions o_;
  headmotion::SegmentOptions so_;
  int beam_ = 10, lag_ = 5;
  double fps_ = 30;
  headmotion::BlendOptions blend_;
  std::optional<headmotion::StreamingDecoder> decoder_;
  std::vector<double> f0_;
  bool last_voiced_ = false;      // the previous frame's f0 within the human range
  int trailing_ = 0;              // unvoiced frames at the end of the phrase so far
  std::deque<std::int64_t> due_;  // frame counts at which a voiced onset's segment may complete
  std::int64_t frames_ = 0, phrase_start_ = 0;
  int pushed_ = 0;
  std::deque<std::pair<std::int64_t, int>> pending_;  // pushed, not yet committed: (first frame, length)
  std::vector<Eigen::Matrix<double, 1, 6>> track_;     // committed motion per pitch frame (100 Hz)
  std::int64_t next_out_ = 0;
  Timestamp origin_ = 0;
  bool have_origin_ = false;
  PacketPool<HeadPose> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(head_motion, HeadMotionNode);

}  // namespace moodflow
