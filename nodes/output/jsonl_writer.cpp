// jsonl_writer: one JSON object per line per face observation (JSON Lines), with what csv_writer writes: frame,
// timestamp, confidence, success, pose, the 68 landmarks and the pupils, then — for each optional input connected — the
// expression estimate (label, confidence, α by name, e), the rig channels by name and the synthesised head pose.
// Other streams are joined to each face frame by nearest timestamp. A missing or non-finite value is null. Lines are
// flushed every 30 frames and at close, so the file is valid line by line up to the last processed frame.
#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "moodflow/registry.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "common/binary_file.hpp"

namespace moodflow {
namespace {

class JsonlWriter final : public Node {
 public:
  static constexpr std::string_view kDoc = "One JSON object per line per frame: landmarks and pose, then expression, rig channels, head motion.";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<FaceObservation> kFace{"face", "face_tracker's observations (one line each)"};
  static constexpr In<ExpressionEstimate> kExpr{"expression", "bilinear_factor's estimates", PortFlags::kOptional};
  static constexpr In<RigFrame> kRig{"channels", "expression_blend's rig channels", PortFlags::kOptional};
  static constexpr In<HeadPose> kHead{"head", "head_motion's synthesised pose", PortFlags::kOptional};
  static constexpr Param<Path> kPath{"path", Required{}, "output .jsonl file (replaced)"};
  MOODFLOW_NODE_SPEC(kFace, kExpr, kRig, kHead, kPath);

  Status open(OpenContext& ctx) override {
    path_ = ctx.param(kPath);
    if (Status s = create_parent_folders(path_); !s.is_ok()) return s;
    f_ = std::fopen(path_.c_str(), "w");
    if (f_ == nullptr) return io_error(fmt::format("{}: cannot write", path_));
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const FaceObservation* o = ctx.get(kFace);
    if (o == nullptr) return Status::ok();
    using nlohmann::json;
    json j;
    j["frame"] = o->frame_index;
    j["timestamp"] = ts::to_seconds(ctx.timestamp());
    j["confidence"] = num(o->confidence);
    j["success"] = o->success;
    const HeadPose& p = o->pose;
    const bool pose = o->success && p.valid;
    j["pose"] = {{"Tx", num(p.tx, pose)}, {"Ty", num(p.ty, pose)}, {"Tz", num(p.tz, pose)},
                 {"pitch_deg", num(p.pitch_deg, pose)}, {"yaw_deg", num(p.yaw_deg, pose)}, {"roll_deg", num(p.roll_deg, pose)}};
    json lm = json::array();
    for (int i = 0; i < kLandmarks; ++i)
      lm.push_back({num(o->landmarks[static_cast<std::size_t>(2 * i)], o->success), num(o->landmarks[static_cast<std::size_t>(2 * i + 1)], o->success)});
    j["landmarks"] = std::move(lm);
    // The pupils (the subject's left eye, then the right): [x, y], or null for a closed eye.
    auto pupil = [&](int e) {
      const float x = o->pupils[static_cast<std::size_t>(2 * e)], y = o->pupils[static_cast<std::size_t>(2 * e + 1)];
      return o->success && std::isfinite(x) && std::isfinite(y) ? json::array({x, y}) : json();
    };
    j["pupils"] = {{"left", pupil(0)}, {"right", pupil(1)}};
    if (const ExpressionEstimate* e = ctx.get(kExpr); e != nullptr && e->valid && e->names) {
      json a = json::object();
      for (std::size_t i = 0; i < e->alpha.size() && i < e->names->size(); ++i) a[(*e->names)[i]] = num(e->alpha[i]);
      json ev = json::array();
      for (float v : e->e) ev.push_back(num(v));
      j["expression"] = {{"label", e->label >= 0 && static_cast<std::size_t>(e->label) < e->names->size() ? json((*e->names)[static_cast<std::size_t>(e->label)]) : json()},
                         {"confidence", num(e->confidence)}, {"alpha", std::move(a)}, {"e", std::move(ev)}};
    } else if (ctx.packet(kExpr) != nullptr) {
      j["expression"] = nullptr;
    }
    if (const RigFrame* r = ctx.get(kRig); r != nullptr && r->names) {
      json c = json::object();
      for (std::size_t i = 0; i < r->values.size() && i < r->names->size(); ++i) c[(*r->names)[i]] = num(r->values[i], r->valid);
      j["channels"] = std::move(c);
    }
    if (const HeadPose* h = ctx.get(kHead); h != nullptr) {
      j["head"] = {{"pitch_deg", num(h->pitch_deg, h->valid)}, {"yaw_deg", num(h->yaw_deg, h->valid)}, {"roll_deg", num(h->roll_deg, h->valid)},
                   {"tx", num(h->tx, h->valid)}, {"ty", num(h->ty, h->valid)}, {"tz", num(h->tz, h->valid)}};
    }
    const std::string line = j.dump() + "\n";
    std::fputs(line.c_str(), f_);
    if (++since_flush_ >= 30) {
      since_flush_ = 0;
      if (std::fflush(f_) != 0) return io_error(fmt::format("{}: write failed (disk full?)", path_));
    }
    return Status::ok();
  }

  Status close() override {
    if (f_ == nullptr) return Status::ok();
    const bool bad = std::fflush(f_) != 0 || std::ferror(f_) != 0;
    std::fclose(f_);
    f_ = nullptr;
    return bad ? io_error(fmt::format("{}: write failed (disk full?)", path_)) : Status::ok();
  }

 private:
  static nlohmann::json num(double v, bool ok = true) { return ok && std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

  std::string path_;
  std::FILE* f_ = nullptr;
  int since_flush_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(jsonl_writer, JsonlWriter);

}  // namespace moodflow
