// face_tracker: per frame, 68 facial landmarks (dlib's shape predictor) on the face found by a detector
// (dlib HOG or an OpenCV Haar cascade) at the start and whenever the track is lost, and followed from the
// last landmarks otherwise (paper §3.1); optionally smoothed by a One Euro filter (Casiez et al. 2012),
// the head pose from the landmarks and a generic 3-D face (solvePnP), and each pupil's centre (gaze.hpp: means
// of gradients inside the eye the landmarks outline; none for a closed eye). A frame without a face emits
// success = false (the stream goes on, joins downstream never stall); a face that returns is re-acquired
// on the next frame. With a performer bundle (`performer`), also the facial configuration of paper §3.1:
// b_s (Eq. 1, the shape aligned to the performer's mean by similarity Procrustes), b_g (Eq. 2, the gray-
// normalised shape-free texture) and y = [B_s b_s ; b_g] (Eq. 3), and optionally the shape-free patch as video.
// Allocates nothing per frame once warm (dlib's and solvePnP's own scratch aside).
#include <fmt/format.h>
#include <array>
#include <cmath>
#include <opencv2/imgproc.hpp>

#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "tracking/model/gaze.hpp"
#include "tracking/model/head_pose.hpp"
#include "tracking/model/landmark_detector.hpp"
#include "tracking/model/one_euro.hpp"
#include "tracking/model/performer.hpp"
#include "tracking/model/performer_check.hpp"
#include "tracking/model/procrustes.hpp"

namespace moodflow {
namespace {

class FaceTracker final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "68 facial landmarks per frame (dlib), detecting the face when it is not being tracked; with a performer "
      "bundle also b_s, b_g and y (paper Eq. 1-3).";
  static constexpr In<VideoFrame> kFrames{"frames", "video frames"};
  static constexpr Out<FaceObservation> kFace{"face", "landmarks, box, success, confidence and head pose per frame"};
  static constexpr Out<HeadPose> kPose{
      "pose", "head pose (pitch/yaw/roll in degrees, translation in mm); valid = false without a face"};
  static constexpr Out<VideoFrame> kPatch{"patch",
                                          "the shape-free texture patch (gray, 128 + 42 x normalised gray; black "
                                          "without a face); silent without a performer"};

  // Detection and landmarks.
  enum class Backend { kDlib };
  static constexpr ChoiceParam kBackend{"landmarks",
                                        Backend::kDlib,
                                        {{"dlib", Backend::kDlib}},
                                        "landmark backend (one today: dlib's shape predictor, `model`)"};
  static constexpr Param<Path> kModel{"model", "/usr/share/dlib/shape_predictor_68_face_landmarks.dat",
                                      "dlib 68-point shape predictor (iBUG 300-W training data: non-commercial use)"};
  static constexpr ChoiceParam kDetector{"detector",
                                         face::Detector::kHog,
                                         {{"hog", face::Detector::kHog}, {"haar", face::Detector::kHaar}},
                                         "face detector: dlib HOG or OpenCV Haar cascade"};
  static constexpr Param<double> kScale{"detect_scale", 0.5, Range{0.1, 1.0},
                                        "the detector runs on the frame scaled by this"};
  static constexpr Param<std::int64_t> kRedetect{"redetect_every", 0, Range{0, 100000},
                                                 "also re-detect every N frames (0: only when lost)"};
  static constexpr Param<double> kLost{"lost_below", 0.25, Range{0, 1},
                                       "confidence below which a track counts as lost"};
  static constexpr Param<std::int64_t> kVerify{
      "verify_every", 5, Range{0, 100000},
      "look for the face again around the track every N frames (re-anchors, notices loss)"};
  enum class VerifyMode { kAuto, kAsync, kBackground, kInline };
  static constexpr ChoiceParam kVerifyMode{
      "verify",
      VerifyMode::kAuto,
      {{"auto", VerifyMode::kAuto}, {"async", VerifyMode::kAsync}, {"background", VerifyMode::kBackground}, {"inline", VerifyMode::kInline}},
      "background: the verify search overlaps tracking and re-anchors the next frame, which waits for it; async: the "
      "same, but no frame waits (it re-anchors the first frame after it is done: the lowest latency, not "
      "deterministic); inline: the same frame; auto: async in live mode, inline otherwise"};
  static constexpr Param<std::int64_t> kCascade{
      "cascade_levels", 0, Range{0, 100},
      "use only the first N levels of the landmark cascade (0: all); fewer = faster live, coarser"};
  static constexpr Param<double> kTexture{"min_texture", 6.0, Range{0, 128},
                                          "gray std-dev below which a tracked region is not a face"};

  // Smoothing and head pose.
  static constexpr Param<bool> kFilter{"filter", true, "smooth the landmarks with a One Euro filter"};
  static constexpr Param<double> kMinCutoff{
      "min_cutoff", 3.0, Range{0.01, 100},
      "One Euro cutoff at rest (Hz): lag at rest = 1 / (2 pi min_cutoff), 53 ms at 3 Hz"};
  static constexpr Param<double> kBeta{"beta", 0.05, Range{0, 100},
                                       "One Euro speed coefficient (cutoff rises by beta x speed in px/s)"};
  static constexpr Param<double> kDCutoff{"d_cutoff", 1.0, Range{0.01, 100},
                                          "One Euro cutoff of the speed estimate (Hz)"};
  static constexpr Param<bool> kFastLidsLips{
      "fast_lids_lips", true,
      "the lids and the lips in face.landmarks from a faster filter of their own (false: from the landmarks' filter, "
      "as the head pose and the facial configuration y always are)"};
  static constexpr Param<double> kFastBeta{
      "fast_beta", 20.0, Range{0, 1000},
      "the lids' and lips' own One Euro speed coefficient, in Hz per eye distance per second: a blink lasts 2-4 "
      "frames at 25 fps and a syllable about 5, so their cutoff must open within a frame (docs/tracking.md#smoothing)"};
  static constexpr Param<double> kFastDCutoff{"fast_d_cutoff", 10.0, Range{0.01, 100},
                                              "cutoff of the lids' and lips' speed estimate (Hz)"};
  static constexpr Param<double> kFocal{"focal", 0.0, Range{0, 1e6},
                                        "camera focal length in pixels for the head pose (0: the frame width)"};
  static constexpr Param<bool> kGaze{"gaze", true, "find each pupil's centre (face.pupils; docs/tracking.md#gaze)"};
  static constexpr Param<double> kClosedBelow{
      "eye_closed_below", 0.12, Range{0, 1},
      "an eye whose opening (lid distance / corner distance) is below this is closed: no pupil"};

  // The performer model (optional).
  static constexpr Param<Path> kPerformer{"performer", "",
                                          "performer bundle directory: adds b_s, b_g and y (paper Eq. 1-3) to face"};
  enum class Mismatch { kHold, kError, kOff };
  static constexpr ChoiceParam kMismatch{
      "mismatch",
      Mismatch::kHold,
      {{"hold", Mismatch::kHold}, {"error", Mismatch::kError}, {"off", Mismatch::kOff}},
      "a face the performer's texture model does not explain (another person, a bundle from another performer): hold "
      "(y withheld, so no expression and the rig holds, said when it starts and ends), error (the run stops), off"};
  static constexpr Param<double> kMismatchResidual{
      "mismatch_residual", 0.65, Range{0.01, 10},
      "median texture residual (normalised gray RMS) over the last 15 tracked frames above which the face is not the "
      "performer's (docs/tracking.md: measured residuals)"};

  MOODFLOW_NODE_SPEC(kFrames, kFace, kPose, kPatch, kBackend, kModel, kDetector, kScale, kRedetect, kLost, kVerify,
                     kVerifyMode, kCascade, kTexture, kFilter, kMinCutoff, kBeta, kDCutoff, kFastLidsLips, kFastBeta, kFastDCutoff, kFocal, kGaze, kClosedBelow, kPerformer,
                     kMismatch, kMismatchResidual);

  Status open(OpenContext& ctx) override {
    face::DetectorOptions o;
    o.predictor_path = ctx.param(kModel);
    o.detector = ctx.param(kDetector);
    o.detect_scale = ctx.param(kScale);
    o.redetect_every = static_cast<int>(ctx.param(kRedetect));
    o.lost_below = ctx.param(kLost);
    o.verify_every = static_cast<int>(ctx.param(kVerify));
    const VerifyMode vm = ctx.param(kVerifyMode);
    const bool async = vm == VerifyMode::kAsync || (vm == VerifyMode::kAuto && ctx.mode() == RunMode::kLive);
    o.verify_in_background = async || vm == VerifyMode::kBackground;
    o.verify_waits = !async;
    // Live: the search runs after this node's work on its frame (release_search below), not beside it.
    o.hold_search = o.verify_in_background && ctx.mode() == RunMode::kLive;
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
    fast_params_ = fp;
    fast_params_.d_cutoff_hz = ctx.param(kFastDCutoff);
    fast_beta_ = ctx.param(kFastBeta);
    fast_on_ = ctx.param(kFastLidsLips);
    focal_ = ctx.param(kFocal);
    gaze_on_ = ctx.param(kGaze);
    face::PupilOptions po;
    po.min_opening = ctx.param(kClosedBelow);
    pupils_ = face::PupilLocator(po);
    bundle_ = ctx.param(kPerformer);
    if (!bundle_.empty()) {
      auto m = face::PerformerModel::load(bundle_);
      if (!m) return m.status();
      if (m->landmarks() != kLandmarks) {
        return invalid_argument(fmt::format("performer bundle '{}' has {} landmarks, the tracker gives {}", bundle_,
                                            m->landmarks(), kLandmarks));
      }
      performer_ = std::make_unique<face::PerformerModel>(std::move(*m));
    }
    emit_patch_ = performer_ != nullptr && ctx.connected(kPatch);
    mismatch_ = ctx.param(kMismatch);
    check_ = face::PerformerCheck(ctx.param(kMismatchResidual));
    pts_.resize(kLandmarks, 2);
    raw_.resize(2 * kLandmarks);
    return Status::ok();
  }

  // A new pass over the media: track it as the first one was (no state from the last frame).
  void restart() override {
    detector_->reset();
    forget_face();
  }

  Status process(ProcessContext& ctx) override {
    const VideoFrame* f = ctx.get(kFrames);
    if (f == nullptr) return Status::ok();
    to_gray(*f);
    const face::LandmarkResult r = detector_->process(gray_);
    auto w = pool_.acquire();
    w->success = r.found;
    w->detected = r.detected;
    w->confidence = r.found ? r.confidence : 0.0f;
    w->landmarks = r.points;
    w->box = {r.box.x, r.box.y, r.box.width, r.box.height};
    w->frame_index = f->index;
    w->pose = HeadPose{};
    w->pupils.fill(kNoPupil);
    if (r.found) {
      smooth_and_pose(*f, ctx.timestamp(), *w);
      if (gaze_on_) locate_pupils(*w);
    } else {
      forget_face();  // a face that comes back starts fresh, without lag from where it was (and may be somebody else)
    }
    auto pose = pose_pool_.acquire();
    *pose = w->pose;
    ctx.emit(kPose, std::move(pose));
    w->b_s.clear();
    w->b_g.clear();
    w->y.clear();
    w->texture_residual = 0;
    w->not_performer = false;
    if (performer_ != nullptr && r.found) {
      if (Status st = configure(ctx, *w); !st.is_ok()) return st;
    }
    if (emit_patch_) ctx.emit(kPatch, patch_frame(*f, r.found));
    ctx.emit(kFace, std::move(w));
    detector_->release_search();
    return Status::ok();
  }

 private:
  void to_gray(const VideoFrame& f) {
    const cv::Mat m = as_mat(f);
    if (f.format == PixelFormat::kGray8) {
      gray_ = m;
    } else {
      cv::cvtColor(m, gray_, f.format == PixelFormat::kRgb8 ? cv::COLOR_RGB2GRAY : cv::COLOR_BGR2GRAY);
    }
  }

  // The One Euro filter over the landmarks (when on), then the head pose from them. The head pose and the facial
  // configuration (pts_) take every point from the landmarks' filter; the observation's lids and lips then come from
  // their own, faster one.
  void smooth_and_pose(const VideoFrame& f, Timestamp t, FaceObservation& w) {
    if (filter_on_) {
      for (int i = 0; i < 2 * kLandmarks; ++i) raw_[i] = w.landmarks[static_cast<std::size_t>(i)];
      const Eigen::VectorXd& sm = filter_.filter(ts::to_seconds(t), raw_);
      for (int i = 0; i < 2 * kLandmarks; ++i) w.landmarks[static_cast<std::size_t>(i)] = static_cast<float>(sm[i]);
    }
    for (int i = 0; i < kLandmarks; ++i) {
      pts_(i, 0) = w.landmarks[static_cast<std::size_t>(2 * i)];
      pts_(i, 1) = w.landmarks[static_cast<std::size_t>(2 * i + 1)];
    }
    if (filter_on_ && fast_on_) fast_lids_lips(t, w);
    if (f.width != width_ || f.height != height_) {
      width_ = f.width;
      height_ = f.height;
      auto in = face::CameraIntrinsics::for_image(width_, height_);
      if (focal_ > 0) in.fx = in.fy = focal_;
      pose_.set_intrinsics(in);
      pose_.reset();
    }
    if (auto p = pose_.estimate(pts_)) {
      w.pose = HeadPose{true,
                        p->pitch_deg,
                        p->yaw_deg,
                        p->roll_deg,
                        p->translation_mm.x(),
                        p->translation_mm.y(),
                        p->translation_mm.z()};
    }
  }

  // The lids and the lips have a filter of their own, whose cutoff opens within a frame of a blink or a syllable: the
  // landmarks' one (3 Hz at rest) closed a one-frame blink under half as far as the raw lids did (MEAD M030 angry,
  // frame 92), and followed MediaPipe's mouth opening at r 0.78-0.91 where this gives 0.84-0.97. It filters them in
  // the face's own frame, so that only their motion on the face opens it, not the head's: the raw points are mapped
  // onto the track's first frame by the similarity that aligns the raw anchors (the nose and the eyes' corners) with
  // it, filtered there, and mapped back by the smoothed anchors' similarity, so they ride on the smoothed head.
  // (Filtered in the image, a nod opened the cutoff and passed the lids' jitter: 19% more on the shipped takes nodding
  // at 2 Hz than held still, FaceTracker.ANodDoesNotOpenTheLidsFilter.) Its speed is in eye distances per second, so
  // the same motion opens it at any face size. The expression model does not get them (nor does `moodflow train`,
  // with fast_lids_lips = false): fed the faster lips, it took CREMA-D 1001's neutral and sad for each other.
  void fast_lids_lips(Timestamp t, FaceObservation& w) {
    for (std::size_t k = 0; k < kAnchors.size(); ++k) {
      anchors_raw_(static_cast<Eigen::Index>(k), 0) = raw_[2 * kAnchors[k]];
      anchors_raw_(static_cast<Eigen::Index>(k), 1) = raw_[2 * kAnchors[k] + 1];
      anchors_smooth_.row(static_cast<Eigen::Index>(k)) = pts_.row(kAnchors[k]);
    }
    if (!fast_filter_.primed()) {  // the track's first frame: the face's frame, and its eye distance
      anchors_face_ = anchors_smooth_;
      face_eyes_ = ((pts_.row(42) + pts_.row(45)) - (pts_.row(36) + pts_.row(39))).norm() / 2;
    }
    if (!(face_eyes_ > 1)) return;
    const face::Similarity to_face = face::align_similarity(anchors_raw_, anchors_face_);
    const face::Similarity to_image = face::align_similarity(anchors_smooth_, anchors_face_).inverse();
    for (std::size_t k = 0; k < kFastPoints.size(); ++k) {
      const Eigen::Vector2d q = to_face.apply(Eigen::Vector2d(raw_[2 * kFastPoints[k]], raw_[2 * kFastPoints[k] + 1]));
      fast_raw_[2 * k] = q.x();
      fast_raw_[2 * k + 1] = q.y();
    }
    fast_params_.beta = fast_beta_ / face_eyes_;
    fast_filter_.set_params(fast_params_);
    const Eigen::VectorXd& fast = fast_filter_.filter(ts::to_seconds(t), fast_raw_);
    for (std::size_t k = 0; k < kFastPoints.size(); ++k) {
      const Eigen::Vector2d q = to_image.apply(Eigen::Vector2d(fast[2 * k], fast[2 * k + 1]));
      w.landmarks[static_cast<std::size_t>(2 * kFastPoints[k])] = static_cast<float>(q.x());
      w.landmarks[static_cast<std::size_t>(2 * kFastPoints[k] + 1)] = static_cast<float>(q.y());
    }
  }

  // Each open eye's pupil, on the smoothed landmarks' eye contours: the subject's left eye (42..47) first.
  void locate_pupils(FaceObservation& w) {
    const face::Eye eyes[2] = {face::Eye::kLeft, face::Eye::kRight};
    for (int i = 0; i < 2; ++i) {
      const face::Pupil p = pupils_.locate(gray_, face::eye_contour(w.landmarks.data(), eyes[i]));
      if (!p.found) continue;
      w.pupils[static_cast<std::size_t>(2 * i)] = p.x;
      w.pupils[static_cast<std::size_t>(2 * i + 1)] = p.y;
    }
  }

  // b_s, b_g and y (Eq. 1-3) for a tracked face, unless the performer check withholds them.
  Status configure(ProcessContext& ctx, FaceObservation& w) {
    if (Status st = performer_->configure(gray_, pts_, ws_, cfg_); !st.is_ok()) return st;
    w.texture_residual = static_cast<float>(cfg_.texture_residual);
    if (mismatch_ != Mismatch::kOff) {
      const face::PerformerCheck::Verdict v = check_.update(w.texture_residual);
      w.not_performer = v.not_performer;
      const double t = ts::to_seconds(ctx.timestamp());
      if (v.not_performer && mismatch_ == Mismatch::kError) {
        return invalid_argument(fmt::format("frame {} ({:.3f} s): {}", w.frame_index, t, mismatch_message()));
      }
      if (v.changed && v.not_performer) {
        ctx.log().warn(fmt::format("frame {} ({:.3f} s): {} y is withheld until it matches again", w.frame_index, t,
                                   mismatch_message()));
      } else if (v.changed) {
        ctx.log().info(
            fmt::format("frame {} ({:.3f} s): the face matches the performer again (median texture "
                        "residual {:.2f})",
                        w.frame_index, t, check_.median()));
      }
    }
    if (!w.not_performer) {
      w.b_s.assign(cfg_.b_s.data(), cfg_.b_s.data() + cfg_.b_s.size());
      w.b_g.assign(cfg_.b_g.data(), cfg_.b_g.data() + cfg_.b_g.size());
      w.y.assign(cfg_.y.data(), cfg_.y.data() + cfg_.y.size());
    }
    return Status::ok();
  }

  // The shape-free patch as an 8-bit gray frame (black without a face).
  Writable<VideoFrame> patch_frame(const VideoFrame& f, bool found) {
    auto pf = patch_pool_.acquire();
    const int width = performer_->warp().width(), height = performer_->warp().height();
    pf->width = width;
    pf->height = height;
    pf->stride = width;
    pf->format = PixelFormat::kGray8;
    pf->index = f.index;
    pf->capture_ns = f.capture_ns;
    pf->pixels.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
    if (found) {
      face::ShapeFreeWarp::to_gray8(ws_.patch, pf->pixels.data());
    } else {
      std::fill(pf->pixels.begin(), pf->pixels.end(), std::uint8_t{0});
    }
    return pf;
  }

  // The per-face state that must not carry over to the next face seen (lost and found again, or a new pass).
  void forget_face() {
    filter_.reset();
    fast_filter_.reset();
    pose_.reset();
    check_.reset();
  }

  std::string mismatch_message() const {
    return fmt::format(
        "the face does not match the performer in '{}' (median texture residual {:.2f} over the last {} "
        "tracked frames, above mismatch_residual {:.2f}): somebody else, or a bundle from another performer?",
        bundle_, check_.median(), check_.frames(), check_.threshold());
  }

  std::unique_ptr<face::LandmarkDetector> detector_;
  face::OneEuroFilter filter_;
  face::HeadPoseEstimator pose_;
  bool filter_on_ = true;
  // The points of the 68-point layout that move fastest: the upper and lower lids (the eyes' corners, 36 39 42 45,
  // stay in the landmarks' filter) and the lips, outer and inner (48-67).
  static constexpr std::array<int, 28> kFastPoints = {37, 38, 40, 41, 43, 44, 46, 47, 48, 49, 50, 51, 52, 53,
                                                      54, 55, 56, 57, 58, 59, 60, 61, 62, 63, 64, 65, 66, 67};
  face::OneEuroFilter fast_filter_;
  face::OneEuroParams fast_params_;
  double fast_beta_ = 20;
  bool fast_on_ = true;
  Eigen::VectorXd fast_raw_ = Eigen::VectorXd::Zero(2 * kFastPoints.size());
  // The points the face's frame is taken from, which neither the lids nor the lips move: the nose (27-35) and the
  // eyes' corners (36 39 42 45).
  static constexpr std::array<int, 13> kAnchors = {27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 39, 42, 45};
  face::Points2 anchors_raw_ = face::Points2::Zero(static_cast<Eigen::Index>(kAnchors.size()), 2);
  face::Points2 anchors_smooth_ = face::Points2::Zero(static_cast<Eigen::Index>(kAnchors.size()), 2);
  // The anchors in the track's first frame: the face's frame.
  face::Points2 anchors_face_ = face::Points2::Zero(static_cast<Eigen::Index>(kAnchors.size()), 2);
  double face_eyes_ = 0;
  bool gaze_on_ = true;
  face::PupilLocator pupils_;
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
  face::PerformerCheck check_;
  std::string bundle_;
  PacketPool<FaceObservation> pool_;
  PacketPool<VideoFrame> patch_pool_;
  PacketPool<HeadPose> pose_pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(face_tracker, FaceTracker);

}  // namespace moodflow
