// Alignment of same-script clips into the bilinear training table (see training.hpp).
#include "bilinear/model/training.hpp"

#include <algorithm>
#include <cmath>

namespace moodflow::bilinear {
namespace {

Eigen::MatrixXd centred(const Eigen::MatrixXd& m) { return m.rowwise() - m.colwise().mean(); }

Eigen::MatrixXd normalised_distances(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  Eigen::MatrixXd d = pairwise_distances(centred(a), centred(b));
  const double mean = d.mean();
  if (mean > 0) d /= mean;
  return d;
}

}  // namespace

Result<AlignedTable> align_sequences(const std::vector<Sequence>& seqs, const AlignOptions& o) {
  if (seqs.size() < 2) return invalid_argument("bilinear training: needs clips of at least 2 expressions");
  const Eigen::Index k = seqs[0].y.cols();
  for (std::size_t i = 0; i < seqs.size(); ++i) {
    const Sequence& s = seqs[i];
    if (s.y.rows() < 2 || s.y.cols() != k) {
      return invalid_argument("bilinear training: clip '" + s.expression + "' needs ≥ 2 frames of " + std::to_string(k) + " dims");
    }
    if (!s.y.allFinite()) return invalid_argument("bilinear training: clip '" + s.expression + "' has non-finite values");
    if (s.audio.size() > 0 && (s.audio.rows() != s.y.rows() || !s.audio.allFinite())) {
      return invalid_argument("bilinear training: clip '" + s.expression + "': audio features must be finite, one row per frame");
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (seqs[j].expression == s.expression) {
        return invalid_argument("bilinear training: two clips for expression '" + s.expression + "'");
      }
    }
  }
  AlignedTable out;
  if (!o.reference.empty()) {
    out.reference = -1;
    for (std::size_t i = 0; i < seqs.size(); ++i) {
      if (seqs[i].expression == o.reference) out.reference = static_cast<int>(i);
    }
    if (out.reference < 0) return invalid_argument("bilinear training: no clip for the reference expression '" + o.reference + "'");
  }
  const Sequence& ref = seqs[static_cast<std::size_t>(out.reference)];
  const int n = static_cast<int>(ref.y.rows());
  for (std::size_t i = 0; i < seqs.size(); ++i) {
    const Sequence& s = seqs[i];
    out.table.expressions.push_back(s.expression);
    if (static_cast<int>(i) == out.reference) {
      DtwPath diag;
      for (int t = 0; t < n; ++t) diag.pairs.emplace_back(t, t);
      out.paths.push_back(std::move(diag));
      out.mean_costs.push_back(0);
      out.table.data.push_back(s.y);
      continue;
    }
    Eigen::MatrixXd cost = normalised_distances(ref.y, s.y);
    if (o.audio_weight > 0 && ref.audio.size() > 0 && s.audio.size() > 0 && ref.audio.cols() == s.audio.cols()) {
      cost += o.audio_weight * normalised_distances(ref.audio, s.audio);
    }
    auto p = dtw(cost, o.dtw);
    if (!p) {
      return invalid_argument("bilinear training: aligning '" + s.expression + "' to '" + ref.expression + "': " + p.status().message());
    }
    out.table.data.push_back(warp_onto_first(*p, s.y, n));
    out.mean_costs.push_back(p->mean_cost);
    out.paths.push_back(std::move(*p));
  }
  return out;
}

}  // namespace moodflow::bilinear
