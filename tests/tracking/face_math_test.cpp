// Unit tests of the engine-free tracking math (nodes/tracking/face): Procrustes, One Euro, PCA (Eq. 1–2),
// shape-free warp (Eq. 2), head pose. Truth is independent of the code under test: known transforms of real
// landmarks (tests/fixtures/landmarks), known low-rank models, closed-form filter responses, cv::projectPoints.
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
#include "tracking/model/head_pose.hpp"
#include "tracking/model/one_euro.hpp"
#include "tracking/model/pca.hpp"
#include "tracking/model/procrustes.hpp"
#include "tracking/model/warp.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;

// ------------------------------------------------------------------------------------------------ Procrustes

TEST(FaceFixture, HasTwentyRealShapes) {
  ASSERT_EQ(fixture_shapes().size(), 20u);
  // Plausible face in a 480×360 frame: outer eye corners 36 (image left) and 45 some 30–120 px apart.
  const Points2& s = fixture_shapes().front();
  const double eyes = (s.row(45) - s.row(36)).norm();
  EXPECT_GT(eyes, 30.0);
  EXPECT_LT(eyes, 120.0);
  EXPECT_LT(s(36, 0), s(45, 0));
}

TEST(Procrustes, RecoversKnownSimilarityOfRealLandmarksExactly) {
  for (const Points2& shape : fixture_shapes()) {
    const Similarity truth = make_similarity(1.7, -63.0, 120.5, -40.25);
    const Similarity got = align_similarity(shape, truth.apply(shape));
    EXPECT_NEAR(got.scale, truth.scale, 1e-12);
    EXPECT_NEAR((got.rotation - truth.rotation).cwiseAbs().maxCoeff(), 0.0, 1e-12);
    EXPECT_NEAR((got.translation - truth.translation).norm(), 0.0, 1e-9);
  }
}

TEST(Procrustes, RecoversKnownSimilarityUnderNoise) {
  // Independent truth: the transforms we applied. Noise σ = 0.5 px on the target points. For n = 68 points of RMS
  // size r (about 45 px × scale) the scale and angle errors have std ≈ σ/(r·√n) (relative, radians): ≤ 0.3% and
  // 0.15° at the smallest scale here; tolerances are ~5 of those.
  std::mt19937 rng(1234);
  std::normal_distribution<double> noise(0.0, 0.5);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  double worst_scale = 0.0, worst_angle = 0.0, worst_point = 0.0;
  for (const Points2& shape : fixture_shapes()) {
    for (int trial = 0; trial < 10; ++trial) {
      const double scale = 0.5 + 2.0 * u01(rng);
      const double angle = -175.0 + 350.0 * u01(rng);
      const Similarity truth = make_similarity(scale, angle, -300.0 + 600.0 * u01(rng), -300.0 + 600.0 * u01(rng));
      Points2 target = truth.apply(shape);
      for (Eigen::Index i = 0; i < target.size(); ++i) target.data()[i] += noise(rng);
      const Similarity got = align_similarity(shape, target);
      EXPECT_NEAR(got.rotation.determinant(), 1.0, 1e-12);
      worst_scale = std::max(worst_scale, std::abs(got.scale / scale - 1.0));
      worst_angle = std::max(worst_angle, angle_diff_deg(got.angle_rad() * kDeg, angle));
      // The transforms agree on the face itself (translation alone depends on where the origin is).
      worst_point = std::max(worst_point, (got.apply(shape) - truth.apply(shape)).rowwise().norm().maxCoeff());
    }
  }
  std::printf("  procrustes under 0.5 px noise, 200 trials: worst scale error %.3f%%, angle %.3f deg, point %.3f px\n",
              100.0 * worst_scale, worst_angle, worst_point);
  EXPECT_LT(worst_scale, 0.015);
  EXPECT_LT(worst_angle, 0.75);
  EXPECT_LT(worst_point, 1.0);
}

TEST(Procrustes, NeverReturnsAReflection) {
  // A mirrored face is best matched by a reflection; align_similarity must still return a rotation.
  std::mt19937 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  for (const Points2& shape : fixture_shapes()) {
    Points2 mirrored = shape;
    mirrored.col(0) *= -1.0;
    const Similarity s = align_similarity(shape, mirrored);
    EXPECT_NEAR(s.rotation.determinant(), 1.0, 1e-12);
    EXPECT_NEAR((s.rotation.transpose() * s.rotation - Eigen::Matrix2d::Identity()).norm(), 0.0, 1e-12);
    EXPECT_GT(s.scale, 0.0);
  }
  for (int trial = 0; trial < 200; ++trial) {
    Points2 a(10, 2), b(10, 2);
    for (Eigen::Index i = 0; i < a.size(); ++i) {
      a.data()[i] = g(rng);
      b.data()[i] = g(rng);
    }
    EXPECT_NEAR(align_similarity(a, b).rotation.determinant(), 1.0, 1e-12);
  }
}

TEST(Procrustes, AgreesWithEigenUmeyama) {
  // An independent implementation (SVD with the determinant correction) on random clouds and real faces.
  std::mt19937 rng(8);
  std::normal_distribution<double> g(0.0, 1.0);
  std::vector<std::pair<Points2, Points2>> cases;
  for (int trial = 0; trial < 100; ++trial) {
    Points2 a(12, 2), b(12, 2);
    for (Eigen::Index i = 0; i < a.size(); ++i) {
      a.data()[i] = g(rng);
      b.data()[i] = g(rng);
    }
    cases.emplace_back(a, b);
  }
  for (std::size_t i = 0; i + 1 < fixture_shapes().size(); ++i)
    cases.emplace_back(fixture_shapes()[i], fixture_shapes()[i + 1]);
  for (const auto& [a, b] : cases) {
    const Eigen::Matrix3d u = Eigen::umeyama(Eigen::MatrixXd(a.transpose()), Eigen::MatrixXd(b.transpose()), true);
    const Eigen::Matrix<double, 2, 3> m = align_similarity(a, b).matrix();
    EXPECT_LT((m - u.topRows<2>()).cwiseAbs().maxCoeff(), 1e-9 * std::max(1.0, u.topRows<2>().cwiseAbs().maxCoeff()));
  }
}

TEST(Procrustes, NormaliseAndDegenerateInput) {
  const Points2 n = normalise(fixture_shapes().front());
  EXPECT_NEAR(centroid(n).norm(), 0.0, 1e-12);
  EXPECT_NEAR(rms_size(n), 1.0, 1e-12);
  Points2 same = Points2::Constant(5, 2, 3.0);
  const Similarity s = align_similarity(same, same.array() + 1.0);
  EXPECT_EQ(s.scale, 1.0);
  EXPECT_NEAR((s.translation - Eigen::Vector2d(1.0, 1.0)).norm(), 0.0, 1e-12);
}

TEST(Procrustes, MeanOfSimilarCopiesIsTheNormalisedShape) {
  // Every shape is an exact similarity copy of one real face: the Procrustes mean must be that face,
  // normalised, in the orientation of the first copy.
  const Points2& base = fixture_shapes()[5];
  std::vector<Points2> copies;
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 12; ++i) {
    copies.push_back(make_similarity(1.0 + 0.5 * u(rng), 90.0 * u(rng), 200.0 * u(rng), 200.0 * u(rng)).apply(base));
  }
  const Points2 mean = procrustes_mean(copies, 20);
  const Points2 expected = normalise(copies.front());
  EXPECT_NEAR((mean - expected).cwiseAbs().maxCoeff(), 0.0, 1e-9);
}

TEST(Procrustes, MeanIsInvariantToPosingTheInputs) {
  // Re-posing every input by an arbitrary similarity leaves the mean unchanged up to the reference rotation.
  const std::vector<Points2>& shapes = fixture_shapes();
  std::vector<Points2> posed;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const Points2& s : shapes) {
    posed.push_back(make_similarity(1.0 + 0.8 * u(rng), 170.0 * u(rng), 500.0 * u(rng), 500.0 * u(rng)).apply(s));
  }
  const Points2 m1 = procrustes_mean(shapes, 50);
  const Points2 m2 = procrustes_mean(posed, 50);
  EXPECT_NEAR(centroid(m1).norm(), 0.0, 1e-12);
  EXPECT_NEAR(rms_size(m1), 1.0, 1e-12);
  const Similarity r = align_similarity(m2, m1);
  EXPECT_NEAR(r.scale, 1.0, 1e-9);
  EXPECT_NEAR((r.apply(m2) - m1).cwiseAbs().maxCoeff(), 0.0, 1e-8);
  // The mean minimises the summed squared distance of the aligned shapes: it beats every input as a template.
  auto spread = [&](const Points2& tmpl) {
    double sum = 0.0;
    for (const Points2& s : shapes) {
      const Points2 n = normalise(s);
      sum += (align_similarity(n, tmpl).apply(n) - tmpl).squaredNorm();
    }
    return sum;
  };
  const double at_mean = spread(m1);
  for (const Points2& s : shapes) EXPECT_LE(at_mean, spread(normalise(s)) + 1e-12);
}

TEST(Procrustes, ShapeVectorIsInterleaved) {
  const Points2& s = fixture_shapes().front();
  const Eigen::VectorXd x = to_shape_vector(s);
  ASSERT_EQ(x.size(), 136);
  EXPECT_EQ(x[0], s(0, 0));
  EXPECT_EQ(x[1], s(0, 1));
  EXPECT_EQ(x[135], s(67, 1));
  EXPECT_EQ(from_shape_vector(x), s);
}

// ------------------------------------------------------------------------------------------------ One Euro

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

// ------------------------------------------------------------------------------------------------ PCA

Eigen::MatrixXd random_orthonormal(Eigen::Index d, Eigen::Index k, std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd a(d, k);
  for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = g(rng);
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  return qr.householderQ() * Eigen::MatrixXd::Identity(d, k);
}

// Samples (rows) = mean + Σ_j sqrt(λ_j)·z_j·u_j + σ·noise.
Eigen::MatrixXd low_rank_samples(const Eigen::MatrixXd& u, const Eigen::VectorXd& lambda, double sigma, int n,
                                 const Eigen::VectorXd& mean, std::mt19937& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd z(n, u.cols()), e(n, u.rows());
  for (Eigen::Index i = 0; i < z.size(); ++i) z.data()[i] = g(rng);
  for (Eigen::Index i = 0; i < e.size(); ++i) e.data()[i] = g(rng);
  Eigen::MatrixXd x = z * lambda.cwiseSqrt().asDiagonal() * u.transpose() + sigma * e;
  x.rowwise() += mean.transpose();
  return x;
}

// Largest principal angle (degrees) between the column spans of two orthonormal bases.
double max_principal_angle_deg(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(a.transpose() * b);
  return std::acos(std::clamp(svd.singularValues().minCoeff(), -1.0, 1.0)) * kDeg;
}

TEST(Pca, RecoversAKnownLowRankModel) {
  std::mt19937 rng(11);
  const int d = 40, n = 2000;
  const Eigen::MatrixXd u = random_orthonormal(d, 4, rng);
  const Eigen::Vector4d lambda(25.0, 9.0, 4.0, 1.0);
  const double sigma = 0.1;
  const Eigen::VectorXd mean = Eigen::VectorXd::LinSpaced(d, -5.0, 5.0);
  const Eigen::MatrixXd x = low_rank_samples(u, lambda, sigma, n, mean, rng);

  Pca pca;
  ASSERT_TRUE(pca.fit(x, 1.0, 4).is_ok());
  ASSERT_EQ(pca.components(), 4);
  const double angle = max_principal_angle_deg(u, pca.basis());
  std::printf("  pca d=40 n=2000 rank 4: largest principal angle to the true subspace %.3f deg\n", angle);
  EXPECT_LT(angle, 1.0);
  EXPECT_LT((pca.mean() - mean).cwiseAbs().maxCoeff(), 0.3);
  // Eigenvalues against the population values (λ + σ²): sampling error is ~√(2/n) ≈ 3%.
  for (int j = 0; j < 4; ++j) EXPECT_NEAR(pca.eigenvalues()[j] / (lambda[j] + sigma * sigma), 1.0, 0.12) << j;

  // Against an independent algorithm: the eigen-decomposition of the d × d sample covariance.
  const Eigen::MatrixXd c = x.rowwise() - x.colwise().mean();
  const Eigen::MatrixXd cov = c.transpose() * c / (n - 1);
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  const Eigen::VectorXd ev = eig.eigenvalues().reverse();
  for (int j = 0; j < d - 1; ++j) EXPECT_NEAR(pca.spectrum()[j], ev[j], 1e-9 * ev[0]) << j;
  EXPECT_NEAR(pca.total_variance(), cov.trace(), 1e-9 * cov.trace());
  const double expected_ratio = ev.head(4).sum() / ev.sum();
  EXPECT_NEAR(pca.explained_variance(), expected_ratio, 1e-12);
  EXPECT_NEAR(pca.explained_variance_ratio().sum(), expected_ratio, 1e-12);
  // Orthonormal components.
  EXPECT_LT((pca.basis().transpose() * pca.basis() - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-12);

  // Keeping by variance fraction: the smallest k whose cumulative ratio (from the independent spectrum) reaches it.
  for (double fraction : {0.5, 0.7, 0.9, 0.95, 0.99}) {
    Pca p;
    ASSERT_TRUE(p.fit(x, fraction).is_ok());
    int k = 0;
    double cum = 0.0;
    while (cum / ev.sum() < fraction) cum += ev[k++];
    EXPECT_EQ(p.components(), k) << "fraction " << fraction;
  }
}

TEST(Pca, ReconstructionErrorEqualsTheDiscardedEigenvalues) {
  std::mt19937 rng(12);
  const int d = 30, n = 400;
  const Eigen::MatrixXd u = random_orthonormal(d, 6, rng);
  Eigen::VectorXd lambda(6);
  lambda << 20, 10, 5, 2.5, 1.2, 0.6;
  const Eigen::MatrixXd x = low_rank_samples(u, lambda, 0.2, n, Eigen::VectorXd::Zero(d), rng);
  Pca full;
  ASSERT_TRUE(full.fit(x).is_ok());
  ASSERT_EQ(full.components(), d);  // full rank: noise in every direction
  double previous = INFINITY;
  Eigen::VectorXd b, r(d);
  std::printf("  pca reconstruction error vs components kept (d=30, n=400):");
  for (int k = 0; k <= d; ++k) {
    const Pca p = full.truncated(k);
    double sum2 = 0.0;
    for (int i = 0; i < n; ++i) {
      b = p.project(x.row(i).transpose());
      p.reconstruct(b, r);
      sum2 += (x.row(i).transpose() - r).squaredNorm();
    }
    // Σ_i ||x_i − x̂_i||² = (n − 1)·Σ_{j ≥ k} λ_j: the sample covariance's discarded eigenvalues.
    const double expected = (n - 1) * p.discarded_variance();
    EXPECT_NEAR(sum2, expected, 1e-8 * (n - 1) * full.total_variance()) << "k = " << k;
    EXPECT_LT(sum2, previous + 1e-9) << "k = " << k;
    if (k <= 8) std::printf(" %d:%.3f", k, sum2 / n);
    previous = sum2;
  }
  std::printf(" (mean squared error per sample)\n");
  EXPECT_NEAR(previous, 0.0, 1e-9);
}

TEST(Pca, ManyDimensionsFewSamples) {
  // The texture case: 4000-dim patches, 300 frames. Rank-10 model + noise. Truth: the generating subspace, and
  // an independent fit through the n × n Gram matrix. Unoptimised (debug/sanitizer) builds run Eigen ~60× slower,
  // so they check a half-size problem with the same shape (d ≫ n).
#ifdef NDEBUG
  const int d = 4000, n = 300;
#else
  const int d = 2000, n = 150;
#endif
  std::mt19937 rng(13);
  const int r = 10;
  const Eigen::MatrixXd u = random_orthonormal(d, r, rng);
  Eigen::VectorXd lambda(r);
  for (int j = 0; j < r; ++j) lambda[j] = 400.0 / (j + 1);
  const Eigen::MatrixXd x = low_rank_samples(u, lambda, 0.05, n, Eigen::VectorXd::Constant(d, 100.0), rng);

  const auto t0 = std::chrono::steady_clock::now();
  Pca pca;
  ASSERT_TRUE(pca.fit(x, 0.999, 50).is_ok());
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_GE(pca.components(), r);
  EXPECT_LE(pca.spectrum().size(), n - 1);
  const double angle = max_principal_angle_deg(u, pca.basis().leftCols(r));
  std::printf("  pca d=%d n=%d: fit %.3f s, %d components for 99.9%%, largest principal angle (rank 10) %.3f deg\n", d,
              n, secs, pca.components(), angle);
  EXPECT_LT(angle, 2.0);
  EXPECT_LT((pca.basis().transpose() * pca.basis() - Eigen::MatrixXd::Identity(pca.components(), pca.components()))
                .cwiseAbs()
                .maxCoeff(),
            1e-10);

  const Eigen::MatrixXd c = x.rowwise() - x.colwise().mean();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> gram(c * c.transpose() / (n - 1));
  const Eigen::VectorXd ev = gram.eigenvalues().reverse();
  for (int j = 0; j < pca.components(); ++j) EXPECT_NEAR(pca.eigenvalues()[j], ev[j], 1e-8 * ev[0]) << j;
  // Gram eigenvectors v give components c'v/‖c'v‖: the same directions up to sign.
  for (int j = 0; j < r; ++j) {
    const Eigen::VectorXd dir = (c.transpose() * gram.eigenvectors().col(n - 1 - j)).normalized();
    EXPECT_NEAR(std::abs(dir.dot(pca.basis().col(j))), 1.0, 1e-8) << j;
  }
}

TEST(Pca, RejectsBadInput) {
  Pca p;
  EXPECT_EQ(p.fit(Eigen::MatrixXd::Ones(1, 5)).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(p.fit(Eigen::MatrixXd::Ones(5, 5)).code(), StatusCode::kInvalidArgument);  // no variance
  Eigen::MatrixXd x = Eigen::MatrixXd::Random(5, 5);
  EXPECT_EQ(p.fit(x, 0.0).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(p.fit(x, 1.5).code(), StatusCode::kInvalidArgument);
  x(2, 3) = NAN;
  EXPECT_EQ(p.fit(x).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(p.empty());
}

class PcaFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("moodflow_pca_test_" + std::to_string(::getpid()) + "_" +
                                                     ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(dir_);
    std::mt19937 rng(21);
    const Eigen::MatrixXd u = random_orthonormal(50, 5, rng);
    const Eigen::MatrixXd x =
        low_rank_samples(u, Eigen::VectorXd::LinSpaced(5, 10.0, 1.0), 0.1, 80, Eigen::VectorXd::Constant(50, 3.0), rng);
    ASSERT_TRUE(pca_.fit(x, 0.95).is_ok());
    path_ = (dir_ / "texture.pca").string();
    ASSERT_TRUE(pca_.save(path_).is_ok());
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::vector<char> bytes() const {
    std::ifstream in(path_, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }
  void write(const std::vector<char>& b) const {
    std::ofstream out(path_, std::ios::binary | std::ios::trunc);
    out.write(b.data(), static_cast<std::streamsize>(b.size()));
  }
  // Re-seals a deliberately edited file with a valid checksum (FNV-1a 64 of all but the last 8 bytes), so
  // the semantic checks behind the checksum are exercised too.
  static void reseal(std::vector<char>& b) {
    std::uint64_t h = 14695981039346656037ull;
    for (std::size_t i = 0; i + 8 < b.size(); ++i) {
      h ^= static_cast<unsigned char>(b[i]);
      h *= 1099511628211ull;
    }
    std::memcpy(b.data() + b.size() - 8, &h, 8);
  }
  static constexpr std::size_t kHeader = 48;

  std::filesystem::path dir_;
  std::string path_;
  Pca pca_;
};

TEST_F(PcaFile, RoundTrip) {
  const Result<Pca> loaded = Pca::load(path_);
  ASSERT_TRUE(loaded.is_ok()) << loaded.status().message();
  EXPECT_EQ(loaded->dims(), 50);
  EXPECT_EQ(loaded->components(), pca_.components());
  EXPECT_EQ(loaded->samples(), 80);
  EXPECT_EQ(loaded->mean(), pca_.mean());
  EXPECT_EQ(loaded->basis(), pca_.basis());
  EXPECT_EQ(loaded->eigenvalues(), pca_.eigenvalues());
  EXPECT_EQ(loaded->spectrum(), pca_.spectrum());
  EXPECT_FALSE(std::filesystem::exists(path_ + ".tmp"));
  EXPECT_EQ(std::filesystem::file_size(path_),
            kHeader + 8 * (50 + 50 * pca_.components() + pca_.components() + pca_.spectrum().size()) + 8);
}

TEST_F(PcaFile, CorruptFilesGiveErrorsNamingTheFile) {
  auto expect_error = [&](StatusCode code, const std::string& words) {
    const Result<Pca> r = Pca::load(path_);
    ASSERT_FALSE(r.is_ok()) << words;
    EXPECT_EQ(r.status().code(), code) << r.status().message();
    EXPECT_NE(r.status().message().find(path_), std::string::npos) << r.status().message();
    EXPECT_NE(r.status().message().find(words), std::string::npos) << r.status().message();
  };
  const std::vector<char> good = bytes();

  std::vector<char> b = good;
  b[kHeader + 8 * 60 + 3] ^= 0x10;  // one bit in the basis
  write(b);
  expect_error(StatusCode::kDataLoss, "checksum");

  b = good;
  b.resize(b.size() - 100);
  write(b);
  expect_error(StatusCode::kDataLoss, "truncated");

  b = good;
  b.push_back('x');
  write(b);
  expect_error(StatusCode::kDataLoss, "trailing bytes");

  b = good;
  b[0] = 'X';
  write(b);
  expect_error(StatusCode::kInvalidArgument, "not a moodflow PCA file");

  b = good;
  b[8] = 9;  // version
  write(b);
  expect_error(StatusCode::kInvalidArgument, "unsupported version 9");

  b = good;
  const std::uint64_t huge = 1ull << 40;  // components > dims
  std::memcpy(b.data() + 24, &huge, 8);
  write(b);
  expect_error(StatusCode::kDataLoss, "inconsistent dimensions");

  b = good;
  const double nan = NAN;
  std::memcpy(b.data() + kHeader + 8 * 7, &nan, 8);  // a mean entry
  reseal(b);
  write(b);
  expect_error(StatusCode::kDataLoss, "NaN");

  b = good;
  const double two = 2.0;
  std::memcpy(b.data() + kHeader + 8 * 50, &two, 8);  // first basis entry: the column is no longer unit length
  reseal(b);
  write(b);
  expect_error(StatusCode::kDataLoss, "orthonormal");

  std::filesystem::remove(path_);
  expect_error(StatusCode::kNotFound, "cannot open");
}

TEST(Pca, ProjectAndReconstructAllocateNothing) {
  if (!test::alloc_counting_available()) GTEST_SKIP() << "allocation counting unavailable (sanitizer build)";
  std::mt19937 rng(31);
  const Eigen::MatrixXd u = random_orthonormal(500, 8, rng);
  const Eigen::MatrixXd x =
      low_rank_samples(u, Eigen::VectorXd::LinSpaced(8, 8.0, 1.0), 0.1, 60, Eigen::VectorXd::Zero(500), rng);
  Pca pca;
  ASSERT_TRUE(pca.fit(x, 1.0, 8).is_ok());
  Eigen::VectorXd b(pca.components()), r(pca.dims());
  const Eigen::VectorXd sample = x.row(3).transpose();
  test::AllocScope scope;
  for (int i = 0; i < 100; ++i) {
    pca.project(sample, b);
    pca.reconstruct(b, r);
  }
  EXPECT_EQ(scope.count(), 0);
  EXPECT_LT((r - sample).norm(), 0.1 * std::sqrt(500.0));
}

// ------------------------------------------------------------------------------------------------ warp

const Points2& mean_shape() {
  static const Points2 m = procrustes_mean(fixture_shapes(), 30);
  return m;
}

// A smooth texture: sums of sines, gray levels around 128 (values up to ±90).
cv::Mat smooth_pattern(int w, int h) {
  cv::Mat p(h, w, CV_32FC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      p.at<float>(y, x) =
          static_cast<float>(128.0 + 50.0 * std::sin(2 * kPi * x / 23.0) * std::cos(2 * kPi * y / 17.0) +
                             40.0 * std::sin(2 * kPi * (x + 2 * y) / 41.0));
    }
  }
  return p;
}

// Blurred noise: a random texture with structure at ~10 px, 8-bit BGR.
cv::Mat random_texture(int w, int h, unsigned seed) {
  cv::RNG rng(seed);
  cv::Mat noise(h, w, CV_32FC3);
  rng.fill(noise, cv::RNG::NORMAL, cv::Scalar::all(0.0), cv::Scalar::all(1.0));
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 3.0);
  cv::Scalar mean, stddev;
  cv::meanStdDev(noise, mean, stddev);
  cv::Mat out;
  noise.convertTo(out, CV_8UC3, 40.0 / stddev[0], 128.0);
  return out;
}

double masked_rms(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask, double* max_abs = nullptr) {
  double sum2 = 0.0, worst = 0.0;
  int n = 0;
  for (int y = 0; y < a.rows; ++y) {
    for (int x = 0; x < a.cols; ++x) {
      if (mask.at<unsigned char>(y, x) == 0) continue;
      const double d = static_cast<double>(a.at<float>(y, x)) - b.at<float>(y, x);
      sum2 += d * d;
      worst = std::max(worst, std::abs(d));
      ++n;
    }
  }
  if (max_abs != nullptr) *max_abs = worst;
  return n > 0 ? std::sqrt(sum2 / n) : INFINITY;
}

cv::Mat eroded(const cv::Mat& mask, int px) {
  cv::Mat out;
  cv::erode(mask, out, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * px + 1, 2 * px + 1)));
  return out;
}

TEST(ShapeFreeWarp, TriangulatesTheMeanShapeStably) {
  const Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok()) << w.status().message();
  // A valid triangulation of a disc: every edge in one or two triangles, the single-use edges forming one closed
  // boundary loop of b edges, and T = 2n − 2 − b (Euler); together the triangles tile the convex hull.
  std::vector<cv::Point2f> pts;
  for (int i = 0; i < 68; ++i)
    pts.emplace_back(static_cast<float>(w->patch_shape()(i, 0)), static_cast<float>(w->patch_shape()(i, 1)));
  std::vector<cv::Point2f> hull;
  cv::convexHull(pts, hull);
  std::map<std::pair<int, int>, int> edges;
  double area = 0.0;
  for (const auto& t : w->triangles()) {
    EXPECT_TRUE(t[0] < t[1] && t[1] < t[2]);
    for (int e = 0; e < 3; ++e) ++edges[{std::min(t[e], t[(e + 1) % 3]), std::max(t[e], t[(e + 1) % 3])}];
    area += std::abs((pts[t[1]] - pts[t[0]]).cross(pts[t[2]] - pts[t[0]])) / 2.0;
  }
  std::map<int, int> boundary_degree;
  int boundary = 0;
  for (const auto& [e, uses] : edges) {
    EXPECT_LE(uses, 2);
    if (uses == 1) {
      ++boundary;
      ++boundary_degree[e.first];
      ++boundary_degree[e.second];
    }
  }
  for (const auto& [v, degree] : boundary_degree) EXPECT_EQ(degree, 2) << "point " << v;
  EXPECT_GE(boundary, static_cast<int>(hull.size()));
  EXPECT_EQ(static_cast<int>(w->triangles().size()), 2 * 68 - 2 - boundary);
  const double hull_area = cv::contourArea(hull);
  EXPECT_NEAR(area, hull_area, 1e-3 * hull_area);
  EXPECT_TRUE(std::is_sorted(w->triangles().begin(), w->triangles().end()));
  // Mask = pixels inside the hull (checked away from its edge, where rounding decides).
  int disagreements = 0;
  for (int y = 0; y < 64; ++y) {
    for (int x = 0; x < 64; ++x) {
      const double dist = cv::pointPolygonTest(hull, cv::Point2f(static_cast<float>(x), static_cast<float>(y)), true);
      const bool inside = w->mask().at<unsigned char>(y, x) != 0;
      if ((dist > 0.01 && !inside) || (dist < -0.01 && inside)) ++disagreements;
    }
  }
  EXPECT_EQ(disagreements, 0);
  EXPECT_EQ(w->pixel_count(), cv::countNonZero(w->mask()));
  // The shape fits inside the margin.
  EXPECT_GE(w->patch_shape().minCoeff(), 0.08 * 64 - 1e-9);
  EXPECT_LE(w->patch_shape().maxCoeff(), 63 - 0.08 * 64 + 1e-9);
  // Same input, same triangles.
  const Result<ShapeFreeWarp> again = ShapeFreeWarp::create(mean_shape(), 64, 64);
  EXPECT_EQ(again->triangles(), w->triangles());
  std::printf(
      "  warp 64x64: %zu triangles (%d boundary edges, %zu hull vertices), %d hull pixels, area %.2f of %.2f px²\n",
      w->triangles().size(), boundary, hull.size(), w->pixel_count(), area, hull_area);
}

TEST(ShapeFreeWarp, RenderingAKnownPatchAndWarpingBackRecoversIt) {
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  cv::Mat known = smooth_pattern(64, 64);
  known.setTo(0.0f, w->mask() == 0);
  const cv::Mat inner = eroded(w->mask(), 2);
  for (std::size_t i : {0u, 7u, 12u}) {  // real faces, each a different piecewise (not global) affine map
    const Points2& target = fixture_shapes()[i];
    ASSERT_EQ(w->folded_triangles(target), 0) << "render is only invertible on an unfolded mesh";
    cv::Mat image(360, 480, CV_32FC1, cv::Scalar(0.0));
    ASSERT_TRUE(w->render(known, target, image).is_ok());
    cv::Mat back;
    ASSERT_TRUE(w->warp(image, target, back).is_ok());
    double worst = 0.0;
    const double rms = masked_rms(back, known, inner, &worst);
    std::printf("  render→warp, frame %zu: RMS %.3f, max %.3f gray levels (pattern std ~45)\n", i, rms, worst);
    EXPECT_LT(rms, 1.0);
    EXPECT_LT(worst, 5.0);
  }
}

TEST(ShapeFreeWarp, CountsFoldedTriangles) {
  // Frames 48–57 of the clip close the mouth so that the inner lips cross (61–63 below 65–67 by ~0.4 px):
  // triangles there flip orientation. Independent count: signed areas computed here.
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  auto area2 = [](const Points2& p, const std::array<int, 3>& t) {
    const Eigen::Vector2d a = p.row(t[0]).transpose(), b = p.row(t[1]).transpose(), c = p.row(t[2]).transpose();
    return (b - a).x() * (c - a).y() - (b - a).y() * (c - a).x();
  };
  int frames_with_folds = 0;
  for (const Points2& s : fixture_shapes()) {
    int expected = 0;
    for (const auto& t : w->triangles()) expected += area2(w->patch_shape(), t) * area2(s, t) > 0.0 ? 0 : 1;
    EXPECT_EQ(w->folded_triangles(s), expected);
    frames_with_folds += expected > 0 ? 1 : 0;
  }
  std::printf("  %d of %zu fixture frames have folded (inner-lip) triangles\n", frames_with_folds,
              fixture_shapes().size());
  EXPECT_GT(frames_with_folds, 0);
  EXPECT_EQ(w->folded_triangles(w->patch_shape()), 0);
  Points2 mirrored = w->patch_shape();
  mirrored.col(0) *= -1.0;
  EXPECT_EQ(w->folded_triangles(mirrored), static_cast<int>(w->triangles().size()));
}

TEST(ShapeFreeWarp, AffineMotionOfImageAndLandmarksLeavesThePatchUnchanged) {
  // Piecewise affine maps compose exactly with an affine map, so warping A(image) at A(landmarks) samples the
  // same points as warping image at landmarks: only interpolation (and 8-bit rounding) differ.
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat image = random_texture(480, 360, 17);
  const Points2& lm = fixture_shapes()[10];
  cv::Mat p1;
  ASSERT_TRUE(w->warp(image, lm, p1).is_ok());

  const Eigen::Vector2d c = centroid(lm);
  struct Motion {
    double angle_deg, sx, sy, shear, tx, ty;
  };
  for (const Motion m :
       {Motion{25, 1.2, 1.2, 0.0, 10, -5}, Motion{-40, 1.1, 0.85, 0.15, -20, 12}, Motion{170, 0.9, 1.0, -0.1, 0, 0}}) {
    const double a = m.angle_deg / kDeg;
    Eigen::Matrix2d rot, sh;
    rot << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
    sh << m.sx, m.shear, 0.0, m.sy;
    const Eigen::Matrix2d lin = rot * sh;
    const Eigen::Vector2d t = c - lin * c + Eigen::Vector2d(m.tx, m.ty);  // about the face centre
    cv::Mat a23 = (cv::Mat_<double>(2, 3) << lin(0, 0), lin(0, 1), t.x(), lin(1, 0), lin(1, 1), t.y());
    cv::Mat moved;
    cv::warpAffine(image, moved, a23, image.size(), cv::INTER_LINEAR, cv::BORDER_REFLECT);
    Points2 lm2(68, 2);
    for (int i = 0; i < 68; ++i) lm2.row(i) = (lin * lm.row(i).transpose() + t).transpose();
    cv::Mat p2;
    ASSERT_TRUE(w->warp(moved, lm2, p2).is_ok());
    double worst = 0.0;
    const double rms = masked_rms(p1, p2, w->mask(), &worst);
    // Sensitivity control: the same comparison with the moved landmarks off by 1.5 px must be clearly worse.
    Points2 off = lm2;
    off.col(0).array() += 1.5;
    cv::Mat p3;
    ASSERT_TRUE(w->warp(moved, off, p3).is_ok());
    const double rms_off = masked_rms(p1, p3, w->mask());
    std::printf(
        "  affine invariance (rot %.0f, scale %.2f/%.2f, shear %.2f): RMS %.3f, max %.2f; 1.5 px off: RMS %.2f\n",
        m.angle_deg, m.sx, m.sy, m.shear, rms, worst, rms_off);
    EXPECT_LT(rms, 1.5);  // texture std 40 gray levels
    EXPECT_GT(rms_off, 3.0 * rms);
  }
}

TEST(ShapeFreeWarp, GrayNormalisationAndTextureVector) {
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 48, 40);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat image = random_texture(480, 360, 5);
  cv::Mat patch;
  ASSERT_TRUE(w->warp(image, fixture_shapes()[3], patch).is_ok());
  EXPECT_EQ(patch.rows, 40);
  EXPECT_EQ(patch.cols, 48);
  const GrayStats stats = ShapeFreeWarp::normalise_gray(patch, w->mask());
  EXPECT_GT(stats.stddev, 5.0);
  Eigen::VectorXd g(w->pixel_count());
  w->to_vector(patch, g);
  EXPECT_NEAR(g.mean(), 0.0, 1e-5);
  EXPECT_NEAR((g.array() - g.mean()).square().mean(), 1.0, 1e-4);
  EXPECT_EQ(cv::countNonZero((patch != 0) & (w->mask() == 0)), 0);
  cv::Mat back;
  w->from_vector(g, back);
  EXPECT_EQ(cv::norm(back, patch, cv::NORM_INF), 0.0);
  // A flat patch normalises to zeros instead of dividing by 0.
  cv::Mat flat(40, 48, CV_32FC1, cv::Scalar(7.0));
  EXPECT_LT(ShapeFreeWarp::normalise_gray(flat, w->mask()).stddev, 1e-6);
  EXPECT_EQ(cv::countNonZero(flat), 0);
}

TEST(ShapeFreeWarp, ColourAndGrayInputAgreeAndBadInputIsAnError) {
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat bgr = random_texture(480, 360, 9);
  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  cv::Mat a, b;
  ASSERT_TRUE(w->warp(bgr, fixture_shapes()[0], a).is_ok());
  ASSERT_TRUE(w->warp(gray, fixture_shapes()[0], b).is_ok());
  // cvtColor rounds gray to integers; the warp mixes colour after interpolation, unrounded.
  EXPECT_LE(cv::norm(a, b, cv::NORM_INF), 0.5 + 1e-3);
  EXPECT_EQ(w->warp(bgr, fixture_shapes()[0].topRows(60), a).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(w->warp(cv::Mat(), fixture_shapes()[0], a).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(w->warp(cv::Mat(10, 10, CV_16UC1), fixture_shapes()[0], a).code(), StatusCode::kInvalidArgument);
  Points2 coincident = mean_shape();
  coincident.row(5) = coincident.row(4);
  EXPECT_FALSE(ShapeFreeWarp::create(coincident, 64, 64).is_ok());
  EXPECT_FALSE(ShapeFreeWarp::create(mean_shape(), 4, 64).is_ok());
}

TEST(ShapeFreeWarp, WarpAllocatesNothingOnceSized) {
  if (!test::alloc_counting_available()) GTEST_SKIP() << "allocation counting unavailable (sanitizer build)";
  Result<ShapeFreeWarp> w = ShapeFreeWarp::create(mean_shape(), 64, 64);
  ASSERT_TRUE(w.is_ok());
  const cv::Mat bgr = random_texture(480, 360, 3);
  cv::Mat patch;
  Eigen::VectorXd g(w->pixel_count());
  ASSERT_TRUE(w->warp(bgr, fixture_shapes()[0], patch).is_ok());  // sizes the patch
  cv::Mat canvas(360, 480, CV_8UC3, cv::Scalar::all(0));
  test::AllocScope scope;
  for (std::size_t i = 0; i < fixture_shapes().size(); ++i) {
    const Status s = w->warp(bgr, fixture_shapes()[i], patch);
    ShapeFreeWarp::normalise_gray(patch, w->mask());
    w->to_vector(patch, g);
    const Status r = w->render(patch, fixture_shapes()[i], canvas);
    EXPECT_TRUE(s.is_ok() && r.is_ok());
  }
  EXPECT_EQ(scope.count(), 0);
}

// ------------------------------------------------------------------------------------------------ head pose

// Projects the generic model with a pose built without the library's Euler code: explicit axis rotations composed
// as documented (Rx·Ry·Rz in the y-up frame), carried into OpenCV's y-down camera frame by F = diag(1, −1, −1),
// turned into a Rodrigues vector and projected by OpenCV.
Points2 project_model(double pitch, double yaw, double roll, const Eigen::Vector3d& t, const CameraIntrinsics& k) {
  const double p = pitch / kDeg, y = yaw / kDeg, r = roll / kDeg;
  const cv::Matx33d rx(1, 0, 0, 0, std::cos(p), -std::sin(p), 0, std::sin(p), std::cos(p));
  const cv::Matx33d ry(std::cos(y), 0, std::sin(y), 0, 1, 0, -std::sin(y), 0, std::cos(y));
  const cv::Matx33d rz(std::cos(r), -std::sin(r), 0, std::sin(r), std::cos(r), 0, 0, 0, 1);
  const cv::Matx33d flip(1, 0, 0, 0, -1, 0, 0, 0, -1);
  const cv::Matx33d rot = flip * (rx * ry * rz) * flip;
  cv::Vec3d rvec;
  cv::Rodrigues(rot, rvec);
  std::vector<cv::Point3d> obj;
  const Points3& m = generic_face_model_68();
  for (int i = 0; i < 68; ++i) obj.emplace_back(m(i, 0), m(i, 1), m(i, 2));
  const cv::Matx33d cam(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  std::vector<cv::Point2d> img;
  cv::projectPoints(obj, rvec, cv::Vec3d(t.x(), t.y(), t.z()), cam, cv::noArray(), img);
  Points2 out(68, 2);
  for (int i = 0; i < 68; ++i) out.row(i) << img[static_cast<std::size_t>(i)].x, img[static_cast<std::size_t>(i)].y;
  return out;
}

TEST(HeadPose, GenericModelIsAPlausibleFrontalFace) {
  const Points3& m = generic_face_model_68();
  ASSERT_EQ(m.rows(), 68);
  EXPECT_LT(m(36, 0), m(45, 0));                           // subject's right eye on the image left
  EXPECT_GT(m(8, 1), m(30, 1));                            // chin below the nose tip (y down)
  EXPECT_LT(m(30, 2), m(0, 2));                            // nose tip nearer the camera than the jaw (z forward)
  EXPECT_NEAR((m.row(45) - m.row(36)).norm(), 91.2, 1.0);  // outer eye corners, mm
}

TEST(HeadPose, SignConventionsAsDocumented) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(640, 480);
  const Eigen::Vector3d t(0, 0, 600);
  const Points2 front = project_model(0, 0, 0, t, k);
  auto nose_minus_eyes = [](const Points2& p) { return Eigen::Vector2d(p.row(30) - 0.5 * (p.row(36) + p.row(45))); };
  // pitch > 0: nose tip moves down in the image relative to the eyes.
  EXPECT_GT(nose_minus_eyes(project_model(15, 0, 0, t, k)).y(), nose_minus_eyes(front).y() + 3.0);
  // yaw > 0: the nose tip moves toward the image right.
  EXPECT_GT(nose_minus_eyes(project_model(0, 20, 0, t, k)).x(), nose_minus_eyes(front).x() + 3.0);
  // roll > 0: counter-clockwise in the image: the eye corner on the image right (45) goes up.
  const Points2 rolled = project_model(0, 0, 15, t, k);
  EXPECT_LT(rolled(45, 1) - rolled(36, 1), -10.0);
  // camera_rotation() is the OpenCV-frame matrix that projects the model as the estimate saw it.
  HeadPoseEstimator est(k);
  const Result<HeadPose> pose = est.estimate(project_model(12, -25, 7, {10, 5, 600}, k));
  ASSERT_TRUE(pose.is_ok());
  const Eigen::Vector3d nose_cam =
      pose->camera_rotation() * generic_face_model_68().row(30).transpose() + pose->translation_mm;
  const Points2 seen = project_model(12, -25, 7, {10, 5, 600}, k);
  EXPECT_NEAR(k.fx * nose_cam.x() / nose_cam.z() + k.cx, seen(30, 0), 1e-6);
  EXPECT_NEAR(k.fy * nose_cam.y() / nose_cam.z() + k.cy, seen(30, 1), 1e-6);
  // And the library's own composition matches the explicit one.
  const Eigen::Matrix3d r = rotation_from_euler_deg(10, -20, 30);
  const Eigen::Matrix3d expected =
      (Eigen::AngleAxisd(10 / kDeg, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(-20 / kDeg, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(30 / kDeg, Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  EXPECT_LT((r - expected).cwiseAbs().maxCoeff(), 1e-12);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-80.0, 80.0);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d e(u(rng), u(rng), u(rng));
    EXPECT_LT((euler_deg_from_rotation(rotation_from_euler_deg(e.x(), e.y(), e.z())) - e).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(HeadPose, RecoversKnownPosesFromExactProjections) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(640, 480);
  HeadPoseEstimator est(k, {.warm_start = false});
  double worst = 0.0, worst_t = 0.0;
  for (double pitch : {-20.0, 0.0, 15.0}) {
    for (double yaw : {-35.0, -10.0, 0.0, 20.0, 40.0}) {
      for (double roll : {-15.0, 0.0, 10.0}) {
        const Eigen::Vector3d t(30.0, -20.0, 650.0);
        const Result<HeadPose> pose = est.estimate(project_model(pitch, yaw, roll, t, k));
        ASSERT_TRUE(pose.is_ok()) << pose.status().message();
        worst = std::max(
            {worst, std::abs(pose->pitch_deg - pitch), std::abs(pose->yaw_deg - yaw), std::abs(pose->roll_deg - roll)});
        worst_t = std::max(worst_t, (pose->translation_mm - t).norm());
      }
    }
  }
  std::printf("  head pose, exact projections, 45 poses: worst angle error %.2e deg, translation %.2e mm\n", worst,
              worst_t);
  EXPECT_LT(worst, 0.5);
  EXPECT_LT(worst_t, 1.0);
  EXPECT_LT(est.last_rms_px(), 1e-3);
}

TEST(HeadPose, NoisyLandmarksGiveAnglesWithinAFewDegrees) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(480, 360);  // CREMA-D's frame size
  std::mt19937 rng(77);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const bool rigid : {false, true}) {
    HeadPoseOptions opts;
    if (rigid) opts.points = rigid_face_points();
    HeadPoseEstimator est(k, opts);
    double sum2 = 0.0, worst = 0.0;
    const int trials = 200;
    for (int i = 0; i < trials; ++i) {
      const double pitch = 15 * u(rng), yaw = 30 * u(rng), roll = 15 * u(rng);
      // Face about 120 px wide at this distance: the size of CREMA-D's faces.
      const Eigen::Vector3d t(20 * u(rng), 20 * u(rng), 600.0);
      Points2 lm = project_model(pitch, yaw, roll, t, k);
      for (Eigen::Index j = 0; j < lm.size(); ++j) lm.data()[j] += noise(rng);
      est.reset();
      const Result<HeadPose> pose = est.estimate(lm);
      ASSERT_TRUE(pose.is_ok()) << pose.status().message();
      for (const double e : {pose->pitch_deg - pitch, pose->yaw_deg - yaw, pose->roll_deg - roll}) {
        sum2 += e * e;
        worst = std::max(worst, std::abs(e));
      }
    }
    std::printf("  head pose, 1 px noise, %s: RMS angle error %.2f deg, worst %.2f deg (200 poses)\n",
                rigid ? "13 rigid points" : "68 points", std::sqrt(sum2 / (3 * trials)), worst);
    EXPECT_LT(worst, rigid ? 8.0 : 4.0);
    EXPECT_LT(std::sqrt(sum2 / (3 * trials)), rigid ? 3.0 : 1.5);
  }
}

TEST(HeadPose, WarmStartFollowsASmoothTrajectory) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(640, 480);
  HeadPoseEstimator est(k);
  double worst = 0.0;
  for (int f = 0; f < 90; ++f) {
    const double s = f / 30.0;
    const double pitch = 10 * std::sin(2 * s), yaw = 35 * std::sin(s), roll = 8 * std::cos(3 * s);
    const Result<HeadPose> pose = est.estimate(project_model(pitch, yaw, roll, {0, 0, 700}, k));
    ASSERT_TRUE(pose.is_ok());
    worst = std::max(
        {worst, std::abs(pose->pitch_deg - pitch), std::abs(pose->yaw_deg - yaw), std::abs(pose->roll_deg - roll)});
  }
  EXPECT_LT(worst, 0.5);
}

TEST(HeadPose, BadInputIsAnError) {
  HeadPoseEstimator est;
  EXPECT_EQ(est.estimate(Points2::Zero(67, 2)).status().code(), StatusCode::kInvalidArgument);
  Points2 lm = project_model(0, 0, 0, {0, 0, 600}, est.intrinsics());
  lm(3, 1) = NAN;
  EXPECT_EQ(est.estimate(lm).status().code(), StatusCode::kInvalidArgument);
  HeadPoseEstimator few(est.intrinsics(), {.warm_start = true, .points = {30, 36, 45}});
  EXPECT_EQ(few.estimate(project_model(0, 0, 0, {0, 0, 600}, est.intrinsics())).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(HeadPose, AgreesInSignWithTheReferenceHeadPoseData) {
  // MEAD M030 (local only): the reference 3DMM head pose per frame vs ours from the face-api landmarks of the same
  // frames. The motion is small (about 1° std per clip), so only the sign convention and the trend are checked:
  // positive correlation on each axis over the eight clips.
  MOODFLOW_SHARED_DATA(lm_dir, "mead/M030/landmarks_faceapi68");
  MOODFLOW_SHARED_DATA(hp_dir, "mead/M030/headpose_3dmm");
  std::vector<double> ref[3], ours[3];
  for (const auto& entry : std::filesystem::directory_iterator(lm_dir)) {
    const std::filesystem::path hp_path = hp_dir / entry.path().filename();
    if (!std::filesystem::exists(hp_path)) continue;
    std::ifstream in(entry.path());
    std::ifstream hp(hp_path);
    std::string lm_line, hp_line;
    std::getline(in, lm_line);
    std::getline(hp, hp_line);  // frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz
    HeadPoseEstimator est(CameraIntrinsics::for_image(256, 256));
    while (std::getline(in, lm_line) && std::getline(hp, hp_line)) {
      std::vector<double> a, b;
      for (auto [line, out] : {std::pair{&lm_line, &a}, std::pair{&hp_line, &b}}) {
        std::stringstream ss(*line);
        std::string cell;
        while (std::getline(ss, cell, ',')) out->push_back(cell.empty() ? NAN : std::stod(cell));
      }
      if (a.size() < 138 || b.size() < 5 || a[0] != b[0]) continue;
      Points2 lm(68, 2);
      for (int i = 0; i < 68; ++i)
        lm.row(i) << a[2 + 2 * static_cast<std::size_t>(i)], a[3 + 2 * static_cast<std::size_t>(i)];
      if (!lm.allFinite()) continue;
      const Result<HeadPose> pose = est.estimate(lm);
      if (!pose.is_ok()) continue;
      const double mine[3] = {pose->pitch_deg, pose->yaw_deg, pose->roll_deg};
      for (int axis = 0; axis < 3; ++axis) {
        ref[axis].push_back(b[2 + static_cast<std::size_t>(axis)]);
        ours[axis].push_back(mine[axis]);
      }
    }
  }
  ASSERT_GT(ref[0].size(), 500u);
  const char* names[3] = {"pitch", "yaw", "roll"};
  for (int axis = 0; axis < 3; ++axis) {
    const Eigen::Map<const Eigen::VectorXd> x(ref[axis].data(), static_cast<Eigen::Index>(ref[axis].size()));
    const Eigen::Map<const Eigen::VectorXd> y(ours[axis].data(), static_cast<Eigen::Index>(ours[axis].size()));
    const Eigen::VectorXd xc = x.array() - x.mean(), yc = y.array() - y.mean();
    const double r = xc.dot(yc) / std::sqrt(xc.squaredNorm() * yc.squaredNorm());
    std::printf("  MEAD M030, %zu frames: %s reference mean %.2f std %.2f, ours mean %.2f std %.2f, correlation %.2f\n",
                ref[axis].size(), names[axis], x.mean(), std::sqrt(xc.squaredNorm() / xc.size()), y.mean(),
                std::sqrt(yc.squaredNorm() / yc.size()), r);
    EXPECT_GT(r, 0.6) << names[axis];
  }
}

// ------------------------------------------------------------------------------------------------ real data

TEST(RealData, ShapeModelOfCremaActor1001) {
  // Eq. 1 on real tracking output: every frame of actor 1001's six clips (face-api reference landmarks), aligned
  // to the Procrustes mean; shape PCA fit on five emotions, reconstruction error measured on the sixth.
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/landmarks_faceapi68");
  std::vector<Points2> train, held_out;
  for (const char* e : {"ANG", "DIS", "FEA", "HAP", "NEU", "SAD"}) {
    std::vector<Points2> s = read_faceapi_csv(dir / (std::string("1001_DFA_") + e + "_XX.csv"));
    ASSERT_FALSE(s.empty()) << e;
    auto& into = std::string(e) == "SAD" ? held_out : train;
    into.insert(into.end(), s.begin(), s.end());
  }
  const Points2 mean = procrustes_mean(train, 30);
  // Aligned to the mean, in units of the training faces' average size (pixels, via the mean scale).
  auto aligned = [&](const std::vector<Points2>& shapes) {
    Eigen::MatrixXd x(static_cast<Eigen::Index>(shapes.size()), 136);
    for (std::size_t i = 0; i < shapes.size(); ++i) {
      x.row(static_cast<Eigen::Index>(i)) =
          to_shape_vector(align_similarity(shapes[i], mean).apply(shapes[i])).transpose();
    }
    return x;
  };
  const Eigen::MatrixXd xt = aligned(train), xh = aligned(held_out);
  double size_px = 0.0;
  for (const Points2& s : train) size_px += rms_size(s);
  size_px /= static_cast<double>(train.size());
  Pca pca;
  ASSERT_TRUE(pca.fit(xt, 1.0, 40).is_ok());
  Pca p95;
  ASSERT_TRUE(p95.fit(xt, 0.95).is_ok());
  std::printf("  CREMA-D 1001: %zu training frames, %zu held out; %d shape components for 95%% variance\n",
              train.size(), held_out.size(), p95.components());
  std::printf("  held-out (SAD) RMS point error, px at the faces' size, vs components:");
  double previous = INFINITY;
  for (int k : {0, 1, 2, 4, 8, 16, 32}) {
    const Pca p = pca.truncated(k);
    double sum2 = 0.0;
    for (Eigen::Index i = 0; i < xh.rows(); ++i)
      sum2 += (xh.row(i).transpose() - p.reconstruct(p.project(xh.row(i).transpose()))).squaredNorm();
    const double rms_px = std::sqrt(sum2 / (68.0 * static_cast<double>(xh.rows()))) * size_px;
    std::printf(" %d:%.2f", k, rms_px);
    EXPECT_LE(rms_px, previous + 1e-9);
    previous = rms_px;
  }
  std::printf("\n");
  EXPECT_LT(previous, 1.0);
}

}  // namespace
}  // namespace moodflow::face
