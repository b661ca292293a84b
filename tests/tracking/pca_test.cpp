// PCA (paper Eq. 1-2) against known low-rank models and the Gram-matrix eigen-solve: recovered bases, the
// reconstruction error equal to the discarded eigenvalues, few samples in many dimensions, bad input, the model file.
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
#include "tracking/model/pca.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;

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

}  // namespace
}  // namespace moodflow::face
