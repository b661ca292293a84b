// expression_shader: the "expression shader" of paper §3.3 / Fig. 2. Per frame, factors y into e and c (as
// bilinear_factor does), replaces e by a named expression or a weighted mix of the training expressions
// (Eq. 7; weights outside [0, 1] extrapolate), re-synthesises y, maps the change back to shape (Eq. 1) and
// shape-free texture (Eq. 2), and renders the modified face into the frame: a piecewise-affine morph to the new
// shape plus the texture change, feathered at the face's boundary. Only the change the model predicts is applied
// (y + ŷ(e′, c) − ŷ(e, c)), so what the model does not capture of this frame is kept. Frames without a face pass
// through unchanged.
#include <fmt/format.h>

#include <sstream>

#include "bilinear/model/factorizer.hpp"
#include "bilinear/render/face_morph.hpp"
#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "tracking/face/performer.hpp"

namespace moodflow {

class ExpressionShader final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Replaces the expression of each frame's face (paper Eq. 7) and renders the modified face into the frame.";
  static constexpr In<VideoFrame> kFrames{"frames", "the video the face was tracked in"};
  static constexpr In<FaceObservation> kFace{"face", "face_tracker's observations (with a performer bundle)"};
  static constexpr Out<VideoFrame> kOut{"shaded", "the frames with the modified expression"};
  static constexpr Param<Path> kPerformer{"performer", "", "performer bundle with [face] and [bilinear] models (required)"};
  static constexpr Param<std::string> kExpression{"expression", "",
      "target: a training expression's name, or a weighted mix such as \"happy:0.5, neutral:0.5\" (required)"};
  static constexpr Param<double> kAmount{"amount", 1.0, Range{-1, 3},
      "how far from the frame's own expression toward the target (1: the target; > 1 extrapolates)"};
  static constexpr Param<double> kPrior{"prior", 1.0, Range{0, 1e6}, "temporal prior of the per-frame factoring"};
  MOODFLOW_NODE_SPEC(kFrames, kFace, kOut, kPerformer, kExpression, kAmount, kPrior);

  Status open(OpenContext& ctx) override {
    const std::string& b = ctx.param(kPerformer);
    if (b.empty()) return invalid_argument("expression_shader needs 'performer' (a trained bundle)");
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
    auto target = parse_mix(ctx.param(kExpression));
    if (!target) return target.status();
    target_ = std::move(*target);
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
    return Status::ok();
  }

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
    face::Points2 pts(kLandmarks, 2);
    for (int i = 0; i < kLandmarks; ++i) {
      pts(i, 0) = o->landmarks[static_cast<std::size_t>(2 * i)];
      pts(i, 1) = o->landmarks[static_cast<std::size_t>(2 * i + 1)];
    }
    for (int k = 0; k < model_->dims(); ++k) y_[k] = o->y[static_cast<std::size_t>(k)];
    if (Status st = factorizer_->solve(y_); !st.is_ok()) return invalid_argument(fmt::format("frame {}: {}", f->index, st.message()));
    const Eigen::VectorXd& e = factorizer_->result().e;
    const Eigen::VectorXd& c = factorizer_->result().c;
    const Eigen::VectorXd e_new = (1 - amount_) * e + amount_ * target_;
    model_->synthesize(e, c, y_cur_);
    model_->synthesize(e_new, c, y_new_);
    y_new_ = y_ + (y_new_ - y_cur_);
    face_->split(y_, bs_, bg_);
    face_->split(y_new_, bs_new_, bg_new_);
    // Shape: the aligned shape moved by the predicted change, back into the image.
    if (Status st = face_->configure(frame, pts, ws_, cfg_); !st.is_ok()) return st;
    const Eigen::VectorXd dx = face_->shape_pca().basis() * (bs_new_ - bs_);
    face::Points2 moved = ws_.aligned;
    for (int i = 0; i < kLandmarks; ++i) {
      moved(i, 0) += dx[2 * i];
      moved(i, 1) += dx[2 * i + 1];
    }
    const face::Similarity to_image = cfg_.to_model.inverse();
    const face::Points2 target_pts = to_image.apply(moved);
    // Texture: the predicted change of the normalised gray levels, in this frame's gray units.
    const Eigen::VectorXd dg = face_->texture_pca().basis() * (bg_new_ - bg_) * cfg_.gray.stddev;
    face_->warp().from_vector(dg, delta_);
    cv::Mat out;
    if (Status st = morph_->render(frame, pts, target_pts, to_image, delta_, out); !st.is_ok()) return st;
    auto w = pool_.acquire();
    *w = *f;
    assign(*w, out, f->format);
    ctx.emit(kOut, std::move(w));
    return Status::ok();
  }

 private:
  // "happy" or "happy:0.5, neutral:0.5" → Σ w_s e_s.
  Result<Eigen::VectorXd> parse_mix(const std::string& spec) const {
    if (spec.empty()) return invalid_argument("expression_shader needs 'expression' (a name or a mix like \"happy:0.5, neutral:0.5\")");
    Eigen::VectorXd e = Eigen::VectorXd::Zero(model_->expression_dims());
    std::stringstream ss(spec);
    std::string item;
    while (std::getline(ss, item, ',')) {
      const auto trim = [](std::string s) {
        s.erase(0, s.find_first_not_of(" \t"));
        s.erase(s.find_last_not_of(" \t") + 1);
        return s;
      };
      std::string name = trim(item);
      double weight = 1.0;
      if (const auto colon = name.find(':'); colon != std::string::npos) {
        try {
          weight = std::stod(name.substr(colon + 1));
        } catch (const std::exception&) {
          return invalid_argument(fmt::format("expression '{}': '{}' is not a number", spec, name.substr(colon + 1)));
        }
        name = trim(name.substr(0, colon));
      }
      const int s = model_->expression_index(name);
      if (s < 0) {
        return invalid_argument(fmt::format("expression '{}': the performer has no expression '{}' (it has: {})", spec, name,
                                            fmt::join(model_->expressions(), ", ")));
      }
      e += weight * model_->expression_vectors().col(s);
    }
    return e;
  }

  std::unique_ptr<face::PerformerModel> face_;
  std::unique_ptr<bilinear::BilinearModel> model_;
  std::unique_ptr<bilinear::Factorizer> factorizer_;
  std::unique_ptr<shader::FaceMorph> morph_;
  Eigen::VectorXd target_;
  double amount_ = 1;
  Eigen::VectorXd y_, y_cur_, y_new_, bs_, bs_new_, bg_, bg_new_;
  face::PerformerModel::Workspace ws_;
  face::FaceConfiguration cfg_;
  cv::Mat delta_;
  PacketPool<VideoFrame> pool_;
};

MOODFLOW_REGISTER_NODE(expression_shader, ExpressionShader);

}  // namespace moodflow
