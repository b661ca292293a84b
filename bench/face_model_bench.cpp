// The performer model (paper §3.1, Eq. 1–3) on real clips: PCA round trip and per-frame cost.
//
//   bench_face_model OUT_DIR CLIP...
//
// Tracks every frame of each clip (face_tracker, defaults), trains the shape and texture PCA on the first 60% of
// each clip's frames keeping every component, and reconstructs both the training and the held-out 40% from the
// leading k components: shape error as RMS per point relative to the reference shape's outer-eye distance,
// texture error as RMS per pixel of the gray-normalised patch (unit variance, so 1.0 is "nothing explained").
// Writes OUT_DIR/pca_roundtrip.csv, and OUT_DIR/face_model.md with the table and the per-frame time of
// PerformerModel::configure() (alignment + shape projection + crop + warp + normalisation + texture projection)
// with the default model (98% / 95% variance).
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "../tests/bilinear/expression_data.hpp"
#include "moodflow/testing/harness.hpp"

namespace fs = std::filesystem;
using namespace moodflow;

namespace {

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s OUT_DIR CLIP...\n", argv[0]);
    return 2;
  }
  const fs::path out_dir = argv[1];
  fs::create_directories(out_dir);
  std::vector<expression_data::TrackedFrame> frames;
  std::vector<std::string> names;
  face::PerformerOptions all;
  all.shape_variance = 1.0;
  all.texture_variance = 1.0;
  face::PerformerTrainer full(all), deflt;
  for (int a = 2; a < argc; ++a) {
    auto f = expression_data::track_clip(fs::path(argv[a]).stem().string(), argv[a], 0.6).frames;
    std::fprintf(stderr, "%s: %zu tracked frames\n", argv[a], f.size());
    names.push_back(fs::path(argv[a]).filename().string());
    for (auto& fr : f) {
      if (fr.train) {
        const cv::Mat img = as_mat(fr.video.get<VideoFrame>());
        if (!full.add(names.back(), img, fr.points).is_ok() || !deflt.add(names.back(), img, fr.points).is_ok()) return 1;
      }
      frames.push_back(std::move(fr));
    }
  }
  auto model = full.fit();
  auto dmodel = deflt.fit();
  if (!model || !dmodel) {
    std::fprintf(stderr, "fit failed: %s\n", (model ? dmodel.status() : model.status()).message().c_str());
    return 1;
  }
  const face::PerformerModel& m = *model;
  const double iod = (m.reference_shape().row(45) - m.reference_shape().row(36)).norm();
  const int kmax_s = m.shape_components(), kmax_g = m.texture_components();

  // Per frame: the aligned shape x and texture g (configure with every component), then truncations.
  face::PerformerModel::Workspace ws;
  face::FaceConfiguration c;
  struct Sample {
    Eigen::VectorXd x, g;
    bool train;
  };
  std::vector<Sample> samples;
  for (const expression_data::TrackedFrame& f : frames) {
    if (!m.configure(as_mat(f.video.get<VideoFrame>()), f.points, ws, c).is_ok()) return 1;
    samples.push_back({ws.x, ws.g, f.train});
  }
  std::vector<int> ks = {1, 2, 3, 4, 6, 8, 10, 12, 16, 20, 25, 30, 40, 50, 60, 80, 100, 150, 200, 300};
  std::ofstream csv(out_dir / "pca_roundtrip.csv");
  csv << "components,shape_train_pct_iod,shape_test_pct_iod,texture_train_rms,texture_test_rms\n";
  struct Row {
    int k;
    double st, sv, tt, tv;
  };
  std::vector<Row> rows;
  for (int k : ks) {
    const face::Pca ps = m.shape_pca().truncated(k), pg = m.texture_pca().truncated(k);
    double se[2] = {0, 0}, te[2] = {0, 0};
    int n[2] = {0, 0};
    for (const Sample& s : samples) {
      const int i = s.train ? 0 : 1;
      se[i] += (s.x - ps.reconstruct(ps.project(s.x))).squaredNorm() / kLandmarks;
      te[i] += (s.g - pg.reconstruct(pg.project(s.g))).squaredNorm() / static_cast<double>(s.g.size());
      ++n[i];
    }
    Row r{k, 100 * std::sqrt(se[0] / n[0]) / iod, 100 * std::sqrt(se[1] / std::max(1, n[1])) / iod,
          std::sqrt(te[0] / n[0]), std::sqrt(te[1] / std::max(1, n[1]))};
    rows.push_back(r);
    csv << fmt::format("{},{:.4f},{:.4f},{:.4f},{:.4f}\n", k, r.st, r.sv, r.tt, r.tv);
    if (k >= std::max(kmax_s, kmax_g)) break;
  }

  // Per-frame cost of configure() with the default model, over every frame, repeated.
  const face::PerformerModel& dm = *dmodel;
  std::vector<double> us;
  for (int rep = 0; rep < 5; ++rep) {
    for (const expression_data::TrackedFrame& f : frames) {
      const cv::Mat img = as_mat(f.video.get<VideoFrame>());
      const auto t0 = std::chrono::steady_clock::now();
      if (!dm.configure(img, f.points, ws, c).is_ok()) return 1;
      us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    }
  }
  int n_train = 0;
  for (const expression_data::TrackedFrame& f : frames) n_train += f.train;
  std::string md;
  md += fmt::format("Clips: {} ({} tracked frames; the first 60% of each clip trains, the last 40% is held out: {} / {}).\n\n",
                    fmt::join(names, ", "), frames.size(), n_train, frames.size() - static_cast<std::size_t>(n_train));
  md += fmt::format("Default model (98% shape / 95% texture variance): {} shape + {} texture components (y has {} dims), "
                    "patch {}×{} ({} pixels), B_s weight {:.1f}.\n\n",
                    dm.shape_components(), dm.texture_components(), dm.y_dims(), dm.warp().width(), dm.warp().height(),
                    dm.texture_pca().dims(), dm.shape_weights().size() ? dm.shape_weights()[0] : 0.0);
  md += "| components kept | shape error, training (% eye dist.) | shape error, held out | texture error, training (RMS, σ units) | texture error, held out |\n";
  md += "|---|---|---|---|---|\n";
  for (const Row& r : rows) {
    md += fmt::format("| {} | {:.2f} | {:.2f} | {:.3f} | {:.3f} |\n", r.k, r.st, r.sv, r.tt, r.tv);
  }
  md += fmt::format("\nconfigure() per frame (one core, {} calls): p50 {:.1f} µs, p99 {:.1f} µs.\n", us.size(),
                    quantile(us, 0.5), quantile(us, 0.99));
  std::ofstream(out_dir / "face_model.md") << md;
  std::fputs(md.c_str(), stdout);
  return 0;
}
