// Alignment of same-script clips into the bilinear training table, and MFCC audio features (see training.hpp).
#include "bilinear/model/training.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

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

Eigen::MatrixXd mfcc_at(const std::vector<float>& samples, int rate, const std::vector<double>& times_s, int coefficients) {
  constexpr int kFft = 512, kBands = 26;
  constexpr double kPi = std::numbers::pi;
  const int win = std::min(kFft, static_cast<int>(std::lround(0.025 * rate)));
  const double lo = 80.0, hi = std::min(7600.0, rate / 2.0);
  auto mel = [](double f) { return 2595.0 * std::log10(1.0 + f / 700.0); };
  auto hz = [](double m) { return 700.0 * (std::pow(10.0, m / 2595.0) - 1.0); };
  // Triangular filters on the DFT bins.
  const int bins = kFft / 2 + 1;
  Eigen::MatrixXd fb = Eigen::MatrixXd::Zero(kBands, bins);
  for (int b = 0; b < kBands; ++b) {
    const double f0 = hz(mel(lo) + (mel(hi) - mel(lo)) * b / (kBands + 1));
    const double f1 = hz(mel(lo) + (mel(hi) - mel(lo)) * (b + 1) / (kBands + 1));
    const double f2 = hz(mel(lo) + (mel(hi) - mel(lo)) * (b + 2) / (kBands + 1));
    for (int q = 0; q < bins; ++q) {
      const double f = static_cast<double>(q) * rate / kFft;
      if (f > f0 && f < f2) fb(b, q) = f <= f1 ? (f - f0) / (f1 - f0) : (f2 - f) / (f2 - f1);
    }
  }
  Eigen::MatrixXd cosines(bins, win), sines(bins, win);
  Eigen::VectorXd hamming(win);
  for (int t = 0; t < win; ++t) {
    hamming[t] = 0.54 - 0.46 * std::cos(2 * kPi * t / (win - 1));
    for (int q = 0; q < bins; ++q) {
      cosines(q, t) = std::cos(2 * kPi * q * t / kFft);
      sines(q, t) = std::sin(2 * kPi * q * t / kFft);
    }
  }
  Eigen::MatrixXd dct(coefficients, kBands);
  for (int c = 0; c < coefficients; ++c)
    for (int b = 0; b < kBands; ++b) dct(c, b) = std::cos(kPi * (c + 1) * (b + 0.5) / kBands);
  Eigen::MatrixXd out(static_cast<Eigen::Index>(times_s.size()), coefficients);
  Eigen::VectorXd frame(win);
  for (std::size_t r = 0; r < times_s.size(); ++r) {
    const long centre = std::lround(times_s[r] * rate);
    for (int t = 0; t < win; ++t) {
      const long at = centre - win / 2 + t;
      frame[t] = at >= 0 && at < static_cast<long>(samples.size()) ? samples[static_cast<std::size_t>(at)] * hamming[t] : 0.0;
    }
    const Eigen::VectorXd re = cosines * frame, im = sines * frame;
    const Eigen::VectorXd power = re.cwiseAbs2() + im.cwiseAbs2();
    const Eigen::VectorXd logmel = (fb * power).array().max(1e-10).log().matrix();
    out.row(static_cast<Eigen::Index>(r)) = (dct * logmel).transpose();
  }
  return out;
}

}  // namespace moodflow::bilinear
