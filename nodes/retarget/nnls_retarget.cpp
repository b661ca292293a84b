// nnls_retarget: per frame, for each of the performer's expressions, the shape the bilinear model synthesises
// with this frame's content (paper §4.2) decomposed onto that expression's keyshapes by NNLS (Eq. 8), warm-started
// from the previous frame. Allocates nothing per frame once warm.
#include <fmt/format.h>

#include "moodflow/registry.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/rig.hpp"
#include "retarget/model/retargeter.hpp"

namespace moodflow {
namespace {

class NnlsRetarget final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Keyshape weights per expression (paper Eq. 8): NNLS of the shape the bilinear model synthesises for each "
      "expression with this frame's content.";
  static constexpr In<ExpressionEstimate> kExpr{"expression", "bilinear_factor's estimates (c and alpha)"};
  static constexpr Out<KeyshapeWeights> kWeights{"weights", "keyshape weights per expression, with alpha"};
  static constexpr Param<Path> kPerformer{"performer", Required{}, "performer bundle with face, bilinear, keyshapes and keymorphs"};
  MOODFLOW_NODE_SPEC(kExpr, kWeights, kPerformer);

  Status open(OpenContext& ctx) override {
    const std::string& b = ctx.param(kPerformer);
    auto face = face::PerformerModel::load(b);
    if (!face) return face.status();
    auto model = bilinear::BilinearModel::load(b);
    if (!model) return model.status();
    auto ks = retarget::load_keyshapes(b);
    if (!ks) return ks.status();
    face_ = std::make_unique<face::PerformerModel>(std::move(*face));
    model_ = std::make_unique<bilinear::BilinearModel>(std::move(*model));
    // Weights only: the keymorphs are expression_blend's business.
    auto r = retarget::Retargeter::create(*face_, *model_, *ks, {}, Rig());
    if (!r) return r.status();
    retarget_ = std::move(*r);
    names_ = std::make_shared<const std::vector<std::string>>(model_->expressions());
    c_.resize(model_->content_dims());
    return Status::ok();
  }

  void restart() override { retarget_->reset(); }  // a new pass: cold NNLS solves, as on the first frame

  Status process(ProcessContext& ctx) override {
    const ExpressionEstimate* e = ctx.get(kExpr);
    if (e == nullptr) return Status::ok();
    auto w = pool_.acquire();
    w->frame_index = e->frame_index;
    w->expressions = names_;
    w->valid = e->valid;
    w->alpha = e->alpha;
    w->weights.resize(static_cast<std::size_t>(retarget_->expressions()));
    if (e->valid) {
      if (static_cast<int>(e->c.size()) != model_->content_dims()) {
        return invalid_argument(fmt::format("frame {}: c has {} dims, the bundle's model {}", e->frame_index, e->c.size(), model_->content_dims()));
      }
      for (int j = 0; j < model_->content_dims(); ++j) c_[j] = e->c[static_cast<std::size_t>(j)];
      if (Status st = retarget_->solve(c_); !st.is_ok()) return st;
      for (int s = 0; s < retarget_->expressions(); ++s) {
        const Eigen::VectorXd& ws = retarget_->weights(s);
        w->weights[static_cast<std::size_t>(s)].assign(ws.data(), ws.data() + ws.size());
      }
    } else {
      for (auto& v : w->weights) v.clear();
    }
    ctx.emit(kWeights, std::move(w));
    return Status::ok();
  }

 private:
  std::unique_ptr<face::PerformerModel> face_;
  std::unique_ptr<bilinear::BilinearModel> model_;
  std::unique_ptr<retarget::Retargeter> retarget_;
  std::shared_ptr<const std::vector<std::string>> names_;
  Eigen::VectorXd c_;
  PacketPool<KeyshapeWeights> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(nnls_retarget, NnlsRetarget);

}  // namespace moodflow
