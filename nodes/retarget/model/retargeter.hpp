// Per-frame retargeting (paper §4.2, Eq. 8–9). For each expression s the bilinear model synthesises the shape
// the performer would make with this frame's content c in that expression — y_s = W(e_s, c), its shape part
// x^(s) = x0 + P_s B_s⁻¹ y_s[shape] (Eq. 1–3 inverted) — and x^(s) is decomposed onto that expression's keyshapes,
// x^(s) ≈ Σ_i w_i B_i^(s), w ≥ 0 (Eq. 8), by NNLS warm-started from the previous frame's weights, with the Gram
// matrices and the projections of x0 and P_s onto the keyshapes precomputed. Then
// H = Σ_j α_j Σ_i w_i^(j) G_i^(j) (Eq. 9), clamped to the rig's ranges.
// One Retargeter per stream; solve() and blend() allocate nothing.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <moodflow/status.hpp>
#include <vector>

#include "bilinear/model/bilinear.hpp"
#include "common/nnls.hpp"
#include "retarget/model/keyshapes.hpp"
#include "common/rig.hpp"
#include "tracking/model/performer.hpp"

namespace moodflow::retarget {

class Retargeter {
 public:
  // Keyshape and keymorph sets are matched to the bilinear model's expressions by name; every expression needs its
  // keyshapes, and its keymorphs unless `keymorphs` is empty (weights only: blend() then gives zeros).
  static Result<std::unique_ptr<Retargeter>> create(const face::PerformerModel& face, const bilinear::BilinearModel& model,
                                                    const std::vector<KeyshapeSet>& keyshapes,
                                                    const std::vector<KeymorphSet>& keymorphs, const Rig& rig);

  int expressions() const { return static_cast<int>(sets_.size()); }
  int keyshapes(int s) const { return static_cast<int>(sets_[static_cast<std::size_t>(s)].b.cols()); }
  const Rig& rig() const { return rig_; }

  // Weights for content c (the bilinear model's J entries). Warm-started from the previous call.
  Status solve(const Eigen::Ref<const Eigen::VectorXd>& c);
  // Decomposes given shapes (one per expression, 2n each) instead of synthesising them: for tests and for
  // retargeting tracked shapes directly.
  Status solve_shapes(const std::vector<Eigen::VectorXd>& shapes);
  const Eigen::VectorXd& weights(int s) const { return sets_[static_cast<std::size_t>(s)].w; }
  const Eigen::VectorXd& shape(int s) const { return sets_[static_cast<std::size_t>(s)].x; }
  // The keyshape reconstruction Σ w_i B_i of expression s (allocates; for checks).
  Eigen::VectorXd reconstruction(int s) const;
  // KKT residual of the last solve of expression s (0 at the exact NNLS solution).
  double kkt(int s) const;
  int iterations(int s) const { return sets_[static_cast<std::size_t>(s)].iterations; }

  // H = Σ_j α_j G_jᵀ w_j, clamped to the channel ranges. alpha: expressions() entries; out: rig().size().
  void blend(const Eigen::Ref<const Eigen::VectorXd>& alpha, Eigen::Ref<Eigen::VectorXd> out) const;

  // Forgets the previous frame's weights: the next solve starts cold, as the first one did (a new stream).
  void reset();
  // Cold solves from now on (for the bench's incremental-vs-cold comparison).
  void set_warm_start(bool on) { warm_ = on; }

 private:
  struct Set {
    int style = 0;           // index in the bilinear model
    Eigen::MatrixXd b;       // 2n × k keyshapes
    Eigen::VectorXd bx0;     // Bᵀ x0
    Eigen::MatrixXd bp;      // Bᵀ P_s (k × ks)
    Eigen::MatrixXd g;       // keymorphs, k × channels
    Nnls nnls;
    Eigen::VectorXd w, rhs, x;
    int iterations = 0;
  };
  Retargeter(const face::PerformerModel& face, const bilinear::BilinearModel& model, Rig rig)
      : face_(face), model_(model), rig_(std::move(rig)) {}

  const face::PerformerModel& face_;
  const bilinear::BilinearModel& model_;
  Rig rig_;
  std::vector<Set> sets_;
  Eigen::VectorXd y_, bs_, bg_;
  bool warm_ = true;
};

// Clamps each value to its channel's range (values: the rig's channel order).
void clamp_to_rig(const Rig& rig, Eigen::Ref<Eigen::VectorXd> values);

}  // namespace moodflow::retarget
