// MFCCs by a real FFT (Eigen's FFT module, kissfft) and a mel filterbank (see mfcc.hpp).
#include "common/mfcc.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <unsupported/Eigen/FFT>

namespace moodflow {

namespace {
constexpr int kFft = 512;
}

struct MfccAnalyzer::Fft {
  Eigen::FFT<double> fft;
};

MfccAnalyzer::~MfccAnalyzer() = default;
MfccAnalyzer::MfccAnalyzer(MfccAnalyzer&&) noexcept = default;
MfccAnalyzer& MfccAnalyzer::operator=(MfccAnalyzer&&) noexcept = default;

MfccAnalyzer::MfccAnalyzer(int rate, const MfccOptions& o) : options_(o), fft_(std::make_unique<Fft>()) {
  fft_->fft.SetFlag(Eigen::FFT<double>::HalfSpectrum);  // a real signal: bins 0 .. kFft / 2 are all there is
  constexpr double kPi = std::numbers::pi;
  win_ = std::clamp(static_cast<int>(std::lround(o.window_s * rate)), 2, kFft);
  const double lo = o.low_hz, hi = std::min(o.high_hz, rate / 2.0);
  auto mel = [](double f) { return 2595.0 * std::log10(1.0 + f / 700.0); };
  auto hz = [](double m) { return 700.0 * (std::pow(10.0, m / 2595.0) - 1.0); };
  const int bins = kFft / 2 + 1;
  filters_ = Eigen::MatrixXd::Zero(o.bands, bins);
  for (int b = 0; b < o.bands; ++b) {
    const double f0 = hz(mel(lo) + (mel(hi) - mel(lo)) * b / (o.bands + 1));
    const double f1 = hz(mel(lo) + (mel(hi) - mel(lo)) * (b + 1) / (o.bands + 1));
    const double f2 = hz(mel(lo) + (mel(hi) - mel(lo)) * (b + 2) / (o.bands + 1));
    for (int q = 0; q < bins; ++q) {
      const double f = static_cast<double>(q) * rate / kFft;
      if (f > f0 && f < f2) filters_(b, q) = f <= f1 ? (f - f0) / (f1 - f0) : (f2 - f) / (f2 - f1);
    }
  }
  hamming_.resize(win_);
  for (int t = 0; t < win_; ++t) hamming_[t] = 0.54 - 0.46 * std::cos(2 * kPi * t / (win_ - 1));
  dct_.resize(o.coefficients, o.bands);
  for (int c = 0; c < o.coefficients; ++c)
    for (int b = 0; b < o.bands; ++b) dct_(c, b) = std::cos(kPi * (c + 1) * (b + 0.5) / o.bands);
  buf_.assign(kFft, 0.0);
  power_.resize(bins);
  logmel_.resize(o.bands);
}

void MfccAnalyzer::frame(const float* samples, long n, long centre, double* out, double* log_energy_db) {
  std::fill(buf_.begin(), buf_.end(), 0.0);
  double energy = 0;
  for (int t = 0; t < win_; ++t) {
    const long at = centre - win_ / 2 + t;
    const double v = at >= 0 && at < n ? samples[at] * hamming_[t] : 0.0;
    buf_[static_cast<std::size_t>(t)] = v;
    energy += v * v;
  }
  fft_->fft.fwd(spec_, buf_);  // the half spectrum, kFft / 2 + 1 bins
  for (Eigen::Index q = 0; q < power_.size(); ++q) power_[q] = std::norm(spec_[static_cast<std::size_t>(q)]);
  logmel_ = (filters_ * power_).array().max(1e-10).log().matrix();
  Eigen::Map<Eigen::VectorXd>(out, options_.coefficients) = dct_ * logmel_;
  if (log_energy_db != nullptr) *log_energy_db = energy > 0 ? std::max(-100.0, 10 * std::log10(energy / win_)) : -100.0;
}

Eigen::MatrixXd mfcc_at(const std::vector<float>& samples, int rate, const std::vector<double>& times_s, int coefficients) {
  MfccOptions o;
  o.coefficients = coefficients;
  MfccAnalyzer a(rate, o);
  Eigen::MatrixXd out(static_cast<Eigen::Index>(times_s.size()), coefficients);
  Eigen::VectorXd row(coefficients);
  for (std::size_t r = 0; r < times_s.size(); ++r) {
    a.frame(samples.data(), static_cast<long>(samples.size()), std::lround(times_s[r] * rate), row.data(), nullptr);
    out.row(static_cast<Eigen::Index>(r)) = row.transpose();
  }
  return out;
}

}  // namespace moodflow
