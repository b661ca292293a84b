// Per-frame NNLS retargeting and keymorph blending (see retargeter.hpp).
#include "retarget/model/retargeter.hpp"

#include <algorithm>

namespace moodflow::retarget {

Result<std::unique_ptr<Retargeter>> Retargeter::create(const face::PerformerModel& face, const bilinear::BilinearModel& model,
                                                       const std::vector<KeyshapeSet>& keyshapes,
                                                       const std::vector<KeymorphSet>& keymorphs, const Rig& rig) {
  if (model.dims() != face.y_dims()) return invalid_argument("retarget: the bilinear model and the face model disagree on y's size");
  std::unique_ptr<Retargeter> r(new Retargeter(face, model, rig));
  const Eigen::VectorXd& x0 = face.shape_pca().mean();
  const Eigen::MatrixXd& ps = face.shape_pca().basis();
  for (int s = 0; s < model.styles(); ++s) {
    const std::string& name = model.expressions()[static_cast<std::size_t>(s)];
    auto ks = std::find_if(keyshapes.begin(), keyshapes.end(), [&](const KeyshapeSet& k) { return k.expression == name; });
    auto km = std::find_if(keymorphs.begin(), keymorphs.end(), [&](const KeymorphSet& k) { return k.expression == name; });
    if (ks == keyshapes.end() || ks->keyshapes.empty()) return invalid_argument("retarget: no keyshapes for expression '" + name + "'");
    const bool weights_only = keymorphs.empty();
    if (!weights_only && km == keymorphs.end()) return invalid_argument("retarget: no keymorphs for expression '" + name + "'");
    Set set;
    set.style = s;
    set.b = ks->basis();
    if (set.b.rows() != x0.size()) return invalid_argument("retarget: keyshapes of '" + name + "' have the wrong size");
    if (!weights_only && (km->values.rows() != set.b.cols() || km->values.cols() != rig.size())) {
      return invalid_argument("retarget: keymorphs of '" + name + "' need " + std::to_string(set.b.cols()) + " × " +
                              std::to_string(rig.size()) + " values");
    }
    set.bx0 = set.b.transpose() * x0;
    set.bp = set.b.transpose() * ps;
    if (!weights_only) set.g = km->values;
    set.nnls = Nnls(set.b.transpose() * set.b);
    set.w = Eigen::VectorXd::Zero(set.b.cols());
    set.rhs = Eigen::VectorXd::Zero(set.b.cols());
    set.x = x0;
    r->sets_.push_back(std::move(set));
  }
  r->y_.resize(model.dims());
  r->bs_.resize(face.shape_components());
  r->bg_.resize(face.texture_components());
  return r;
}

Status Retargeter::solve(const Eigen::Ref<const Eigen::VectorXd>& c) {
  if (c.size() != model_.content_dims()) return invalid_argument("retarget: c has the wrong size");
  if (!c.allFinite()) return invalid_argument("retarget: c is not finite");
  for (Set& s : sets_) {
    model_.synthesize(model_.expression_vectors().col(s.style), c, y_);
    face_.split(y_, bs_, bg_);
    s.rhs.noalias() = s.bp * bs_;
    s.rhs += s.bx0;
    if (!warm_) s.w.setZero();
    s.iterations = s.nnls.solve(s.rhs, s.w).iterations;
  }
  return Status::ok();
}

void Retargeter::reset() {
  for (Set& s : sets_) s.w.setZero();
}

Status Retargeter::solve_shapes(const std::vector<Eigen::VectorXd>& shapes) {
  if (shapes.size() != sets_.size()) return invalid_argument("retarget: one shape per expression");
  for (std::size_t i = 0; i < sets_.size(); ++i) {
    Set& s = sets_[i];
    if (shapes[i].size() != s.b.rows()) return invalid_argument("retarget: shape of the wrong size");
    s.x = shapes[i];
    s.rhs.noalias() = s.b.transpose() * shapes[i];
    if (!warm_) s.w.setZero();
    s.iterations = s.nnls.solve(s.rhs, s.w).iterations;
  }
  return Status::ok();
}

Eigen::VectorXd Retargeter::reconstruction(int s) const {
  const Set& set = sets_[static_cast<std::size_t>(s)];
  return set.b * set.w;
}

double Retargeter::kkt(int s) const {
  const Set& set = sets_[static_cast<std::size_t>(s)];
  return set.nnls.kkt_residual(set.rhs, set.w);
}

void Retargeter::blend(const Eigen::Ref<const Eigen::VectorXd>& alpha, Eigen::Ref<Eigen::VectorXd> out) const {
  out.setZero();
  for (std::size_t j = 0; j < sets_.size(); ++j) {
    if (alpha[static_cast<Eigen::Index>(j)] == 0 || sets_[j].g.size() == 0) continue;
    out.noalias() += alpha[static_cast<Eigen::Index>(j)] * (sets_[j].g.transpose() * sets_[j].w);
  }
  clamp_to_rig(rig_, out);
}

void clamp_to_rig(const Rig& rig, Eigen::Ref<Eigen::VectorXd> values) {
  for (int c = 0; c < rig.size() && c < values.size(); ++c) {
    const Channel& ch = rig.channels()[static_cast<std::size_t>(c)];
    values[c] = std::clamp(values[c], static_cast<double>(ch.min), static_cast<double>(ch.max));
  }
}

}  // namespace moodflow::retarget
