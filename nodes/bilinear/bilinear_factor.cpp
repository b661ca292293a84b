// bilinear_factor: per frame, the performer's facial configuration y (from face_tracker with a performer bundle)
// factored into expression e and content c by the bilinear model (paper §3.3, Eq. 5–6), warm-started from the
// previous frame, with an optional temporal prior against jitter; α = e's weights over the training expressions.
// A frame without a face emits valid = false and the next face starts from the mean content again.
// Allocates nothing per frame once warm (the packet pool's vectors keep their capacity).
#include <fmt/format.h>

#include "bilinear/model/factorizer.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"

namespace moodflow {
namespace {

class BilinearFactor final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Factors each frame's y into expression e and content c (bilinear model, paper Eq. 5-6); alpha over the "
      "training expressions.";
  static constexpr In<FaceObservation> kFace{"face", "face observations with y (face_tracker with a performer)"};
  static constexpr Out<ExpressionEstimate> kExpr{"expression", "e, c, alpha, label and confidence per frame"};
  static constexpr Param<Path> kPerformer{"performer", Required{}, "performer bundle with a [bilinear] model"};
  static constexpr Param<double> kPrior{"prior", 1.0, Range{0, 1e6},
                                        "temporal prior strength toward the previous frame's e and c (0: off)"};
  static constexpr Param<double> kTol{"tolerance", 1e-6, Range{0, 1}, "relative change of the fit that ends the iterations"};
  static constexpr Param<std::int64_t> kIter{"max_iterations", 30, Range{1, 10000}, "iteration cap per frame"};
  MOODFLOW_NODE_SPEC(kFace, kExpr, kPerformer, kPrior, kTol, kIter);

  Status open(OpenContext& ctx) override {
    const std::string& b = ctx.param(kPerformer);
    auto m = bilinear::BilinearModel::load(b);
    if (!m) return m.status();
    model_ = std::make_unique<bilinear::BilinearModel>(std::move(*m));
    bilinear::FactorOptions o;
    o.prior = ctx.param(kPrior);
    o.tolerance = ctx.param(kTol);
    o.max_iterations = static_cast<int>(ctx.param(kIter));
    factorizer_ = std::make_unique<bilinear::Factorizer>(*model_, o);
    names_ = std::make_shared<const std::vector<std::string>>(model_->expressions());
    y_.resize(model_->dims());
    return Status::ok();
  }

  void restart() override { factorizer_->reset(); }  // a new pass: a cold start, as on the first frame

  Status process(ProcessContext& ctx) override {
    const FaceObservation* f = ctx.get(kFace);
    if (f == nullptr) return Status::ok();
    auto w = pool_.acquire();
    w->frame_index = f->frame_index;
    w->names = names_;
    w->e.clear();
    w->c.clear();
    w->alpha.clear();
    w->valid = false;
    w->label = -1;
    w->confidence = 0;
    w->residual = 0;
    w->iterations = 0;
    if (f->success && !f->y.empty()) {
      if (static_cast<int>(f->y.size()) != model_->dims()) {
        return invalid_argument(fmt::format("frame {}: y has {} dims, the bilinear model {} (a different performer bundle?)",
                                            f->frame_index, f->y.size(), model_->dims()));
      }
      for (int k = 0; k < model_->dims(); ++k) y_[k] = f->y[static_cast<std::size_t>(k)];
      if (Status st = factorizer_->solve(y_); !st.is_ok()) {
        return invalid_argument(fmt::format("frame {}: {}", f->frame_index, st.message()));
      }
      const auto& r = factorizer_->result();
      w->valid = true;
      w->e.assign(r.e.data(), r.e.data() + r.e.size());
      w->c.assign(r.c.data(), r.c.data() + r.c.size());
      w->alpha.assign(r.alpha.data(), r.alpha.data() + r.alpha.size());
      w->label = r.label;
      w->confidence = static_cast<float>(r.confidence);
      w->residual = static_cast<float>(r.relative_residual);
      w->iterations = r.iterations;
    } else {
      factorizer_->reset();
    }
    ctx.emit(kExpr, std::move(w));
    return Status::ok();
  }

 private:
  std::unique_ptr<bilinear::BilinearModel> model_;
  std::unique_ptr<bilinear::Factorizer> factorizer_;
  std::shared_ptr<const std::vector<std::string>> names_;
  Eigen::VectorXd y_;
  PacketPool<ExpressionEstimate> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(bilinear_factor, BilinearFactor);

}  // namespace moodflow
