// The head-motion database, matching, trellis, decoders and blending (paper §5.2–5.4, Eq. 10–15).
//
// Database: clips of speech with head pose (pitch, yaw, roll in degrees, then translation) resampled to the pitch
// frames (100 Hz); each clip's pitch cleaned and segmented (prosody.hpp), the motion sliced by the same boundaries;
// mirrored copies added (yaw and roll negated: the same speech with the head turning the other way, §6).
//
// Matching, per test phrase: the top M database phrases by Euclidean distance of normalised phrase features; then
// for each test segment, over those phrases' segments, D = b·Gd + c·Pd + (1 − b − c)·Ld (Eq. 10–12) — Gd the
// distance of normalised geometric features, Pd the RMS difference of the length-normalised contours (semitones,
// divided by the database's mean pairwise value), Ld the relative length difference — keeping the top K.
// Trellis: node cost D; transition C = ω1·H + ω2·R (Eq. 13–15), H = ωP‖ΔP‖² + ωV‖ΔV‖² + ωA‖ΔA‖² on the rotation
// angles at the boundary, each ω making its term average 1/3 over the database's consecutive segment pairs (so H
// averages 1), R = 0 for the database's own next segment, 2 for the same segment again, 1 otherwise; ω1 = ω2 = 1.
//
// Decoding: offline Viterbi over a phrase; or StreamingDecoder, a windowed beam/Viterbi fed one segment at a time:
// beam width B, a prefix is committed as soon as every survivor's traceback shares it, and at the latest when it is
// L segments old (forced: survivors that disagree are dropped).
//
// Blending: each chosen motion segment is fitted to its test segment's length — played at its own speed when the
// lengths differ by at most `natural_within` (cut, or continued into the segment that follows it in its clip), else
// resampled linearly as in the paper — and joined to the previous segment's end by an offset that decays with time
// constant `settle_s` (0: the paper's constant offset); at the end of each phrase a linear warp pulls the pose back
// to the chosen segment's own end (drift correction); seams can be smoothed over ±`smooth` frames (off by default:
// on HDTF the smoothing raised the largest seam step 2-5×). Offline (blend_motion) and streaming (head_motion) use
// the same segment_motion and the same join.
//
// Implemented in database.cpp (the database, its statistics, costs and bundle files), trellis.cpp (matching, Viterbi,
// StreamingDecoder) and blend.cpp.
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "headmotion/model/prosody.hpp"

namespace moodflow::headmotion {

struct MotionClip {
  std::string name;
  std::vector<double> f0;  // Hz per pitch frame (0 unvoiced), raw
  Eigen::MatrixXd pose;    // frames × 6 (pitch, yaw, roll degrees; tx, ty, tz), same frames as f0
  double frame_rate = 100.0;
};

struct DbSegment {
  int clip = 0;
  bool mirrored = false;
  int phrase = 0;          // database phrase index
  int next = -1;           // the database segment that follows it in its clip (−1: none)
  Segment prosody;
  Eigen::MatrixXd motion;  // length × 6
};

struct DbPhrase {
  int first = 0, last = 0;  // segment indices [first, last)
  Eigen::VectorXd features;
};

struct MatchOptions {
  int phrases = 10;   // M
  int candidates = 10;  // K
  double b = 0.05, c = 0.3;
  double w_h = 1.0, w_r = 1.0;  // ω1, ω2
};

class MotionDatabase {
 public:
  static Result<MotionDatabase> build(const std::vector<MotionClip>& clips, const SegmentOptions& so = {}, bool mirror = true);

  const std::vector<DbSegment>& segments() const { return segments_; }
  const std::vector<DbPhrase>& phrases() const { return phrases_; }
  const std::vector<std::string>& clips() const { return clips_; }
  const SegmentOptions& segment_options() const { return so_; }

  // Node and transition costs (see above).
  double node_cost(const Segment& test, int db, const MatchOptions& o) const;
  double transition_cost(int from, int to, const MatchOptions& o) const;
  // The top M phrases for a test phrase's features (ties by index): through a k-d tree over the normalised phrase
  // features, exact; top_phrases_by_scan is the brute-force reference it equals.
  std::vector<int> top_phrases(const Eigen::VectorXd& features, int m) const;
  std::vector<int> top_phrases_by_scan(const Eigen::VectorXd& features, int m) const;
  // Bytes the database holds (motion, prosody, phrases, index).
  std::size_t memory_bytes() const;

  Status save(const std::string& bundle_dir) const;
  static Result<MotionDatabase> load(const std::string& bundle_dir);

 private:
  SegmentOptions so_;
  std::vector<std::string> clips_;
  std::vector<DbSegment> segments_;
  std::vector<DbPhrase> phrases_;
  Eigen::VectorXd phrase_mean_, phrase_std_, geo_std_;
  double contour_scale_ = 1, wp_ = 1, wv_ = 1, wa_ = 1;
  // The k-d tree: node i splits its phrases kd_order_[begin, end) at dimension dim (−1: a leaf) by value split.
  struct KdNode {
    int begin = 0, end = 0, dim = -1, left = -1, right = -1;
    double split = 0;
  };
  std::vector<KdNode> kd_nodes_;
  std::vector<int> kd_order_;
  int build_kd(int begin, int end);
  void finish_statistics();
  const DbSegment& segment(int i) const { return segments_[static_cast<std::size_t>(i)]; }
};

// One stage of the trellis: the K candidate database segments of a test segment and their node costs.
struct Stage {
  std::vector<int> db;
  std::vector<double> cost;
};

std::vector<Stage> build_trellis(const MotionDatabase& db, const Segmentation& test, int phrase, const MatchOptions& o);
// One stage on its own (streaming): the candidates for `test` among the top M phrases for `phrase_features`.
Stage match_segment(const MotionDatabase& db, const Segment& test, const Eigen::VectorXd& phrase_features, const MatchOptions& o);

struct DecodedPath {
  std::vector<int> db;  // chosen database segment per stage
  double cost = 0;      // Σ node + transition costs
};

DecodedPath viterbi(const MotionDatabase& db, const std::vector<Stage>& stages, const MatchOptions& o);
double path_cost(const MotionDatabase& db, const std::vector<Stage>& stages, const std::vector<int>& choice_db, const MatchOptions& o);

// The streaming decoder's default maximum lag (segments): on HDTF, leave-one-out, its paths cost the same as offline
// Viterbi's from lag 5 on (tests/headmotion/headmotion_test.cpp).
inline constexpr int kDefaultDecoderLag = 5;

class StreamingDecoder {
 public:
  StreamingDecoder(const MotionDatabase& db, const MatchOptions& o, int beam, int max_lag);
  // Adds the next stage; returns the database segments committed by it (in order).
  std::vector<int> push(const Stage& s);
  // No more stages: commits the rest of the best path.
  std::vector<int> finish();
  int forced() const { return forced_; }
  // Per committed stage: how many stages later it was committed.
  const std::vector<int>& commit_lags() const { return lags_; }

 private:
  struct State {
    double cost;
    int db;
    int back;  // index into the previous stage's states (−1 at the first)
  };
  std::vector<int> commit_upto(int stage_excl, int from_state);
  // The cheapest state of a stage (the first of equal ones).
  static int best_state(const std::vector<State>& stage);
  const MotionDatabase& db_;
  MatchOptions o_;
  int beam_, lag_;
  std::vector<std::vector<State>> stages_;  // stages from `first_` on
  int first_ = 0, forced_ = 0;
  std::vector<int> lags_;
};

// The rows of m resampled linearly to n rows (first and last rows kept).
Eigen::MatrixXd resample_rows(const Eigen::MatrixXd& m, int n);

struct BlendOptions {
  int smooth = 0;  // frames each side of a seam to smooth (0: off; on HDTF smoothing made the seam steps larger)
  // A database segment within this relative length of its test segment plays at its own speed (resampling changes
  // the motion's frequency content, §5.4); further off, it is resampled. 0: always resample (the paper).
  double natural_within = 0.2;
  double settle_s = 1.0;        // time constant of the join offset's decay (s); 0: constant offsets (the paper)
  double frame_rate = 100.0;    // pitch frames per second
};

// The motion of database segment `db_segment` fitted to `length` frames (see BlendOptions).
Eigen::MatrixXd segment_motion(const MotionDatabase& db, int db_segment, int length, const BlendOptions& o = {});
// Joins motion m (rows = frames) to a pose `start`: adds the offset start − m's first row, decaying as
// exp(−i / (settle_s · frame_rate)) i frames in (constant when settle_s is 0).
void join_to(const Eigen::RowVectorXd& start, Eigen::MatrixXd& m, const BlendOptions& o);

// Pose per frame (rows = test frames, 6 columns) for the test segmentation with the chosen database segment per
// test segment (all phrases, in order).
Eigen::MatrixXd blend_motion(const MotionDatabase& db, const Segmentation& test, const std::vector<int>& chosen,
                             const BlendOptions& o = {});

}  // namespace moodflow::headmotion
