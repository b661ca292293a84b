// Boersma's autocorrelation pitch tracker with a fixed-lag path finder (see pitch.hpp).
#include "headmotion/model/pitch.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <unsupported/Eigen/FFT>

namespace moodflow::headmotion {
namespace {

constexpr double kPi = std::numbers::pi;

// Windowed-sinc interpolation of y (indices lo..hi, y[k - lo]) at x, depth `depth` samples to each side, with a
// raised-cosine window that reaches zero one sample beyond the span used (as Boersma 1993, Eq. 22).
double interpolate_sinc(const double* y, int lo, int hi, double x, int depth) {
  if (x < lo || x > hi) return 0.0;
  const int midleft = static_cast<int>(std::floor(x)), midright = midleft + 1;
  if (x == midleft) return y[midleft - lo];
  const int left = std::max(lo, midright - depth), right = std::min(hi, midleft + depth);
  // sin(π(x − i)) alternates in sign with i, and the window's cosine advances by a fixed angle per sample, so
  // both come from recurrences: two trigonometric calls per side instead of two per sample.
  const double frac = x - midleft;
  const double s0 = std::sin(kPi * frac);
  double result = 0;
  {
    const double span = x - left + 1, step = kPi / span;
    double c_prev = std::cos(kPi * (frac - 1) / span), c = std::cos(kPi * frac / span);  // angles for d − 1, d
    const double k2 = 2 * std::cos(step);
    double sign = 1, d = frac;
    for (int i = midleft; i >= left; --i) {
      result += y[i - lo] * sign * s0 / (kPi * d) * 0.5 * (1 + c);
      const double c_next = k2 * c - c_prev;
      c_prev = c, c = c_next, d += 1, sign = -sign;
    }
  }
  {
    const double span = right - x + 1, step = kPi / span, d0 = 1 - frac;
    double c_prev = std::cos(kPi * (d0 - 1) / span), c = std::cos(kPi * d0 / span);
    const double k2 = 2 * std::cos(step);
    double sign = 1, d = d0;
    for (int i = midright; i <= right; ++i) {
      result += y[i - lo] * sign * s0 / (kPi * d) * 0.5 * (1 + c);
      const double c_next = k2 * c - c_prev;
      c_prev = c, c = c_next, d += 1, sign = -sign;
    }
  }
  return result;
}

// The maximum of the sinc interpolation near integer index `mid`, by Brent's method (golden section with
// parabolic steps) on [mid − 1, mid + 1]: about ten evaluations instead of forty.
void improve_maximum(const double* y, int lo, int hi, int mid, int depth, double& x_out, double& y_out) {
  auto f = [&](double x) { return -interpolate_sinc(y, lo, hi, x, depth); };  // minimise the negative
  const double cgold = 0.3819660112501051, tol = 1e-7;
  double a = std::max<double>(lo, mid - 1), b = std::min<double>(hi, mid + 1);
  double x = mid, w = mid, v = mid;
  double fx = f(x), fw = fx, fv = fx;
  double d = 0, e = 0;
  for (int it = 0; it < 100; ++it) {
    const double xm = 0.5 * (a + b), tol1 = tol * std::abs(x) + 1e-10, tol2 = 2 * tol1;
    if (std::abs(x - xm) <= tol2 - 0.5 * (b - a)) break;
    bool golden = true;
    if (std::abs(e) > tol1) {
      double r = (x - w) * (fx - fv), q = (x - v) * (fx - fw), p = (x - v) * q - (x - w) * r;
      q = 2 * (q - r);
      if (q > 0) p = -p;
      q = std::abs(q);
      const double etemp = e;
      e = d;
      if (std::abs(p) < std::abs(0.5 * q * etemp) && p > q * (a - x) && p < q * (b - x)) {
        d = p / q;
        const double u = x + d;
        if (u - a < tol2 || b - u < tol2) d = xm > x ? tol1 : -tol1;
        golden = false;
      }
    }
    if (golden) {
      e = (x >= xm ? a : b) - x;
      d = cgold * e;
    }
    const double u = std::abs(d) >= tol1 ? x + d : x + (d > 0 ? tol1 : -tol1);
    const double fu = f(u);
    if (fu <= fx) {
      (u >= x ? a : b) = x;
      v = w, fv = fw, w = x, fw = fx, x = u, fx = fu;
    } else {
      (u < x ? a : b) = u;
      if (fu <= fw || w == x) {
        v = w, fv = fw, w = u, fw = fu;
      } else if (fu <= fv || v == x || v == w) {
        v = u, fv = fu;
      }
    }
  }
  x_out = x;
  y_out = -fx;
}

}  // namespace

Result<PitchTracker> PitchTracker::create(double rate, const PitchOptions& o) {
  if (!(rate > 0)) return invalid_argument("pitch: sample rate must be positive");
  if (!(o.floor > 0) || !(o.ceiling > o.floor)) return invalid_argument("pitch: need 0 < floor < ceiling");
  if (!(o.time_step > 0)) return invalid_argument("pitch: time step must be positive");
  PitchTracker p;
  p.o_ = o;
  p.rate_ = rate;
  p.o_.max_candidates = std::max(o.max_candidates, static_cast<int>(std::floor(o.ceiling / o.floor)));
  p.ceiling_ = std::min(o.ceiling, 0.5 * rate);
  const double dt_window = 3.0 / o.floor;
  p.nperiod_ = static_cast<int>(std::floor(rate / o.floor));
  p.half_period_ = p.nperiod_ / 2 + 1;
  p.half_win_ = static_cast<int>(std::floor(dt_window * rate)) / 2 - 1;
  if (p.half_win_ < 2) return invalid_argument("pitch: analysis window too short for this sample rate");
  p.nwin_ = 2 * p.half_win_;
  p.max_lag_ = std::min(static_cast<int>(std::floor(p.nwin_ / 3.0)) + 2, p.nwin_);
  p.nfft_ = 1;
  while (p.nfft_ < p.nwin_ * 1.5) p.nfft_ *= 2;
  p.brent_ixmax_ = static_cast<int>(std::floor(p.nwin_ * 0.5));
  p.window_.resize(static_cast<std::size_t>(p.nwin_));
  for (int i = 0; i < p.nwin_; ++i) p.window_[static_cast<std::size_t>(i)] = 0.5 - 0.5 * std::cos((i + 1) * 2 * kPi / (p.nwin_ + 1));
  // The window's normalised autocorrelation.
  Eigen::FFT<double> fft;
  std::vector<double> w(static_cast<std::size_t>(p.nfft_), 0.0);
  std::copy(p.window_.begin(), p.window_.end(), w.begin());
  std::vector<std::complex<double>> spec;
  fft.fwd(spec, w);
  for (auto& s : spec) s = std::norm(s);
  fft.inv(p.window_r_, spec);
  const double r0 = p.window_r_[0];
  for (auto& v : p.window_r_) v /= r0;
  p.frame_.assign(static_cast<std::size_t>(p.nfft_), 0.0);
  p.ac_.assign(static_cast<std::size_t>(p.nfft_), 0.0);
  p.r_buf_.assign(static_cast<std::size_t>(2 * p.brent_ixmax_ + 1), 0.0);
  p.spec_.resize(static_cast<std::size_t>(p.nfft_));
  // Unknown length: the first frame sits where its window starts at the first sample.
  p.t1_ = (p.half_win_ + 1.0) / rate;
  return p;
}

void PitchTracker::set_total_samples(std::int64_t n) {
  total_ = n;
  const double duration = n / rate_, dt_window = 3.0 / o_.floor;
  frames_total_ = static_cast<std::int64_t>(std::floor((duration - dt_window) / o_.time_step)) + 1;
  if (frames_total_ < 1) frames_total_ = 0;
  // Praat: sample i (0-based) at (i + 0.5) / rate; frames placed symmetrically in the duration.
  t1_ = 0.5 * duration - 0.5 * static_cast<double>(frames_total_ - 1) * o_.time_step;
}

void PitchTracker::analyse(double t, Frame& fr) {
  fr.time = t;
  fr.cands.clear();
  fr.cands.push_back({0.0, 0.0});  // the unvoiced candidate
  // Sample indices (0-based; sample i at (i + 0.5)/rate): left = the last sample at or before t.
  const std::int64_t left = static_cast<std::int64_t>(std::floor(t * rate_ - 0.5)), right = left + 1;
  auto at = [&](std::int64_t i) {
    const std::int64_t k = i - buf_start_;
    return k >= 0 && k < static_cast<std::int64_t>(buf_.size()) ? buf_[static_cast<std::size_t>(k)] : 0.0;
  };
  double mean = 0;
  for (std::int64_t i = right - nperiod_; i <= left + nperiod_; ++i) mean += at(i);
  mean /= 2.0 * nperiod_;
  const std::int64_t start = right - half_win_;
  for (int j = 0; j < nwin_; ++j) frame_[static_cast<std::size_t>(j)] = (at(start + j) - mean) * window_[static_cast<std::size_t>(j)];
  std::fill(frame_.begin() + nwin_, frame_.end(), 0.0);
  double peak = 0;
  for (int j = std::max(0, half_win_ - half_period_); j < std::min(nwin_, half_win_ + half_period_); ++j) {
    peak = std::max(peak, std::abs(frame_[static_cast<std::size_t>(j)]));
  }
  fr.intensity = global_peak_ > 0 ? std::min(1.0, peak / global_peak_) : 0.0;
  if (peak == 0) return;
  static thread_local Eigen::FFT<double> fft;
  fft.fwd(spec_, frame_);
  for (auto& s : spec_) s = std::norm(s);
  fft.inv(ac_, spec_);
  // r[lag] for lag in −brent_ixmax..brent_ixmax, stored at r_buf_[lag + brent_ixmax].
  double* r = r_buf_.data() + brent_ixmax_;
  r[0] = 1.0;
  for (int i = 1; i <= brent_ixmax_; ++i) r[i] = r[-i] = ac_[static_cast<std::size_t>(i)] / (ac_[0] * window_r_[static_cast<std::size_t>(i)]);
  const int lo = -brent_ixmax_, hi = brent_ixmax_;
  std::vector<int>& imax = imax_;
  imax.assign(1, 0);
  for (int i = 2; i < max_lag_ && i < brent_ixmax_; ++i) {
    if (!(r[i] > 0.5 * o_.voicing_threshold && r[i] > r[i - 1] && r[i] >= r[i + 1])) continue;
    const double dr = 0.5 * (r[i + 1] - r[i - 1]), d2r = 2.0 * r[i] - r[i - 1] - r[i + 1];
    const double f = rate_ / (i + dr / d2r);
    double s = interpolate_sinc(r_buf_.data(), lo, hi, rate_ / f, 30);
    if (s > 1.0) s = 1.0 / s;
    std::size_t place = 0;
    if (static_cast<int>(fr.cands.size()) < o_.max_candidates) {
      fr.cands.push_back({f, s});
      imax.push_back(i);
      continue;
    }
    double weakest = 2.0;
    for (std::size_t k = 1; k < fr.cands.size(); ++k) {
      const double ls = fr.cands[k].strength - o_.octave_cost * std::log2(o_.floor / fr.cands[k].f);
      if (ls < weakest) weakest = ls, place = k;
    }
    if (s - o_.octave_cost * std::log2(o_.floor / f) <= weakest) place = 0;
    if (place) {
      fr.cands[place] = {f, s};
      imax[place] = i;
    }
  }
  for (std::size_t k = 1; k < fr.cands.size(); ++k) {
    double x = 0, y = 0;
    improve_maximum(r_buf_.data(), lo, hi, imax[k], 70, x, y);
    fr.cands[k].f = rate_ / x;
    fr.cands[k].strength = y > 1.0 ? 1.0 / y : y;
  }
}

void PitchTracker::advance_viterbi(const Frame& fr) {
  const double tsc = 0.01 / o_.time_step;
  const double ojc = o_.octave_jump_cost * tsc, vuc = o_.voiced_unvoiced_cost * tsc;
  double unvoiced = o_.silence_threshold <= 0 ? 0 : 2 - fr.intensity / (o_.silence_threshold / (1 + o_.voicing_threshold));
  unvoiced = o_.voicing_threshold + std::max(0.0, unvoiced);
  std::vector<double> d(fr.cands.size());
  auto voiceless = [&](double f) { return f <= 0 || f > ceiling_; };
  for (std::size_t k = 0; k < fr.cands.size(); ++k) {
    const Candidate& c = fr.cands[k];
    d[k] = voiceless(c.f) ? unvoiced : c.strength - o_.octave_cost * std::log2(ceiling_ / c.f);
  }
  std::vector<int> psi(fr.cands.size(), 0);
  if (!frames_.empty()) {
    const Frame& prev = frames_.back();
    const std::vector<double>& pd = delta_.back();
    double best_all = -1e300;
    for (std::size_t k2 = 0; k2 < fr.cands.size(); ++k2) {
      const double f2 = fr.cands[k2].f;
      double best = -1e300;
      int place = 0;
      for (std::size_t k1 = 0; k1 < prev.cands.size(); ++k1) {
        const double f1 = prev.cands[k1].f;
        const bool pv = voiceless(f1), cv = voiceless(f2);
        const double tc = pv != cv ? vuc : cv ? 0.0 : ojc * std::abs(std::log2(f1 / f2));
        const double v = pd[k1] - tc;
        if (v > best) best = v, place = static_cast<int>(k1);
      }
      d[k2] += best;
      psi[k2] = place;
      best_all = std::max(best_all, d[k2]);
    }
    for (double& v : d) v -= best_all;  // keep the scores bounded
  }
  frames_.push_back(fr);
  delta_.push_back(std::move(d));
  psi_.push_back(std::move(psi));
}

void PitchTracker::emit(std::int64_t upto, std::vector<PitchFrame>& out) {
  if (frames_.empty() || upto <= first_pending_) return;
  // Backtrack from the best state of the newest frame.
  const std::vector<double>& last = delta_.back();
  int place = static_cast<int>(std::max_element(last.begin(), last.end()) - last.begin());
  std::vector<int>& chosen = chosen_;
  chosen.resize(frames_.size());
  for (std::size_t i = frames_.size(); i-- > 0;) {
    chosen[i] = place;
    place = psi_[i][static_cast<std::size_t>(place)];
  }
  const std::int64_t n = std::min<std::int64_t>(upto - first_pending_, static_cast<std::int64_t>(frames_.size()));
  for (std::int64_t i = 0; i < n; ++i) {
    const Frame& f = frames_.front();
    const Candidate& c = f.cands[static_cast<std::size_t>(chosen[static_cast<std::size_t>(i)])];
    const bool v = c.f > 0 && c.f <= ceiling_;
    out.push_back({f.time, v ? c.f : 0.0, c.strength, f.intensity});
    frames_.pop_front();
    delta_.pop_front();
    psi_.pop_front();
    ++first_pending_;
  }
  if (!psi_.empty()) std::fill(psi_.front().begin(), psi_.front().end(), 0);  // the new first frame has no past
}

void PitchTracker::push(const float* samples, std::size_t n, std::vector<PitchFrame>& out) {
  for (std::size_t i = 0; i < n; ++i) {
    const double v = samples[i];
    buf_.push_back(v);
    if (!fixed_peak_) global_peak_ = std::max(global_peak_, std::abs(v));
  }
  const std::int64_t have = buf_start_ + static_cast<std::int64_t>(buf_.size());
  for (;;) {
    if (frames_total_ >= 0 && next_frame_ >= frames_total_) break;
    const double t = t1_ + static_cast<double>(next_frame_) * o_.time_step;
    const std::int64_t left = static_cast<std::int64_t>(std::floor(t * rate_ - 0.5));
    const std::int64_t need = std::max<std::int64_t>(left + nperiod_, left + 1 + half_win_) + 1;  // one past the last sample used
    if (need > have && (total_ < 0 || need <= total_)) break;
    Frame fr;
    analyse(t, fr);
    advance_viterbi(fr);
    ++next_frame_;
    if (o_.lag_frames > 0 && next_frame_ - first_pending_ > o_.lag_frames) emit(next_frame_ - o_.lag_frames, out);
  }
  // Drop samples no future frame needs.
  const double tn = t1_ + static_cast<double>(next_frame_) * o_.time_step;
  const std::int64_t keep_from = static_cast<std::int64_t>(std::floor(tn * rate_ - 0.5)) + 1 - std::max(nperiod_, half_win_) - 2;
  if (keep_from > buf_start_ + 4096) {
    const std::int64_t drop = std::min<std::int64_t>(keep_from - buf_start_, static_cast<std::int64_t>(buf_.size()));
    buf_.erase(buf_.begin(), buf_.begin() + drop);
    buf_start_ += drop;
  }
}

void PitchTracker::finish(std::vector<PitchFrame>& out) {
  if (total_ < 0) {
    total_ = buf_start_ + static_cast<std::int64_t>(buf_.size());
    // Frames whose window fits in what arrived.
    const double t_end = static_cast<double>(total_) / rate_;
    frames_total_ = std::max<std::int64_t>(next_frame_, static_cast<std::int64_t>(std::floor((t_end - t1_ - (half_win_ + 1.0) / rate_) / o_.time_step)) + 1);
  }
  push(nullptr, 0, out);
  emit(next_frame_, out);
}

Result<std::vector<PitchFrame>> pitch_of_utterance(const float* mono, std::size_t n, double sample_rate, const PitchOptions& options) {
  auto t = PitchTracker::create(sample_rate, options);
  if (!t) return t.status();
  t->set_total_samples(static_cast<std::int64_t>(n));
  double peak = 0;
  for (std::size_t i = 0; i < n; ++i) peak = std::max(peak, static_cast<double>(std::abs(mono[i])));
  t->set_global_peak(peak);
  std::vector<PitchFrame> frames;
  t->push(mono, n, frames);
  t->finish(frames);
  return frames;
}

}  // namespace moodflow::headmotion
