// Real clips of one performer in several expressions, tracked and turned into a trained performer (face model +
// bilinear model) the way `moodflow train` does it: every frame tracked (face_tracker, defaults), the first
// `train_fraction` of each clip's frames for training, the rest held out. Shared by the expression tests and
// bench/expression_bench.cpp.
#pragma once

#include <algorithm>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "bilinear/model/bilinear.hpp"
#include "bilinear/model/factorizer.hpp"
#include "bilinear/model/training.hpp"
#include "common/frame_mat.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "tracking/face/performer.hpp"

namespace moodflow::expression_data {

namespace fs = std::filesystem;

struct TrackedFrame {
  Packet video;
  face::Points2 points;
  double time_s = 0;
  bool train = false;
  Eigen::VectorXd y;  // filled once the performer exists
};

struct Clip {
  std::string expression;
  fs::path path;
  std::vector<TrackedFrame> frames;  // tracked frames only
  int total_frames = 0;
  std::vector<float> audio;  // mono, `audio_rate` Hz (empty: none)
  int audio_rate = 0;
};

inline std::vector<Packet> run_all(const std::string& type, const std::string& params) {
  auto h = testing::NodeHarness::create(type, params);
  if (!h || !(*h)->open().is_ok()) return {};
  while ((*h)->run().is_ok()) {
  }
  return (*h)->output(type == "audio_file" ? "audio" : "frames");
}

inline Clip track_clip(const std::string& expression, const fs::path& video, double train_fraction,
                       const fs::path& wav = {}) {
  Clip c;
  c.expression = expression;
  c.path = video;
  const auto frames = run_all("video_file", "path = \"" + video.string() + "\"");
  c.total_frames = static_cast<int>(frames.size());
  auto h = testing::NodeHarness::create("face_tracker", "");
  if (!h || !(*h)->open().is_ok()) return c;
  for (const auto& f : frames) {
    (*h)->push("frames", f);
    if (!(*h)->run().is_ok()) return c;
  }
  const auto faces = (*h)->output("face");
  const auto n_train = static_cast<std::size_t>(train_fraction * static_cast<double>(frames.size()));
  for (std::size_t i = 0; i < faces.size(); ++i) {
    const auto& o = faces[i].get<FaceObservation>();
    if (!o.success) continue;
    face::Points2 p(kLandmarks, 2);
    for (int j = 0; j < kLandmarks; ++j) {
      p(j, 0) = o.landmarks[static_cast<std::size_t>(2 * j)];
      p(j, 1) = o.landmarks[static_cast<std::size_t>(2 * j + 1)];
    }
    c.frames.push_back({frames[i], std::move(p), ts::to_seconds(frames[i].timestamp()), i < n_train, {}});
  }
  if (!wav.empty() && fs::exists(wav)) {
    for (const auto& b : run_all("audio_file", "path = \"" + wav.string() + "\"\nsample_rate = 16000\n")) {
      const auto& a = b.get<AudioBlock>();
      c.audio_rate = a.sample_rate;
      c.audio.insert(c.audio.end(), a.samples.begin(), a.samples.end());
    }
  }
  return c;
}

struct Trained {
  face::PerformerModel face;
  bilinear::BilinearModel model;
  bilinear::AlignedTable table;
};

// Trains the face model on the training frames of `clips`, computes y for every frame, aligns the training
// parts (reference: `reference`), fits the bilinear model.
inline Result<Trained> train(std::vector<Clip>& clips, const std::string& reference, const bilinear::FitOptions& fit = {},
                             const face::PerformerOptions& fo = {}) {
  face::PerformerTrainer t(fo);
  for (const Clip& c : clips)
    for (const TrackedFrame& f : c.frames)
      if (f.train) {
        if (Status st = t.add(c.expression, as_mat(f.video.get<VideoFrame>()), f.points); !st.is_ok()) return st;
      }
  auto fm = t.fit();
  if (!fm) return fm.status();
  face::PerformerModel::Workspace ws;
  face::FaceConfiguration cfg;
  std::vector<bilinear::Sequence> seqs;
  for (Clip& c : clips) {
    bilinear::Sequence s;
    s.expression = c.expression;
    int n = 0;
    for (TrackedFrame& f : c.frames) {
      if (Status st = fm->configure(as_mat(f.video.get<VideoFrame>()), f.points, ws, cfg); !st.is_ok()) return st;
      f.y = cfg.y;
      n += f.train;
    }
    s.y.resize(n, fm->y_dims());
    std::vector<double> times;
    int r = 0;
    for (const TrackedFrame& f : c.frames)
      if (f.train) {
        s.y.row(r++) = f.y.transpose();
        times.push_back(f.time_s);
      }
    if (!c.audio.empty()) s.audio = bilinear::mfcc_at(c.audio, c.audio_rate, times);
    seqs.push_back(std::move(s));
  }
  bilinear::AlignOptions ao;
  ao.reference = reference;
  auto table = bilinear::align_sequences(seqs, ao);
  if (!table) return table.status();
  auto model = bilinear::BilinearModel::fit(table->table, fit);
  if (!model) return model.status();
  return Trained{std::move(*fm), std::move(*model), std::move(*table)};
}

// The expression of a clip's held-out frames: e averaged over them (factored in order, warm-started, with
// `prior`), then the nearest training expression vector. Also the mean ‖Δe‖ per frame (jitter).
struct Recognition {
  int predicted = -1;
  double jitter = 0;
  int frames = 0;
};

inline Recognition recognise(const Trained& t, const Clip& c, double prior) {
  bilinear::Factorizer f(t.model, {30, 1e-6, prior});
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(t.model.expression_dims()), last;
  Recognition r;
  for (const TrackedFrame& fr : c.frames) {
    if (fr.train) continue;
    if (!f.solve(fr.y).is_ok()) continue;
    const Eigen::VectorXd& e = f.result().e;
    if (r.frames > 0) r.jitter += (e - last).norm();
    last = e;
    sum += e;
    ++r.frames;
  }
  if (r.frames == 0) return r;
  r.jitter /= std::max(1, r.frames - 1);
  const Eigen::VectorXd mean = sum / r.frames;
  double best = INFINITY;
  for (int s = 0; s < t.model.styles(); ++s) {
    const double d = (mean - t.model.expression_vectors().col(s)).norm();
    if (d < best) best = d, r.predicted = s;
  }
  return r;
}

}  // namespace moodflow::expression_data
