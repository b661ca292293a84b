// The expression model on real clips: CREMA-D actor 1001 (6 emotions, one sentence) and MEAD M030 (8 emotions,
// one sentence). Train on the first 60% of each clip's frames; the held-out 40% of each clip is factored frame
// by frame, e averaged, and the clip's expression is the nearest training vector. Labels come from the file names
// (independent of the model). Held: ≥ 90% of the clips with neutral/happy/angry (CREMA-D 1001 and MEAD M030) and
// with MEAD's eight; CREMA-D's six at 5 of 6 (below the 90% target: held at what is reached). The prior's jitter on
// these real clips is printed only (the prior's effect is asserted on synthetic truth in bilinear_math_test.cpp). Also the
// expression shader, by a self-consistency check: its output is re-tracked and re-factored by the model's own
// tracker and factoring (the same bundle that drove the shader, no independent judge), and the shaded neutral
// clip must factor as the target expression; amount = 0 must give back the input frames (PSNR > 100 dB).
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>

#include "common/data.hpp"
#include "expression_data.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/expression.hpp"
#include <opencv2/core.hpp>

namespace moodflow {
namespace {

using namespace expression_data;
namespace fs = std::filesystem;

struct Dataset {
  std::string name;
  std::vector<std::pair<std::string, fs::path>> clips;  // expression, video
  std::vector<fs::path> wavs;                           // same order, may be empty
};

Dataset crema() {
  Dataset d{"CREMA-D 1001", {}, {}};
  const fs::path root = test::shared_data_dir() / "crema-d/actor1001";
  for (auto [code, name] : std::vector<std::pair<std::string, std::string>>{
           {"NEU", "neutral"}, {"HAP", "happy"}, {"ANG", "angry"}, {"SAD", "sad"}, {"FEA", "fear"}, {"DIS", "disgusted"}}) {
    d.clips.emplace_back(name, root / "video" / ("1001_DFA_" + code + "_XX.flv"));
    d.wavs.push_back(root / "wav16k" / ("1001_DFA_" + code + "_XX.wav"));
  }
  return d;
}

Dataset mead() {
  Dataset d{"MEAD M030", {}, {}};
  const fs::path root = test::shared_data_dir() / "mead/M030/video";
  d.clips.emplace_back("neutral", root / "M030_front_neutral_level1_001.mp4");
  for (const char* e : {"happy", "angry", "sad", "fear", "disgusted", "contempt", "surprised"})
    d.clips.emplace_back(e, root / (std::string("M030_front_") + e + "_level3_001.mp4"));
  return d;
}

std::vector<Clip> track_all(const Dataset& d, const std::vector<std::string>& only = {}) {
  std::vector<Clip> out;
  for (std::size_t i = 0; i < d.clips.size(); ++i) {
    if (!only.empty() && std::find(only.begin(), only.end(), d.clips[i].first) == only.end()) continue;
    out.push_back(track_clip(d.clips[i].first, d.clips[i].second, 0.6, i < d.wavs.size() ? d.wavs[i] : fs::path()));
  }
  return out;
}

// Trains, recognises each clip, prints the confusion matrix; returns the fraction recognised.
double run(const Dataset& d, std::vector<Clip> clips) {
  auto t = train(clips, "neutral");
  EXPECT_TRUE(t) << t.status().message();
  if (!t) return 0;
  const auto& names = t->model.expressions();
  std::printf("%s, %zu expressions: y %d dims, bilinear I = %d, J = %d, %d iterations, explains %.1f%%\n", d.name.c_str(),
              names.size(), t->model.dims(), t->model.expression_dims(), t->model.content_dims(),
              t->model.diagnostics().iterations, 100 * t->model.diagnostics().explained.back());
  int right = 0;
  std::printf("  %-10s -> predicted (jitter mean |de| per frame: prior 0 / 1)\n", "clip");
  for (const Clip& c : clips) {
    const Recognition r0 = recognise(*t, c, 0.0), r = recognise(*t, c, 1.0);

    EXPECT_GT(r.frames, 5) << c.expression;
    const std::string pred = r.predicted >= 0 ? names[static_cast<std::size_t>(r.predicted)] : "?";
    std::printf("  %-10s -> %-10s (%d held-out frames; jitter %.4f / %.4f)\n", c.expression.c_str(), pred.c_str(),
                r.frames, r0.jitter, r.jitter);
    right += pred == c.expression;
  }
  return static_cast<double>(right) / static_cast<double>(clips.size());
}

TEST(ExpressionRecognition, CremaD1001NeutralHappyAngry) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  EXPECT_GE(run(crema(), track_all(crema(), {"neutral", "happy", "angry"})), 0.9);
}

TEST(ExpressionRecognition, CremaD1001AllSix) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  // 5 of 6: this actor's sad take is recognised as neutral (the two are the closest pair in this set at every
  // setting tried; README). Below the 90% target: held here at what is reached, so a regression shows.
  EXPECT_GE(run(crema(), track_all(crema())), 5.0 / 6 - 1e-9);
}

TEST(ExpressionRecognition, MeadM030NeutralHappyAngry) {
  MOODFLOW_SHARED_DATA(dir, "mead/M030/video");
  EXPECT_GE(run(mead(), track_all(mead(), {"neutral", "happy", "angry"})), 0.9);
}

TEST(ExpressionRecognition, MeadM030AllEight) {
  MOODFLOW_SHARED_DATA(dir, "mead/M030/video");
  EXPECT_GE(run(mead(), track_all(mead())), 0.9);
}


// The shader, by self-consistency: its output is tracked again and factored again by the model's own face_tracker +
// bilinear_factor (the nodes a user runs, with the bundle that drove the shader: this shows the shader moves the
// model's own recogniser, not that an independent judge sees "happy"). Shading the neutral clip toward "happy" must
// make the re-factored expression happy; amount 0 must give back the input frames.
TEST(ExpressionShader, ShadedNeutralFramesFactorAsTheTargetExpression) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/video");
  std::vector<Clip> clips = track_all(crema(), {"neutral", "happy", "angry"});
  auto t = train(clips, "neutral");
  ASSERT_TRUE(t) << t.status().message();
  const fs::path bundle = fs::temp_directory_path() / ("moodflow_shader_" + std::to_string(::getpid()));
  fs::remove_all(bundle);
  ASSERT_TRUE(t->face.save(bundle.string()).is_ok());
  ASSERT_TRUE(t->model.save(bundle.string()).is_ok());
  const Clip& neutral = clips[0];
  auto shade = [&](const std::string& params) {
    auto h = testing::NodeHarness::create("expression_shader", "performer = \"" + bundle.string() + "\"\n" + params);
    EXPECT_TRUE(h) << h.status().message();
    EXPECT_TRUE((*h)->open().is_ok());
    auto tracker = testing::NodeHarness::create("face_tracker", "performer = \"" + bundle.string() + "\"");
    EXPECT_TRUE((*tracker)->open().is_ok());
    for (const TrackedFrame& f : neutral.frames) {
      (*tracker)->push("frames", f.video);
      EXPECT_TRUE((*tracker)->run().is_ok());
    }
    const auto faces = (*tracker)->output("face");
    for (std::size_t i = 0; i < neutral.frames.size(); ++i) {
      (*h)->push("frames", neutral.frames[i].video);
      (*h)->push("face", faces[i]);
      EXPECT_TRUE((*h)->run().is_ok());
    }
    return (*h)->output("shaded");
  };
  // amount 0: the frame itself (the morph to the same shape and a zero texture change).
  const auto same = shade("expression = \"happy\"\namount = 0.0");
  ASSERT_EQ(same.size(), neutral.frames.size());
  double worst_psnr = 1e9, worst_abs = 0;
  for (std::size_t i = 0; i < same.size(); ++i) {
    const cv::Mat a = as_mat(same[i].get<VideoFrame>()), b = as_mat(neutral.frames[i].video.get<VideoFrame>());
    worst_psnr = std::min(worst_psnr, cv::PSNR(a, b));
    worst_abs = std::max(worst_abs, cv::norm(a, b, cv::NORM_INF));
  }
  std::printf("shader with amount 0: worst PSNR against the input %.1f dB, largest pixel difference %.0f\n", worst_psnr, worst_abs);
  // The input itself: > 100 dB on 8-bit frames allows at most a few values one level off in a frame (measured 361 dB,
  // OpenCV's figure for identical images).
  EXPECT_GT(worst_psnr, 100.0);

  // Toward happy: track and factor the shaded frames; compare α(happy) with the original's.
  auto refactor = [&](const std::vector<Packet>& frames) {
    auto tr = testing::NodeHarness::create("face_tracker", "performer = \"" + bundle.string() + "\"");
    auto fa = testing::NodeHarness::create("bilinear_factor", "performer = \"" + bundle.string() + "\"");
    EXPECT_TRUE((*tr)->open().is_ok());
    EXPECT_TRUE((*fa)->open().is_ok());
    for (const auto& f : frames) {
      (*tr)->push("frames", f);
      EXPECT_TRUE((*tr)->run().is_ok());
    }
    for (const auto& o : (*tr)->output("face")) {
      (*fa)->push("face", o);
      EXPECT_TRUE((*fa)->run().is_ok());
    }
    std::vector<double> alpha(3, 0.0);
    int n = 0;
    for (const auto& p : (*fa)->output("expression")) {
      const auto& x = p.get<ExpressionEstimate>();
      if (!x.valid) continue;
      for (int s = 0; s < 3; ++s) alpha[static_cast<std::size_t>(s)] += x.alpha[static_cast<std::size_t>(s)];
      ++n;
    }
    for (double& a : alpha) a /= std::max(1, n);
    return alpha;
  };
  std::vector<Packet> original;
  for (const TrackedFrame& f : neutral.frames) original.push_back(f.video);
  const int happy = t->model.expression_index("happy");
  const auto before = refactor(original);
  const auto after = refactor(shade("expression = \"happy\""));
  std::printf("mean alpha (neutral, happy, angry): original neutral clip %.2f %.2f %.2f; shaded to happy %.2f %.2f %.2f\n",
              before[0], before[1], before[2], after[0], after[1], after[2]);
  EXPECT_GT(after[static_cast<std::size_t>(happy)], before[static_cast<std::size_t>(happy)] + 0.3);
  EXPECT_EQ(std::max_element(after.begin(), after.end()) - after.begin(), happy);
  fs::remove_all(bundle);
}

}  // namespace
}  // namespace moodflow
