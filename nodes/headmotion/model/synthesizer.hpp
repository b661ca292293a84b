// The streaming head-motion synthesis of the head_motion node (paper §5), engine-free: pitch frames (10 ms) in, head
// poses at `fps` out, as soon as the motion under them is decided. A segment is matched once the next voiced onset has
// been seen (and max_gap + 2 frames more, so the pitch cleaning around it has settled); the StreamingDecoder commits a
// prefix as soon as all its survivors agree, at the latest `lag` segments later. Committed motion is fitted to its
// segment's length (segment_motion) and joined to what came before with the decaying offset (join_to). A pause of
// `breath` frames or more ends a phrase: the decoder is flushed there, and the breath holds the last pose.
// One thread; per frame it re-segments the current phrase only when a segment may have completed.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <optional>
#include <utility>
#include <vector>

#include "headmotion/model/gesture.hpp"
#include "headmotion/model/motion.hpp"

namespace moodflow::headmotion {

struct SynthesisOptions {
  MatchOptions match;
  BlendOptions blend;
  int beam = 10;                 // B
  int lag = kDefaultDecoderLag;  // L
  double fps = 30;               // output pose rate
  // Spoken affirmations and negations (keyword()): a segment that overlaps one, or starts within `gesture_after_s`
  // of its end, gets the `gesture_candidates` database segments of that gesture (nods, shakes: classify_gesture)
  // nearest in node cost added to its stage, and every candidate of that gesture has its node cost c replaced by
  // (1 − gesture_bias)·c − 3·gesture_bias: the transition cost decides most choices (R is 0-2, H averages 1), so
  // the gain must outweigh a broken continuity (0: no bias).
  double gesture_bias = 0.7;
  int gesture_candidates = 5;
  double gesture_after_s = 0.3;
  bool log_committed = false;  // keep committed() (tests, evaluation; it grows with the stream)
};

using PoseRow = Eigen::Matrix<double, 1, 6>;  // pitch, yaw, roll (degrees), translation (the database's units)

class StreamingSynthesizer {
 public:
  // `db` must outlive the synthesizer.
  StreamingSynthesizer(const MotionDatabase& db, const SynthesisOptions& o);

  // One pitch frame (f0 in Hz; 0 or out of range: unvoiced). The poses it made ready are appended to `out`; pose k
  // is at k / fps s from the first frame.
  void push(double f0, std::vector<PoseRow>& out);
  // The stream has ended: the rest of the poses.
  void finish(std::vector<PoseRow>& out);
  // The index of the next pose to come (every pose before it has been given out).
  std::int64_t next_pose() const noexcept { return next_out_; }
  // A spoken keyword of gesture g over pitch frames [first, last] (frame 0 = the first pushed). Segments matched
  // after this call see it: give keywords before the pitch frames that end their segments (the head_motion node's
  // input sync does).
  void keyword(std::int64_t first, std::int64_t last, Gesture g);
  // Per committed segment, in order (with log_committed): its first pitch frame, the database segment, and the
  // gesture its stage was biased toward.
  struct Committed {
    std::int64_t first = 0;
    int db = 0;
    Gesture biased = Gesture::kNone;
  };
  const std::vector<Committed>& committed() const noexcept { return committed_; }
  // The database's gesture labels (classify_gesture of each segment's motion).
  const std::vector<Gesture>& gestures() const noexcept { return gestures_; }

 private:
  void new_phrase();
  void step(bool end, std::vector<PoseRow>& out);
  void append(const std::vector<int>& committed);
  void emit(bool end, std::vector<PoseRow>& out);

  const MotionDatabase& db_;
  SynthesisOptions o_;
  SegmentOptions so_;
  std::optional<StreamingDecoder> decoder_;
  std::vector<double> f0_;
  bool last_voiced_ = false;      // the previous frame's f0 within the human range
  int trailing_ = 0;              // unvoiced frames at the end of the phrase so far
  std::deque<std::int64_t> due_;  // frame counts at which a voiced onset's segment may complete
  std::int64_t frames_ = 0, phrase_start_ = 0;
  int pushed_ = 0;
  struct Pending {
    std::int64_t first = 0;
    int length = 0;
    Gesture biased = Gesture::kNone;
  };
  std::deque<Pending> pending_;  // pushed, not yet committed
  Stage biased(const Segment& s, std::int64_t first, Stage stage, Gesture& which);
  std::vector<std::pair<double, int>> near_;  // biased()'s candidates by node cost
  std::vector<Gesture> gestures_;
  std::vector<int> nods_, shakes_;
  struct Spoken {
    std::int64_t first, last;
    Gesture g;
  };
  std::deque<Spoken> keywords_;
  std::vector<Committed> committed_;
  std::vector<PoseRow> track_;                        // committed motion per pitch frame (100 Hz)
  std::int64_t next_out_ = 0;
};

}  // namespace moodflow::headmotion
