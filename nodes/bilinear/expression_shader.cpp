// expression_shader: the "expression shader" of paper §3.3 / Fig. 2. Per frame, factors y into e and c (as
// bilinear_factor does), replaces e by a named expression or a weighted mix of the training expressions
// (Eq. 7; weights outside [0, 1] extrapolate), re-synthesises y, maps the change back to shape (Eq. 1) and
// shape-free texture (Eq. 2), and renders the modified face into the frame: a piecewise-affine morph to the new
// shape plus the texture change, feathered at the face's boundary. Only the change the model predicts is applied
// (y + ŷ(e′, c) − ŷ(e, c)), so what the model does not capture of this frame is kept. Frames without a face pass
// through unchanged.
#include <fmt/format.h>


#include "bilinear/model/factorizer.hpp"
#include "bilinear/render/face_morph.hpp"
#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "tracking/model/performer.hpp"

namespace moodflow {
namespace {

class ExpressionShader final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Replaces the expression of each frame's face (paper Eq. 7) and renders the modified face into the frame.";
  static constexpr In<VideoFrame> kFrames{"frames", "the video the face was tracked in"};
  static constexpr In<FaceObservation> kFace{"face", "face_tracker's observations (with a performer bundle)"};
  static constexpr Out<VideoFrame> kOut{"shaded", "the frames with the modified expression"};
  static constexpr Param<Path> kPerformer{"performer", Required{}, "performer bundle with [face] and [bilinear] models"};
  static constexpr Param<std::string> kExpression{"expression", "",
      "target: a training expression's name, or a weighted mix such as \"happy:0.5, neutral:0.5\" (required)"};
  static constexpr Param<double> kAmount{"amount", 1.0, Range{-1, 3},
      "how far from the frame's own expression toward the target (1: the target; > 1 extrapolates)"};
  static constexpr Param<double> kPrior{"prior", 1.0, Range{0, 1e6}, "temporal prior of the per-frame factoring"};
  MOODFLOW_NODE_SPEC(kFrames, kFace, kOut, kPerformer, kExpression, kAmount, kPrior);

  Status open(OpenContext& ctx) override {
    const std::string& b = ctx.param(kPerformer);
    auto face = face::PerformerModel::load(b);
    if (!face) return face.status();
    auto bil = bilinear::BilinearModel::load(b);
    if (!bil) return bil.status();
    face_ = std::make_unique<face::PerformerModel>(std::move(*face));
    model_ = std::make_unique<bilinear::BilinearModel>(std::move(*bil));
    if (model_->dims() != face_->y_dims()) {
      return invalid_argument(fmt::format("performer bundle '{}': the bilinear model has {} dims, the face model's y {}",
                                          b, model_->dims(), face_->y_dims()));
    }
    if (ctx.param(kExpression).empty()) {
      return invalid_argument("expression_shader needs 'expression' (a name or a mix like \"happy:0.5, neutral:0.5\")");
    }
    auto mix = bilinear::expression_mix(ctx.param(kExpression), model_->expressions());
    if (!mix) return mix.status();
    target_ = model_->expression_vectors() * *mix;  // Σ w_s e_s
    amount_ = ctx.param(kAmount);
    bilinear::FactorOptions o;
    o.prior = ctx.param(kPrior);
    factorizer_ = std::make_unique<bilinear::Factorizer>(*model_, o);
    morph_ = std::make_unique<shader::FaceMorph>(*face_);
    const int k = model_->dims();
    y_.resize(k);
    y_cur_.resize(k);
    y_new_.resize(k);
    bs_.resize(face_->shape_components());
    bs_new_.resize(face_->shape_components());
    bg_.resize(face_->texture_components());
    bg_new_.resize(face_->texture_components());
    pts_.resize(kLandmarks, 2);
    moved_.resize(kLandmarks, 2);
    target_pts_.resize(kLandmarks, 2);
    dx_.resize(face_->shape_pca().dims());
    dg_.resize(face_->texture_pca().dims());
    return Status::ok();
  }

  void restart() override { factorizer_->reset(); }  // a new pass over the media: a cold start

  Status process(ProcessContext& ctx) override {
    const VideoFrame* f = ctx.get(kFrames);
    const FaceObservation* o = ctx.get(kFace);
    if (f == nullptr) return Status::ok();
    if (o == nullptr || !o->success || o->y.empty()) {
      factorizer_->reset();
      ctx.forward(kOut, *ctx.packet(kFrames));
      return Status::ok();
    }
    if (static_cast<int>(o->y.size()) != model_->dims()) {
      return invalid_argument(fmt::format("frame {}: y has {} dims, the bundle's model {}", f->index, o->y.size(), model_->dims()));
    }
    const cv::Mat frame = as_mat(*f);
    for (int i = 0; i < kLandmarks; ++i) {
      pts_(i, 0) = o->landmarks[static_cast<std::size_t>(2 * i)];
      pts_(i, 1) = o->landmarks[static_cast<std::size_t>(2 * i + 1)];
    }
    for (int k = 0; k < model_->dims(); ++k) y_[k] = o->y[static_cast<std::size_t>(k)];
    if (Status st = factorizer_->solve(y_); !st.is_ok()) return invalid_argument(fmt::format("frame {}: {}", f->index, st.message()));
    const Eigen::VectorXd& e = factorizer_->result().e;
    const Eigen::VectorXd& c = factorizer_->result().c;
    e_new_ = (1 - amount_) * e + amount_ * target_;
    model_->synthesize(e, c, y_cur_);
    model_->synthesize(e_new_, c, y_new_);
    y_new_ += y_ - y_cur_;
    face_->split(y_, bs_, bg_);
    face_->split(y_new_, bs_new_, bg_new_);
    // Shape: the aligned shape moved by the predicted change, back into the image.
    if (Status st = face_->configure(frame, pts_, ws_, cfg_); !st.is_ok()) return st;
    bs_new_ -= bs_;
    dx_.noalias() = face_->shape_pca().basis() * bs_new_;
    for (int i = 0; i < kLandmarks; ++i) {
      moved_(i, 0) = ws_.aligned(i, 0) + dx_[2 * i];
      moved_(i, 1) = ws_.aligned(i, 1) + dx_[2 * i + 1];
    }
    const face::Similarity to_image = cfg_.to_model.inverse();
    to_image.apply(moved_, target_pts_);
    // Texture: the predicted change of the normalised gray levels, in this frame's gray units.
    bg_new_ -= bg_;
    dg_.noalias() = face_->texture_pca().basis() * bg_new_;
    dg_ *= cfg_.gray.stddev;
    face_->warp().from_vector(dg_, delta_);
    if (Status st = morph_->render(frame, pts_, target_pts_, to_image, delta_, out_); !st.is_ok()) return st;
    auto w = pool_.acquire();
    w->index = f->index;
    w->capture_ns = f->capture_ns;
    w->dropped_before = f->dropped_before;
    assign(*w, out_, f->format);
    ctx.emit(kOut, std::move(w));
    return Status::ok();
  }

 private:
  std::unique_ptr<face::PerformerModel> face_;
  std::unique_ptr<bilinear::BilinearModel> model_;
  std::unique_ptr<bilinear::Factorizer> factorizer_;
  std::unique_ptr<shader::FaceMorph> morph_;
  Eigen::VectorXd target_;
  double amount_ = 1;
  Eigen::VectorXd y_, y_cur_, y_new_, bs_, bs_new_, bg_, bg_new_, e_new_, dx_, dg_;
  face::Points2 pts_, moved_, target_pts_;
  cv::Mat out_;
  face::PerformerModel::Workspace ws_;
  face::FaceConfiguration cfg_;
  cv::Mat delta_;
  PacketPool<VideoFrame> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(expression_shader, ExpressionShader);

}  // namespace moodflow
