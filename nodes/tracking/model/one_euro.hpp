// The One Euro filter (Casiez, Roussel, Vogel, CHI 2012) for a vector of values, used to steady tracked
// landmarks before paper Eq. 1: a first-order low-pass whose cutoff rises with the signal's speed.
// Not thread-safe (one filter per stream). filter() allocates only when the vector size changes (first call).
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>

namespace moodflow::face {

// The three parameters of the filter. Tuning (Casiez et al. §4): set beta = 0 and lower min_cutoff until
// jitter at rest is acceptable; then raise beta until fast motion no longer lags.
struct OneEuroParams {
  // Cutoff (Hz) when the signal is at rest. Lower: less jitter, but more lag on slow motion. The lag at
  // rest is 1/(2π·min_cutoff): 1 Hz → 159 ms on slow drifts.
  double min_cutoff_hz = 1.0;
  // Speed coefficient, in Hz per (value unit / s): the cutoff is min_cutoff + beta·|filtered speed|. Higher:
  // less lag on fast motion (and more jitter passed when moving). 0 makes a fixed low-pass.
  double beta = 0.0;
  // Cutoff (Hz) of the low-pass on the speed estimate that drives the adaptive cutoff. 1 Hz is the paper's
  // recommendation and rarely needs changing.
  double d_cutoff_hz = 1.0;
};

// An ok Status when every parameter is finite, cutoffs > 0, beta >= 0; else invalid_argument naming it.
Status check(const OneEuroParams& params);

// One filter over N components filtered independently (each with its own adaptive cutoff), sharing the
// timestamps. Uses the previous raw value for the speed, as the authors' reference implementation does.
class OneEuroFilter {
 public:
  OneEuroFilter() = default;
  explicit OneEuroFilter(const OneEuroParams& params) : params_(params) {}

  // New parameters take effect from the next sample; the state is kept.
  void set_params(const OneEuroParams& params) { params_ = params; }
  const OneEuroParams& params() const { return params_; }

  // Forgets the state: the next filter() passes its input through (use after a lost track).
  void reset() { primed_ = false; }
  bool primed() const { return primed_; }

  // Filters one sample taken at t_s (seconds; strictly increasing). The first sample after construction or
  // reset() (or with a different size) sizes the state (allocates once) and is returned unchanged.
  // A timestamp not after the previous one leaves the state alone and returns the previous output.
  // Returns a reference to the filter's state, valid until the next call. No allocation once sized.
  const Eigen::VectorXd& filter(double t_s, const Eigen::Ref<const Eigen::VectorXd>& values);

  // Last output and the filtered speed per component (value units / s).
  const Eigen::VectorXd& value() const { return x_hat_; }
  const Eigen::VectorXd& speed() const { return dx_hat_; }

  // --- The lag the filter adds -----------------------------------------------------------------------
  // A first-order low-pass with cutoff fc, fed a ramp, settles to a delay of exactly τ = 1/(2π·fc): for the
  // discrete smoother with α = 1/(1 + τ/Δt) the steady-state lag is (1−α)/α·Δt = τ at any sample rate.
  static double lag_s(double cutoff_hz);
  // The cutoff the filter settles to on a ramp of the given speed: min_cutoff + beta·|speed|.
  double cutoff_hz(double speed) const;
  // Steady-state lag on a ramp of that speed: lag_s(cutoff_hz(speed)). Largest at rest: max_lag_s().
  double ramp_lag_s(double speed) const { return lag_s(cutoff_hz(speed)); }
  double max_lag_s() const { return lag_s(params_.min_cutoff_hz); }
  // The lag implied by the current speed estimate, the largest over the components (0 before any sample).
  double current_lag_s() const;

  // Smoothing factor for one step of dt_s at the given cutoff.
  static double alpha(double cutoff_hz, double dt_s);
  // Variance ratio out/in for white noise through the fixed smoother (beta = 0) at sample step dt_s:
  // α/(2−α). E.g. 30 fps, 1 Hz: α = 0.173, ratio 0.095 (noise std ÷ 3.2).
  static double white_noise_variance_ratio(double cutoff_hz, double dt_s);

 private:
  OneEuroParams params_;
  bool primed_ = false;
  double t_prev_ = 0.0;
  Eigen::VectorXd x_prev_;  // previous raw value
  Eigen::VectorXd x_hat_;   // filtered value (the output)
  Eigen::VectorXd dx_hat_;  // filtered speed
};

}  // namespace moodflow::face
