// From tracked clips to the bilinear training table (paper §3.2): the same script spoken in each expression,
// time-aligned so that frames correspond, then stacked as S expressions × C content samples × K dims.
//
// Alignment: every clip is warped onto a reference clip's timeline by DTW (dtw.hpp: slope within [1/2, 2],
// Sakoe–Chiba band). The frame cost is the Euclidean distance between the clips' y vectors after removing each
// clip's own mean (the expression's steady part, which is not what should be matched), divided by its mean
// over the cost matrix; where both clips have audio features (e.g. mfcc_at() of common/mfcc.hpp), their distance, likewise
// normalised and weighted by `audio_weight`, is added. Content sample c is reference frame c; the values of
// another clip at c are the mean of the clip's frames that the path pairs with c.
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "bilinear/model/bilinear.hpp"
#include "bilinear/model/dtw.hpp"

namespace moodflow::bilinear {

struct Sequence {
  std::string expression;
  Eigen::MatrixXd y;      // T × K, one frame per row
  Eigen::MatrixXd audio;  // T × F audio features at the same frames, or empty
};

struct AlignOptions {
  DtwOptions dtw;
  std::string reference;      // the expression whose clip is the timeline ("": the first sequence)
  double audio_weight = 1.0;  // weight of the audio distance when both clips have audio (0: visual only)
};

struct AlignedTable {
  Table table;
  int reference = 0;                 // index of the reference sequence
  std::vector<DtwPath> paths;        // per sequence: reference frame ↔ its frame (the reference: the diagonal)
  std::vector<double> mean_costs;    // per sequence: the path's mean normalised cost
};

// Needs ≥ 2 sequences with distinct expression names, equal K, finite values, and audio either of matching
// length or empty.
Result<AlignedTable> align_sequences(const std::vector<Sequence>& sequences, const AlignOptions& options = {});

}  // namespace moodflow::bilinear
