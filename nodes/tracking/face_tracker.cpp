// face_tracker: per frame, 68 facial landmarks (dlib's shape predictor) on the face found by a detector
// (dlib HOG or an OpenCV Haar cascade) at the start and whenever the track is lost, and followed from the
// last landmarks otherwise (paper §3.1). A frame without a face emits success = false (the stream goes
// on, joins downstream never stall); a face that returns is re-acquired on the next frame. Allocates
// nothing per frame once warm (the model's own scratch aside).
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "tracking/face/landmark_detector.hpp"

namespace moodflow {

class FaceTracker final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "68 facial landmarks per frame (dlib), detecting the face when it is not being tracked.";
  static constexpr In<VideoFrame> kFrames{"frames", "video frames"};
  static constexpr Out<FaceObservation> kFace{"face", "landmarks, box, success and confidence per frame"};
  static constexpr Param<Path> kModel{"model", "/usr/share/dlib/shape_predictor_68_face_landmarks.dat",
                                      "dlib 68-point shape predictor (iBUG 300-W training data: non-commercial use)"};
  static constexpr Param<Choice> kDetector{"detector", "hog", "hog|haar", "face detector: dlib HOG or OpenCV Haar cascade"};
  static constexpr Param<double> kScale{"detect_scale", 0.5, Range{0.1, 1.0}, "the detector runs on the frame scaled by this"};
  static constexpr Param<std::int64_t> kRedetect{"redetect_every", 0, Range{0, 100000}, "also re-detect every N frames (0: only when lost)"};
  static constexpr Param<double> kLost{"lost_below", 0.25, Range{0, 1}, "confidence below which a track counts as lost"};
  static constexpr Param<std::int64_t> kVerify{"verify_every", 1, Range{0, 100000},
                                               "look for the face again around the track every N frames (re-anchors, notices loss)"};
  static constexpr Param<double> kTexture{"min_texture", 6.0, Range{0, 128}, "gray std-dev below which a tracked region is not a face"};
  MOODFLOW_NODE_SPEC(kFrames, kFace, kModel, kDetector, kScale, kRedetect, kLost, kVerify, kTexture);

  Status open(OpenContext& ctx) override {
    face::DetectorOptions o;
    o.predictor_path = ctx.param(kModel);
    o.detector = ctx.param(kDetector);
    o.detect_scale = ctx.param(kScale);
    o.redetect_every = static_cast<int>(ctx.param(kRedetect));
    o.lost_below = ctx.param(kLost);
    o.verify_every = static_cast<int>(ctx.param(kVerify));
    o.min_texture = ctx.param(kTexture);
    auto d = face::LandmarkDetector::create(o);
    if (!d) return d.status();
    detector_ = std::move(*d);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const VideoFrame* f = ctx.get(kFrames);
    if (f == nullptr) return Status::ok();
    const cv::Mat m = as_mat(*f);
    if (f->format == PixelFormat::kGray8) {
      gray_ = m;
    } else {
      cv::cvtColor(m, gray_, f->format == PixelFormat::kRgb8 ? cv::COLOR_RGB2GRAY : cv::COLOR_BGR2GRAY);
    }
    const face::LandmarkResult r = detector_->process(gray_);
    auto w = pool_.acquire();
    w->success = r.found;
    w->detected = r.detected;
    w->confidence = r.found ? r.confidence : 0.0f;
    w->landmarks = r.points;
    w->box = {r.box.x, r.box.y, r.box.width, r.box.height};
    w->frame_index = f->index;
    w->pose = HeadPose{};
    w->b_s.clear();
    w->b_g.clear();
    w->y.clear();
    ctx.emit(kFace, std::move(w));
    return Status::ok();
  }

 private:
  std::unique_ptr<face::LandmarkDetector> detector_;
  cv::Mat gray_;
  PacketPool<FaceObservation> pool_;
};

MOODFLOW_REGISTER_NODE(face_tracker, FaceTracker);

}  // namespace moodflow
