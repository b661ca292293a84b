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

// The expression of a clip's held-out frames (training::recognise over them, in order).
using Recognition = training::Recognition;
inline Recognition recognise(const Trained& t, const Clip& c, double prior) {
  std::vector<Eigen::VectorXd> ys;
  for (const TrackedFrame& fr : c.frames)
    if (!fr.train) ys.push_back(fr.y);
  return training::recognise(t.model, ys, prior);
}

}  // namespace moodflow::expression_data
