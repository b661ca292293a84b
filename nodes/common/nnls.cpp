// Lawson–Hanson NNLS in Gram form with a warm start (see nnls.hpp).
#include "common/nnls.hpp"

#include <algorithm>
#include <cmath>

namespace moodflow {

Nnls::Nnls(const Eigen::MatrixXd& gram, double tolerance, int max_iterations)
    : g_(gram), tol_(tolerance), max_iter_(max_iterations > 0 ? max_iterations : 3 * static_cast<int>(gram.rows()) + 10) {
  const Eigen::Index n = g_.rows();
  passive_ = Eigen::VectorXi::Zero(n);
  index_ = Eigen::VectorXi::Zero(n);
  chol_ = Eigen::MatrixXd::Zero(n, n);
  z_ = Eigen::VectorXd::Zero(n);
  w_ = Eigen::VectorXd::Zero(n);
  rhs_ = Eigen::VectorXd::Zero(n);
}

bool Nnls::solve_passive(const Eigen::Ref<const Eigen::VectorXd>& b) {
  np_ = 0;
  for (Eigen::Index j = 0; j < g_.rows(); ++j) {
    if (passive_[j]) index_[np_++] = static_cast<int>(j);
  }
  z_.setZero();
  if (np_ == 0) return true;
  // Cholesky of G_PP into the lower triangle of chol_.
  const double scale = std::max(g_.diagonal().maxCoeff(), 1e-300);
  for (int r = 0; r < np_; ++r) {
    for (int c = 0; c <= r; ++c) {
      double s = g_(index_[r], index_[c]);
      for (int k = 0; k < c; ++k) s -= chol_(r, k) * chol_(c, k);
      if (r == c) {
        if (!(s > 1e-13 * scale)) return false;
        chol_(r, r) = std::sqrt(s);
      } else {
        chol_(r, c) = s / chol_(c, c);
      }
    }
  }
  // Forward and back substitution.
  for (int r = 0; r < np_; ++r) {
    double s = b[index_[r]];
    for (int k = 0; k < r; ++k) s -= chol_(r, k) * rhs_[k];
    rhs_[r] = s / chol_(r, r);
  }
  for (int r = np_ - 1; r >= 0; --r) {
    double s = rhs_[r];
    for (int k = r + 1; k < np_; ++k) s -= chol_(k, r) * rhs_[k];
    rhs_[r] = s / chol_(r, r);
  }
  for (int r = 0; r < np_; ++r) z_[index_[r]] = rhs_[r];
  return true;
}

Nnls::Stats Nnls::solve(const Eigen::Ref<const Eigen::VectorXd>& b, Eigen::Ref<Eigen::VectorXd> x) {
  const Eigen::Index n = g_.rows();
  Stats st;
  for (Eigen::Index j = 0; j < n; ++j) {
    if (!(x[j] > 0)) x[j] = 0;  // also clears NaN
    passive_[j] = x[j] > 0 ? 1 : 0;
  }
  const double btol = tol_ * std::max(1.0, b.cwiseAbs().maxCoeff());
  bool inner_first = passive_.sum() > 0;  // warm start: make the passive set's solution feasible first
  for (;;) {
    if (!inner_first) {
      // Outer loop: the inactive variable with the largest positive gradient joins the passive set.
      w_.noalias() = b - g_ * x;
      Eigen::Index t = -1;
      double best = btol;
      for (Eigen::Index j = 0; j < n; ++j) {
        if (!passive_[j] && w_[j] > best) best = w_[j], t = j;
      }
      if (t < 0) {
        st.converged = true;
        return st;
      }
      if (st.iterations >= max_iter_) return st;
      passive_[t] = 1;
      ++st.iterations;
    }
    inner_first = false;
    // Inner loop: solve on the passive set; step back to feasibility while some entry is not positive.
    for (;;) {
      if (!solve_passive(b)) {
        // Degenerate (dependent columns): drop the newest-looking member with the smallest value.
        Eigen::Index drop = -1;
        for (Eigen::Index j = 0; j < n; ++j)
          if (passive_[j] && (drop < 0 || x[j] < x[drop])) drop = j;
        if (drop < 0) break;
        passive_[drop] = 0;
        x[drop] = 0;
        continue;
      }
      double alpha = 2.0;
      int block = -1;
      for (int r = 0; r < np_; ++r) {
        const int j = index_[r];
        if (z_[j] <= 0) {
          const double a = x[j] / (x[j] - z_[j]);
          if (a < alpha) alpha = a, block = j;
        }
      }
      if (alpha > 1.0) {
        x = z_;
        break;
      }
      x += alpha * (z_ - x);
      x[block] = 0;  // the blocking variable (exactly 0 in exact arithmetic)
      for (int r = 0; r < np_; ++r) {
        const int j = index_[r];
        if (x[j] <= 0) {
          x[j] = 0;
          passive_[j] = 0;
        }
      }
      if (++st.iterations > 4 * max_iter_) return st;
    }
  }
}

double Nnls::kkt_residual(const Eigen::Ref<const Eigen::VectorXd>& b, const Eigen::Ref<const Eigen::VectorXd>& x) const {
  const Eigen::VectorXd w = b - g_ * x;
  const double scale = std::max(1.0, b.cwiseAbs().maxCoeff());
  double worst = 0;
  for (Eigen::Index j = 0; j < x.size(); ++j) {
    worst = std::max(worst, -x[j]);
    worst = std::max(worst, x[j] > 0 ? std::abs(w[j]) / scale : w[j] / scale);
  }
  return worst;
}

}  // namespace moodflow
