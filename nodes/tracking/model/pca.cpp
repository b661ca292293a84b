// PCA for the shape and texture models (paper Eq. 1 and 2): thin SVD of the centred data, truncation by variance
// fraction or count, a validated binary file. fit()/load() allocate; project()/reconstruct() into sized outputs don't.
#include "tracking/model/pca.hpp"

#include "common/binary_file.hpp"

#include <Eigen/SVD>
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <vector>

namespace moodflow::face {

static_assert(std::endian::native == std::endian::little, "the PCA file format is written as little-endian");

namespace {

constexpr char kMagic[8] = {'M', 'F', 'P', 'C', 'A', '\0', '\0', '\0'};
constexpr std::size_t kHeaderBytes = 8 + 4 + 4 + 4 * 8;
// Far beyond any face model (a 256×256 texture is 65536 dims); guards the size arithmetic of corrupt headers.
constexpr std::uint64_t kMaxDim = std::uint64_t{1} << 26;

std::string file_error(const std::string& path, const std::string& what) { return "pca file '" + path + "': " + what; }

}  // namespace

Status Pca::fit(const Eigen::MatrixXd& samples_rows, double variance_fraction, int max_components) {
  const Eigen::Index n = samples_rows.rows();
  const Eigen::Index d = samples_rows.cols();
  if (n < 2 || d < 1) {
    return invalid_argument("pca fit: need at least 2 samples of at least 1 dimension, got " + std::to_string(n) +
                            " × " + std::to_string(d));
  }
  if (!(variance_fraction > 0.0 && variance_fraction <= 1.0)) {
    return invalid_argument("pca fit: variance_fraction must be in (0, 1], got " + std::to_string(variance_fraction));
  }
  if (!samples_rows.allFinite()) return invalid_argument("pca fit: samples contain NaN or infinite values");

  Eigen::VectorXd mean = samples_rows.colwise().mean().transpose();
  const Eigen::MatrixXd centred = samples_rows.rowwise() - mean.transpose();
  // Right singular vectors of the centred data are the principal directions; σ²/(n−1) their variances.
  // BDCSVD transposes a wide matrix internally, so d ≫ n costs O(d·n²) and never forms the d × d covariance.
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeThinV);
  const Eigen::VectorXd& sigma = svd.singularValues();
  const Eigen::Index m = std::min<Eigen::Index>(n - 1, d);  // centring removes one degree of freedom
  Eigen::VectorXd spectrum = sigma.head(m).array().square() / static_cast<double>(n - 1);
  const double s_max = sigma.size() > 0 ? sigma[0] : 0.0;
  const double rank_tol = static_cast<double>(std::max(n, d)) * std::numeric_limits<double>::epsilon() * s_max;
  Eigen::Index rank = 0;
  while (rank < m && sigma[rank] > rank_tol) ++rank;
  // Values below the rank tolerance are rounding noise, not variance.
  for (Eigen::Index j = rank; j < m; ++j) spectrum[j] = 0.0;
  const double total = spectrum.sum();
  if (!(total > 0.0)) return invalid_argument("pca fit: the samples have no variance (all rows are equal)");

  Eigen::Index k = 0;
  double cumulative = 0.0;
  while (k < rank) {
    cumulative += spectrum[k];
    ++k;
    if (cumulative / total >= variance_fraction * (1.0 - 1e-12)) break;
  }
  if (max_components > 0) k = std::min<Eigen::Index>(k, max_components);

  Eigen::MatrixXd basis = svd.matrixV().leftCols(k);
  for (Eigen::Index j = 0; j < k; ++j) {
    Eigen::Index at = 0;
    basis.col(j).cwiseAbs().maxCoeff(&at);
    if (basis(at, j) < 0.0) basis.col(j) *= -1.0;
  }

  mean_ = std::move(mean);
  basis_ = std::move(basis);
  eigenvalues_ = spectrum.head(k);
  spectrum_ = std::move(spectrum);
  samples_ = static_cast<int>(n);
  return Status::ok();
}

Eigen::VectorXd Pca::explained_variance_ratio() const {
  const double total = total_variance();
  if (!(total > 0.0)) return Eigen::VectorXd::Zero(eigenvalues_.size());
  return eigenvalues_ / total;
}

double Pca::explained_variance() const {
  const double total = total_variance();
  return total > 0.0 ? eigenvalues_.sum() / total : 0.0;
}

double Pca::discarded_variance() const { return spectrum_.sum() - eigenvalues_.sum(); }

Pca Pca::truncated(int k) const {
  const Eigen::Index kk = std::clamp<Eigen::Index>(k, 0, basis_.cols());
  Pca out;
  out.mean_ = mean_;
  out.basis_ = basis_.leftCols(kk);
  out.eigenvalues_ = eigenvalues_.head(kk);
  out.spectrum_ = spectrum_;
  out.samples_ = samples_;
  return out;
}

void Pca::project(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> b) const {
  // One dot product per component: no temporary for x − x0.
  for (Eigen::Index j = 0; j < basis_.cols(); ++j) b[j] = basis_.col(j).dot(x - mean_);
}

Eigen::VectorXd Pca::project(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  Eigen::VectorXd b(basis_.cols());
  project(x, b);
  return b;
}

void Pca::reconstruct(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::Ref<Eigen::VectorXd> x) const {
  x = mean_;
  x.noalias() += basis_ * b;
}

Eigen::VectorXd Pca::reconstruct(const Eigen::Ref<const Eigen::VectorXd>& b) const {
  Eigen::VectorXd x(mean_.size());
  reconstruct(b, x);
  return x;
}

Status Pca::save(const std::string& path) const {
  if (empty()) return invalid_argument(file_error(path, "refusing to save an empty (unfitted) model"));
  const std::uint64_t d = static_cast<std::uint64_t>(mean_.size());
  const std::uint64_t k = static_cast<std::uint64_t>(basis_.cols());
  const std::uint64_t m = static_cast<std::uint64_t>(spectrum_.size());
  const std::uint64_t n = static_cast<std::uint64_t>(samples_);
  std::vector<char> bytes;
  bytes.reserve(kHeaderBytes + 8 * (d + d * k + k + m) + 8);
  append_bytes(bytes, kMagic, sizeof kMagic);
  const std::uint32_t version = kFileVersion, reserved = 0;
  append_bytes(bytes, &version, 4);
  append_bytes(bytes, &reserved, 4);
  for (std::uint64_t v : {d, k, m, n}) append_bytes(bytes, &v, 8);
  append_bytes(bytes, mean_.data(), 8 * d);
  append_bytes(bytes, basis_.data(), 8 * d * k);  // Eigen is column-major
  append_bytes(bytes, eigenvalues_.data(), 8 * k);
  append_bytes(bytes, spectrum_.data(), 8 * m);
  const std::uint64_t sum = fnv1a64(bytes.data(), bytes.size());
  append_bytes(bytes, &sum, 8);

  return write_file_atomically(path, std::string_view(bytes.data(), bytes.size()), "pca file '" + path + "': ");
}

Result<Pca> Pca::load(const std::string& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return not_found(file_error(path, "cannot open for reading"));
  const std::streamoff size = in.tellg();
  if (size < 0) return io_error(file_error(path, "cannot determine its size"));
  const auto file_bytes = static_cast<std::uint64_t>(size);
  if (file_bytes < kHeaderBytes + 8) {
    return data_loss(file_error(path, "truncated: " + std::to_string(file_bytes) + " bytes, shorter than the header"));
  }
  char header[kHeaderBytes];
  in.seekg(0);
  in.read(header, kHeaderBytes);
  if (!in) return io_error(file_error(path, "read failed"));
  if (std::memcmp(header, kMagic, sizeof kMagic) != 0) {
    return invalid_argument(file_error(path, "not a moodflow PCA file (bad magic)"));
  }
  std::uint32_t version = 0;
  std::memcpy(&version, header + 8, 4);
  if (version != kFileVersion) {
    return invalid_argument(file_error(path, "unsupported version " + std::to_string(version) + " (this build reads " +
                                                 std::to_string(kFileVersion) + ")"));
  }
  std::uint64_t d = 0, k = 0, m = 0, n = 0;
  std::memcpy(&d, header + 16, 8);
  std::memcpy(&k, header + 24, 8);
  std::memcpy(&m, header + 32, 8);
  std::memcpy(&n, header + 40, 8);
  if (d == 0 || d > kMaxDim || k > d || m > kMaxDim || k > m || n < 2 || n > kMaxDim) {
    return data_loss(file_error(path, "inconsistent dimensions: dims " + std::to_string(d) + ", components " +
                                          std::to_string(k) + ", spectrum " + std::to_string(m) + ", samples " +
                                          std::to_string(n)));
  }
  const std::uint64_t expected = kHeaderBytes + 8 * (d + d * k + k + m) + 8;
  if (file_bytes != expected) {
    return data_loss(file_error(path, (file_bytes < expected ? "truncated: " : "trailing bytes: ") +
                                          std::to_string(file_bytes) + " bytes, the header implies " +
                                          std::to_string(expected)));
  }
  std::vector<char> bytes(expected);
  in.seekg(0);
  in.read(bytes.data(), static_cast<std::streamsize>(expected));
  if (!in) return io_error(file_error(path, "read failed"));
  std::uint64_t stored_sum = 0;
  std::memcpy(&stored_sum, bytes.data() + expected - 8, 8);
  if (fnv1a64(bytes.data(), expected - 8) != stored_sum) {
    return data_loss(file_error(path, "checksum mismatch: the file is corrupt"));
  }

  Pca pca;
  const char* p = bytes.data() + kHeaderBytes;
  auto take = [&p](double* dst, std::uint64_t count) {
    if (count > 0) std::memcpy(dst, p, 8 * count);  // k or m may be 0: an empty vector has no data()
    p += 8 * count;
  };
  pca.mean_.resize(static_cast<Eigen::Index>(d));
  pca.basis_.resize(static_cast<Eigen::Index>(d), static_cast<Eigen::Index>(k));
  pca.eigenvalues_.resize(static_cast<Eigen::Index>(k));
  pca.spectrum_.resize(static_cast<Eigen::Index>(m));
  take(pca.mean_.data(), d);
  take(pca.basis_.data(), d * k);
  take(pca.eigenvalues_.data(), k);
  take(pca.spectrum_.data(), m);
  pca.samples_ = static_cast<int>(n);

  if (!pca.mean_.allFinite() || !pca.basis_.allFinite() || !pca.eigenvalues_.allFinite() ||
      !pca.spectrum_.allFinite()) {
    return data_loss(file_error(path, "contains NaN or infinite values"));
  }
  for (Eigen::Index j = 0; j < pca.spectrum_.size(); ++j) {
    if (pca.spectrum_[j] < 0.0 || (j > 0 && pca.spectrum_[j] > pca.spectrum_[j - 1] * (1.0 + 1e-9))) {
      return data_loss(
          file_error(path, "eigenvalues are not non-negative and non-increasing (at " + std::to_string(j) + ")"));
    }
  }
  if (k > 0 && (pca.eigenvalues_ - pca.spectrum_.head(static_cast<Eigen::Index>(k))).cwiseAbs().maxCoeff() > 0.0) {
    return data_loss(file_error(path, "kept eigenvalues differ from the head of the spectrum"));
  }
  if (k > 0) {
    const double err = (pca.basis_.transpose() * pca.basis_ -
                        Eigen::MatrixXd::Identity(static_cast<Eigen::Index>(k), static_cast<Eigen::Index>(k)))
                           .cwiseAbs()
                           .maxCoeff();
    if (err > 1e-8) {
      return data_loss(
          file_error(path, "components are not orthonormal (max |P'P − I| = " + std::to_string(err) + ")"));
    }
  }
  return pca;
}

}  // namespace moodflow::face
