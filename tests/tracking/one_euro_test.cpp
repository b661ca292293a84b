// The One Euro filter (Casiez et al. 2012) against its closed-form responses: convergence rate, white-noise
// reduction, ramp lag; resets, out-of-order time stamps, no allocation after the first call.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "alloc_counter.hpp"
#include "face_fixtures.hpp"
#include "common/data.hpp"
#include "tracking/model/one_euro.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;

TEST(OneEuro, ChecksParameters) {
  EXPECT_TRUE(check(OneEuroParams{}).is_ok());
  EXPECT_FALSE(check(OneEuroParams{0.0, 0.0, 1.0}).is_ok());
  EXPECT_FALSE(check(OneEuroParams{1.0, -0.1, 1.0}).is_ok());
  EXPECT_FALSE(check(OneEuroParams{1.0, 0.0, NAN}).is_ok());
  EXPECT_NE(check(OneEuroParams{1.0, -0.1, 1.0}).message().find("beta"), std::string::npos);
}

TEST(OneEuro, ConstantSignalConvergesAtTheClosedFormRate) {
  // beta = 0: a step from 0 to 1 decays as (1 − α)^k, α = 1/(1 + τ/Δt), τ = 1/(2π fc).
  const double fc = 1.5, dt = 1.0 / 30.0;
  OneEuroFilter f({fc, 0.0, 1.0});
  Eigen::VectorXd x = Eigen::VectorXd::Zero(3);
  f.filter(0.0, x);
  x.setConstant(1.0);
  const double a = 1.0 / (1.0 + 1.0 / (2.0 * kPi * fc) / dt);
  for (int k = 1; k <= 90; ++k) {
    const Eigen::VectorXd& y = f.filter(k * dt, x);
    ASSERT_NEAR(1.0 - y[0], std::pow(1.0 - a, k), 1e-12) << "step " << k;
  }
  // With beta > 0 it converges too, and a constant from the start is passed exactly.
  OneEuroFilter g({1.0, 0.5, 1.0});
  g.filter(0.0, Eigen::VectorXd::Zero(1));
  double y = 0.0;
  for (int k = 1; k <= 150; ++k) y = g.filter(k * dt, Eigen::VectorXd::Ones(1))[0];
  EXPECT_NEAR(y, 1.0, 1e-3);
  OneEuroFilter h({1.0, 0.5, 1.0});
  for (int k = 0; k < 30; ++k) EXPECT_EQ(h.filter(k * dt, Eigen::VectorXd::Constant(2, 4.25))[1], 4.25);
}

TEST(OneEuro, ReducesWhiteNoiseByTheExpectedFactor) {
  // Fixed cutoff (beta = 0): an exponential smoother passes a fraction α/(2 − α) of white-noise variance.
  const double fc = 1.0, dt = 1.0 / 30.0;
  std::mt19937 rng(42);
  std::normal_distribution<double> noise(0.0, 2.0);
  OneEuroFilter f({fc, 0.0, 1.0});
  Eigen::VectorXd x(2);
  double sum2_in = 0.0, sum2_out = 0.0;
  const int n = 200000, warmup = 300;
  for (int k = 0; k < n + warmup; ++k) {
    x << 10.0 + noise(rng), -3.0 + noise(rng);
    const Eigen::VectorXd& y = f.filter(k * dt, x);
    if (k >= warmup) {
      sum2_in += (x[0] - 10.0) * (x[0] - 10.0);
      sum2_out += (y[0] - 10.0) * (y[0] - 10.0);
    }
  }
  const double measured = sum2_out / sum2_in;
  const double expected = OneEuroFilter::white_noise_variance_ratio(fc, dt);
  std::printf("  one euro, 30 Hz, fc 1 Hz: noise variance ratio measured %.4f, formula %.4f (std ÷ %.2f)\n", measured,
              expected, std::sqrt(1.0 / measured));
  EXPECT_NEAR(measured / expected, 1.0, 0.05);
  // Independent of the helper: α = 0.1732 at 30 Hz, 1 Hz → ratio 0.0948.
  EXPECT_NEAR(expected, 0.0948, 5e-4);

  // Speed adaptation lets more noise through (its derivative jitters), but far less than the input.
  OneEuroFilter adaptive({fc, 0.05, 1.0});
  sum2_in = sum2_out = 0.0;
  for (int k = 0; k < 50000; ++k) {
    x << 10.0 + noise(rng), 0.0;
    const double y = adaptive.filter(k * dt, x)[0];
    if (k >= warmup) {
      sum2_in += (x[0] - 10.0) * (x[0] - 10.0);
      sum2_out += (y - 10.0) * (y - 10.0);
    }
  }
  std::printf("  one euro, beta 0.05: noise variance ratio %.4f\n", sum2_out / sum2_in);
  EXPECT_GT(sum2_out / sum2_in, expected);
  EXPECT_LT(sum2_out / sum2_in, 0.5);
}

TEST(OneEuro, RampLagMatchesTheFormula) {
  // On a ramp x = v·t the filtered speed settles to v, the cutoff to min_cutoff + beta·v and the output lags
  // by τ = 1/(2π fc) exactly — also with jittered timestamps.
  struct Case {
    double beta, speed, rate_hz;
    bool jitter;
  };
  for (const Case c : {Case{0.0, 50.0, 30.0, false}, Case{0.01, 50.0, 30.0, false}, Case{0.02, 200.0, 60.0, false},
                       Case{0.01, 50.0, 30.0, true}}) {
    OneEuroFilter f({1.0, c.beta, 1.0});
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> jitter(-0.3, 0.3);
    double t = 0.0, lag = 0.0;
    for (int k = 0; k < static_cast<int>(20.0 * c.rate_hz); ++k) {
      t += (1.0 + (c.jitter ? jitter(rng) : 0.0)) / c.rate_hz;
      const double x = c.speed * t;
      const double y = f.filter(t, Eigen::VectorXd::Constant(1, x))[0];
      lag = (x - y) / c.speed;
    }
    const double formula = 1.0 / (2.0 * kPi * (1.0 + c.beta * c.speed));
    std::printf("  one euro ramp: beta %.2f, %.0f units/s, %.0f Hz%s: lag measured %.2f ms, formula %.2f ms\n", c.beta,
                c.speed, c.rate_hz, c.jitter ? " (jittered)" : "", 1e3 * lag, 1e3 * formula);
    EXPECT_NEAR(lag, formula, 1e-6);
    EXPECT_NEAR(f.ramp_lag_s(c.speed), formula, 1e-12);
    EXPECT_NEAR(f.current_lag_s(), formula, 1e-6);
  }
  EXPECT_NEAR(OneEuroFilter({1.0, 0.0, 1.0}).max_lag_s(), 0.159155, 1e-6);
}

TEST(OneEuro, ResetAndOutOfOrderTimestamps) {
  OneEuroFilter f({1.0, 0.0, 1.0});
  f.filter(0.0, Eigen::VectorXd::Constant(1, 0.0));
  const double y1 = f.filter(0.1, Eigen::VectorXd::Constant(1, 10.0))[0];
  EXPECT_EQ(f.filter(0.1, Eigen::VectorXd::Constant(1, 99.0))[0], y1);   // same time: unchanged
  EXPECT_EQ(f.filter(0.05, Eigen::VectorXd::Constant(1, 99.0))[0], y1);  // earlier: unchanged
  f.reset();
  EXPECT_FALSE(f.primed());
  EXPECT_EQ(f.filter(5.0, Eigen::VectorXd::Constant(1, 7.0))[0], 7.0);
}

TEST(OneEuro, NoAllocationAfterTheFirstCall) {
  if (!test::alloc_counting_available()) GTEST_SKIP() << "allocation counting unavailable (sanitizer build)";
  OneEuroFilter f({1.0, 0.01, 1.0});
  Eigen::VectorXd x = Eigen::VectorXd::Random(136);
  f.filter(0.0, x);
  test::AllocScope scope;
  double sink = 0.0;
  for (int k = 1; k < 1000; ++k) {
    x[k % 136] += 0.5;
    sink += f.filter(k / 30.0, x)[0];
  }
  EXPECT_EQ(scope.count(), 0);
  EXPECT_TRUE(std::isfinite(sink));
}

}  // namespace
}  // namespace moodflow::face
