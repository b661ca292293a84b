// landmarks_file: landmarks from another tracker's CSV (OpenFace 2.x, or face-api style) as the same
// FaceObservation stream face_tracker emits, so users of OpenFace and other trackers can feed the
// pipeline. Timestamps come from the file (OpenFace) or from frame / fps (face-api). The whole file is
// read and checked in open() (a non-finite value is an error naming file:line); process() only copies.
#include <cmath>
#include <fmt/format.h>

#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "tracking/model/landmark_csv.hpp"

namespace moodflow {
namespace {

class LandmarksFile final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Landmarks from an OpenFace 2.x or face-api style CSV, as a FaceObservation stream.";
  static constexpr Out<FaceObservation> kFace{"face", "landmarks per frame (success = false where the file has none)"};
  static constexpr Param<Path> kPath{"path", Required{}, "the CSV file"};
  static constexpr Param<double> kFps{"fps", 30.0, Range{0.1, 1000}, "frame rate, for files without timestamps"};
  MOODFLOW_NODE_SPEC(kFace, kPath, kFps);

  Status open(OpenContext& ctx) override {
    auto f = face::read_landmark_csv(ctx.param(kPath));
    if (!f) return f.status();
    file_ = std::move(*f);
    fps_ = ctx.param(kFps);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    if (next_ >= file_.rows.size()) return Status::end_of_stream();
    const auto& r = file_.rows[next_++];
    auto w = pool_.acquire();
    w->success = r.success;
    w->detected = true;
    w->confidence = r.confidence;
    w->landmarks = r.points;
    float x0 = 1e30f, y0 = 1e30f, x1 = -1e30f, y1 = -1e30f;
    for (int i = 0; i < kLandmarks; ++i) {
      x0 = std::min(x0, r.points[2 * i]);
      x1 = std::max(x1, r.points[2 * i]);
      y0 = std::min(y0, r.points[2 * i + 1]);
      y1 = std::max(y1, r.points[2 * i + 1]);
    }
    w->box = r.success ? std::array<float, 4>{x0, y0, x1 - x0, y1 - y0} : std::array<float, 4>{};
    w->frame_index = r.frame;
    const Timestamp t = r.timestamp_s >= 0 ? ts::from_seconds(r.timestamp_s)
                                           : static_cast<Timestamp>(std::llround(static_cast<double>(r.frame) * 1e6 / fps_));
    ctx.emit_at(kFace, std::move(w), t);
    return Status::ok();
  }

 private:
  face::LandmarkFile file_;
  std::size_t next_ = 0;
  double fps_ = 30;
  PacketPool<FaceObservation> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(landmarks_file, LandmarksFile);

}  // namespace moodflow
