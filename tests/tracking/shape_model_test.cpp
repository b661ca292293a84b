// The shape model (paper Eq. 1) on real tracking output: CREMA-D actor 1001's six clips (face-api reference landmarks),
// fitted on five emotions and measured on the sixth.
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
#include "tracking/model/pca.hpp"
#include "tracking/model/procrustes.hpp"

namespace moodflow::face {
namespace {

using namespace test_fixtures;

TEST(RealData, ShapeModelOfCremaActor1001) {
  // Eq. 1 on real tracking output: every frame of actor 1001's six clips (face-api reference landmarks), aligned
  // to the Procrustes mean; shape PCA fit on five emotions, reconstruction error measured on the sixth.
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/landmarks_faceapi68");
  std::vector<Points2> train, held_out;
  for (const char* e : {"ANG", "DIS", "FEA", "HAP", "NEU", "SAD"}) {
    std::vector<Points2> s = read_faceapi_csv(dir / (std::string("1001_DFA_") + e + "_XX.csv"));
    ASSERT_FALSE(s.empty()) << e;
    auto& into = std::string(e) == "SAD" ? held_out : train;
    into.insert(into.end(), s.begin(), s.end());
  }
  const Points2 mean = procrustes_mean(train, 30);
  // Aligned to the mean, in units of the training faces' average size (pixels, via the mean scale).
  auto aligned = [&](const std::vector<Points2>& shapes) {
    Eigen::MatrixXd x(static_cast<Eigen::Index>(shapes.size()), 136);
    for (std::size_t i = 0; i < shapes.size(); ++i) {
      x.row(static_cast<Eigen::Index>(i)) =
          to_shape_vector(align_similarity(shapes[i], mean).apply(shapes[i])).transpose();
    }
    return x;
  };
  const Eigen::MatrixXd xt = aligned(train), xh = aligned(held_out);
  double size_px = 0.0;
  for (const Points2& s : train) size_px += rms_size(s);
  size_px /= static_cast<double>(train.size());
  Pca pca;
  ASSERT_TRUE(pca.fit(xt, 1.0, 40).is_ok());
  Pca p95;
  ASSERT_TRUE(p95.fit(xt, 0.95).is_ok());
  std::printf("  CREMA-D 1001: %zu training frames, %zu held out; %d shape components for 95%% variance\n",
              train.size(), held_out.size(), p95.components());
  std::printf("  held-out (SAD) RMS point error, px at the faces' size, vs components:");
  double previous = INFINITY;
  for (int k : {0, 1, 2, 4, 8, 16, 32}) {
    const Pca p = pca.truncated(k);
    double sum2 = 0.0;
    for (Eigen::Index i = 0; i < xh.rows(); ++i)
      sum2 += (xh.row(i).transpose() - p.reconstruct(p.project(xh.row(i).transpose()))).squaredNorm();
    const double rms_px = std::sqrt(sum2 / (68.0 * static_cast<double>(xh.rows()))) * size_px;
    std::printf(" %d:%.2f", k, rms_px);
    EXPECT_LE(rms_px, previous + 1e-9);
    previous = rms_px;
  }
  std::printf("\n");
  EXPECT_LT(previous, 1.0);
}

}  // namespace
}  // namespace moodflow::face
