// Real clips of one performer in several expressions, tracked and turned into a trained performer (face model +
// bilinear model) by the same steps `moodflow train` runs (apps/moodflow/training_pipeline.hpp), on the first
// `train_fraction` of each clip's frames; the rest are held out. Shared by the expression and retargeting tests and
// bench/expression_bench.cpp, bench/face_model_bench.cpp, bench/retarget_bench.cpp.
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
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "tracking/model/performer.hpp"
#include "training_pipeline.hpp"

namespace moodflow::expression_data {

namespace fs = std::filesystem;

struct TrackedFrame {
  Packet video;
  face::Points2 points;
  double time_s = 0;  // the frame's timestamp (s)
  bool train = false;
  Eigen::VectorXd y;  // filled once the performer exists
};

struct Clip {
  std::string expression;
  fs::path path;
  std::vector<TrackedFrame> frames;  // tracked frames only
  int total_frames = 0;
  training::TrackedClip tracked;     // the same frames as the training pipeline holds them (with the audio)
};

inline Clip track_clip(const std::string& expression, const fs::path& video, double train_fraction,
                       const fs::path& wav = {}) {
  Clip c;
  c.expression = expression;
  c.path = video;
  const auto frames = training::decode_video(video.string());
  c.total_frames = static_cast<int>(frames.size());
  auto t = training::track(expression, frames);
  if (!t) return c;
  const auto n_train = static_cast<int>(train_fraction * static_cast<double>(frames.size()));
  for (std::size_t i = 0; i < t->frames.size(); ++i)
    c.frames.push_back({t->frames[i], t->points[i], t->times[i], t->decoded_index[i] < n_train, {}});
  if (!wav.empty() && fs::exists(wav)) t->audio = training::decode_audio(wav.string());
  c.tracked = std::move(*t);
  return c;
}

struct Trained {
  face::PerformerModel face;
  bilinear::BilinearModel model;
  bilinear::AlignedTable table;
  std::vector<std::vector<Eigen::VectorXd>> shapes;  // per clip, per tracked frame: aligned shape (model frame)
};

// Trains the face model on the training frames of `clips`, computes y for every frame, aligns the training
// parts (reference: `reference`), fits the bilinear model — training_pipeline's steps, as `moodflow train`.
inline training::Use training_frames(const std::vector<Clip>& clips) {
  training::Use use;
  for (const Clip& c : clips) {
    use.emplace_back();
    for (const TrackedFrame& f : c.frames) use.back().push_back(f.train);
  }
  return use;
}

inline Result<Trained> train(std::vector<Clip>& clips, const std::string& reference, const bilinear::FitOptions& fit = {},
                             const face::PerformerOptions& fo = {}) {
  std::vector<training::TrackedClip> tracked;
  for (const Clip& c : clips) tracked.push_back(c.tracked);
  const training::Use use = training_frames(clips);
  auto fm = training::fit_face(tracked, use, fo);
  if (!fm) return fm.status();
  auto configured = training::configure(*fm, tracked);
  if (!configured) return configured.status();
  for (std::size_t c = 0; c < clips.size(); ++c)
    for (std::size_t i = 0; i < clips[c].frames.size(); ++i) clips[c].frames[i].y = configured->y[c].row(static_cast<Eigen::Index>(i)).transpose();
  auto b = training::fit_bilinear(tracked, *configured, use, reference, fit);
  if (!b) return b.status();
  return Trained{std::move(*fm), std::move(b->model), std::move(b->table), std::move(configured->shapes)};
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
