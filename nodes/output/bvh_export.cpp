// bvh_export: a head-pose stream as a Biovision BVH file — one joint `Head` with the translation (as given, mm) and
// the rotation (degrees; channel order Yrotation Xrotation Zrotation, i.e. R = Ry(yaw)·Rx(pitch)·Rz(roll), with
// Xrotation = pitch, Yrotation = yaw, Zrotation = roll exactly as the pose has them: the convention
// `moodflow headmotion build` reads back), one frame per pose packet. Frame Time is the interval between the first two
// poses (`fps` overrides it; an interval outside 1/240-1 s, e.g. a repeated time stamp, gives 30 fps). A frame with
// no valid pose repeats the last one (BVH has no gaps); leading ones the first valid pose, or after 300 frames
// without one the rest pose. The header's frame
// count is patched and the file flushed every 30 frames and at close, so it is a valid BVH up to the last frame
// written after an error or Ctrl-C.
#include <fmt/format.h>

#include <cmath>
#include <cstdio>

#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "common/binary_file.hpp"

namespace moodflow {
namespace {

class BvhExport final : public Node {
 public:
  static constexpr std::string_view kDoc = "Writes head pose (head_motion or face_tracker) as a BVH motion file.";
  static constexpr In<HeadPose> kPose{"pose", "head pose, one BVH frame each"};
  static constexpr Param<Path> kPath{"path", Required{}, "output .bvh file (replaced)"};
  static constexpr Param<double> kFps{"fps", 0.0, Range{0, 1000}, "frame rate written in the header; 0: from the first two poses' interval"};
  MOODFLOW_NODE_SPEC(kPose, kPath, kFps);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    path_ = ctx.param(kPath);
    fps_ = ctx.param(kFps);
    if (Status s = create_parent_folders(path_); !s.is_ok()) return s;
    f_ = std::fopen(path_.c_str(), "w");
    if (f_ == nullptr) return io_error(fmt::format("{}: cannot write", path_));
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const HeadPose* p = ctx.get(kPose);
    if (p == nullptr) return Status::ok();
    const bool ok = p->valid && finite(*p);
    if (!header_) {
      // Until the header is out (the first two poses give the frame interval, and the first valid pose is what
      // any leading invalid frames repeat), poses wait here.
      if (pending_.empty()) t_first_ = ctx.timestamp();
      if (pending_.size() == 1) t_second_ = ctx.timestamp();
      pending_.push_back(ok ? *p : HeadPose{});
      if (ok && !have_) last_ = *p, have_ = true;
      // No valid pose for a long while: the leading frames get the rest pose, and the file starts now.
      if (!have_ && pending_.size() >= kMaxPending) last_ = HeadPose{true, 0, 0, 0, 0, 0, 0}, have_ = true;
      if (!have_ || pending_.size() < 2) return Status::ok();
      return write_pending();
    }
    if (ok) last_ = *p;
    row(last_);
    if (++since_flush_ >= 30) return flush();
    return Status::ok();
  }

  Status close() override {
    if (f_ == nullptr) return Status::ok();
    Status s = header_ || !have_ ? Status::ok() : write_pending();
    if (!header_) write_header(fps_ > 0 ? 1.0 / fps_ : 1.0 / 30.0);  // no valid pose at all: a valid, empty motion
    if (s.is_ok()) s = flush();
    std::fclose(f_);
    f_ = nullptr;
    return s;
  }

 private:
  NodeLog log_;
  static bool finite(const HeadPose& p) {
    for (double v : {p.pitch_deg, p.yaw_deg, p.roll_deg, p.tx, p.ty, p.tz})
      if (!std::isfinite(v)) return false;
    return true;
  }

  Status write_pending() {
    double dt = fps_ > 0 ? 1.0 / fps_ : pending_.size() >= 2 ? ts::to_seconds(t_second_ - t_first_) : 1.0 / 30.0;
    if (fps_ <= 0 && (dt < 1.0 / 240 || dt > 1.0)) {  // two poses with (nearly) the same time stamp, or far apart
      log_.warn(fmt::format("{}: the first two poses are {:.6f} s apart; writing 30 fps (set 'fps' to choose)", path_, dt));
      dt = 1.0 / 30.0;
    }
    write_header(dt);
    HeadPose fill;
    for (const HeadPose& q : pending_)
      if (q.valid) {
        fill = q;
        break;
      }
    for (const HeadPose& q : pending_) {
      if (q.valid) fill = q;
      row(fill);
    }
    pending_.clear();
    return flush();
  }

  void write_header(double dt) {
    std::fputs("HIERARCHY\nROOT Head\n{\n  OFFSET 0.0 0.0 0.0\n  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\n"
               "  End Site\n  {\n    OFFSET 0.0 100.0 0.0\n  }\n}\nMOTION\nFrames: ", f_);
    count_pos_ = std::ftell(f_);
    std::fputs("0          \n", f_);  // patched in place: 11 characters
    std::fprintf(f_, "Frame Time: %.6f\n", dt);
    header_ = true;
  }

  void row(const HeadPose& p) {
    std::fprintf(f_, "%.4f %.4f %.4f %.4f %.4f %.4f\n", p.tx, p.ty, p.tz, p.yaw_deg, p.pitch_deg, p.roll_deg);
    ++frames_;
  }

  Status flush() {
    since_flush_ = 0;
    if (header_) {
      const long end = std::ftell(f_);
      std::fseek(f_, count_pos_, SEEK_SET);
      std::fprintf(f_, "%-11ld", frames_);
      std::fseek(f_, end, SEEK_SET);
    }
    if (std::fflush(f_) != 0 || std::ferror(f_) != 0) return io_error(fmt::format("{}: write failed (disk full?)", path_));
    return Status::ok();
  }

  std::string path_;
  double fps_ = 0;
  std::FILE* f_ = nullptr;
  bool header_ = false, have_ = false;
  long count_pos_ = 0, frames_ = 0;
  int since_flush_ = 0;
  Timestamp t_first_ = 0, t_second_ = 0;
  HeadPose last_;
  std::vector<HeadPose> pending_;
  static constexpr std::size_t kMaxPending = 300;  // poses held back at most while none is valid (10 s at 30 fps)
};

}  // namespace

MOODFLOW_REGISTER_NODE(bvh_export, BvhExport);

}  // namespace moodflow
