// face_tracker: per frame, 68 facial landmarks (dlib's shape predictor) on the face found by a detector
// (dlib HOG or an OpenCV Haar cascade) at the start and whenever the track is lost, and followed from the
// last landmarks otherwise (paper §3.1); optionally smoothed by a One Euro filter (Casiez et al. 2012),
// and the head pose from the landmarks and a generic 3-D face (solvePnP). A frame without a face emits
// success = false (the stream goes on, joins downstream never stall); a face that returns is re-acquired
// on the next frame. With a performer bundle (`performer`), also the facial configuration of paper §3.1:
// b_s (Eq. 1, the shape aligned to the performer's mean by similarity Procrustes), b_g (Eq. 2, the gray-
// normalised shape-free texture) and y = [B_s b_s ; b_g] (Eq. 3), and optionally the shape-free patch as video.
// Allocates nothing per frame once warm (dlib's and solvePnP's own scratch aside).
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "tracking/face/head_pose.hpp"
#include "tracking/face/landmark_detector.hpp"
#include "tracking/face/one_euro.hpp"
#include "tracking/face/performer.hpp"

namespace moodflow {

class FaceTracker final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "68 facial landmarks per frame (dlib), detecting the face when it is not being tracked; with a performer "
      "bundle also b_s, b_g and y (paper Eq. 1-3).";
  static constexpr In<VideoFrame> kFrames{"frames", "video frames"};
  static constexpr Out<FaceObservation> kFace{"face", "landmarks, box, success, confidence and head pose per frame"};
  static constexpr Out<HeadPose> kPose{"pose", "head pose (pitch/yaw/roll in degrees, translation in mm); valid = false without a face"};
  static constexpr Param<Choice> kBackend{"landmarks", "dlib", "dlib",
                                          "landmark backend (one today: dlib's shape predictor, `model`)"};
  static constexpr Param<Path> kModel{"model", "/usr/share/dlib/shape_predictor_68_face_landmarks.dat",
                                      "dlib 68-point shape predictor (iBUG 300-W training data: non-commercial use)"};
  static constexpr Param<Choice> kDetector{"detector", "hog", "hog|haar", "face detector: dlib HOG or OpenCV Haar cascade"};
  static constexpr Param<double> kScale{"detect_scale", 0.5, Range{0.1, 1.0}, "the detector runs on the frame scaled by this"};
  static constexpr Param<std::int64_t> kRedetect{"redetect_every", 0, Range{0, 100000}, "also re-detect every N frames (0: only when lost)"};
  static constexpr Param<double> kLost{"lost_below", 0.25, Range{0, 1}, "confidence below which a track counts as lost"};
  static constexpr Param<std::int64_t> kVerify{"verify_every", 5, Range{0, 100000},
                                               "look for the face again around the track every N frames (re-anchors, notices loss)"};
  static constexpr Param<Choice> kVerifyMode{"verify", "auto", "auto|background|inline",
                                             "background: the verify search overlaps tracking and re-anchors the next frame (low latency); inline: the same frame; auto: background in live mode, inline otherwise"};
  static constexpr Param<std::int64_t> kCascade{"cascade_levels", 0, Range{0, 100},
                                                "use only the first N levels of the landmark cascade (0: all); fewer = faster live, coarser"};
  static constexpr Param<double> kTexture{"min_texture", 6.0, Range{0, 128}, "gray std-dev below which a tracked region is not a face"};
  static constexpr Param<bool> kFilter{"filter", true, "smooth the landmarks with a One Euro filter"};
  static constexpr Param<double> kMinCutoff{"min_cutoff", 3.0, Range{0.01, 100},
                                            "One Euro cutoff at rest (Hz): lag at rest = 1 / (2 pi min_cutoff), 53 ms at 3 Hz"};
  static constexpr Param<double> kBeta{"beta", 0.05, Range{0, 100}, "One Euro speed coefficient (cutoff rises by beta x speed in px/s)"};
  static constexpr Param<double> kDCutoff{"d_cutoff", 1.0, Range{0.01, 100}, "One Euro cutoff of the speed estimate (Hz)"};
  static constexpr Out<VideoFrame> kPatch{"patch", "the shape-free texture patch (gray, 128 + 42 x normalised gray; black without a face); silent without a performer"};
  static constexpr Param<double> kFocal{"focal", 0.0, Range{0, 1e6}, "camera focal length in pixels for the head pose (0: the frame width)"};
  static constexpr Param<Path> kPerformer{"performer", "", "performer bundle directory: adds b_s, b_g and y (paper Eq. 1-3) to face"};
  static constexpr Param<Choice> kMismatch{
      "mismatch", "hold", "hold|error|off",
      "a face the performer's texture model does not explain (another person, a bundle from another performer): hold "
      "(y withheld, so no expression and the rig holds, with a message when it starts and ends), error (the run "
      "stops), off (no check)"};
  static constexpr Param<double> kMismatchResidual{
      "mismatch_residual", 0.65, Range{0.01, 10},
      "median texture residual over the last 15 tracked frames above which the face is not the performer's "
      "(normalised gray RMS; measured: the performer 0.04-0.52 even in expressions the bundle was not trained on, "
      "other people 0.82-1.0)"};
  MOODFLOW_NODE_SPEC(kFrames, kFace, kPose, kPatch, kBackend, kModel, kDetector, kScale, kRedetect, kLost, kVerify, kVerifyMode, kCascade, kTexture,
                     kFilter, kMinCutoff, kBeta, kDCutoff, kFocal, kPerformer, kMismatch, kMismatchResidual);

  Status open(OpenContext& ctx) override {
    face::DetectorOptions o;
    o.predictor_path = ctx.param(kModel);
    o.detector = ctx.param(kDetector);
    o.detect_scale = ctx.param(kScale);
    o.redetect_every = static_cast<int>(ctx.param(kRedetect));
    o.lost_below = ctx.param(kLost);
    o.verify_every = static_cast<int>(ctx.param(kVerify));
    const std::string& vm = ctx.param(kVerifyMode);
    o.verify_in_background = vm == "background" || (vm == "auto" && ctx.mode() == RunMode::kLive);
    o.cascade_levels = static_cast<int>(ctx.param(kCascade));
    o.min_texture = ctx.param(kTexture);
    auto d = face::LandmarkDetector::create(o);
    if (!d) return d.status();
    detector_ = std::move(*d);
    filter_on_ = ctx.param(kFilter);
    face::OneEuroParams fp;
    fp.min_cutoff_hz = ctx.param(kMinCutoff);
    fp.beta = ctx.param(kBeta);
    fp.d_cutoff_hz = ctx.param(kDCutoff);
    filter_.set_params(fp);
    focal_ = ctx.param(kFocal);
    if (const std::string& b = ctx.param(kPerformer); !b.empty()) {
      auto m = face::PerformerModel::load(b);
      if (!m) return m.status();
      if (m->landmarks() != kLandmarks) {
        return invalid_argument(fmt::format("performer bundle '{}' has {} landmarks, the tracker gives {}", b,
                                            m->landmarks(), kLandmarks));
      }
      performer_ = std::make_unique<face::PerformerModel>(std::move(*m));
    }
    emit_patch_ = performer_ != nullptr && ctx.connected(kPatch);
    const std::string& mm = ctx.param(kMismatch);
    mismatch_ = mm == "off" ? Mismatch::kOff : mm == "error" ? Mismatch::kError : Mismatch::kHold;
    mismatch_residual_ = ctx.param(kMismatchResidual);
    id_ = ctx.node_id();
    bundle_ = ctx.param(kPerformer);
    residuals_.reserve(15);
    sorted_.reserve(15);
    pts_.resize(kLandmarks, 2);
    raw_.resize(2 * kLandmarks);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const VideoFrame* f = ctx.get(kFrames);
    if (f == nullptr) return Status::ok();
    if (f->restart) {  // a new pass over the media: track it as the first one was (no state from the last frame)
      detector_->reset();
      forget_face();
    }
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
    w->restart = f->restart;
    w->pose = HeadPose{};
    if (!r.found) {
      forget_face();  // a face that comes back starts fresh, without lag from where it was (and may be somebody else)
    } else {
      if (filter_on_) {
        for (int i = 0; i < 2 * kLandmarks; ++i) raw_[i] = r.points[static_cast<std::size_t>(i)];
        const Eigen::VectorXd& sm = filter_.filter(ts::to_seconds(ctx.timestamp()), raw_);
        for (int i = 0; i < 2 * kLandmarks; ++i) w->landmarks[static_cast<std::size_t>(i)] = static_cast<float>(sm[i]);
      }
      if (f->width != width_ || f->height != height_) {
        width_ = f->width;
        height_ = f->height;
        auto in = face::CameraIntrinsics::for_image(width_, height_);
        if (focal_ > 0) in.fx = in.fy = focal_;
        pose_.set_intrinsics(in);
        pose_.reset();
      }
      for (int i = 0; i < kLandmarks; ++i) {
        pts_(i, 0) = w->landmarks[static_cast<std::size_t>(2 * i)];
        pts_(i, 1) = w->landmarks[static_cast<std::size_t>(2 * i + 1)];
      }
      if (auto p = pose_.estimate(pts_)) {
        w->pose = HeadPose{true, p->pitch_deg, p->yaw_deg, p->roll_deg, p->translation_mm.x(), p->translation_mm.y(),
                           p->translation_mm.z()};
      }
    }
    auto pw = pose_pool_.acquire();
    *pw = w->pose;
    ctx.emit(kPose, std::move(pw));
    w->b_s.clear();
    w->b_g.clear();
    w->y.clear();
    w->texture_residual = 0;
    w->not_performer = false;
    if (performer_ != nullptr && r.found) {
      if (Status st = performer_->configure(gray_, pts_, ws_, cfg_); !st.is_ok()) return st;
      w->texture_residual = static_cast<float>(cfg_.texture_residual);
      if (mismatch_ != Mismatch::kOff && !performer_check(*w, ctx.timestamp())) {
        return invalid_argument(fmt::format("frame {} ({:.3f} s): {}", f->index, ts::to_seconds(ctx.timestamp()), mismatch_message()));
      }
      if (!w->not_performer) {
        w->b_s.assign(cfg_.b_s.data(), cfg_.b_s.data() + cfg_.b_s.size());
        w->b_g.assign(cfg_.b_g.data(), cfg_.b_g.data() + cfg_.b_g.size());
        w->y.assign(cfg_.y.data(), cfg_.y.data() + cfg_.y.size());
      }
    }
    if (emit_patch_) {
      auto pf = patch_pool_.acquire();
      const int pwid = performer_->warp().width(), ph = performer_->warp().height();
      pf->width = pwid;
      pf->height = ph;
      pf->stride = pwid;
      pf->format = PixelFormat::kGray8;
      pf->index = f->index;
      pf->capture_ns = f->capture_ns;
      pf->pixels.resize(static_cast<std::size_t>(pwid) * static_cast<std::size_t>(ph));
      if (r.found) {
        for (int yy = 0; yy < ph; ++yy) {
          const float* src = ws_.patch.ptr<float>(yy);
          for (int xx = 0; xx < pwid; ++xx) {
            const float v = 128.0f + 42.0f * src[xx];
            pf->pixels[static_cast<std::size_t>(yy * pwid + xx)] =
                static_cast<std::uint8_t>(std::clamp(v, 0.0f, 255.0f) + 0.5f);
          }
        }
      } else {
        std::fill(pf->pixels.begin(), pf->pixels.end(), std::uint8_t{0});
      }
      ctx.emit(kPatch, std::move(pf));
    }
    ctx.emit(kFace, std::move(w));
    return Status::ok();
  }

 private:
  enum class Mismatch { kHold, kError, kOff };
  // The per-face state that must not carry over to the next face seen (lost and found again, or a new pass).
  void forget_face() {
    filter_.reset();
    pose_.reset();
    residuals_.clear();
  }
  std::string mismatch_message() const {
    return fmt::format("the face does not match the performer in '{}' (median texture residual {:.2f} over the last {} "
                       "tracked frames, above mismatch_residual {:.2f}): somebody else, or a bundle from another performer?",
                       bundle_, median_, residuals_.size(), mismatch_residual_);
  }
  // Updates the window of residuals with this frame's; false when the run must stop (mismatch = "error").
  bool performer_check(FaceObservation& w, Timestamp t) {
    constexpr std::size_t kWindow = 15;
    if (residuals_.size() == kWindow) residuals_.erase(residuals_.begin());
    residuals_.push_back(w.texture_residual);
    sorted_.assign(residuals_.begin(), residuals_.end());
    std::nth_element(sorted_.begin(), sorted_.begin() + static_cast<std::ptrdiff_t>(sorted_.size() / 2), sorted_.end());
    median_ = sorted_[sorted_.size() / 2];
    w.not_performer = median_ > mismatch_residual_;
    if (w.not_performer && mismatch_ == Mismatch::kError) return false;
    if (w.not_performer != mismatched_) {
      mismatched_ = w.not_performer;
      if (mismatched_) {
        std::fprintf(stderr, "%s: frame %lld (%.3f s): %s y is withheld until it matches again\n", id_.c_str(),
                     static_cast<long long>(w.frame_index), ts::to_seconds(t), mismatch_message().c_str());
      } else {
        std::fprintf(stderr, "%s: frame %lld (%.3f s): the face matches the performer again (median texture residual %.2f)\n",
                     id_.c_str(), static_cast<long long>(w.frame_index), ts::to_seconds(t), median_);
      }
    }
    return true;
  }

  std::unique_ptr<face::LandmarkDetector> detector_;
  face::OneEuroFilter filter_;
  face::HeadPoseEstimator pose_;
  bool filter_on_ = true;
  double focal_ = 0;
  int width_ = 0, height_ = 0;
  face::Points2 pts_;
  Eigen::VectorXd raw_;
  cv::Mat gray_;
  std::unique_ptr<face::PerformerModel> performer_;
  face::PerformerModel::Workspace ws_;
  face::FaceConfiguration cfg_;
  bool emit_patch_ = false;
  Mismatch mismatch_ = Mismatch::kHold;
  double mismatch_residual_ = 0.65;
  std::vector<float> residuals_, sorted_;  // the last tracked frames' texture residuals (capacity reserved in open)
  float median_ = 0;
  bool mismatched_ = false;
  std::string id_, bundle_;
  PacketPool<FaceObservation> pool_;
  PacketPool<VideoFrame> patch_pool_;
  PacketPool<HeadPose> pose_pool_;
};

MOODFLOW_REGISTER_NODE(face_tracker, FaceTracker);

}  // namespace moodflow
