// Face detection and 68-point landmarks for one frame: dlib's HOG face detector (or an OpenCV Haar
// cascade) finds a face when there is none to track; dlib's shape predictor (an ensemble of regression
// trees, Kazemi & Sullivan 2014) places the 68 iBUG points. Between detections the face box follows the
// last landmarks. Engine-free (OpenCV + dlib; dlib stays inside the .cpp). One caller thread at a time (a
// background verify search runs on the detector's own worker thread); buffers are reused.
#pragma once

#include <array>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "moodflow/status.hpp"

namespace moodflow::face {

// The face detector that finds a face when there is none to track.
enum class Detector { kHog, kHaar };  // dlib's HOG detector, or an OpenCV Haar cascade

struct DetectorOptions {
  std::string predictor_path = "/usr/share/dlib/shape_predictor_68_face_landmarks.dat";
  Detector detector = Detector::kHog;
  std::string haar_path = "/usr/share/opencv4/haarcascades/haarcascade_frontalface_default.xml";
  double detect_scale = 0.5;       // the detector runs on the frame scaled by this (speed)
  double min_face_fraction = 0.1;  // faces smaller than this fraction of the frame height are ignored
  double lost_below = 0.25;        // a tracked shape whose fit score falls below this is lost
  int redetect_every = 0;          // also re-detect on the whole frame every N frames (0: only when lost)
  int verify_every = 5;            // look for the face again around the track every N frames (0: never)
  // true: the verify search runs on a worker thread while the frame is tracked, and its result re-anchors the next
  // frame (which waits for it: deterministic, and in live mode the search overlaps the wait for the next frame, so
  // it leaves the per-frame latency); false: inline, re-anchoring the frame it searched.
  bool verify_in_background = true;
  // With verify_in_background: true, the next frame waits for the search (deterministic); false, no frame waits for
  // it, and its result re-anchors the first frame after it is done (live: a search slowed by a busy machine never
  // delays a frame; which frame it re-anchors then depends on timing).
  bool verify_waits = true;
  // With verify_in_background: the search a frame asks for waits for release_search(), which the caller calls once
  // its own work on the frame is done, so that the search runs in the time before the next frame and does not share
  // the cores with the rest of the frame (live). The next process() releases a search still held.
  bool hold_search = false;
  // Use only the first N levels of the shape predictor's cascade (0: all; the iBUG model has 15). Each level is 500
  // regression trees whose leaves are spread over ~100 MB: in live mode, where a frame arrives after 33 ms of other
  // work, the trees are out of cache and the predictor's time is memory time, so fewer levels cost proportionally
  // less, for a somewhat coarser fit (bench/latency.sh, tests/tracking measure both).
  int cascade_levels = 0;
  double min_texture = 6.0;        // gray-level std-dev below which the tracked region is not a face
};

struct LandmarkResult {
  bool found = false;
  bool detected = false;  // came from the detector this frame (false: tracked)
  float confidence = 0;
  std::array<float, 136> points{};  // x0, y0, ... x67, y67
  cv::Rect2f box;
};

class LandmarkDetector {
 public:
  ~LandmarkDetector();
  LandmarkDetector(const LandmarkDetector&) = delete;
  LandmarkDetector& operator=(const LandmarkDetector&) = delete;
  // Errors name the model file (missing, unreadable, not a 68-point predictor).
  static Result<std::unique_ptr<LandmarkDetector>> create(const DetectorOptions& opt);
  // The shape predictor `create` loaded, as dlib serialises it (tests compare it with dlib's own reader's).
  std::string predictor_bytes() const;
  // The HOG face detector it loaded, likewise (against dlib::get_frontal_face_detector()).
  std::string face_detector_bytes() const;

  // `gray` is the frame as 8-bit gray. Picks the face nearest the last track when several are found.
  LandmarkResult process(const cv::Mat& gray);
  // Starts the background search the last process() asked for, when DetectorOptions::hold_search holds it.
  void release_search();
  void reset();

 private:
  struct Impl;
  explicit LandmarkDetector(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace moodflow::face
