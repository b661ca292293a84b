// Rendering a modified face back into its frame (the expression shader, paper §3.3 / Fig. 2): a piecewise-affine
// morph of the frame from the tracked landmarks to new ones, plus a gray-level texture change drawn over the
// new shape, blended into the frame without a visible boundary.
//
// The mesh is the performer's triangulation of the reference shape (ShapeFreeWarp::triangles()) extended by a
// ring of 8 anchor points on a box 1.5 × the face's size around it, which stay where they are: outside the ring
// the frame is untouched, inside it the morph is continuous, so a jaw that moves leaves no seam. The texture
// change is faded in over a band at the face's hull (Gaussian-feathered mask).
// Not thread-safe per instance (it keeps scratch); its own buffers are reused across frames (OpenCV's erode and
// Gaussian blur keep scratch of their own).
#pragma once

#include <array>
#include <moodflow/status.hpp>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>
#include <vector>

#include "tracking/model/performer.hpp"

namespace moodflow::shader {

class FaceMorph {
 public:
  explicit FaceMorph(const face::PerformerModel& model);

  // out = frame morphed from `from` to `to` (image pixels, the model's point count), plus `delta_patch` (CV_32FC1,
  // the model's patch size, in gray levels; may be empty) rendered at `to` and feathered. `model_to_image` maps
  // the model frame into the image (the inverse of FaceConfiguration::to_model), for placing the anchor ring.
  // frame: CV_8UC3 (BGR) or CV_8UC1; out gets the same type and size.
  Status render(const cv::Mat& frame, const face::Points2& from, const face::Points2& to,
                const face::Similarity& model_to_image, const cv::Mat& delta_patch, cv::Mat& out);

 private:
  const face::PerformerModel& m_;
  std::vector<std::array<int, 3>> tris_;  // over points 0..n−1 and the ring n..n+7
  face::Points2 ring_model_;               // the ring in the model frame
  face::Points2 src_, dst_;
  cv::Mat delta_, mask_, feather_;
  std::vector<cv::Point> poly_, hull_;
};

}  // namespace moodflow::shader
