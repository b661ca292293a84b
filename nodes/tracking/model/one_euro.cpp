// One Euro filter (Casiez et al. 2012): adaptive first-order low-pass for landmark jitter (before Eq. 1).
// Not thread-safe; filter() allocates only when the vector size changes.
#include "tracking/model/one_euro.hpp"

#include <cmath>
#include <numbers>
#include <string>

namespace moodflow::face {

Status check(const OneEuroParams& p) {
  if (!std::isfinite(p.min_cutoff_hz) || p.min_cutoff_hz <= 0.0) {
    return invalid_argument("one euro filter: min_cutoff must be a finite number > 0 Hz, got " +
                            std::to_string(p.min_cutoff_hz));
  }
  if (!std::isfinite(p.beta) || p.beta < 0.0) {
    return invalid_argument("one euro filter: beta must be a finite number >= 0, got " + std::to_string(p.beta));
  }
  if (!std::isfinite(p.d_cutoff_hz) || p.d_cutoff_hz <= 0.0) {
    return invalid_argument("one euro filter: d_cutoff must be a finite number > 0 Hz, got " +
                            std::to_string(p.d_cutoff_hz));
  }
  return Status::ok();
}

double OneEuroFilter::alpha(double cutoff_hz, double dt_s) {
  const double tau = 1.0 / (2.0 * std::numbers::pi * cutoff_hz);
  return 1.0 / (1.0 + tau / dt_s);
}

double OneEuroFilter::lag_s(double cutoff_hz) { return 1.0 / (2.0 * std::numbers::pi * cutoff_hz); }

double OneEuroFilter::cutoff_hz(double speed) const { return params_.min_cutoff_hz + params_.beta * std::abs(speed); }

double OneEuroFilter::white_noise_variance_ratio(double cutoff_hz, double dt_s) {
  const double a = alpha(cutoff_hz, dt_s);
  return a / (2.0 - a);
}

double OneEuroFilter::current_lag_s() const {
  if (!primed_ || dx_hat_.size() == 0) return 0.0;
  // The slowest component has the lowest cutoff, hence the largest lag.
  return ramp_lag_s(dx_hat_.cwiseAbs().minCoeff());
}

const Eigen::VectorXd& OneEuroFilter::filter(double t_s, const Eigen::Ref<const Eigen::VectorXd>& values) {
  if (!primed_ || x_hat_.size() != values.size()) {
    x_prev_ = values;  // allocates only when the size changes
    x_hat_ = values;
    dx_hat_.setZero(values.size());
    t_prev_ = t_s;
    primed_ = true;
    return x_hat_;
  }
  const double dt = t_s - t_prev_;
  if (!(dt > 0.0)) return x_hat_;
  t_prev_ = t_s;
  const double a_d = alpha(params_.d_cutoff_hz, dt);
  for (Eigen::Index i = 0; i < values.size(); ++i) {
    const double x = values[i];
    const double dx = (x - x_prev_[i]) / dt;
    dx_hat_[i] += a_d * (dx - dx_hat_[i]);
    const double a = alpha(cutoff_hz(dx_hat_[i]), dt);
    x_hat_[i] += a * (x - x_hat_[i]);
    x_prev_[i] = x;
  }
  return x_hat_;
}

}  // namespace moodflow::face
