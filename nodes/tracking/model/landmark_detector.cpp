// LandmarkDetector (see landmark_detector.hpp). dlib's headers stay in this file.
#include "landmark_detector.hpp"

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/opencv/cv_image.h>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

#include "tracking/model/procrustes.hpp"

namespace moodflow::face {

// The verify search: a region kVerifyRegion × the landmarks' box around the track, scaled to kVerifyWidth px
// wide (the face then spans about kVerifyWidth / kVerifyRegion px; HOG's window is 80 px).
constexpr float kVerifyRegion = 2.0f;

// The index of the highest-scoring detection (faces is not empty).
std::size_t strongest(const std::vector<std::pair<cv::Rect2f, double>>& faces) {
  std::size_t best = 0;
  for (std::size_t i = 1; i < faces.size(); ++i)
    if (faces[i].second > faces[best].second) best = i;
  return best;
}
constexpr double kVerifyWidth = 200.0;

struct LandmarkDetector::Impl {
  DetectorOptions opt;
  dlib::frontal_face_detector hog;
  cv::CascadeClassifier haar;
  dlib::shape_predictor predictor;
  cv::Mat small;
  bool tracking = false;
  LandmarkResult last;
  // The detector's box and the landmarks fitted in it, at the last detection. While tracking, the box for
  // the next frame is that box moved by the similarity taking the anchor's rigid points (brows, eyes, nose:
  // not the jaw or the mouth, which move with speech) onto the last frame's: a box framed like the boxes the
  // predictor was trained on, which does not breathe with the mouth (a box from the landmarks' bounding box
  // would grow with every open mouth and drift).
  cv::Rect2f anchor_box;
  Points2 anchor_rigid, last_rigid;
  static constexpr std::array<int, 31> kRigid = {17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32,
                                                 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47};
  static void rigid_points(const std::array<float, 136>& p, Points2& out) {
    out.resize(static_cast<Eigen::Index>(kRigid.size()), 2);
    for (std::size_t i = 0; i < kRigid.size(); ++i) {
      out(static_cast<Eigen::Index>(i), 0) = p[static_cast<std::size_t>(2 * kRigid[i])];
      out(static_cast<Eigen::Index>(i), 1) = p[static_cast<std::size_t>(2 * kRigid[i] + 1)];
    }
  }
  cv::Rect2f tracked_box() {
    rigid_points(last.points, last_rigid);
    const Similarity t = align_similarity(anchor_rigid, last_rigid);
    const Eigen::Vector2d c = t.apply(Eigen::Vector2d(anchor_box.x + 0.5 * anchor_box.width,
                                                     anchor_box.y + 0.5 * anchor_box.height));
    const float w = static_cast<float>(t.scale * anchor_box.width), h = static_cast<float>(t.scale * anchor_box.height);
    return {static_cast<float>(c.x()) - 0.5f * w, static_cast<float>(c.y()) - 0.5f * h, w, h};
  }
  int since_detect = 0, since_verify = 0;
  int levels_in_model = 0;

  // The background verify search (verify_in_background): one job at a time, on a copy of the frame.
  struct Verify {
    std::thread worker;
    std::mutex mu;
    std::condition_variable cv;
    bool pending = false, done = false, stop = false;
    cv::Mat gray, small;
    dlib::frontal_face_detector hog;
    cv::CascadeClassifier haar;
    cv::Rect roi;
    bool found = false;
    std::pair<cv::Rect2f, double> face;
    LandmarkResult fit;
  } bg;

  ~Impl() {
    if (bg.worker.joinable()) {
      {
        std::lock_guard<std::mutex> l(bg.mu);
        bg.stop = true;
      }
      bg.cv.notify_all();
      bg.worker.join();
    }
  }

  void worker_loop() {
    std::unique_lock<std::mutex> l(bg.mu);
    for (;;) {
      bg.cv.wait(l, [&] { return bg.stop || (bg.pending && !bg.done); });
      if (bg.stop) return;
      l.unlock();
      auto faces = detect(bg.gray, bg.roi, bg.small, bg.hog, bg.haar);
      bool found = !faces.empty();
      if (found) {
        bg.face = faces[strongest(faces)];
        bg.fit = LandmarkResult{};
        fit(bg.gray, bg.face.first, bg.fit);
      }
      l.lock();
      bg.found = found;
      bg.done = true;
      bg.cv.notify_all();
    }
  }

  void start_verify(const cv::Mat& gray, const cv::Rect& roi) {
    if (!bg.worker.joinable()) {
      if (opt.detector == Detector::kHaar) {
        bg.haar.load(opt.haar_path);
      } else {
        bg.hog = hog;
      }
      bg.worker = std::thread([this] { worker_loop(); });
    }
    {
      std::lock_guard<std::mutex> l(bg.mu);
      gray.copyTo(bg.gray);
      bg.roi = roi;
      bg.pending = true;
      bg.done = false;
    }
    bg.cv.notify_all();
  }

  // Waits for a pending search; true when there was one, with `found` and the face in bg.
  bool finish_verify() {
    std::unique_lock<std::mutex> l(bg.mu);
    if (!bg.pending) return false;
    bg.cv.wait(l, [&] { return bg.done; });
    bg.pending = false;
    return true;
  }

  // Landmarks from a detector box, and the box's framing relative to them for tracking.
  void anchor(const cv::Mat& gray, const std::pair<cv::Rect2f, double>& face, LandmarkResult& r) {
    r = LandmarkResult{};
    fit(gray, face.first, r);
    r.found = true;
    r.detected = true;
    r.confidence = static_cast<float>(std::clamp((face.second + 1.0) / 2.0, 0.3, 1.0));
    anchor_box = face.first;
    rigid_points(r.points, anchor_rigid);
  }

  // The region the detector searches around a face box (kVerifyRegion × its size), inside the frame.
  static cv::Rect verify_region(const cv::Rect2f& b, const cv::Mat& gray) {
    const float mx = 0.5f * (kVerifyRegion - 1) * b.width, my = 0.5f * (kVerifyRegion - 1) * b.height;
    const cv::Rect roi(cv::Point(static_cast<int>(b.x - mx), static_cast<int>(b.y - my)),
                       cv::Size(static_cast<int>(kVerifyRegion * b.width), static_cast<int>(kVerifyRegion * b.height)));
    return roi & cv::Rect(0, 0, gray.cols, gray.rows);
  }

  static cv::Rect2f bbox(const std::array<float, 136>& p) {
    float x0 = p[0], x1 = p[0], y0 = p[1], y1 = p[1];
    for (int i = 0; i < 68; ++i) {
      x0 = std::min(x0, p[2 * i]);
      x1 = std::max(x1, p[2 * i]);
      y0 = std::min(y0, p[2 * i + 1]);
      y1 = std::max(y1, p[2 * i + 1]);
    }
    return {x0, y0, x1 - x0, y1 - y0};
  }

  void fit(const cv::Mat& gray, const cv::Rect2f& box, LandmarkResult& r) const {
    dlib::cv_image<unsigned char> img(cvIplImage(gray));
    const dlib::rectangle rect(static_cast<long>(box.x), static_cast<long>(box.y), static_cast<long>(box.x + box.width),
                               static_cast<long>(box.y + box.height));
    const dlib::full_object_detection s = predictor(img, rect);
    for (unsigned i = 0; i < 68 && i < s.num_parts(); ++i) {
      r.points[2 * i] = static_cast<float>(s.part(i).x());
      r.points[2 * i + 1] = static_cast<float>(s.part(i).y());
    }
    r.box = box;
  }

  // Detected faces (boxes in full-frame pixels) with scores; `roi` limits the search (empty: everywhere).
  std::vector<std::pair<cv::Rect2f, double>> detect(const cv::Mat& gray_full, cv::Rect roi = {}) { return detect(gray_full, roi, small, hog, haar); }
  // With the caller's buffer and detectors (the background search has its own copies: dlib's and OpenCV's
  // detectors keep scratch state).
  std::vector<std::pair<cv::Rect2f, double>> detect(const cv::Mat& gray_full, cv::Rect roi, cv::Mat& small, dlib::frontal_face_detector& hog,
                                                    cv::CascadeClassifier& haar) const {
    if (roi.area() == 0) roi = cv::Rect(0, 0, gray_full.cols, gray_full.rows);
    const cv::Mat gray = gray_full(roi);
    // In a region around a tracked face, scale so the face is ~100 px (HOG finds faces from ~80 px).
    const double s = roi.width == gray_full.cols ? opt.detect_scale : std::min(1.0, kVerifyWidth / std::max(1, roi.width));
    cv::resize(gray, small, cv::Size(), s, s, cv::INTER_AREA);
    std::vector<std::pair<cv::Rect2f, double>> out;
    const double min_h = opt.min_face_fraction * gray.rows;
    if (opt.detector == Detector::kHaar) {
      std::vector<cv::Rect> faces;
      std::vector<int> levels;
      std::vector<double> weights;
      haar.detectMultiScale(small, faces, levels, weights, 1.1, 3, 0, cv::Size(), cv::Size(), true);
      for (std::size_t i = 0; i < faces.size(); ++i) {
        cv::Rect2f b(faces[i].x / s + roi.x, faces[i].y / s + roi.y, faces[i].width / s, faces[i].height / s);
        if (b.height >= min_h) out.push_back({b, i < weights.size() ? weights[i] : 1.0});
      }
      return out;
    }
    dlib::cv_image<unsigned char> img(cvIplImage(small));
    std::vector<dlib::rect_detection> dets;
    hog(img, dets, 0.0);
    for (const auto& d : dets) {
      cv::Rect2f b(static_cast<float>(d.rect.left() / s + roi.x), static_cast<float>(d.rect.top() / s + roi.y),
                   static_cast<float>(d.rect.width() / s), static_cast<float>(d.rect.height() / s));
      if (b.height >= min_h) out.push_back({b, d.detection_confidence});
    }
    return out;
  }
};

LandmarkDetector::LandmarkDetector(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
LandmarkDetector::~LandmarkDetector() = default;

Result<std::unique_ptr<LandmarkDetector>> LandmarkDetector::create(const DetectorOptions& opt) {
  auto m = std::make_unique<Impl>();
  m->opt = opt;
  if (!std::filesystem::exists(opt.predictor_path)) {
    return not_found(fmt::format("{}: no such landmark model (Debian package libdlib-data installs it)", opt.predictor_path));
  }
  try {
    if (opt.cascade_levels <= 0) {
      dlib::deserialize(opt.predictor_path) >> m->predictor;
    } else {
      // The first `cascade_levels` levels of the cascade only: read the model's parts as dlib writes them
      // (version, initial shape, forests, anchors, deltas), keep the leading levels, and read that back.
      std::ifstream in(opt.predictor_path, std::ios::binary);
      int version = 0;
      dlib::matrix<float, 0, 1> initial;
      std::vector<std::vector<dlib::impl::regression_tree>> forests;
      std::vector<std::vector<unsigned long>> anchors;
      std::vector<std::vector<dlib::vector<float, 2>>> deltas;
      dlib::deserialize(version, in);
      dlib::deserialize(initial, in);
      dlib::deserialize(forests, in);
      dlib::deserialize(anchors, in);
      dlib::deserialize(deltas, in);
      m->levels_in_model = static_cast<int>(forests.size());
      const std::size_t keep = std::min<std::size_t>(forests.size(), static_cast<std::size_t>(opt.cascade_levels));
      forests.resize(keep), anchors.resize(keep), deltas.resize(keep);
      std::ostringstream out;
      dlib::serialize(version, out);
      dlib::serialize(initial, out);
      dlib::serialize(forests, out);
      dlib::serialize(anchors, out);
      dlib::serialize(deltas, out);
      std::istringstream back(out.str());
      dlib::deserialize(m->predictor, back);
    }
  } catch (const std::exception& e) {
    return data_loss(fmt::format("{}: not a dlib shape predictor: {}", opt.predictor_path, e.what()));
  }
  if (m->predictor.num_parts() != 68) {
    return invalid_argument(fmt::format("{}: has {} landmarks, the tracker needs the 68-point iBUG model",
                                        opt.predictor_path, m->predictor.num_parts()));
  }
  if (opt.detector == Detector::kHaar) {
    if (!m->haar.load(opt.haar_path)) {
      return not_found(fmt::format("{}: cannot load the Haar cascade (Debian package opencv-data installs it)", opt.haar_path));
    }
  } else {
    m->hog = dlib::get_frontal_face_detector();
  }
  return std::unique_ptr<LandmarkDetector>(new LandmarkDetector(std::move(m)));
}

void LandmarkDetector::reset() {
  impl_->finish_verify();
  impl_->tracking = false;
  impl_->since_detect = 0;
}

LandmarkResult LandmarkDetector::process(const cv::Mat& gray) {
  Impl& m = *impl_;
  LandmarkResult r;
  const cv::Rect2f frame(0, 0, static_cast<float>(gray.cols), static_cast<float>(gray.rows));
  bool need_detect = !m.tracking || (m.opt.redetect_every > 0 && ++m.since_detect >= m.opt.redetect_every);
  // A background search started on the last frame: its face re-anchors the track (the anchor's rigid points are
  // that frame's, so the similarity to the last frame's points carries the box forward); no face there: detect.
  if (m.finish_verify() && m.tracking) {
    if (!m.bg.found) {
      need_detect = true;
    } else {
      m.anchor_box = m.bg.face.first;
      Impl::rigid_points(m.bg.fit.points, m.anchor_rigid);
      m.last.confidence = static_cast<float>(std::clamp((m.bg.face.second + 1.0) / 2.0, 0.3, 1.0));
    }
  }
  // Every few frames while tracking, the detector looks again in the region around the face: this
  // re-anchors a shape that drifted and notices a face that is gone (a shape predictor always returns a
  // shape, face or no face). In the background, the search runs while this frame is tracked.
  if (!need_detect && m.opt.verify_every > 0 && m.opt.verify_in_background && ++m.since_verify >= m.opt.verify_every) {
    m.since_verify = 0;
    const cv::Rect roi = m.verify_region(Impl::bbox(m.last.points), gray);
    if (roi.area() > 0) m.start_verify(gray, roi);
  }
  if (!need_detect && m.opt.verify_every > 0 && !m.opt.verify_in_background && ++m.since_verify >= m.opt.verify_every) {
    m.since_verify = 0;
    const cv::Rect roi = m.verify_region(Impl::bbox(m.last.points), gray);
    auto faces = roi.area() > 0 ? m.detect(gray, roi) : decltype(m.detect(gray)){};
    if (faces.empty()) {
      need_detect = true;
    } else {
      m.anchor(gray, faces[strongest(faces)], r);
      m.tracking = true;
      m.last = r;
          return r;
    }
  }
  if (!need_detect) {
    // Track: the detector's box moved with the face (see tracked_box()).
    const cv::Rect2f lb = Impl::bbox(m.last.points);
    const cv::Rect2f box = m.tracked_box();
    if ((box & frame).area() < 0.5f * box.area()) {
      need_detect = true;  // mostly out of the frame: look again
    } else {
      m.fit(gray, box, r);
      const cv::Rect2f nb = Impl::bbox(r.points);
      const float iou = (nb & lb).area() / std::max(1.0f, (nb | lb).area());
      r.confidence = m.last.confidence * 0.9f + 0.1f * iou;
      // A face has texture; a blank or saturated region where the face was does not.
      cv::Scalar mean, sd;
      const cv::Rect roi = cv::Rect(nb) & cv::Rect(0, 0, gray.cols, gray.rows);
      if (roi.area() > 0) cv::meanStdDev(gray(roi), mean, sd);
      if (iou < 0.5f || r.confidence < m.opt.lost_below || roi.area() == 0 || sd[0] < m.opt.min_texture) {
        need_detect = true;  // the shape jumped or collapsed: the face is probably gone
      } else {
        r.found = true;
      }
    }
  }
  if (need_detect) {
    m.finish_verify();  // a search in flight (started this frame) is moot now
    m.since_detect = 0;
    auto faces = m.detect(gray);
    if (faces.empty()) {
      m.tracking = false;
      return LandmarkResult{};
    }
    // Several faces: the one nearest the last track (or the strongest when there was none).
    std::size_t best = 0;
    if (m.tracking || m.last.found) {
      const cv::Point2f c(m.last.box.x + m.last.box.width / 2, m.last.box.y + m.last.box.height / 2);
      float bd = 1e30f;
      for (std::size_t i = 0; i < faces.size(); ++i) {
        const cv::Point2f fc(faces[i].first.x + faces[i].first.width / 2, faces[i].first.y + faces[i].first.height / 2);
        const float d = std::hypot(fc.x - c.x, fc.y - c.y);
        if (d < bd) {
          bd = d;
          best = i;
        }
      }
    } else {
      best = strongest(faces);
    }
    // The whole-frame search runs coarse (detect_scale); a second look in the region around the face, at the
    // verify resolution, gives the box the predictor does best with (on CREMA-D, a coarse box gives 20-25%
    // error on the first frame, the refined one 4%).
    auto refined = m.detect(gray, m.verify_region(faces[best].first, gray));
    if (!refined.empty()) faces[best].first = refined[strongest(refined)].first;
    m.anchor(gray, faces[best], r);
    m.since_verify = 0;
  }
  m.tracking = r.found;
  m.last = r;
  return r;
}

}  // namespace moodflow::face
