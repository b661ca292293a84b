// Non-negative least squares, min ‖A x − y‖² subject to x ≥ 0, by Lawson & Hanson's active-set method
// (Solving Least Squares Problems, 1974, ch. 23), in Gram form: the solver sees G = AᵀA and b = Aᵀy only, so
// a fixed dictionary A (keyshapes, expression vectors) pays for G once and each new y costs one A'y.
//
// Warm start: solve(b, x) starts from the x passed in (clamped to ≥ 0), taking its positive entries as the
// initial passive set — from the previous frame's solution, most frames need one or two set changes instead of
// building the set from empty. Subproblems are solved by an in-place Cholesky of G restricted to the passive
// set, in buffers sized at construction: solve() allocates nothing.
//
// Termination: when every inactive variable's gradient component w_j = (b − Gx)_j ≤ tolerance (KKT), or after
// max_iterations set changes (then `converged` is false). kkt_residual() reports how far a point is from the KKT
// conditions of the problem (0 at the exact solution).
#pragma once

#include <Eigen/Core>

namespace moodflow {

class Nnls {
 public:
  Nnls() = default;
  // G must be symmetric positive semi-definite (n × n); it is copied.
  explicit Nnls(const Eigen::MatrixXd& gram, double tolerance = 1e-12, int max_iterations = 0);

  int size() const { return static_cast<int>(g_.rows()); }
  const Eigen::MatrixXd& gram() const { return g_; }

  struct Stats {
    int iterations = 0;      // passive-set changes
    bool converged = false;
  };
  // Solves for b (n entries) into x (n entries, the warm start on entry).
  Stats solve(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::Ref<Eigen::VectorXd> x);

  // max over j of the KKT violation at x: negative x_j, positive gradient where x_j = 0, or a non-zero gradient
  // where x_j > 0, relative to max(1, |b|∞).
  double kkt_residual(const Eigen::Ref<const Eigen::VectorXd>& b, const Eigen::Ref<const Eigen::VectorXd>& x) const;

 private:
  // z_P = G_PP⁻¹ b_P for the passive set in passive_; false if G_PP is not positive definite.
  bool solve_passive(const Eigen::Ref<const Eigen::VectorXd>& b);

  Eigen::MatrixXd g_;
  double tol_ = 1e-12;
  int max_iter_ = 0;
  Eigen::VectorXi passive_;  // 1: in the passive set
  Eigen::VectorXi index_;    // the passive set's indices, first np_ entries
  int np_ = 0;
  Eigen::MatrixXd chol_;     // np × np Cholesky factor (top-left corner)
  Eigen::VectorXd z_, w_, rhs_;
};

}  // namespace moodflow
