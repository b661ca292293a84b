// The streaming head-motion synthesis (see synthesizer.hpp).
#include "headmotion/model/synthesizer.hpp"

#include <algorithm>
#include <cmath>

#include "headmotion/model/prosody.hpp"

namespace moodflow::headmotion {

StreamingSynthesizer::StreamingSynthesizer(const MotionDatabase& db, const SynthesisOptions& o)
    : db_(db), o_(o), so_(db.segment_options()) {
  gestures_.reserve(db.segments().size());
  for (std::size_t i = 0; i < db.segments().size(); ++i) {
    gestures_.push_back(classify_gesture(db.segments()[i].motion));
    if (gestures_.back() == Gesture::kNod) nods_.push_back(static_cast<int>(i));
    if (gestures_.back() == Gesture::kShake) shakes_.push_back(static_cast<int>(i));
  }
  new_phrase();
}

void StreamingSynthesizer::keyword(std::int64_t first, std::int64_t last, Gesture g) {
  if (g == Gesture::kNone || o_.gesture_bias <= 0) return;
  keywords_.push_back({first, std::max(first, last), g});
}

// The stage of a segment starting at pitch frame `first`, biased toward the gesture of a keyword it overlaps (or
// follows within gesture_after_s).
Stage StreamingSynthesizer::biased(const Segment& s, std::int64_t first, Stage stage, Gesture& which) {
  which = Gesture::kNone;
  const std::int64_t last = first + s.length() - 1;
  const auto after = static_cast<std::int64_t>(std::lround(o_.gesture_after_s * 100));
  for (const Spoken& k : keywords_)
    if (first <= k.last + after && last >= k.first) which = k.g;
  if (which == Gesture::kNone) return stage;
  const std::vector<int>& pool = which == Gesture::kNod ? nods_ : shakes_;
  if (pool.empty()) {
    which = Gesture::kNone;
    return stage;
  }
  // The gesture's segments nearest in node cost join the stage.
  std::vector<std::pair<double, int>>& near = near_;  // reused: no allocation once it has grown
  near.clear();
  for (int d : pool) near.emplace_back(db_.node_cost(s, d, o_.match), d);
  const std::size_t keep = std::min(near.size(), static_cast<std::size_t>(std::max(0, o_.gesture_candidates)));
  std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(keep), near.end());
  for (std::size_t i = 0; i < keep; ++i) {
    if (std::find(stage.db.begin(), stage.db.end(), near[i].second) != stage.db.end()) continue;
    stage.db.push_back(near[i].second);
    stage.cost.push_back(near[i].first);
  }
  // The transition cost decides most choices (R alone is 0-2, H averages 1), so a weight on the node cost alone
  // would not move the path: a gesture candidate also gains gesture_bias × kGestureGain.
  constexpr double kGestureGain = 3.0;
  const double b = std::min(1.0, o_.gesture_bias);
  for (std::size_t i = 0; i < stage.db.size(); ++i)
    if (gestures_[static_cast<std::size_t>(stage.db[i])] == which) stage.cost[i] = (1 - b) * stage.cost[i] - b * kGestureGain;
  return stage;
}

void StreamingSynthesizer::push(double f0, std::vector<PoseRow>& out) {
  f0_.push_back(f0);
  ++frames_;
  // Segmentation only changes at a voiced onset (a segment is complete once the onset after it is max_gap + 2 frames
  // old, when cleaning around it has settled) and when a pause grows into a breath; re-segment then only.
  const bool voiced = f0 >= so_.min_f0 && f0 <= so_.max_f0;
  if (voiced && !last_voiced_) due_.push_back(frames_ - 1 + so_.max_gap + 2);
  trailing_ = voiced ? 0 : trailing_ + 1;
  last_voiced_ = voiced;
  bool due = trailing_ == so_.breath;
  while (!due_.empty() && due_.front() <= frames_) {
    due_.pop_front();
    due = true;
  }
  if (due) step(false, out);
}

void StreamingSynthesizer::finish(std::vector<PoseRow>& out) { step(true, out); }

void StreamingSynthesizer::new_phrase() {
  phrase_start_ = frames_;
  while (!keywords_.empty() && keywords_.front().last + 100 < frames_) keywords_.pop_front();
  f0_.clear();
  trailing_ = 0;
  last_voiced_ = false;
  pushed_ = 0;
  pending_.clear();
  decoder_.emplace(db_, o_.match, o_.beam, o_.lag);
}

// Re-segments the current phrase's pitch; matches newly completed segments; blends committed ones; emits poses.
void StreamingSynthesizer::step(bool end, std::vector<PoseRow>& out) {
  const auto cleaned = clean_pitch(f0_, so_);
  const auto seg = segment_pitch(cleaned, 100.0, so_);
  const int n = static_cast<int>(f0_.size());
  // The phrase ends at a breath (the trailing unvoiced run) or at the end of the stream.
  int trailing = 0;
  while (trailing < n && cleaned[static_cast<std::size_t>(n - 1 - trailing)] <= 0) ++trailing;
  const bool phrase_end = end || (trailing >= so_.breath && !seg.segments.empty());
  const int complete =
      phrase_end ? static_cast<int>(seg.segments.size()) : std::max(0, static_cast<int>(seg.segments.size()) - 1);
  for (int k = pushed_; k < complete; ++k) {
    const Segment& s = seg.segments[static_cast<std::size_t>(k)];
    if (!phrase_end && s.end > n - so_.max_gap - 2) break;  // cleaning may still change around its end
    // Stage: candidates from the top M phrases of the phrase so far.
    Gesture which = Gesture::kNone;
    const Stage stage = biased(s, phrase_start_ + s.begin, match_segment(db_, s, seg.phrases.back().features, o_.match), which);
    if (stage.db.empty()) break;
    pending_.push_back({phrase_start_ + s.begin, s.length(), which});
    append(decoder_->push(stage));
    pushed_ = k + 1;
  }
  if (phrase_end && pushed_ == complete) {
    append(decoder_->finish());
    // Frames of the breath (no segment) hold the last pose.
    const std::int64_t phrase_end_frame = phrase_start_ + n;
    while (static_cast<std::int64_t>(track_.size()) < phrase_end_frame) {
      track_.push_back(track_.empty() ? PoseRow::Zero() : track_.back());
    }
    new_phrase();
  }
  emit(end, out);
}

void StreamingSynthesizer::append(const std::vector<int>& committed) {
  for (int dbi : committed) {
    const auto [begin, len, which] = pending_.front();
    pending_.pop_front();
    if (o_.log_committed) committed_.push_back({begin, dbi, which});
    const Eigen::MatrixXd& m = db_.segments()[static_cast<std::size_t>(dbi)].motion;
    while (static_cast<std::int64_t>(track_.size()) < begin)
      track_.push_back(track_.empty() ? PoseRow(m.row(0)) : track_.back());
    Eigen::MatrixXd r = segment_motion(db_, dbi, len, o_.blend);
    if (!track_.empty()) join_to(track_.back(), r, o_.blend);
    for (int i = 0; i < len; ++i) track_.push_back(r.row(i));
  }
}

void StreamingSynthesizer::emit(bool end, std::vector<PoseRow>& out) {
  // Output pose k is at k / fps from the first pitch frame; it needs the track at 100 k / fps.
  for (;;) {
    const double x = 100.0 * static_cast<double>(next_out_) / o_.fps;
    const std::int64_t need = static_cast<std::int64_t>(std::floor(x)) + 1;
    if (need >= static_cast<std::int64_t>(track_.size()) && !(end && need <= frames_ && !track_.empty())) break;
    if (need > frames_) break;
    const std::size_t a = std::min(track_.size() - 1, static_cast<std::size_t>(std::floor(x)));
    const std::size_t b = std::min(track_.size() - 1, a + 1);
    const double u = x - std::floor(x);
    out.push_back(track_[a] + u * (track_[b] - track_[a]));
    ++next_out_;
  }
}

}  // namespace moodflow::headmotion
