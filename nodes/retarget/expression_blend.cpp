// expression_blend: the rig's channel values per frame (paper Eq. 9), H(t) = Σ_j α_j(t) Σ_i w_i^(j)(t) G_i^(j):
// the keyshape weights of each expression mapped through that expression's keymorphs and mixed by α — from the
// factoring (default), a fixed expression or mix (`expression`), or a schedule over media time (`schedule`,
// linear between its entries) — then clamped to the rig's ranges and optionally smoothed (one-pole low-pass with
// time constant `smooth_ms`: a step reaches 63% after smooth_ms, the lag of a ramp is smooth_ms).
// A frame without a face repeats the last values with valid = false. Allocates nothing per frame once warm.
#include <fmt/format.h>

#include <cmath>
#include <sstream>

#include "moodflow/registry.hpp"
#include "moodflow/types/rig.hpp"
#include "retarget/model/rig_gltf.hpp"
#include "bilinear/model/bilinear.hpp"
#include "retarget/model/keyshapes.hpp"
#include "retarget/model/retargeter.hpp"

namespace moodflow {
namespace {

class ExpressionBlend final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Rig channel values per frame (paper Eq. 9): keyshape weights through the keymorphs, mixed by alpha.";
  static constexpr In<KeyshapeWeights> kWeights{"weights", "nnls_retarget's keyshape weights"};
  static constexpr Out<RigFrame> kRig{"channels", "named rig channel values per frame"};
  static constexpr Param<Path> kPerformer{"performer", Required{}, "performer bundle with keyshapes and keymorphs"};
  static constexpr Param<std::string> kRigName{"rig", "arkit", "\"arkit\" (the 52 ARKit blendshapes) or a .gltf/.glb/.vrm file whose morph targets are the channels"};
  static constexpr Param<std::string> kExpression{"expression", "", "fixed alpha: a name or a mix \"happy:0.5, neutral:0.5\" (\"\": alpha from the factoring)"};
  static constexpr Param<std::string> kSchedule{"schedule", "", "alpha over media time: \"0: neutral; 2.5: happy; 4: happy:0.5, angry:0.5\" (linear between entries)"};
  static constexpr Param<double> kSmooth{"smooth_ms", 0.0, Range{0, 10000}, "one-pole smoothing time constant of the output (0: off); the lag it adds"};
  MOODFLOW_NODE_SPEC(kWeights, kRig, kPerformer, kRigName, kExpression, kSchedule, kSmooth);

  Status open(OpenContext& ctx) override {
    const std::string& b = ctx.param(kPerformer);
    const std::string& rig = ctx.param(kRigName);
    auto r = retarget::load_rig(rig);
    if (!r) return r.status();
    rig_ = std::move(*r);
    auto ks = retarget::load_keyshapes(b);
    if (!ks) return ks.status();
    sets_ = std::move(*ks);
    auto km = retarget::load_keymorphs(b, sets_, rig_);
    if (!km) return km.status();
    morphs_ = std::move(*km);
    for (const auto& s : sets_) names_in_order_.push_back(s.expression);
    if (auto st = parse_alpha(ctx.param(kExpression), fixed_); !st.is_ok()) return st;
    has_fixed_ = !ctx.param(kExpression).empty();
    if (const std::string& sched = ctx.param(kSchedule); !sched.empty()) {
      std::stringstream ss(sched);
      std::string item;
      while (std::getline(ss, item, ';')) {
        const auto colon = item.find(':');
        if (colon == std::string::npos) return invalid_argument("schedule entry '" + item + "': expected \"TIME: EXPRESSION\"");
        Eigen::VectorXd a;
        if (auto st = parse_alpha(item.substr(colon + 1), a); !st.is_ok()) return st;
        double t = 0;
        try {
          t = std::stod(item.substr(0, colon));
        } catch (const std::exception&) {
          return invalid_argument("schedule entry '" + item + "': the time is not a number");
        }
        if (!schedule_.empty() && t <= schedule_.back().first) return invalid_argument("schedule times must increase");
        schedule_.emplace_back(t, a);
      }
    }
    smooth_s_ = ctx.param(kSmooth) / 1000.0;
    names_ = std::make_shared<const std::vector<std::string>>([&] {
      std::vector<std::string> n;
      for (const auto& c : rig_.channels()) n.push_back(c.name);
      return n;
    }());
    out_ = Eigen::VectorXd::Zero(rig_.size());
    state_ = out_;
    alpha_ = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(sets_.size()));
    return Status::ok();
  }

  // A new pass: no smoothing from (or holding of) the last pass's final frame.
  void restart() override {
    have_last_ = false;
    state_.setZero();
  }

  Status process(ProcessContext& ctx) override {
    const KeyshapeWeights* w = ctx.get(kWeights);
    if (w == nullptr) return Status::ok();
    auto o = pool_.acquire();
    o->names = names_;
    o->frame_index = w->frame_index;
    o->valid = w->valid;
    if (w->valid) {
      if (w->weights.size() != sets_.size()) {
        return invalid_argument(fmt::format("frame {}: weights for {} expressions, the bundle has {}", w->frame_index, w->weights.size(), sets_.size()));
      }
      const double t = ts::to_seconds(ctx.timestamp());
      if (!schedule_.empty()) {
        scheduled(t);
      } else if (has_fixed_) {
        alpha_ = fixed_;
      } else {
        for (std::size_t j = 0; j < sets_.size(); ++j) alpha_[static_cast<Eigen::Index>(j)] = j < w->alpha.size() ? w->alpha[j] : 0.0f;
      }
      out_.setZero();
      for (std::size_t j = 0; j < sets_.size(); ++j) {
        const double a = alpha_[static_cast<Eigen::Index>(j)];
        if (a == 0) continue;
        const auto& ws = w->weights[j];
        if (static_cast<Eigen::Index>(ws.size()) != morphs_[j].values.rows()) {
          return invalid_argument(fmt::format("frame {}: {} weights for '{}', the bundle has {} keyshapes", w->frame_index, ws.size(), sets_[j].expression, morphs_[j].values.rows()));
        }
        for (std::size_t i = 0; i < ws.size(); ++i) out_ += (a * ws[i]) * morphs_[j].values.row(static_cast<Eigen::Index>(i)).transpose();
      }
      retarget::clamp_to_rig(rig_, out_);
      if (smooth_s_ > 0 && have_last_) {
        const double k = 1.0 - std::exp(-(t - last_t_) / smooth_s_);
        state_ += std::clamp(k, 0.0, 1.0) * (out_ - state_);
      } else {
        state_ = out_;
      }
      last_t_ = t;
      have_last_ = true;
    }
    o->values.resize(static_cast<std::size_t>(rig_.size()));
    for (int c = 0; c < rig_.size(); ++c) o->values[static_cast<std::size_t>(c)] = static_cast<float>(state_[c]);
    ctx.emit(kRig, std::move(o));
    return Status::ok();
  }

 private:
  Status parse_alpha(const std::string& spec, Eigen::VectorXd& a) const {
    auto mix = bilinear::expression_mix(spec, names_in_order_);
    if (!mix) return mix.status();
    a = std::move(*mix);
    return Status::ok();
  }

  void scheduled(double t) {
    if (t <= schedule_.front().first) {
      alpha_ = schedule_.front().second;
      return;
    }
    for (std::size_t i = 1; i < schedule_.size(); ++i) {
      if (t <= schedule_[i].first) {
        const double u = (t - schedule_[i - 1].first) / (schedule_[i].first - schedule_[i - 1].first);
        alpha_ = (1 - u) * schedule_[i - 1].second + u * schedule_[i].second;
        return;
      }
    }
    alpha_ = schedule_.back().second;
  }

  Rig rig_;
  std::vector<retarget::KeyshapeSet> sets_;
  std::vector<retarget::KeymorphSet> morphs_;
  std::vector<std::string> names_in_order_;
  Eigen::VectorXd fixed_, alpha_, out_, state_;
  bool has_fixed_ = false;
  std::vector<std::pair<double, Eigen::VectorXd>> schedule_;
  double smooth_s_ = 0, last_t_ = 0;
  bool have_last_ = false;
  std::shared_ptr<const std::vector<std::string>> names_;
  PacketPool<RigFrame> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(expression_blend, ExpressionBlend);

}  // namespace moodflow
