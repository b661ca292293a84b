// The expression model on real clips (paper §3.2–3.3): per-frame factoring cost, jitter with and without the
// temporal prior, the expression shader's cost, and the Fig. 2 image (neutral → halfway happy → happy).
//
//   bench_expression OUT_DIR
//
// Needs ../shared/data (CREMA-D actor 1001; MEAD M030 too for the jitter table). Trains as the tests do: the first
// 60% of each clip. Writes OUT_DIR/expression.md and OUT_DIR/expression_shader.png.
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "../tests/bilinear/expression_data.hpp"
#include "moodflow/testing/harness.hpp"

using namespace moodflow;
using namespace moodflow::expression_data;
namespace fs = std::filesystem;

namespace {

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

const fs::path kData = fs::path(MOODFLOW_SOURCE_DIR) / ".." / "shared" / "data";

std::vector<Clip> crema(const std::vector<std::string>& names) {
  std::vector<Clip> out;
  const std::map<std::string, std::string> code = {{"neutral", "NEU"}, {"happy", "HAP"}, {"angry", "ANG"},
                                                   {"sad", "SAD"},     {"fear", "FEA"},  {"disgusted", "DIS"}};
  for (const auto& n : names) {
    const fs::path root = kData / "crema-d/actor1001";
    out.push_back(track_clip(n, root / "video" / ("1001_DFA_" + code.at(n) + "_XX.flv"), 0.6,
                             root / "wav16k" / ("1001_DFA_" + code.at(n) + "_XX.wav")));
  }
  return out;
}

std::vector<Clip> mead() {
  std::vector<Clip> out;
  const fs::path root = kData / "mead/M030/video";
  out.push_back(track_clip("neutral", root / "M030_front_neutral_level1_001.mp4", 0.6));
  for (const char* e : {"happy", "angry", "sad", "fear", "disgusted", "contempt", "surprised"})
    out.push_back(track_clip(e, root / (std::string("M030_front_") + e + "_level3_001.mp4"), 0.6));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
    return 2;
  }
  if (!fs::exists(kData / "crema-d/actor1001/video")) {
    std::fprintf(stderr, "needs ../shared/data (CREMA-D actor 1001): not present\n");
    return 0;
  }
  const fs::path out = argv[1];
  fs::create_directories(out);
  std::string md;

  // Jitter with the prior off and on (held-out frames), and recognition, on both datasets.
  md += "| set | clip | held-out frames | recognised as | jitter, prior 0 | jitter, prior 1 (default) |\n|---|---|---|---|---|---|\n";
  for (int set = 0; set < 2; ++set) {
    std::vector<Clip> clips = set == 0 ? crema({"neutral", "happy", "angry", "sad", "fear", "disgusted"}) : mead();
    if (set == 1 && clips[0].frames.empty()) continue;
    auto t = train(clips, "neutral");
    if (!t) {
      std::fprintf(stderr, "training failed: %s\n", t.status().message().c_str());
      return 1;
    }
    for (const Clip& c : clips) {
      const Recognition r0 = recognise(*t, c, 0.0), r1 = recognise(*t, c, 1.0);
      md += fmt::format("| {} | {} | {} | {} | {:.4f} | {:.4f} |\n", set == 0 ? "CREMA-D 1001" : "MEAD M030", c.expression,
                        r1.frames, r1.predicted >= 0 ? t->model.expressions()[static_cast<std::size_t>(r1.predicted)] : "?",
                        r0.jitter, r1.jitter);
    }
  }

  // Speed and the figure: neutral/happy/angry of CREMA-D.
  std::vector<Clip> clips = crema({"neutral", "happy", "angry"});
  auto t = train(clips, "neutral");
  if (!t) return 1;
  std::vector<double> us;
  for (int rep = 0; rep < 20; ++rep) {
    for (const Clip& c : clips) {
      bilinear::Factorizer f(t->model, {30, 1e-6, 1.0});
      for (const TrackedFrame& fr : c.frames) {
        const auto t0 = std::chrono::steady_clock::now();
        if (!f.solve(fr.y).is_ok()) return 1;
        us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
      }
    }
  }
  md += fmt::format("\nFactoring (neutral/happy/angry model: y {} dims, I = {}, J = {}), warm-started per clip, {} calls: "
                    "p50 {:.1f} µs, p99 {:.1f} µs (the first frame of a clip, a cold multi-start, is the p99 side).\n",
                    t->model.dims(), t->model.expression_dims(), t->model.content_dims(), us.size(), quantile(us, 0.5),
                    quantile(us, 0.99));

  const fs::path bundle = fs::temp_directory_path() / ("moodflow_bench_expr_" + std::to_string(::getpid()));
  fs::remove_all(bundle);
  if (!t->face.save(bundle.string()).is_ok() || !t->model.save(bundle.string()).is_ok()) return 1;
  const Clip& neutral = clips[0];
  auto tracker = testing::NodeHarness::create("face_tracker", "performer = \"" + bundle.string() + "\"");
  if (!tracker || !(*tracker)->open().is_ok()) return 1;
  for (const TrackedFrame& f : neutral.frames) {
    (*tracker)->push("frames", f.video);
    if (!(*tracker)->run().is_ok()) return 1;
  }
  const auto faces = (*tracker)->output("face");
  const std::size_t pick = neutral.frames.size() / 3;
  std::vector<cv::Mat> panels;
  std::vector<double> shade_us;
  for (double amount : {0.0, 0.5, 1.0}) {
    auto h = testing::NodeHarness::create("expression_shader", fmt::format("performer = \"{}\"\nexpression = \"happy\"\namount = {}", bundle.string(), amount));
    if (!h || !(*h)->open().is_ok()) return 1;
    for (std::size_t i = 0; i < neutral.frames.size(); ++i) {
      (*h)->push("frames", neutral.frames[i].video);
      (*h)->push("face", faces[i]);
      const auto t0 = std::chrono::steady_clock::now();
      if (!(*h)->run().is_ok()) return 1;
      if (amount > 0) shade_us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    }
    const auto shaded = (*h)->output("shaded");
    const cv::Mat frame = as_mat(shaded[pick].get<VideoFrame>()).clone();
    // Crop around the face.
    const auto& o = faces[pick].get<FaceObservation>();
    cv::Rect box(static_cast<int>(o.box[0] - 0.35f * o.box[2]), static_cast<int>(o.box[1] - 0.45f * o.box[3]),
                 static_cast<int>(1.7f * o.box[2]), static_cast<int>(1.8f * o.box[3]));
    box &= cv::Rect(0, 0, frame.cols, frame.rows);
    cv::Mat crop;
    cv::resize(frame(box), crop, cv::Size(240, 240 * box.height / std::max(1, box.width)), 0, 0, cv::INTER_AREA);
    cv::putText(crop, amount == 0 ? "neutral (input)" : amount < 1 ? "halfway happy" : "happy", cv::Point(8, 20),
                cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    panels.push_back(crop);
  }
  cv::Mat fig;
  cv::hconcat(panels, fig);
  cv::imwrite((out / "expression_shader.png").string(), fig);
  md += fmt::format("Expression shader (480×360 frames, factoring + re-synthesis + morph + texture), {} frames: p50 {:.2f} ms, p99 {:.2f} ms.\n",
                    shade_us.size(), quantile(shade_us, 0.5) / 1000, quantile(shade_us, 0.99) / 1000);
  fs::remove_all(bundle);
  std::ofstream(out / "expression.md") << md;
  std::fputs(md.c_str(), stdout);
  return 0;
}
