// Bilinear style × content models (Tenenbaum & Freeman, "Separating style and content with bilinear models",
// Neural Computation 2000, §2–3), as paper §3.2 uses them: style = expression, content = visual speech.
//
// Symmetric model (Eq. 4):  y_{k,s,c} = e_sᵀ W_k c  — W holds K matrices of I × J, e_s ∈ R^I, c ∈ R^J.
// Fitted by T&F's alternating SVD: the rows of the expression matrix A (I × S) and the content matrix
// B (J × C) are kept orthonormal, each found as the leading right singular vectors of the data's vector
// transpose with the other factor projected out, until the explained variance stops changing; then
// W_k = Σ_{s,c} y_{k,s,c} e_s c'. Asymmetric model (T&F §2.1): y_{s,c} = A_s b_c, A_s ∈ R^{K×J} per expression,
// from one SVD; it is stored as a symmetric one whose expression vectors are the S unit vectors (I = S,
// W_k(s, :) = row k of A_s), so synthesis and the per-frame solver are the same for both (e is then a weight
// vector over the training expressions).
//
// The training table holds S expressions × C content samples × K dimensions; expressions are named.
// Everything here allocates; the per-frame solver is in factorizer.hpp.
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

namespace moodflow::bilinear {

// Y(s, c, k), stored as S matrices of C × K (one content sample per row).
struct Table {
  std::vector<std::string> expressions;
  std::vector<Eigen::MatrixXd> data;  // per expression: C × K
  int styles() const { return static_cast<int>(data.size()); }
  int contents() const { return data.empty() ? 0 : static_cast<int>(data[0].rows()); }
  int dims() const { return data.empty() ? 0 : static_cast<int>(data[0].cols()); }
};

enum class ModelKind { kSymmetric, kAsymmetric };

struct FitOptions {
  ModelKind kind = ModelKind::kSymmetric;
  // Expression dimension I (≤ S) and content dimension J (≤ C): > 0 given; 0 chosen as the fewest whose
  // singular values of the corresponding unfolding explain `variance` of the total.
  int expression_dims = 0;
  int content_dims = 0;
  double variance = 0.95;
  int max_iterations = 100;
  double tolerance = 1e-9;  // stop when the explained variance changes by less than this (relative)
};

struct FitDiagnostics {
  std::vector<double> explained;  // fraction of ‖Y‖² the model explains, after each iteration
  int iterations = 0;
  bool converged = false;
  double rms_residual = 0;  // RMS per entry of Y − Ŷ over the table
};

class BilinearModel {
 public:
  BilinearModel() = default;

  static Result<BilinearModel> fit(const Table& table, const FitOptions& options = {});

  ModelKind kind() const { return kind_; }
  int expression_dims() const { return static_cast<int>(expr_.rows()); }  // I (asymmetric: S)
  int content_dims() const { return static_cast<int>(content_.rows()); }  // J
  int dims() const { return k_; }                                        // K
  int styles() const { return static_cast<int>(names_.size()); }
  const std::vector<std::string>& expressions() const { return names_; }
  // The training expressions' vectors e_s, one per column (I × S), and contents (J × C).
  const Eigen::MatrixXd& expression_vectors() const { return expr_; }
  const Eigen::MatrixXd& content_vectors() const { return content_; }
  // The mean of the training content vectors (the first frame's guess, paper §3.3).
  Eigen::VectorXd mean_content() const { return content_.rowwise().mean(); }
  const FitDiagnostics& diagnostics() const { return diag_; }
  // Index of a named expression, or −1.
  int expression_index(const std::string& name) const;

  // The basis in the two layouts the solver uses (symmetric models):
  //   by_content: (K·I) × J, row k·I + i = W_k(i, :)  — W_by_content · c = vec(M_eᵀ), M_e(k, i) = Σ_j W_k(i,j) c_j
  //   by_expression: (K·J) × I, row k·J + j = W_k(:, j)ᵀ — W_by_expression · e = vec(M_cᵀ)
  const Eigen::MatrixXd& by_content() const { return w_by_content_; }
  const Eigen::MatrixXd& by_expression() const { return w_by_expression_; }

  // ŷ = Σ_ij e_i c_j W_k(i,j) for every k (Eq. 4). Allocates nothing (y must have dims() entries).
  void synthesize(const Eigen::Ref<const Eigen::VectorXd>& e, const Eigen::Ref<const Eigen::VectorXd>& c,
                  Eigen::Ref<Eigen::VectorXd> y) const;

  // Bundle storage: DIR/bilinear.mat (matrix file) and the [bilinear] table of DIR/performer.toml (kept with
  // every other table). load() validates the manifest against the file (dimensions, names, finite values).
  Status save(const std::string& bundle_dir) const;
  static Result<BilinearModel> load(const std::string& bundle_dir);
  static constexpr std::int64_t kVersion = 1;

 private:
  void build_layouts(const std::vector<Eigen::MatrixXd>& w);  // from W_k (I × J each)

  ModelKind kind_ = ModelKind::kSymmetric;
  int k_ = 0;
  std::vector<std::string> names_;
  Eigen::MatrixXd expr_, content_;
  Eigen::MatrixXd w_by_content_, w_by_expression_;
  FitDiagnostics diag_;
};

// A mix of named expressions, "happy" or "happy:0.5, neutral:0.5" (weights may be any number: outside [0, 1]
// they extrapolate), as weights over `names` (one entry per name; "" gives all zeros). Errors name the spec and
// list the names there are.
Result<Eigen::VectorXd> expression_mix(const std::string& spec, const std::vector<std::string>& names);

}  // namespace moodflow::bilinear
