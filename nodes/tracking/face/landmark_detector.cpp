// LandmarkDetector (see landmark_detector.hpp). dlib's headers stay in this file.
#include "landmark_detector.hpp"

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/opencv/cv_image.h>
#include <filesystem>
#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/objdetect.hpp>

namespace moodflow::face {

struct LandmarkDetector::Impl {
  DetectorOptions opt;
  dlib::frontal_face_detector hog;
  cv::CascadeClassifier haar;
  dlib::shape_predictor predictor;
  cv::Mat small;
  bool tracking = false;
  LandmarkResult last;
  // The detector's box relative to the landmarks' bounding box, learnt at each detection, so a box
  // made from tracked landmarks looks like the boxes the predictor was trained on.
  float rel_x = 0, rel_y = 0, rel_w = 1, rel_h = 1;
  int since_detect = 0, since_verify = 0;

  // Landmarks from a detector box, and the box's framing relative to them for tracking.
  void anchor(const cv::Mat& gray, const std::pair<cv::Rect2f, double>& face, LandmarkResult& r) {
    r = LandmarkResult{};
    fit(gray, face.first, r);
    r.found = true;
    r.detected = true;
    r.confidence = static_cast<float>(std::clamp((face.second + 1.0) / 2.0, 0.3, 1.0));
    const cv::Rect2f lb = bbox(r.points);
    const cv::Rect2f& db = face.first;
    if (lb.width > 1 && lb.height > 1) {
      rel_x = (db.x - lb.x) / lb.width;
      rel_y = (db.y - lb.y) / lb.height;
      rel_w = db.width / lb.width;
      rel_h = db.height / lb.height;
    }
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

  void fit(const cv::Mat& gray, const cv::Rect2f& box, LandmarkResult& r) {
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
  std::vector<std::pair<cv::Rect2f, double>> detect(const cv::Mat& gray_full, cv::Rect roi = {}) {
    if (roi.area() == 0) roi = cv::Rect(0, 0, gray_full.cols, gray_full.rows);
    const cv::Mat gray = gray_full(roi);
    // In a region around a tracked face, scale so the face is ~100 px (HOG finds faces from ~80 px).
    const double s = roi.width == gray_full.cols ? opt.detect_scale : std::min(1.0, 240.0 / std::max(1, roi.width));
    cv::resize(gray, small, cv::Size(), s, s, cv::INTER_AREA);
    std::vector<std::pair<cv::Rect2f, double>> out;
    const double min_h = opt.min_face_fraction * gray.rows;
    if (opt.detector == "haar") {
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
    dlib::deserialize(opt.predictor_path) >> m->predictor;
  } catch (const std::exception& e) {
    return data_loss(fmt::format("{}: not a dlib shape predictor: {}", opt.predictor_path, e.what()));
  }
  if (m->predictor.num_parts() != 68) {
    return invalid_argument(fmt::format("{}: has {} landmarks, the tracker needs the 68-point iBUG model",
                                        opt.predictor_path, m->predictor.num_parts()));
  }
  if (opt.detector == "haar") {
    if (!m->haar.load(opt.haar_path)) {
      return not_found(fmt::format("{}: cannot load the Haar cascade (Debian package opencv-data installs it)", opt.haar_path));
    }
  } else {
    m->hog = dlib::get_frontal_face_detector();
  }
  return std::unique_ptr<LandmarkDetector>(new LandmarkDetector(std::move(m)));
}

void LandmarkDetector::reset() {
  impl_->tracking = false;
  impl_->since_detect = 0;
}

LandmarkResult LandmarkDetector::process(const cv::Mat& gray) {
  Impl& m = *impl_;
  LandmarkResult r;
  const cv::Rect2f frame(0, 0, static_cast<float>(gray.cols), static_cast<float>(gray.rows));
  bool need_detect = !m.tracking || (m.opt.redetect_every > 0 && ++m.since_detect >= m.opt.redetect_every);
  // Every few frames while tracking, the detector looks again in the region around the face: this
  // re-anchors a shape that drifted and notices a face that is gone (a shape predictor always returns a
  // shape, face or no face).
  if (!need_detect && m.opt.verify_every > 0 && ++m.since_verify >= m.opt.verify_every) {
    m.since_verify = 0;
    const cv::Rect2f lb = Impl::bbox(m.last.points);
    cv::Rect roi(cv::Point(static_cast<int>(lb.x - lb.width), static_cast<int>(lb.y - lb.height)),
                 cv::Size(static_cast<int>(3 * lb.width), static_cast<int>(3 * lb.height)));
    roi &= cv::Rect(0, 0, gray.cols, gray.rows);
    auto faces = roi.area() > 0 ? m.detect(gray, roi) : decltype(m.detect(gray)){};
    if (faces.empty()) {
      need_detect = true;
    } else {
      std::size_t best = 0;
      for (std::size_t i = 1; i < faces.size(); ++i) {
        if (faces[i].second > faces[best].second) best = i;
      }
      m.anchor(gray, faces[best], r);
      m.tracking = true;
      m.last = r;
      return r;
    }
  }
  if (!need_detect) {
    // Track: a box from the last landmarks, in the detector's framing.
    const cv::Rect2f lb = Impl::bbox(m.last.points);
    cv::Rect2f box(lb.x + m.rel_x * lb.width, lb.y + m.rel_y * lb.height, m.rel_w * lb.width, m.rel_h * lb.height);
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
      for (std::size_t i = 1; i < faces.size(); ++i) {
        if (faces[i].second > faces[best].second) best = i;
      }
    }
    m.anchor(gray, faces[best], r);
    m.since_verify = 0;
  }
  m.tracking = r.found;
  m.last = r;
  return r;
}

}  // namespace moodflow::face
