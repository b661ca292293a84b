// The training report of `moodflow train` (issue #9): BUNDLE/report/index.html, one self-contained page (inline CSS,
// no scripts) with its images beside it — PNG thumbnails (cv::imwrite) and SVG plots (svg_plot.hpp) — so the artist
// or engineer can see at a glance whether a performer trained well:
//   1. tracked landmarks on the first, middle and last tracked frame of every clip;
//   2. PCA variance: cumulative explained variance against component count, shape and texture, the cuts marked;
//   3. bilinear fit convergence: explained variance per iteration, and the clips' alignment costs;
//   4. expression vectors of each clip: the training clips factored frame by frame (as bilinear_factor does,
//      prior 1), α per expression over time, mean α and how often each clip is labelled its own expression;
//   5. keyshape contact sheets (the PNGs already in BUNDLE/keyshapes/);
//   6. pitch contour with segments: the first head-motion clip's f0 (raw and cleaned), segment and phrase bounds;
//   7. head-motion database coverage: segment lengths, pitch mean vs head rotation range, yaw vs pitch covered.
// A section without data says so. Everything here only reads the trained models; it takes well under a second.
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "bilinear/model/bilinear.hpp"
#include "bilinear/model/training.hpp"
#include "headmotion/model/motion.hpp"
#include "retarget/model/keyshapes.hpp"
#include "tracking/model/performer.hpp"

namespace moodflow::app {

struct ReportFrame {
  cv::Mat image;         // the frame (BGR or gray; not copied, only read)
  face::Points2 points;  // its landmarks, image pixels
  int index = 0;         // among the clip's tracked frames
  double time = 0;       // s from the clip's start
};

struct ReportClip {
  std::string expression, video;
  int decoded = 0, tracked = 0;      // frames decoded, frames with a face
  std::vector<ReportFrame> samples;  // a few tracked frames (start, middle, end)
  Eigen::MatrixXd y;                 // facial configuration per tracked frame (rows), as the bilinear model saw them
  std::vector<double> times;         // s, per row of y
};

struct ReportStep {
  std::string name, summary;
  double seconds = 0;
};

struct ReportInput {
  std::string bundle, training_file, performer;
  std::vector<ReportStep> steps;
  std::vector<ReportClip> clips;
  const face::PerformerModel* face = nullptr;
  const bilinear::BilinearModel* bilinear = nullptr;
  const bilinear::AlignedTable* aligned = nullptr;
  const std::vector<retarget::KeyshapeSet>* keyshapes = nullptr;
  // Head motion: the database and its clips (null / empty when the training file has no [[headmotion]]).
  const headmotion::MotionDatabase* motion = nullptr;
  const std::vector<headmotion::MotionClip>* motion_clips = nullptr;
  // Without head-motion clips, section 6 analyses this speech instead (the first training clip's audio), if any.
  std::vector<float> speech;
  int speech_rate = 0;
  std::string speech_name;
};

// Writes BUNDLE/report/ (replacing an earlier report there): index.html and its images. Returns the path of
// index.html, or the error of the first file that could not be written (naming it).
Result<std::string> write_report(const ReportInput& in);

}  // namespace moodflow::app
