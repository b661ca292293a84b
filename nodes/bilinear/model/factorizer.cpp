// Per-frame alternating least squares with a temporal prior (see factorizer.hpp).
#include "bilinear/model/factorizer.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

namespace moodflow::bilinear {
namespace {

// Euclidean projection onto the probability simplex (Duchi et al. 2008); `sorted` is scratch of x's size.
void project_simplex(Eigen::Ref<Eigen::VectorXd> x, Eigen::VectorXd& sorted) {
  const Eigen::Index n = x.size();
  sorted = x;
  std::sort(sorted.data(), sorted.data() + n, std::greater<double>());
  double cum = 0, theta = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    cum += sorted[i];
    const double t = (cum - 1.0) / static_cast<double>(i + 1);
    if (sorted[i] - t > 0) theta = t;
  }
  for (Eigen::Index i = 0; i < n; ++i) x[i] = std::max(x[i] - theta, 0.0);
}

}  // namespace

Factorizer::Factorizer(const BilinearModel& model, const FactorOptions& options)
    : m_(model),
      o_(options),
      ni_(model.expression_dims()),
      nj_(model.content_dims()),
      nk_(model.dims()),
      ns_(model.styles()) {
  const Eigen::MatrixXd& ev = m_.expression_vectors();
  e_norm_ = ev.colwise().norm().mean();
  r_.e = Eigen::VectorXd::Zero(ni_);
  r_.c = m_.mean_content();
  r_.alpha = Eigen::VectorXd::Constant(ns_, 1.0 / ns_);
  v_.resize(static_cast<Eigen::Index>(nk_) * ni_);
  u_.resize(static_cast<Eigen::Index>(nk_) * nj_);
  e_prev_ = r_.e;
  c_prev_ = r_.c;
  e_best_ = r_.e;
  c_best_ = r_.c;
  y_hat_.resize(nk_);
  rhs_e_.resize(ni_);
  rhs_c_.resize(nj_);
  ne_.resize(ni_, ni_);
  nc_.resize(nj_, nj_);
  // Allocate the factorisations once (compute() later reuses the storage). Not LLT(size) + move: Eigen 3.4's sized
  // constructor leaves its info flag uninitialised and the move copies it (UBSan: invalid enum load).
  llt_e_.compute(Eigen::MatrixXd::Identity(ni_, ni_));
  llt_c_.compute(Eigen::MatrixXd::Identity(nj_, nj_));
  grad_.resize(ns_);
  z_.resize(ns_);
  a_prev_.resize(ns_);
  sort_.resize(ns_);
  gram_ = ev.transpose() * ev;  // S × S

  lip_ = std::max(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(gram_).eigenvalues().maxCoeff(), 1e-12);
}

void Factorizer::reset() { warm_ = false; }

bool Factorizer::rescale() {
  // γ: the nearest training expression's line (largest |cos|), e scaled to that vector's projection on it.
  const Eigen::MatrixXd& ev = m_.expression_vectors();
  const double en2 = r_.e.squaredNorm();
  if (!(en2 > 0)) return false;
  double best = -1, gamma = 0;
  for (int s = 0; s < ns_; ++s) {
    const double d = r_.e.dot(ev.col(s));
    const double cos2 = d * d / (en2 * std::max(ev.col(s).squaredNorm(), 1e-300));
    if (cos2 > best) best = cos2, gamma = d / en2;
  }
  if (!std::isfinite(gamma) || std::abs(gamma) * std::sqrt(en2) < 1e-6 * e_norm_) return false;
  r_.e *= gamma;
  return true;
}

void Factorizer::barycentric(const Eigen::Ref<const Eigen::VectorXd>& e, Eigen::VectorXd& alpha) {
  // FISTA with adaptive restart (O'Donoghue & Candès 2015) on f(α) = ½‖Eα − e‖² over the simplex:
  // ∇f = Gα − Eᵀe, step 1/L with L = λ_max(G). From the previous frame's α it typically needs a few steps.
  const Eigen::MatrixXd& ev = m_.expression_vectors();
  z_ = alpha;
  a_prev_ = alpha;
  double t = 1;
  for (int it = 0; it < 5000; ++it) {
    grad_.noalias() = gram_ * z_;
    grad_.noalias() -= ev.transpose() * e;
    alpha = z_ - grad_ / lip_;
    project_simplex(alpha, sort_);
    // Restart when the momentum points uphill.
    if ((z_ - alpha).dot(alpha - a_prev_) > 0) {
      t = 1;
      z_ = alpha;
    } else {
      const double t_next = 0.5 * (1 + std::sqrt(1 + 4 * t * t));
      z_ = alpha + ((t - 1) / t_next) * (alpha - a_prev_);
      t = t_next;
    }
    const double moved = (alpha - a_prev_).cwiseAbs().maxCoeff();
    a_prev_ = alpha;
    if (moved < 1e-13) break;
  }
}

void Factorizer::ridge_step(const Eigen::Map<const Eigen::MatrixXd>& mt, const Eigen::Ref<const Eigen::VectorXd>& y,
                            bool prior, const Eigen::VectorXd& prev, Eigen::MatrixXd& normal, Eigen::VectorXd& rhs,
                            Eigen::LLT<Eigen::MatrixXd>& llt, Eigen::VectorXd& out) const {
  normal.noalias() = mt * mt.transpose();
  rhs.noalias() = mt * y;
  if (prior) {
    const double lam = o_.prior * normal.trace() / static_cast<double>(normal.rows());
    normal.diagonal().array() += lam;
    rhs += lam * prev;
  } else {
    normal.diagonal().array() += 1e-12 * std::max(normal.trace(), 1e-300);
  }
  llt.compute(normal);
  out = llt.solve(rhs);
}

double Factorizer::als(const Eigen::Ref<const Eigen::VectorXd>& y, bool prior, bool c_first, int& iterations) {
  const Eigen::MatrixXd& wc = m_.by_content();
  const Eigen::MatrixXd& we = m_.by_expression();
  double last = -1;
  const double ynorm = std::max(y.norm(), 1e-300);
  int it = 0;
  for (; it < o_.max_iterations; ++it) {
    if (!(c_first && it == 0)) {
      // e-step (Eq. 5): M_eᵀ = reshape(W_by_content · c) as I × K.
      v_.noalias() = wc * r_.c;
      ridge_step(Eigen::Map<const Eigen::MatrixXd>(v_.data(), ni_, nk_), y, prior, e_prev_, ne_, rhs_e_, llt_e_, r_.e);
      if (!rescale()) {
        const double en = r_.e.norm();
        if (en > 0) r_.e *= e_norm_ / en;
      }
    }
    // c-step (Eq. 6): M_cᵀ = reshape(W_by_expression · e) as J × K.
    u_.noalias() = we * r_.e;
    const Eigen::Map<const Eigen::MatrixXd> mct(u_.data(), nj_, nk_);
    ridge_step(mct, y, prior, c_prev_, nc_, rhs_c_, llt_c_, r_.c);
    // Fit: ŷ = M_c c.
    y_hat_.noalias() = mct.transpose() * r_.c;
    const double res = (y - y_hat_).norm();
    if (last >= 0 && std::abs(last - res) <= o_.tolerance * std::max(res, 1e-12 * ynorm)) {
      last = res;
      ++it;
      break;
    }
    last = res;
  }
  iterations += it;
  return last;
}

Status Factorizer::solve(const Eigen::Ref<const Eigen::VectorXd>& y) {
  if (y.size() != nk_) {
    return invalid_argument("bilinear factor: y has " + std::to_string(y.size()) + " dims, the model " + std::to_string(nk_));
  }
  if (!y.allFinite()) return invalid_argument("bilinear factor: y has non-finite values");
  int iterations = 0;
  double res = 0;
  if (!warm_) {
    // Cold start: the paper's guess (the mean content, e first), and one start from each training expression
    // (c first); the best fit wins. ALS finds a local optimum, and expression and content trade off.
    r_.c = m_.mean_content();
    double best = als(y, false, false, iterations);
    e_best_ = r_.e;
    c_best_ = r_.c;
    for (int s = 0; s < ns_; ++s) {
      r_.e = m_.expression_vectors().col(s);
      const double r = als(y, false, true, iterations);
      if (r < best) {
        best = r;
        e_best_ = r_.e;
        c_best_ = r_.c;
      }
    }
    r_.e = e_best_;
    r_.c = c_best_;
    res = best;
  } else {
    e_prev_ = r_.e;
    c_prev_ = r_.c;
    res = als(y, o_.prior > 0, false, iterations);
  }
  r_.iterations = iterations;
  r_.residual = res;
  r_.relative_residual = res / std::max(y.norm(), 1e-300);
  barycentric(r_.e, r_.alpha);
  Eigen::Index best = 0;
  r_.confidence = r_.alpha.maxCoeff(&best);
  r_.label = static_cast<int>(best);
  warm_ = true;
  return Status::ok();
}

}  // namespace moodflow::bilinear
