// Head pose from the landmarks and a generic 3-D face: the sign conventions as documented, known poses projected by
// OpenCV (cv::projectPoints, not the library's Euler code), noisy landmarks, warm starts, the reference pose data.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/QR>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "alloc_counter.hpp"
#include "face_fixtures.hpp"
#include "common/data.hpp"
#include "tracking/model/head_pose.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;

// Projects the generic model with a pose built without the library's Euler code: explicit axis rotations composed
// as documented (Rx·Ry·Rz in the y-up frame), carried into OpenCV's y-down camera frame by F = diag(1, −1, −1),
// turned into a Rodrigues vector and projected by OpenCV.
Points2 project_model(double pitch, double yaw, double roll, const Eigen::Vector3d& t, const CameraIntrinsics& k) {
  const double p = pitch / kDeg, y = yaw / kDeg, r = roll / kDeg;
  const cv::Matx33d rx(1, 0, 0, 0, std::cos(p), -std::sin(p), 0, std::sin(p), std::cos(p));
  const cv::Matx33d ry(std::cos(y), 0, std::sin(y), 0, 1, 0, -std::sin(y), 0, std::cos(y));
  const cv::Matx33d rz(std::cos(r), -std::sin(r), 0, std::sin(r), std::cos(r), 0, 0, 0, 1);
  const cv::Matx33d flip(1, 0, 0, 0, -1, 0, 0, 0, -1);
  const cv::Matx33d rot = flip * (rx * ry * rz) * flip;
  cv::Vec3d rvec;
  cv::Rodrigues(rot, rvec);
  std::vector<cv::Point3d> obj;
  const Points3& m = generic_face_model_68();
  for (int i = 0; i < 68; ++i) obj.emplace_back(m(i, 0), m(i, 1), m(i, 2));
  const cv::Matx33d cam(k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1);
  std::vector<cv::Point2d> img;
  cv::projectPoints(obj, rvec, cv::Vec3d(t.x(), t.y(), t.z()), cam, cv::noArray(), img);
  Points2 out(68, 2);
  for (int i = 0; i < 68; ++i) out.row(i) << img[static_cast<std::size_t>(i)].x, img[static_cast<std::size_t>(i)].y;
  return out;
}

TEST(HeadPose, GenericModelIsAPlausibleFrontalFace) {
  const Points3& m = generic_face_model_68();
  ASSERT_EQ(m.rows(), 68);
  EXPECT_LT(m(36, 0), m(45, 0));                           // subject's right eye on the image left
  EXPECT_GT(m(8, 1), m(30, 1));                            // chin below the nose tip (y down)
  EXPECT_LT(m(30, 2), m(0, 2));                            // nose tip nearer the camera than the jaw (z forward)
  EXPECT_NEAR((m.row(45) - m.row(36)).norm(), 91.2, 1.0);  // outer eye corners, mm
}

TEST(HeadPose, SignConventionsAsDocumented) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(640, 480);
  const Eigen::Vector3d t(0, 0, 600);
  const Points2 front = project_model(0, 0, 0, t, k);
  auto nose_minus_eyes = [](const Points2& p) { return Eigen::Vector2d(p.row(30) - 0.5 * (p.row(36) + p.row(45))); };
  // pitch > 0: nose tip moves down in the image relative to the eyes.
  EXPECT_GT(nose_minus_eyes(project_model(15, 0, 0, t, k)).y(), nose_minus_eyes(front).y() + 3.0);
  // yaw > 0: the nose tip moves toward the image right.
  EXPECT_GT(nose_minus_eyes(project_model(0, 20, 0, t, k)).x(), nose_minus_eyes(front).x() + 3.0);
  // roll > 0: counter-clockwise in the image: the eye corner on the image right (45) goes up.
  const Points2 rolled = project_model(0, 0, 15, t, k);
  EXPECT_LT(rolled(45, 1) - rolled(36, 1), -10.0);
  // camera_rotation() is the OpenCV-frame matrix that projects the model as the estimate saw it.
  HeadPoseEstimator est(k);
  const Result<HeadPose> pose = est.estimate(project_model(12, -25, 7, {10, 5, 600}, k));
  ASSERT_TRUE(pose.is_ok());
  const Eigen::Vector3d nose_cam =
      pose->camera_rotation() * generic_face_model_68().row(30).transpose() + pose->translation_mm;
  const Points2 seen = project_model(12, -25, 7, {10, 5, 600}, k);
  EXPECT_NEAR(k.fx * nose_cam.x() / nose_cam.z() + k.cx, seen(30, 0), 1e-6);
  EXPECT_NEAR(k.fy * nose_cam.y() / nose_cam.z() + k.cy, seen(30, 1), 1e-6);
  // And the library's own composition matches the explicit one.
  const Eigen::Matrix3d r = rotation_from_euler_deg(10, -20, 30);
  const Eigen::Matrix3d expected =
      (Eigen::AngleAxisd(10 / kDeg, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(-20 / kDeg, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(30 / kDeg, Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  EXPECT_LT((r - expected).cwiseAbs().maxCoeff(), 1e-12);
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-80.0, 80.0);
  for (int i = 0; i < 100; ++i) {
    const Eigen::Vector3d e(u(rng), u(rng), u(rng));
    EXPECT_LT((euler_deg_from_rotation(rotation_from_euler_deg(e.x(), e.y(), e.z())) - e).cwiseAbs().maxCoeff(), 1e-9);
  }
}

TEST(HeadPose, RecoversKnownPosesFromExactProjections) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(640, 480);
  HeadPoseEstimator est(k, {.warm_start = false});
  double worst = 0.0, worst_t = 0.0;
  for (double pitch : {-20.0, 0.0, 15.0}) {
    for (double yaw : {-35.0, -10.0, 0.0, 20.0, 40.0}) {
      for (double roll : {-15.0, 0.0, 10.0}) {
        const Eigen::Vector3d t(30.0, -20.0, 650.0);
        const Result<HeadPose> pose = est.estimate(project_model(pitch, yaw, roll, t, k));
        ASSERT_TRUE(pose.is_ok()) << pose.status().message();
        worst = std::max(
            {worst, std::abs(pose->pitch_deg - pitch), std::abs(pose->yaw_deg - yaw), std::abs(pose->roll_deg - roll)});
        worst_t = std::max(worst_t, (pose->translation_mm - t).norm());
      }
    }
  }
  std::printf("  head pose, exact projections, 45 poses: worst angle error %.2e deg, translation %.2e mm\n", worst,
              worst_t);
  EXPECT_LT(worst, 0.5);
  EXPECT_LT(worst_t, 1.0);
  EXPECT_LT(est.last_rms_px(), 1e-3);
}

TEST(HeadPose, NoisyLandmarksGiveAnglesWithinAFewDegrees) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(480, 360);  // CREMA-D's frame size
  std::mt19937 rng(77);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const bool rigid : {false, true}) {
    HeadPoseOptions opts;
    if (rigid) opts.points = rigid_face_points();
    HeadPoseEstimator est(k, opts);
    double sum2 = 0.0, worst = 0.0;
    const int trials = 200;
    for (int i = 0; i < trials; ++i) {
      const double pitch = 15 * u(rng), yaw = 30 * u(rng), roll = 15 * u(rng);
      // Face about 120 px wide at this distance: the size of CREMA-D's faces.
      const Eigen::Vector3d t(20 * u(rng), 20 * u(rng), 600.0);
      Points2 lm = project_model(pitch, yaw, roll, t, k);
      for (Eigen::Index j = 0; j < lm.size(); ++j) lm.data()[j] += noise(rng);
      est.reset();
      const Result<HeadPose> pose = est.estimate(lm);
      ASSERT_TRUE(pose.is_ok()) << pose.status().message();
      for (const double e : {pose->pitch_deg - pitch, pose->yaw_deg - yaw, pose->roll_deg - roll}) {
        sum2 += e * e;
        worst = std::max(worst, std::abs(e));
      }
    }
    std::printf("  head pose, 1 px noise, %s: RMS angle error %.2f deg, worst %.2f deg (200 poses)\n",
                rigid ? "13 rigid points" : "68 points", std::sqrt(sum2 / (3 * trials)), worst);
    EXPECT_LT(worst, rigid ? 8.0 : 4.0);
    EXPECT_LT(std::sqrt(sum2 / (3 * trials)), rigid ? 3.0 : 1.5);
  }
}

TEST(HeadPose, WarmStartFollowsASmoothTrajectory) {
  const CameraIntrinsics k = CameraIntrinsics::for_image(640, 480);
  HeadPoseEstimator est(k);
  double worst = 0.0;
  for (int f = 0; f < 90; ++f) {
    const double s = f / 30.0;
    const double pitch = 10 * std::sin(2 * s), yaw = 35 * std::sin(s), roll = 8 * std::cos(3 * s);
    const Result<HeadPose> pose = est.estimate(project_model(pitch, yaw, roll, {0, 0, 700}, k));
    ASSERT_TRUE(pose.is_ok());
    worst = std::max(
        {worst, std::abs(pose->pitch_deg - pitch), std::abs(pose->yaw_deg - yaw), std::abs(pose->roll_deg - roll)});
  }
  EXPECT_LT(worst, 0.5);
}

TEST(HeadPose, BadInputIsAnError) {
  HeadPoseEstimator est;
  EXPECT_EQ(est.estimate(Points2::Zero(67, 2)).status().code(), StatusCode::kInvalidArgument);
  Points2 lm = project_model(0, 0, 0, {0, 0, 600}, est.intrinsics());
  lm(3, 1) = NAN;
  EXPECT_EQ(est.estimate(lm).status().code(), StatusCode::kInvalidArgument);
  HeadPoseEstimator few(est.intrinsics(), {.warm_start = true, .points = {30, 36, 45}});
  EXPECT_EQ(few.estimate(project_model(0, 0, 0, {0, 0, 600}, est.intrinsics())).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(HeadPose, AgreesInSignWithTheReferenceHeadPoseData) {
  // MEAD M030 (local only): the reference 3DMM head pose per frame vs ours from the face-api landmarks of the same
  // frames. The motion is small (about 1° std per clip), so only the sign convention and the trend are checked:
  // positive correlation on each axis over the eight clips.
  MOODFLOW_SHARED_DATA(lm_dir, "mead/M030/landmarks_faceapi68");
  MOODFLOW_SHARED_DATA(hp_dir, "mead/M030/headpose_3dmm");
  std::vector<double> ref[3], ours[3];
  for (const auto& entry : std::filesystem::directory_iterator(lm_dir)) {
    const std::filesystem::path hp_path = hp_dir / entry.path().filename();
    if (!std::filesystem::exists(hp_path)) continue;
    std::ifstream in(entry.path());
    std::ifstream hp(hp_path);
    std::string lm_line, hp_line;
    std::getline(in, lm_line);
    std::getline(hp, hp_line);  // frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz
    HeadPoseEstimator est(CameraIntrinsics::for_image(256, 256));
    while (std::getline(in, lm_line) && std::getline(hp, hp_line)) {
      std::vector<double> a, b;
      for (auto [line, out] : {std::pair{&lm_line, &a}, std::pair{&hp_line, &b}}) {
        std::stringstream ss(*line);
        std::string cell;
        while (std::getline(ss, cell, ',')) out->push_back(cell.empty() ? NAN : std::stod(cell));
      }
      if (a.size() < 138 || b.size() < 5 || a[0] != b[0]) continue;
      Points2 lm(68, 2);
      for (int i = 0; i < 68; ++i)
        lm.row(i) << a[2 + 2 * static_cast<std::size_t>(i)], a[3 + 2 * static_cast<std::size_t>(i)];
      if (!lm.allFinite()) continue;
      const Result<HeadPose> pose = est.estimate(lm);
      if (!pose.is_ok()) continue;
      const double mine[3] = {pose->pitch_deg, pose->yaw_deg, pose->roll_deg};
      for (int axis = 0; axis < 3; ++axis) {
        ref[axis].push_back(b[2 + static_cast<std::size_t>(axis)]);
        ours[axis].push_back(mine[axis]);
      }
    }
  }
  ASSERT_GT(ref[0].size(), 500u);
  const char* names[3] = {"pitch", "yaw", "roll"};
  for (int axis = 0; axis < 3; ++axis) {
    const Eigen::Map<const Eigen::VectorXd> x(ref[axis].data(), static_cast<Eigen::Index>(ref[axis].size()));
    const Eigen::Map<const Eigen::VectorXd> y(ours[axis].data(), static_cast<Eigen::Index>(ours[axis].size()));
    const Eigen::VectorXd xc = x.array() - x.mean(), yc = y.array() - y.mean();
    const double r = xc.dot(yc) / std::sqrt(xc.squaredNorm() * yc.squaredNorm());
    std::printf("  MEAD M030, %zu frames: %s reference mean %.2f std %.2f, ours mean %.2f std %.2f, correlation %.2f\n",
                ref[axis].size(), names[axis], x.mean(), std::sqrt(xc.squaredNorm() / xc.size()), y.mean(),
                std::sqrt(yc.squaredNorm() / yc.size()), r);
    EXPECT_GT(r, 0.6) << names[axis];
  }
}

}  // namespace
}  // namespace moodflow::face
