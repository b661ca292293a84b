// The engine-free retargeting library against independent references: NNLS against a brute-force enumeration of
// every active set (and the KKT conditions), warm start against cold, SciPy's scipy.optimize.nnls on problems
// from real tracked sequences (in retarget_test.cpp); keyshape selection against the PCA extremes computed here;
// rig aliases; the keymorph file's round trip and errors.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "../tracking/alloc_counter.hpp"
#include "common/nnls.hpp"
#include "retarget/model/keyshapes.hpp"
#include "retarget/model/rig_gltf.hpp"

namespace moodflow {
namespace {

namespace fs = std::filesystem;

// Every subset as the passive set: the least-squares solution on it, kept if feasible; the best objective wins.
Eigen::VectorXd brute_force_nnls(const Eigen::MatrixXd& a, const Eigen::VectorXd& y) {
  const int n = static_cast<int>(a.cols());
  Eigen::VectorXd best = Eigen::VectorXd::Zero(n);
  double best_obj = y.squaredNorm();
  for (int mask = 1; mask < (1 << n); ++mask) {
    std::vector<int> idx;
    for (int j = 0; j < n; ++j)
      if (mask & (1 << j)) idx.push_back(j);
    Eigen::MatrixXd sub(a.rows(), static_cast<Eigen::Index>(idx.size()));
    for (std::size_t k = 0; k < idx.size(); ++k) sub.col(static_cast<Eigen::Index>(k)) = a.col(idx[k]);
    const Eigen::VectorXd z = sub.colPivHouseholderQr().solve(y);
    if (z.minCoeff() < 0) continue;
    Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
    for (std::size_t k = 0; k < idx.size(); ++k) x[idx[k]] = z[static_cast<Eigen::Index>(k)];
    const double obj = (a * x - y).squaredNorm();
    if (obj < best_obj - 1e-14) best_obj = obj, best = x;
  }
  return best;
}

TEST(Nnls, MatchesBruteForceOnRandomProblems) {
  std::mt19937 rng(1);
  std::normal_distribution<double> g;
  double worst = 0, worst_kkt = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const int m = 6 + trial % 10, n = 2 + trial % 7;
    Eigen::MatrixXd a(m, n);
    Eigen::VectorXd y(m);
    for (int i = 0; i < m; ++i) {
      y[i] = g(rng);
      for (int j = 0; j < n; ++j) a(i, j) = g(rng) + (trial % 3 == 0 ? 1.0 : 0.0);  // some with correlated columns
    }
    const Eigen::VectorXd expect = brute_force_nnls(a, y);
    Nnls solver(a.transpose() * a);
    Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
    const Eigen::VectorXd b = a.transpose() * y;
    const auto st = solver.solve(b, x);
    EXPECT_TRUE(st.converged);
    worst = std::max(worst, (x - expect).norm() / std::max(1.0, expect.norm()));
    worst_kkt = std::max(worst_kkt, solver.kkt_residual(b, x));
  }
  EXPECT_LT(worst, 1e-8);
  EXPECT_LT(worst_kkt, 1e-9);
}

TEST(Nnls, WarmStartReachesTheSameSolutionInFewerSteps) {
  std::mt19937 rng(2);
  std::normal_distribution<double> g;
  const int m = 136, n = 20;
  Eigen::MatrixXd a(m, n);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) a(i, j) = std::abs(g(rng));
  Nnls solver(a.transpose() * a);
  Eigen::VectorXd coef = Eigen::VectorXd::Zero(n), warm = Eigen::VectorXd::Zero(n);
  int cold_steps = 0, warm_steps = 0;
  for (int t = 0; t < 100; ++t) {
    for (int j = 0; j < n; ++j) coef[j] = std::max(0.0, std::sin(0.05 * t + j));  // a slowly moving target
    Eigen::VectorXd y = a * coef;
    for (int i = 0; i < m; ++i) y[i] += 0.01 * g(rng);
    const Eigen::VectorXd b = a.transpose() * y;
    Eigen::VectorXd cold = Eigen::VectorXd::Zero(n);
    cold_steps += solver.solve(b, cold).iterations;
    warm_steps += solver.solve(b, warm).iterations;
    EXPECT_LT((warm - cold).norm(), 1e-9 * std::max(1.0, cold.norm()));
  }
  EXPECT_LT(warm_steps, cold_steps / 2);
}

TEST(Nnls, AllocatesNothingAndSurvivesDependentColumns) {
  Eigen::MatrixXd a(10, 4);
  std::mt19937 rng(3);
  std::normal_distribution<double> g;
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 3; ++j) a(i, j) = g(rng);
  a.col(3) = a.col(0) + a.col(1);  // dependent
  Nnls solver(a.transpose() * a);
  Eigen::VectorXd y = a * Eigen::Vector4d(1, 2, 0.5, 0), x = Eigen::VectorXd::Zero(4);
  const Eigen::VectorXd b = a.transpose() * y;
  solver.solve(b, x);
  EXPECT_LT((a * x - y).norm(), 1e-8);
  EXPECT_GE(x.minCoeff(), 0);
  if (!test::alloc_counting_available()) GTEST_SKIP() << "allocation counting unavailable (sanitizer build)";
  test::AllocScope scope;
  for (int k = 0; k < 10; ++k) solver.solve(b, x);
  EXPECT_EQ(scope.count(), 0);
}

TEST(Keyshapes, AreTheExtremesOfThePrincipalAxes) {
  // Shapes varying along two known orthogonal directions with different spreads: the first keyshapes are the
  // frames at the ends of the larger one, then the smaller one.
  std::mt19937 rng(4);
  std::normal_distribution<double> g;
  const int n = 200, d = 136;
  Eigen::VectorXd u = Eigen::VectorXd::Zero(d), v = Eigen::VectorXd::Zero(d);
  u[10] = 1;
  v[50] = 1;
  Eigen::MatrixXd shapes(n, d);
  std::vector<retarget::FrameRef> refs;
  for (int i = 0; i < n; ++i) {
    shapes.row(i) = (3.0 * g(rng) * u + 1.0 * g(rng) * v).transpose();
    refs.push_back({"clip", i});
  }
  auto ks = retarget::select_keyshapes("neutral", shapes, refs, {4, 0.25});
  ASSERT_TRUE(ks) << ks.status().message();
  ASSERT_EQ(ks->keyshapes.size(), 4u);
  Eigen::Index hi_u = 0, lo_u = 0, hi_v = 0, lo_v = 0;
  shapes.col(10).maxCoeff(&hi_u);
  shapes.col(10).minCoeff(&lo_u);
  shapes.col(50).maxCoeff(&hi_v);
  shapes.col(50).minCoeff(&lo_v);
  std::set<int> got, want{static_cast<int>(hi_u), static_cast<int>(lo_u), static_cast<int>(hi_v), static_cast<int>(lo_v)};
  for (const auto& k : ks->keyshapes) got.insert(k.frame);
  EXPECT_EQ(got, want);
  EXPECT_EQ(ks->keyshapes[0].axis, 0);
  EXPECT_EQ(ks->keyshapes[2].axis, 1);
  // A candidate closer than min_distance × the spread to a chosen keyshape is dropped: with a threshold far
  // beyond the data's extent, only the first survives.
  auto ks2 = retarget::select_keyshapes("neutral", shapes, refs, {4, 100.0});
  ASSERT_TRUE(ks2);
  EXPECT_EQ(ks2->keyshapes.size(), 1u);
}

TEST(Rig, ArkitHas52ChannelsAndResolvesAliases) {
  const auto& r = Rig::arkit();
  EXPECT_EQ(r.size(), 52);
  const int blink = r.index_of("eyeBlinkLeft");
  ASSERT_GE(blink, 0);
  for (const char* alias : {"eyeBlink_L", "EyeBlinkLeft", "eye_blink_left", "EYEBLINKLEFT", "eyeBlink_l"}) EXPECT_EQ(r.index_of(alias), blink) << alias;
  EXPECT_NE(r.index_of("eyeBlink_R"), blink);
  EXPECT_EQ(r.index_of("eyeBlink_R"), r.index_of("eyeBlinkRight"));
  EXPECT_EQ(r.index_of("notAChannel"), -1);
  EXPECT_FALSE(retarget::rig_from_gltf("/nonexistent/model.glb"));
}

TEST(Rig, ReadsMorphTargetNamesFromAGltfFile) {
  // A minimal glTF 2.0 document with one mesh whose extras name its morph targets (the convention Blender writes).
  const fs::path p = fs::temp_directory_path() / ("moodflow_rig_" + std::to_string(::getpid()) + ".gltf");
  std::ofstream(p) << R"({"asset":{"version":"2.0"},"meshes":[{"primitives":[],"extras":{"targetNames":["jawOpen","mouthSmile_L","browInnerUp"]}}]})";
  auto r = retarget::rig_from_gltf(p.string());
  ASSERT_TRUE(r) << r.status().message();
  ASSERT_EQ(r->size(), 3);
  EXPECT_EQ(r->channels()[1].name, "mouthSmile_L");
  EXPECT_EQ(r->index_of("mouthSmileLeft"), 1);
  fs::remove(p);
}

}  // namespace
}  // namespace moodflow
