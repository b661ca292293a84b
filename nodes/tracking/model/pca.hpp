// PCA for the shape (paper Eq. 1: x = x0 + Ps·bs) and texture (Eq. 2: g = g0 + Pg·bg) models: thin SVD of the
// centred data (sound when dims ≫ samples), project, reconstruct, save/load. fit()/load() allocate; a fitted Pca's
// const members are thread-safe, and project()/reconstruct() into sized outputs allocate nothing.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <moodflow/status.hpp>
#include <string>

namespace moodflow::face {

class Pca {
 public:
  Pca() = default;

  // Fits to `samples_rows` (one sample per row: n × d). Keeps the fewest leading components whose explained
  // variance reaches `variance_fraction` (in (0, 1]), at most `max_components` (≤ 0: no cap), and never a
  // component with (numerically) zero variance. Eigenvalues are sample variances (divided by n − 1).
  // Needs n ≥ 2 and finite values. Uses a thin SVD of the centred data (via its d × n transpose when d > n,
  // so a 4000-dim texture from 300 frames costs O(d·n²), and the covariance is never formed).
  // Component signs are fixed (largest-magnitude entry positive) so fits are reproducible.
  Status fit(const Eigen::MatrixXd& samples_rows, double variance_fraction = 1.0, int max_components = 0);

  bool empty() const { return mean_.size() == 0; }
  int dims() const { return static_cast<int>(mean_.size()); }
  int components() const { return static_cast<int>(basis_.cols()); }
  int samples() const { return samples_; }

  const Eigen::VectorXd& mean() const { return mean_; }                // x0 / g0: d
  const Eigen::MatrixXd& basis() const { return basis_; }              // Ps / Pg: d × k, orthonormal columns
  const Eigen::VectorXd& eigenvalues() const { return eigenvalues_; }  // k, non-increasing
  // Every eigenvalue of the fit, kept or not (min(n − 1, d) of them): the full spectrum, for error curves.
  const Eigen::VectorXd& spectrum() const { return spectrum_; }
  double total_variance() const { return spectrum_.sum(); }
  // Per kept component: eigenvalue / total variance.
  Eigen::VectorXd explained_variance_ratio() const;
  // Fraction of the total variance the kept components explain (Σ kept / Σ all).
  double explained_variance() const;
  // Σ of the discarded eigenvalues. Over the n training samples, Σ_i ||x_i − reconstruct(project(x_i))||² equals
  // (n − 1) × this; it is the expected squared error for a new sample from the same distribution.
  double discarded_variance() const;

  // A copy keeping only the first k components (k clamped to [0, components()]). Allocates.
  Pca truncated(int k) const;

  // b = P'(x − x0). x: dims() entries; b: components() entries (a Ref cannot be resized).
  void project(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> b) const;
  Eigen::VectorXd project(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  // x = x0 + P·b. b: components() entries; out: dims() entries.
  void reconstruct(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::Ref<Eigen::VectorXd> x) const;
  Eigen::VectorXd reconstruct(const Eigen::Ref<const Eigen::VectorXd>& b) const;

  // Binary file (little-endian doubles), versioned, with a checksum. save() writes to path + ".tmp" and
  // renames, so a crash never leaves a half file under the real name. load() checks the magic, version,
  // the sizes against the file length (before allocating), the checksum, finite values, non-negative
  // non-increasing eigenvalues and orthonormal components; every error names the file.
  Status save(const std::string& path) const;
  static Result<Pca> load(const std::string& path);

  // File layout, version 1 (all little-endian):
  //   char[8] "MFPCA\0\0\0"; u32 version = 1; u32 reserved = 0;
  //   u64 dims d; u64 components k; u64 spectrum length m; u64 samples n;
  //   f64 mean[d]; f64 basis[d·k] (column-major); f64 eigenvalues[k]; f64 spectrum[m];
  //   u64 FNV-1a 64 of every preceding byte.
  static constexpr std::uint32_t kFileVersion = 1;

 private:
  Eigen::VectorXd mean_;
  Eigen::MatrixXd basis_;
  Eigen::VectorXd eigenvalues_;
  Eigen::VectorXd spectrum_;
  int samples_ = 0;
};

}  // namespace moodflow::face
