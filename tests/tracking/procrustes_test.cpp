// Procrustes (paper Eq. 1's alignment): known similarity transforms of real landmarks (tests/fixtures/landmarks),
// recovered exactly and under noise, against Eigen::umeyama, never a reflection; the Procrustes mean.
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
#include "tracking/model/procrustes.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;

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

}  // namespace
}  // namespace moodflow::face
