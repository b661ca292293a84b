// Head pose (pitch/yaw/roll in degrees, translation in mm) from 68 landmarks and a generic 3-D face by cv::solvePnP:
// the rigid motion that Eq. 1's similarity alignment removes from the shape, as its own stream. One estimator per
// stream (not thread-safe); its buffers are sized once, but solvePnP allocates small temporaries internally.
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <vector>

#include "tracking/model/procrustes.hpp"

namespace moodflow::face {

// Pinhole intrinsics in pixels (no distortion).
struct CameraIntrinsics {
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  // The usual uncalibrated guess: focal length = image width, principal point = image centre
  // ((w − 1)/2, (h − 1)/2 with pixel centres at integers).
  static CameraIntrinsics for_image(int width, int height);
};

// Conventions. Angles are reported in a right-handed frame with x to the viewer's right, y up and z toward the
// viewer (OpenGL's camera frame), as the project's reference head-pose data (../shared/data/*/headpose_3dmm) are:
// on MEAD M030 (741 frames) our angles from its face-api landmarks correlate with that data at r = 0.88 (pitch),
// 0.81 (yaw), 0.99 (roll), where OpenCV-frame angles would negate yaw and roll (test
// HeadPose.AgreesInSignWithTheReferenceHeadPoseData). The head's rotation in that frame is
//   R = Rx(pitch) · Ry(yaw) · Rz(roll)
// (right-handed rotations about x, y, z, applied to the head in the order z, y, x), the identity being a face
// looking straight into the camera. As a viewer of the image sees it:
//   pitch > 0: the face turns down (forehead toward the camera, the nose tip moves down in the image);
//   yaw   > 0: the face turns toward the image's right (the subject's own left);
//   roll  > 0: the face rotates counter-clockwise in the image.
// translation_mm is in OpenCV's camera frame instead (x right, y down, z forward: z is the distance), because
// that is what projection needs: X_cam = camera_rotation() · X_head + translation_mm, X_head being the generic
// face's coordinates (below). The head origin is about the middle of the head, behind the nose bridge, and
// distances are *for the generic face's size* (a smaller real face reads as farther).
struct HeadPose {
  double pitch_deg = 0.0;
  double yaw_deg = 0.0;
  double roll_deg = 0.0;
  Eigen::Vector3d translation_mm = Eigen::Vector3d::Zero();

  // R in the reporting (y-up) frame: rotation_from_euler_deg(pitch, yaw, roll).
  Eigen::Matrix3d rotation() const;
  // The same rotation in OpenCV's camera frame: F·R·F with F = diag(1, −1, −1).
  Eigen::Matrix3d camera_rotation() const;
};

// R = Rx(pitch) · Ry(yaw) · Rz(roll), degrees.
Eigen::Matrix3d rotation_from_euler_deg(double pitch_deg, double yaw_deg, double roll_deg);
// The inverse, (pitch, yaw, roll) in degrees, yaw in [−90, 90] (gimbal lock at |yaw| = 90°).
Eigen::Vector3d euler_deg_from_rotation(const Eigen::Matrix3d& r);

// The generic 3-D face: 68 points in iBUG/dlib order, millimetres, in OpenCV's camera frame for a frontal face
// (x to the image right, y down, z away from the camera).
using Points3 = Eigen::Matrix<double, Eigen::Dynamic, 3>;
const Points3& generic_face_model_68();
// Points that barely move with expression (nose bridge and base, the four eye corners; 13 points): a steadier
// choice than all 68 when the jaw contour slides with yaw or the mouth opens, at the cost of depth leverage.
const std::vector<int>& rigid_face_points();

struct HeadPoseOptions {
  // Refine from the previous frame's pose (after a success); otherwise every frame is a cold start (below).
  bool warm_start = true;
  // Indices of the landmarks to fit (≥ 6); empty = all 68.
  std::vector<int> points;
};

class HeadPoseEstimator {
 public:
  HeadPoseEstimator() : HeadPoseEstimator(CameraIntrinsics::for_image(640, 480)) {}
  explicit HeadPoseEstimator(const CameraIntrinsics& intrinsics, HeadPoseOptions options = {});

  void set_intrinsics(const CameraIntrinsics& intrinsics) { intrinsics_ = intrinsics; }
  const CameraIntrinsics& intrinsics() const { return intrinsics_; }
  // Forgets the warm start (after a lost track).
  void reset() { have_previous_ = false; }

  // Pose from 68 landmarks in image pixels. With a previous success and warm_start, one Levenberg–Marquardt
  // refinement from the previous pose; otherwise (or if that fails) a cold start that refines two
  // initialisations, a frontal face at the distance the landmarks' size implies and EPnP, keeping the one with
  // the lower reprojection error (solvePnP's own DLT start can return the mirror pose behind the camera).
  // Errors: wrong point count, non-finite input, or no solution in front of the camera; exceptions from OpenCV
  // are caught and returned as internal errors.
  Result<HeadPose> estimate(const Points2& landmarks);
  // RMS reprojection error (pixels) over the fitted points of the last successful estimate: a fit-quality
  // signal (generic face vs this face, plus landmark noise).
  double last_rms_px() const { return last_rms_px_; }

 private:
  CameraIntrinsics intrinsics_;
  HeadPoseOptions options_;
  std::vector<int> indices_;
  std::vector<double> object_;  // n × 3 row-major
  std::vector<double> image_;   // n × 2 row-major
  double rvec_[3] = {0, 0, 0};
  double tvec_[3] = {0, 0, 0};
  bool have_previous_ = false;
  double last_rms_px_ = 0.0;
};

}  // namespace moodflow::face
