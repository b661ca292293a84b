// Nods and shakes (headmotion/model/gesture.hpp) against a generator with known labels: nods (pitch oscillating
// 1-2 cycles at 1.5-3 Hz, 2-6°) and shakes (the same in yaw) over a drifting head, against distractors that are no
// gesture (a slow turn with a slow sway, a single tilt that stays, a still head), all with noise; then the counts
// in the real database (HDTF and BEAT2), printed.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "common/data.hpp"
#include "headmotion/model/gesture.hpp"
#include "headmotion/model/motion.hpp"
#include "headmotion/model/sources.hpp"

namespace moodflow::headmotion {
namespace {

Eigen::MatrixXd generated(Gesture g, int kind, std::mt19937& r) {
  std::uniform_real_distribution<double> u(0, 1);
  const int n = 120;  // 1.2 s
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, 6);
  const double a = 2 + 4 * u(r), f = 1.5 + 1.5 * u(r), cycles = u(r) < 0.5 ? 1 : 2, drift = 4 * (u(r) - 0.5), sign = u(r) < 0.5 ? -1 : 1;
  const double start = 0.1 + 0.2 * u(r);
  for (int i = 0; i < n; ++i) {
    const double t = i / 100.0, s = t - start;
    const double osc = s > 0 && s * f < cycles ? sign * a * std::sin(2 * M_PI * f * s) : 0;
    m(i, 0) = drift * t + (g == Gesture::kNod ? osc : 0);
    m(i, 1) = -drift * t + (g == Gesture::kShake ? osc : 0);
    if (g == Gesture::kNone) {
      if (kind == 0) m(i, 1) += 15 * t + 5 * std::sin(2 * M_PI * 0.3 * t), m(i, 0) += 3 * std::sin(2 * M_PI * 0.4 * t);  // a slow look
      if (kind == 1) m(i, 0) += s > 0 ? sign * a * std::min(1.0, s * 4) : 0;  // a tilt that stays
    }
    m(i, 0) += 0.15 * (u(r) - 0.5), m(i, 1) += 0.15 * (u(r) - 0.5);
  }
  return m;
}

TEST(HeadMotionGesture, FindsGeneratedNodsAndShakesAmongDistractors) {
  std::mt19937 r(9);
  int confusion[3][3] = {};  // truth × found
  for (int k = 0; k < 600; ++k) {
    const Gesture truth = k % 3 == 0 ? Gesture::kNod : k % 3 == 1 ? Gesture::kShake : Gesture::kNone;
    const Gesture got = classify_gesture(generated(truth, (k / 3) % 3, r));
    ++confusion[static_cast<int>(truth)][static_cast<int>(got)];
  }
  std::printf("truth \\ found: none nod shake\n");
  for (int t = 0; t < 3; ++t) std::printf("%-5s %4d %4d %4d\n", gesture_name(static_cast<Gesture>(t)), confusion[t][0], confusion[t][1], confusion[t][2]);
  for (int g = 1; g <= 2; ++g) {
    const double found = confusion[0][g] + confusion[1][g] + confusion[2][g];
    const double precision = confusion[g][g] / std::max(1.0, found), recall = confusion[g][g] / 200.0;
    std::printf("%s: precision %.3f, recall %.3f\n", gesture_name(static_cast<Gesture>(g)), precision, recall);
    EXPECT_GE(precision, 0.95) << gesture_name(static_cast<Gesture>(g));
    EXPECT_GE(recall, 0.9) << gesture_name(static_cast<Gesture>(g));
  }
}

TEST(HeadMotionGesture, CountsInTheRealDatabase) {
  MOODFLOW_SHARED_DATA(dir, "hdtf/wav");
  std::vector<MotionClip> clips;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    auto l = load_motion_clip(e.path().string(), (dir.parent_path() / "headpose_3dmm" / (e.path().stem().string() + ".csv")).string());
    ASSERT_TRUE(l) << l.status().message();
    clips.push_back(l->clip);
  }
  const auto beat2 = test::shared_data_dir() / "beat2";
  if (std::filesystem::exists(beat2 / "2_scott_0_1_1_body.bvh")) {
    auto l = load_motion_clip((beat2 / "2_scott_0_1_1.flac").string(), (beat2 / "2_scott_0_1_1_body.bvh").string());
    ASSERT_TRUE(l) << l.status().message();
    clips.push_back(l->clip);
  }
  auto db = MotionDatabase::build(clips, {}, false);
  ASSERT_TRUE(db);
  int counts[3] = {};
  for (const auto& s : db->segments()) ++counts[static_cast<int>(classify_gesture(s.motion))];
  std::printf("%zu database segments (no mirrored copies): %d nods, %d shakes, %d neither\n", db->segments().size(), counts[1], counts[2], counts[0]);
  EXPECT_EQ(counts[0] + counts[1] + counts[2], static_cast<int>(db->segments().size()));
}

}  // namespace
}  // namespace moodflow::headmotion
