// csv_writer: one row per face observation in the style of OpenFace's output (frame, timestamp, confidence,
// success, head pose, the 68 landmarks, the pupils' centres), then — for each optional input connected — the expression estimate (label,
// confidence, α per expression, e), the rig channels by name, and the synthesised head pose. Other streams are
// joined to each face frame by nearest timestamp. The header is written once every connected stream has shown its
// names (the expression's with its first valid estimate, which also gives e's size; or after 300 rows); rows are
// flushed every 30 rows and at close, so the file is valid up to the last processed frame after an error or Ctrl-C. Missing values are empty fields; a non-finite value is never written.
#include <fmt/format.h>

#include <cmath>
#include <cstdio>
#include <deque>

#include "moodflow/registry.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "common/binary_file.hpp"

namespace moodflow {
namespace {

class CsvWriter final : public Node {
 public:
  static constexpr std::string_view kDoc = "One CSV row per frame, OpenFace style: landmarks and pose, then expression, rig channels, head motion.";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<FaceObservation> kFace{"face", "face_tracker's observations (one row each)"};
  static constexpr In<ExpressionEstimate> kExpr{"expression", "bilinear_factor's estimates", PortFlags::kOptional};
  static constexpr In<RigFrame> kRig{"channels", "expression_blend's rig channels", PortFlags::kOptional};
  static constexpr In<HeadPose> kHead{"head", "head_motion's synthesised pose", PortFlags::kOptional};
  static constexpr Param<Path> kPath{"path", Required{}, "output CSV file (replaced)"};
  MOODFLOW_NODE_SPEC(kFace, kExpr, kRig, kHead, kPath);

  Status open(OpenContext& ctx) override {
    path_ = ctx.param(kPath);
    if (Status s = create_parent_folders(path_); !s.is_ok()) return s;
    f_ = std::fopen(path_.c_str(), "w");
    if (f_ == nullptr) return io_error(fmt::format("{}: cannot write", path_));
    want_expr_ = ctx.connected(kExpr);
    want_rig_ = ctx.connected(kRig);
    want_head_ = ctx.connected(kHead);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const FaceObservation* o = ctx.get(kFace);
    if (o == nullptr) return Status::ok();
    const ExpressionEstimate* e = ctx.get(kExpr);
    const RigFrame* r = ctx.get(kRig);
    const HeadPose* h = ctx.get(kHead);
    // The expression columns come from the first valid estimate (an invalid one, e.g. no face yet, has no e).
    if (e != nullptr && e->valid && e->names && expr_names_.empty()) {
      expr_names_ = *e->names;
      e_dims_ = e->e.size();
    }
    if (r != nullptr && r->names && rig_names_.empty()) rig_names_ = *r->names;
    std::string row = fmt::format("{},{:.6f},{:.3f},{}", o->frame_index, ts::to_seconds(ctx.timestamp()), o->confidence, o->success ? 1 : 0);
    const HeadPose& p = o->pose;
    for (double v : {p.tx, p.ty, p.tz, p.pitch_deg, p.yaw_deg, p.roll_deg}) row += "," + num(o->success && p.valid, v);
    for (int i = 0; i < kLandmarks; ++i) row += "," + num(o->success, o->landmarks[static_cast<std::size_t>(2 * i)]);
    for (int i = 0; i < kLandmarks; ++i) row += "," + num(o->success, o->landmarks[static_cast<std::size_t>(2 * i + 1)]);
    for (float v : o->pupils) row += "," + num(o->success, v);  // empty for a closed eye (NaN)
    pending_.push_back({std::move(row), e ? *e : ExpressionEstimate{}, r ? *r : RigFrame{}, h ? *h : HeadPose{}, e != nullptr, r != nullptr, h != nullptr});
    const bool names_known = (!want_expr_ || !expr_names_.empty()) && (!want_rig_ || !rig_names_.empty());
    if (!header_written_ && (names_known || pending_.size() >= 300)) write_header();
    if (header_written_) {
      while (!pending_.empty()) write_row(pending_.front()), pending_.pop_front();
      if (++since_flush_ >= 30) {
        since_flush_ = 0;
        if (std::fflush(f_) != 0) return io_error(fmt::format("{}: write failed (disk full?)", path_));
      }
    }
    return Status::ok();
  }

  Status close() override {
    if (f_ == nullptr) return Status::ok();
    if (!header_written_) write_header();
    while (!pending_.empty()) write_row(pending_.front()), pending_.pop_front();
    const bool bad = std::fflush(f_) != 0 || std::ferror(f_) != 0;
    std::fclose(f_);
    f_ = nullptr;
    return bad ? io_error(fmt::format("{}: write failed (disk full?)", path_)) : Status::ok();
  }

 private:
  struct Pending {
    std::string base;
    ExpressionEstimate e;
    RigFrame r;
    HeadPose h;
    bool has_e, has_r, has_h;
  };

  static std::string num(bool ok, double v) { return ok && std::isfinite(v) ? fmt::format("{:.4f}", v) : std::string(); }

  void write_header() {
    std::string hdr = "frame,timestamp,confidence,success,pose_Tx,pose_Ty,pose_Tz,pose_pitch_deg,pose_yaw_deg,pose_roll_deg";
    for (int i = 0; i < kLandmarks; ++i) hdr += fmt::format(",x_{}", i);
    for (int i = 0; i < kLandmarks; ++i) hdr += fmt::format(",y_{}", i);
    hdr += ",pupil_left_x,pupil_left_y,pupil_right_x,pupil_right_y";
    if (want_expr_) {
      hdr += ",expression,expression_confidence";
      for (const auto& n : expr_names_) hdr += ",alpha_" + n;
      for (std::size_t i = 0; i < e_dims_; ++i) hdr += fmt::format(",e_{}", i);
    }
    if (want_rig_)
      for (const auto& n : rig_names_) hdr += "," + n;
    if (want_head_) hdr += ",head_pitch_deg,head_yaw_deg,head_roll_deg,head_tx,head_ty,head_tz";
    std::fputs((hdr + "\n").c_str(), f_);
    header_written_ = true;
  }

  void write_row(const Pending& p) {
    std::string row = p.base;
    if (want_expr_) {
      const bool ok = p.has_e && p.e.valid;
      row += "," + (ok && p.e.label >= 0 && static_cast<std::size_t>(p.e.label) < expr_names_.size() ? expr_names_[static_cast<std::size_t>(p.e.label)] : std::string());
      row += "," + num(ok, p.e.confidence);
      for (std::size_t i = 0; i < expr_names_.size(); ++i) row += "," + num(ok && i < p.e.alpha.size(), ok && i < p.e.alpha.size() ? p.e.alpha[i] : 0.0);
      for (std::size_t i = 0; i < e_dims_; ++i) row += "," + num(ok && i < p.e.e.size(), ok && i < p.e.e.size() ? p.e.e[i] : 0.0);
    }
    if (want_rig_)
      for (std::size_t i = 0; i < rig_names_.size(); ++i) row += "," + num(p.has_r && p.r.valid && i < p.r.values.size(), i < p.r.values.size() ? p.r.values[i] : 0.0);
    if (want_head_) {
      for (double v : {p.h.pitch_deg, p.h.yaw_deg, p.h.roll_deg, p.h.tx, p.h.ty, p.h.tz}) row += "," + num(p.has_h && p.h.valid, v);
    }
    std::fputs((row + "\n").c_str(), f_);
  }

  std::string path_;
  std::FILE* f_ = nullptr;
  bool want_expr_ = false, want_rig_ = false, want_head_ = false, header_written_ = false;
  std::vector<std::string> expr_names_, rig_names_;
  std::size_t e_dims_ = 0;
  std::deque<Pending> pending_;
  int since_flush_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(csv_writer, CsvWriter);

}  // namespace moodflow
