// Per-frame factoring of y into expression e and content c (paper §3.3, Eq. 5–6): alternating least squares
// on the bilinear model, warm-started from the previous frame (the first frame, or after reset(), from the mean
// training content as the paper does, and from each training expression vector, keeping the best fit), with an optional temporal prior — a ridge penalty pulling e and c toward the previous
// frame's — to tame the jitter the paper notes (§7), and the barycentric weights α of e over the training
// expression vectors (Eq. 9's α) on the probability simplex.
//
//   e ← argmin ‖y − M_e(c) e‖² + λ_e ‖e − e_prev‖²,   M_e(c)_{k,i} = Σ_j W_k(i,j) c_j
//   c ← argmin ‖y − M_c(e) c‖² + λ_c ‖c − c_prev‖²,   M_c(e)_{k,j} = Σ_i W_k(i,j) e_i
// λ_e = prior · tr(M_eᵀM_e)/I, λ_c = prior · tr(M_cᵀM_c)/J (scale-free: prior = 0.1 weighs the previous frame
// like a tenth of the data). The model fixes e and c only up to a scale (γe, c/γ, γ of either sign); after each
// e-step γ scales e to the projection of the nearest training expression vector (largest |cos|) onto e's line,
// so a frame of a training expression gets exactly that expression's vector, e is reported on the training
// vectors' scale and sign, and frames, the prior and the shader's blends all use the same units. Iterates until the relative change of the
// fit ‖y − ŷ‖ is below the tolerance or the iteration cap.
//
// One Factorizer per stream (it holds the previous frame); solve() allocates nothing.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <moodflow/status.hpp>

#include "bilinear/model/bilinear.hpp"

namespace moodflow::bilinear {

struct FactorOptions {
  int max_iterations = 30;
  double tolerance = 1e-6;
  double prior = 0.0;  // temporal prior strength (0: off)
};

struct Factoring {
  Eigen::VectorXd e;      // I
  Eigen::VectorXd c;      // J
  Eigen::VectorXd alpha;  // S: barycentric weights over the training expressions (≥ 0, sum 1)
  int label = 0;          // argmax α
  double confidence = 0;  // α[label]
  double residual = 0;    // ‖y − ŷ‖
  double relative_residual = 0;  // ‖y − ŷ‖ / ‖y‖
  int iterations = 0;
};

class Factorizer {
 public:
  Factorizer(const BilinearModel& model, const FactorOptions& options);

  // Starts the next solve from the mean content again (e.g. after the face was lost).
  void reset();
  // y must have model.dims() entries and be finite.
  Status solve(const Eigen::Ref<const Eigen::VectorXd>& y);
  const Factoring& result() const { return r_; }

  // α for a given e (exposed for tests and the shader): min ‖E α − e‖² over the simplex, by accelerated
  // projected gradient from `alpha`'s current value. Allocates nothing.
  void barycentric(const Eigen::Ref<const Eigen::VectorXd>& e, Eigen::VectorXd& alpha);

 private:
  const BilinearModel& m_;
  FactorOptions o_;
  int ni_, nj_, nk_, ns_;
  double e_norm_;
  bool warm_ = false;
  Factoring r_;
  // Scratch (sized once).
  Eigen::VectorXd v_, u_, e_prev_, c_prev_, y_hat_, rhs_e_, rhs_c_, grad_, z_, a_prev_, sort_;
  Eigen::MatrixXd ne_, nc_, gram_;
  Eigen::LLT<Eigen::MatrixXd> llt_e_, llt_c_;
  bool rescale();  // γ for the current e (see above); false when ill-defined
  // One half-step: out = argmin ‖y − mtᵀ x‖² (+ λ‖x − prev‖²) over x, mt = Mᵀ (one row per unknown), the ridge toward `prev`
  // when `prior` (λ = prior · tr(MMᵀ)/rows), a vanishing one otherwise. Allocates nothing.
  void ridge_step(const Eigen::Map<const Eigen::MatrixXd>& mt, const Eigen::Ref<const Eigen::VectorXd>& y, bool prior,
                  const Eigen::VectorXd& prev, Eigen::MatrixXd& normal, Eigen::VectorXd& rhs,
                  Eigen::LLT<Eigen::MatrixXd>& llt, Eigen::VectorXd& out) const;
  // ALS from the current r_.e / r_.c until convergence; returns ‖y − ŷ‖.
  double als(const Eigen::Ref<const Eigen::VectorXd>& y, bool prior, bool c_first, int& iterations);
  Eigen::VectorXd e_best_, c_best_;
  double lip_ = 1;
};

}  // namespace moodflow::bilinear
