// Head pose from 2-D landmarks: cv::solvePnP (SOLVEPNP_ITERATIVE) against a generic 68-point 3-D face, Euler angles
// R = Rx(pitch)·Ry(yaw)·Rz(roll) in a y-up frame. Rigid motion removed from Eq. 1's shape, as its own stream. One
// estimator per stream; its buffers are sized at construction, solvePnP allocates small temporaries internally.
#include "tracking/model/head_pose.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <string>

namespace moodflow::face {
namespace {

constexpr double kDeg = 180.0 / std::numbers::pi;

// Generic mean face, 68 iBUG points, millimetres. These values are the mean 3-D face widely circulated with
// the 68-point landmark tools: `assets/model.txt` of github.com/yinguobing/head-pose-estimation (where it is
// read with z negated), `landmarks_68_3D` in DeepFaceLab's facelib/LandmarksProcessor.py, and other projects
// that call it OpenFace's "wild face" 68-landmark model; we could not trace it further back, so treat it as an
// approximate anthropometric mean (outer eye corners 91 mm apart, nose tip 37 mm in front of the jaw line's
// plane). Stored here in DeepFaceLab's orientation, which is the OpenCV camera frame for a frontal face:
// x to the image right (point 0, the subject's right jaw, at x < 0), y down (chin at y = +77), z away from the
// camera (nose tip at z = −37). Right-handed, so solvePnP never has to explain a mirrored face.
constexpr double kModel68[68][3] = {
    {-73.393523, -29.801432, 47.667532},   // 0
    {-72.775014, -10.949766, 45.909403},   // 1
    {-70.533638, 7.929818, 44.842580},     // 2
    {-66.850058, 26.074280, 43.141114},    // 3
    {-59.790187, 42.564390, 38.635298},    // 4
    {-48.368973, 56.481080, 30.750622},    // 5
    {-34.121101, 67.246992, 18.456453},    // 6
    {-17.875411, 75.056892, 3.609035},     // 7
    {0.098749, 77.061286, -0.881698},      // 8
    {17.477031, 74.758448, 5.181201},      // 9
    {32.648966, 66.929021, 19.176563},     // 10
    {46.372358, 56.311389, 30.770570},     // 11
    {57.343480, 42.419126, 37.628629},     // 12
    {64.388482, 25.455880, 40.886309},     // 13
    {68.212038, 6.990805, 42.281449},      // 14
    {70.486405, -11.666193, 44.142567},    // 15
    {71.375822, -30.365191, 47.140426},    // 16
    {-61.119406, -49.361602, 14.254422},   // 17
    {-51.287588, -58.769795, 7.268147},    // 18
    {-37.804800, -61.996155, 0.442051},    // 19
    {-24.022754, -61.033399, -6.606501},   // 20
    {-11.635713, -56.686759, -11.967398},  // 21
    {12.056636, -57.391033, -12.051204},   // 22
    {25.106256, -61.902186, -7.315098},    // 23
    {38.338588, -62.777713, -1.022953},    // 24
    {51.191007, -59.302347, 5.349435},     // 25
    {60.053851, -50.190255, 11.615746},    // 26
    {0.653940, -42.193790, -13.380835},    // 27
    {0.804809, -30.993721, -21.150853},    // 28
    {0.992204, -19.944596, -29.284036},    // 29
    {1.226783, -8.414541, -36.948060},     // 30
    {-14.772472, 2.598255, -20.132003},    // 31
    {-7.180239, 4.751589, -23.536684},     // 32
    {0.555920, 6.562900, -25.944448},      // 33
    {8.272499, 4.661005, -23.695741},      // 34
    {15.214351, 2.643046, -20.858157},     // 35
    {-46.047290, -37.471411, 7.037989},    // 36
    {-37.674688, -42.730510, 3.021217},    // 37
    {-27.883856, -42.711517, 1.353629},    // 38
    {-19.648268, -36.754742, -0.111088},   // 39
    {-28.272965, -35.134493, -0.147273},   // 40
    {-38.082418, -34.919043, 1.476612},    // 41
    {19.265868, -37.032306, -0.665746},    // 42
    {27.894191, -43.342445, 0.247660},     // 43
    {37.437529, -43.110822, 1.696435},     // 44
    {45.170805, -38.086515, 4.894163},     // 45
    {38.196454, -35.532024, 0.282961},     // 46
    {28.764989, -35.484289, -1.172675},    // 47
    {-28.916267, 28.612716, -2.240310},    // 48
    {-17.533194, 22.172187, -15.934335},   // 49
    {-6.684590, 19.029051, -22.611355},    // 50
    {0.381001, 20.721118, -23.748437},     // 51
    {8.375443, 19.035460, -22.721995},     // 52
    {18.876618, 22.394109, -15.610679},    // 53
    {28.794412, 28.079924, -3.217393},     // 54
    {19.057574, 36.298248, -14.987997},    // 55
    {8.956375, 39.634575, -22.554245},     // 56
    {0.381549, 40.395647, -23.591626},     // 57
    {-7.428895, 39.836405, -22.406106},    // 58
    {-18.160634, 36.677899, -15.121907},   // 59
    {-24.377490, 28.677771, -4.785684},    // 60
    {-6.897633, 25.475976, -20.893742},    // 61
    {0.340663, 26.014269, -22.220479},     // 62
    {8.444722, 25.326198, -21.025520},     // 63
    {24.474473, 28.323008, -5.712776},     // 64
    {8.449166, 30.596216, -20.671489},     // 65
    {0.205322, 31.408738, -21.903670},     // 66
    {-7.198266, 30.844876, -20.328022},    // 67
};

}  // namespace

CameraIntrinsics CameraIntrinsics::for_image(int width, int height) {
  CameraIntrinsics k;
  k.fx = k.fy = static_cast<double>(width);
  k.cx = 0.5 * (width - 1);
  k.cy = 0.5 * (height - 1);
  return k;
}

Eigen::Matrix3d rotation_from_euler_deg(double pitch_deg, double yaw_deg, double roll_deg) {
  const double p = pitch_deg / kDeg, y = yaw_deg / kDeg, r = roll_deg / kDeg;
  Eigen::Matrix3d rx, ry, rz;
  rx << 1, 0, 0, 0, std::cos(p), -std::sin(p), 0, std::sin(p), std::cos(p);
  ry << std::cos(y), 0, std::sin(y), 0, 1, 0, -std::sin(y), 0, std::cos(y);
  rz << std::cos(r), -std::sin(r), 0, std::sin(r), std::cos(r), 0, 0, 0, 1;
  return rx * ry * rz;
}

Eigen::Vector3d euler_deg_from_rotation(const Eigen::Matrix3d& r) {
  // R = Rx·Ry·Rz has R(0,2) = sin(yaw), R(1,2) = −sin(pitch)cos(yaw), R(2,2) = cos(pitch)cos(yaw),
  // R(0,1) = −cos(yaw)sin(roll), R(0,0) = cos(yaw)cos(roll).
  const double yaw = std::asin(std::clamp(r(0, 2), -1.0, 1.0));
  const double pitch = std::atan2(-r(1, 2), r(2, 2));
  const double roll = std::atan2(-r(0, 1), r(0, 0));
  return {pitch * kDeg, yaw * kDeg, roll * kDeg};
}

// OpenCV's camera frame (y down, z forward) and the reporting frame (y up, z toward the viewer) differ by F, a
// half turn about x; F·Rx(a)·F = Rx(a), F·Ry(a)·F = Ry(−a), F·Rz(a)·F = Rz(−a).
const Eigen::Matrix3d kFlipYZ = Eigen::Vector3d(1.0, -1.0, -1.0).asDiagonal();

Eigen::Matrix3d HeadPose::rotation() const { return rotation_from_euler_deg(pitch_deg, yaw_deg, roll_deg); }
Eigen::Matrix3d HeadPose::camera_rotation() const { return kFlipYZ * rotation() * kFlipYZ; }

const Points3& generic_face_model_68() {
  static const Points3 model = [] {
    Points3 m(68, 3);
    for (int i = 0; i < 68; ++i) {
      for (int j = 0; j < 3; ++j) m(i, j) = kModel68[i][j];
    }
    return m;
  }();
  return model;
}

const std::vector<int>& rigid_face_points() {
  static const std::vector<int> points = {27, 28, 29, 30, 31, 32, 33, 34, 35, 36, 39, 42, 45};
  return points;
}

HeadPoseEstimator::HeadPoseEstimator(const CameraIntrinsics& intrinsics, HeadPoseOptions options)
    : intrinsics_(intrinsics), options_(std::move(options)) {
  if (options_.points.empty()) {
    for (int i = 0; i < 68; ++i) indices_.push_back(i);
  } else {
    for (int i : options_.points) {
      if (i >= 0 && i < 68) indices_.push_back(i);
    }
  }
  const Points3& model = generic_face_model_68();
  object_.resize(indices_.size() * 3);
  image_.resize(indices_.size() * 2);
  for (std::size_t j = 0; j < indices_.size(); ++j) {
    for (int c = 0; c < 3; ++c) object_[3 * j + static_cast<std::size_t>(c)] = model(indices_[j], c);
  }
}

namespace {

struct Solution {
  Eigen::Vector3d rvec = Eigen::Vector3d::Zero();
  Eigen::Vector3d tvec = Eigen::Vector3d::Zero();
  double rms_px = INFINITY;
  bool valid = false;
};

// Runs solvePnP (flags, optionally from `start`) and scores the result by its reprojection RMS. A solution is
// valid when finite and in front of the camera. OpenCV exceptions land in `error`.
Solution solve_pnp(const cv::Mat& object, const cv::Mat& image, const cv::Matx33d& k, const Solution* start, int flags,
                   std::string& error) {
  Solution s;
  double r[3] = {0, 0, 0}, t[3] = {0, 0, 0};
  if (start != nullptr) {
    for (int i = 0; i < 3; ++i) {
      r[i] = start->rvec[i];
      t[i] = start->tvec[i];
    }
  }
  cv::Mat rvec(3, 1, CV_64F, r), tvec(3, 1, CV_64F, t);
  try {
    if (!cv::solvePnP(object, image, k, cv::noArray(), rvec, tvec, start != nullptr, flags)) return s;
  } catch (const std::exception& e) {
    error = e.what();
    return s;
  }
  // solvePnP may have replaced the headers' buffers; read through the headers.
  s.rvec = {rvec.at<double>(0), rvec.at<double>(1), rvec.at<double>(2)};
  s.tvec = {tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)};
  if (!s.rvec.allFinite() || !s.tvec.allFinite() || !(s.tvec.z() > 0.0)) return s;
  const double angle = s.rvec.norm();
  const Eigen::Matrix3d rot =
      angle > 0.0 ? Eigen::AngleAxisd(angle, s.rvec / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  double sum2 = 0.0;
  for (int j = 0; j < object.rows; ++j) {
    const Eigen::Vector3d c =
        rot * Eigen::Vector3d(object.at<double>(j, 0), object.at<double>(j, 1), object.at<double>(j, 2)) + s.tvec;
    if (!(c.z() > 0.0)) return s;  // a point behind the camera: not a real view of a face
    const double du = k(0, 0) * c.x() / c.z() + k(0, 2) - image.at<double>(j, 0);
    const double dv = k(1, 1) * c.y() / c.z() + k(1, 2) - image.at<double>(j, 1);
    sum2 += du * du + dv * dv;
  }
  s.rms_px = std::sqrt(sum2 / object.rows);
  s.valid = std::isfinite(s.rms_px);
  return s;
}

}  // namespace

Result<HeadPose> HeadPoseEstimator::estimate(const Points2& landmarks) {
  if (landmarks.rows() != 68) {
    return invalid_argument("head pose: expected 68 landmarks, got " + std::to_string(landmarks.rows()));
  }
  if (indices_.size() < 6) {
    return invalid_argument("head pose: at least 6 valid point indices are needed, got " +
                            std::to_string(indices_.size()));
  }
  if (!landmarks.allFinite()) return invalid_argument("head pose: landmarks are not finite");
  if (!(intrinsics_.fx > 0.0 && intrinsics_.fy > 0.0)) return invalid_argument("head pose: focal length must be > 0");
  const int n = static_cast<int>(indices_.size());
  for (int j = 0; j < n; ++j) {
    image_[2 * static_cast<std::size_t>(j)] = landmarks(indices_[static_cast<std::size_t>(j)], 0);
    image_[2 * static_cast<std::size_t>(j) + 1] = landmarks(indices_[static_cast<std::size_t>(j)], 1);
  }
  const cv::Mat object(n, 3, CV_64F, object_.data());
  const cv::Mat image(n, 2, CV_64F, image_.data());
  const cv::Matx33d k(intrinsics_.fx, 0, intrinsics_.cx, 0, intrinsics_.fy, intrinsics_.cy, 0, 0, 1);
  std::string error;

  Solution best;
  if (options_.warm_start && have_previous_) {
    Solution previous;
    previous.rvec = Eigen::Map<const Eigen::Vector3d>(rvec_);
    previous.tvec = Eigen::Map<const Eigen::Vector3d>(tvec_);
    best = solve_pnp(object, image, k, &previous, cv::SOLVEPNP_ITERATIVE, error);
  }
  if (!best.valid) {
    // Cold start. solvePnP's own initialisation (DLT) can land on the mirror solution behind the camera for a
    // shallow point set, so two starts are refined and the better kept: (a) a frontal face at the distance its
    // image size implies, (b) EPnP.
    Eigen::Vector2d img_c = Eigen::Vector2d::Zero();
    Eigen::Vector3d mdl_c = Eigen::Vector3d::Zero();
    for (int j = 0; j < n; ++j) {
      img_c += Eigen::Vector2d(image_[2 * j], image_[2 * j + 1]);
      mdl_c += Eigen::Vector3d(object_[3 * j], object_[3 * j + 1], object_[3 * j + 2]);
    }
    img_c /= n;
    mdl_c /= n;
    double img_s = 0.0, mdl_s = 0.0;
    for (int j = 0; j < n; ++j) {
      img_s += (Eigen::Vector2d(image_[2 * j], image_[2 * j + 1]) - img_c).squaredNorm();
      mdl_s += (Eigen::Vector2d(object_[3 * j], object_[3 * j + 1]) - mdl_c.head<2>()).squaredNorm();
    }
    Solution frontal;
    if (img_s > 0.0) {
      const double z = intrinsics_.fx * std::sqrt(mdl_s / img_s);
      frontal.tvec = Eigen::Vector3d((img_c.x() - intrinsics_.cx) * z / intrinsics_.fx,
                                     (img_c.y() - intrinsics_.cy) * z / intrinsics_.fy, z) -
                     mdl_c;
      const Solution a = solve_pnp(object, image, k, &frontal, cv::SOLVEPNP_ITERATIVE, error);
      if (a.valid && a.rms_px < best.rms_px) best = a;
    }
    const Solution e = solve_pnp(object, image, k, nullptr, cv::SOLVEPNP_EPNP, error);
    if (e.valid) {
      const Solution b = solve_pnp(object, image, k, &e, cv::SOLVEPNP_ITERATIVE, error);
      if (b.valid && b.rms_px < best.rms_px) best = b;
    }
  }
  if (!best.valid) {
    have_previous_ = false;
    return internal_error(error.empty() ? std::string("head pose: solvePnP found no solution in front of the camera")
                                        : "head pose: solvePnP failed: " + error);
  }
  for (int i = 0; i < 3; ++i) {
    rvec_[i] = best.rvec[i];
    tvec_[i] = best.tvec[i];
  }
  have_previous_ = true;
  last_rms_px_ = best.rms_px;

  const double angle = best.rvec.norm();
  const Eigen::Matrix3d r =
      angle > 0.0 ? Eigen::AngleAxisd(angle, best.rvec / angle).toRotationMatrix() : Eigen::Matrix3d::Identity();
  HeadPose pose;
  const Eigen::Vector3d e = euler_deg_from_rotation(kFlipYZ * r * kFlipYZ);
  pose.pitch_deg = e.x();
  pose.yaw_deg = e.y();
  pose.roll_deg = e.z();
  pose.translation_mm = best.tvec;
  return pose;
}

}  // namespace moodflow::face
