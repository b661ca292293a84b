// The training pipeline's steps (see training_pipeline.hpp).
#include "training_pipeline.hpp"

#include <fmt/format.h>

#include "bilinear/model/factorizer.hpp"
#include "common/frame_mat.hpp"
#include "common/mfcc.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"

namespace moodflow::training {
namespace {

std::string quoted(const std::string& s) {
  std::string q = "\"";
  for (char c : s) q += c == '"' || c == '\\' ? std::string("\\") + c : std::string(1, c);
  return q + "\"";
}

bool used(const Use& use, std::size_t c, std::size_t i) { return use.empty() || use[c][i]; }

}  // namespace

std::vector<Packet> run_source(const std::string& type, const std::string& params, const char* port, const Tick& tick) {
  auto h = testing::NodeHarness::create(type, params);
  if (!h || !(*h)->open().is_ok()) return {};
  while ((*h)->run().is_ok()) {
    if (tick) tick();
  }
  return (*h)->output(port);
}

std::vector<Packet> decode_video(const std::string& video, double start, double stop, const Tick& tick) {
  return run_source("video_file", fmt::format("path = {}\nstart = {}\nstop = {}", quoted(video), start, stop), "frames", tick);
}

Audio decode_audio(const std::string& path, int rate) {
  Audio a;
  for (const auto& b : run_source("audio_file", fmt::format("path = {}\nsample_rate = {}", quoted(path), rate), "audio")) {
    const auto& block = b.get<AudioBlock>();
    a.rate = block.sample_rate;
    a.samples.insert(a.samples.end(), block.samples.begin(), block.samples.end());
  }
  return a;
}

Result<TrackedClip> track(const std::string& expression, const std::vector<Packet>& frames, const Tick& tick) {
  // The landmarks the facial configuration is made from at run time: the lids and lips without their faster filter.
  auto h = testing::NodeHarness::create("face_tracker", "fast_lids_lips = false");
  if (!h) return h.status();
  if (Status st = (*h)->open(); !st.is_ok()) return Status(st.code(), "the face tracker does not open (is libdlib-data installed?): " + st.message());
  TrackedClip t;
  t.expression = expression;
  t.decoded = static_cast<int>(frames.size());
  for (const auto& f : frames) {
    (*h)->push("frames", f);
    if (Status st = (*h)->run(); !st.is_ok()) return st;
    if (tick) tick();
  }
  const auto faces = (*h)->output("face");
  for (std::size_t i = 0; i < faces.size() && i < frames.size(); ++i) {
    const auto& o = faces[i].get<FaceObservation>();
    if (!o.success) continue;
    face::Points2 p(kLandmarks, 2);
    for (int j = 0; j < kLandmarks; ++j) {
      p(j, 0) = o.landmarks[static_cast<std::size_t>(2 * j)];
      p(j, 1) = o.landmarks[static_cast<std::size_t>(2 * j + 1)];
    }
    t.frames.push_back(frames[i]);
    t.points.push_back(std::move(p));
    t.times.push_back(ts::to_seconds(frames[i].timestamp()));
    t.decoded_index.push_back(static_cast<int>(i));
  }
  return t;
}

Result<face::PerformerModel> fit_face(const std::vector<TrackedClip>& clips, const Use& use, const face::PerformerOptions& options, const Tick& tick) {
  face::PerformerTrainer trainer(options);
  for (std::size_t c = 0; c < clips.size(); ++c)
    for (std::size_t i = 0; i < clips[c].frames.size(); ++i) {
      if (!used(use, c, i)) continue;
      if (Status st = trainer.add(clips[c].expression, as_mat(clips[c].frames[i].get<VideoFrame>()), clips[c].points[i]); !st.is_ok()) return st;
      if (tick) tick();
    }
  return trainer.fit();
}

Result<Configured> configure(const face::PerformerModel& face, const std::vector<TrackedClip>& clips, const Tick& tick) {
  Configured out;
  face::PerformerModel::Workspace ws;
  face::FaceConfiguration cfg;
  for (const TrackedClip& t : clips) {
    Eigen::MatrixXd y(static_cast<Eigen::Index>(t.frames.size()), face.y_dims());
    std::vector<Eigen::VectorXd> shapes;
    for (std::size_t i = 0; i < t.frames.size(); ++i) {
      if (Status st = face.configure(as_mat(t.frames[i].get<VideoFrame>()), t.points[i], ws, cfg); !st.is_ok()) {
        return Status(st.code(), fmt::format("{} clip, tracked frame {}: {}", t.expression, i, st.message()));
      }
      y.row(static_cast<Eigen::Index>(i)) = cfg.y.transpose();
      shapes.push_back(ws.x);
      if (tick) tick();
    }
    out.y.push_back(std::move(y));
    out.shapes.push_back(std::move(shapes));
  }
  return out;
}

Result<Bilinear> fit_bilinear(const std::vector<TrackedClip>& clips, const Configured& configured, const Use& use, const std::string& reference,
                              const bilinear::FitOptions& options) {
  std::vector<bilinear::Sequence> seqs;
  for (std::size_t c = 0; c < clips.size(); ++c) {
    const TrackedClip& t = clips[c];
    bilinear::Sequence s;
    s.expression = t.expression;
    std::vector<Eigen::Index> rows;
    std::vector<double> times;
    for (std::size_t i = 0; i < t.frames.size(); ++i)
      if (used(use, c, i)) rows.push_back(static_cast<Eigen::Index>(i)), times.push_back(t.times[i] + t.audio_offset);
    s.y.resize(static_cast<Eigen::Index>(rows.size()), configured.y[c].cols());
    for (std::size_t r = 0; r < rows.size(); ++r) s.y.row(static_cast<Eigen::Index>(r)) = configured.y[c].row(rows[r]);
    if (t.audio.rate > 0) s.audio = mfcc_at(t.audio.samples, t.audio.rate, times);
    seqs.push_back(std::move(s));
  }
  bilinear::AlignOptions ao;
  ao.reference = reference;
  auto table = bilinear::align_sequences(seqs, ao);
  if (!table) return table.status();
  auto model = bilinear::BilinearModel::fit(table->table, options);
  if (!model) return model.status();
  return Bilinear{std::move(*model), std::move(*table), std::move(seqs)};
}

Result<std::vector<retarget::KeyshapeSet>> select_keyshapes(const std::vector<TrackedClip>& clips, const Configured& configured, const Use& use,
                                                            const std::vector<std::string>& names, const retarget::KeyshapeOptions& options) {
  std::vector<retarget::KeyshapeSet> sets;
  for (std::size_t c = 0; c < clips.size(); ++c) {
    const auto& shapes = configured.shapes[c];
    std::vector<retarget::FrameRef> refs;
    for (std::size_t i = 0; i < shapes.size(); ++i)
      if (used(use, c, i)) refs.push_back({names[c], static_cast<int>(i)});
    Eigen::MatrixXd rows(static_cast<Eigen::Index>(refs.size()), shapes.empty() ? 0 : shapes[0].size());
    for (std::size_t r = 0; r < refs.size(); ++r) rows.row(static_cast<Eigen::Index>(r)) = shapes[static_cast<std::size_t>(refs[r].frame)].transpose();
    auto ks = retarget::select_keyshapes(clips[c].expression, rows, refs, options);
    if (!ks) return ks.status();
    sets.push_back(std::move(*ks));
  }
  return sets;
}

Recognition recognise(const bilinear::BilinearModel& model, const std::vector<Eigen::VectorXd>& ys, double prior) {
  bilinear::Factorizer f(model, {30, 1e-6, prior});
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(model.expression_dims()), last;
  Recognition r;
  for (const Eigen::VectorXd& y : ys) {
    if (!f.solve(y).is_ok()) continue;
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
  for (int s = 0; s < model.styles(); ++s) {
    const double d = (mean - model.expression_vectors().col(s)).norm();
    if (d < best) best = d, r.predicted = s;
  }
  return r;
}

}  // namespace moodflow::training
