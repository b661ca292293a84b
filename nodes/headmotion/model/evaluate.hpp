// An evaluation of head motion from speech that can decide: pooled over clips and speakers, held-out, with bootstrap
// confidence intervals, the synthesised motion against the real one, the paper's blending, random segments and chance.
//
// - Pieces: every clip longer than `max_piece_s` is cut into near-equal pieces of `min_piece_s`–`max_piece_s`
//   seconds, each cut in the longest pause within ±2 s of its target time (shorter clips stay whole).
// - Folds: `within` — each piece synthesised from a database of its speaker's other pieces (leave one piece out;
//   a speaker with one piece has no fold); `across` — from a database of every other speaker's pieces (leave one
//   speaker out).
// - Variants per test piece: `real` (its recorded motion), `ours` (offline Viterbi per phrase, blend_motion's
//   defaults), `paper` (the same path blended as the paper does: every segment resampled, constant join offsets),
//   `random` (database segments drawn at random, blended like ours; the mean over `random_draws` draws) and `chance`
//   (the piece's own real motion circularly shifted against its speech by 25, 35, …, 75% of its length: it keeps its
//   spectrum and loses its timing; the mean over the shifts).
// - Measure: the first canonical correlation (CCA) between prosody (held f0 in semitones, intensity, their deltas)
//   and the three rotation angles, over all test pieces' frames pooled (each piece's columns centred), and the mean
//   acceleration (second difference of the angles) over the real motion's.
// - Intervals: a block bootstrap over the pooled frames (blocks of `block_s` seconds within pieces, drawn
//   with replacement, `resamples` times, the same draw for every variant), 95% percentile intervals shifted by the
//   resamples' median bias (a resample repeats blocks, which raises a canonical correlation), for each variant and
//   for the paired differences real − chance, ours − chance, ours − random, ours − paper and real − ours. A
//   difference whose interval excludes 0 is decided.
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "headmotion/model/motion.hpp"
#include "headmotion/model/sources.hpp"

namespace moodflow::headmotion {

// First canonical correlation between the columns of x and of y (rows = frames).
double first_canonical_correlation(const Eigen::MatrixXd& x, const Eigen::MatrixXd& y);
// Per frame from the second: held f0 (semitones), intensity and their deltas; and the rotation angles.
Eigen::MatrixXd prosody_rows(const std::vector<double>& f0, const std::vector<double>& intensity);
Eigen::MatrixXd rotation_rows(const Eigen::MatrixXd& pose);

struct SpeakerClip {
  std::string speaker;
  LoadedClip clip;
};

struct EvaluationOptions {
  double min_piece_s = 10, max_piece_s = 20;
  double block_s = 3;
  int resamples = 1000;
  int random_draws = 5;
  unsigned seed = 1;
  MatchOptions match;
  BlendOptions blend;
};

// Pieces of a clip (see above); names get "#k" when cut.
std::vector<SpeakerClip> cut_into_pieces(const SpeakerClip& c, const EvaluationOptions& o);

struct Interval {
  double value = 0, low = 0, high = 0;  // the estimate on all frames and its 95% bootstrap interval
  bool above_zero() const { return low > 0; }
};

struct EvaluationRow {
  std::string label;  // "all", or a speaker
  int pieces = 0, frames = 0;
  Interval real, ours, paper, random, chance;
  Interval ours_minus_chance, ours_minus_random, ours_minus_paper, real_minus_ours, real_minus_chance;
  double accel_ours = 0, accel_paper = 0, accel_random = 0;  // over the real motion's
};

struct Evaluation {
  std::string scheme;  // "within" or "across"
  std::vector<EvaluationRow> rows;  // "all" first, then per speaker
  std::vector<std::string> skipped; // speakers without a fold, and why
};

// The pieces of every clip, grouped by speaker; `scheme` "within" or "across".
Result<Evaluation> evaluate_head_motion(const std::vector<SpeakerClip>& pieces, const std::string& scheme, const EvaluationOptions& o = {});

// The table as Markdown.
std::string evaluation_markdown(const Evaluation& e);

}  // namespace moodflow::headmotion
