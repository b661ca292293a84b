// Real clips turned into a retargeting performer (face + bilinear model, keyshapes per expression, suggested
// ARKit keymorphs), as the tests and bench/retarget_bench.cpp use it.
#pragma once

#include "../bilinear/expression_data.hpp"
#include "retarget/model/keyshapes.hpp"

namespace moodflow {

using namespace expression_data;

inline fs::path shared_data() { return fs::path(MOODFLOW_SOURCE_DIR) / ".." / "shared" / "data"; }

struct Performer {
  Trained t;
  std::vector<retarget::KeyshapeSet> keyshapes;
  std::vector<retarget::KeymorphSet> keymorphs;
  std::vector<std::vector<Eigen::VectorXd>> shapes;  // per clip, per tracked frame: aligned shape (model frame)
};

inline Performer build(std::vector<Clip>& clips) {
  auto t = train(clips, "neutral");
  if (!t) std::fprintf(stderr, "training failed: %s\n", t.status().message().c_str());
  Performer p{std::move(*t), {}, {}, {}};
  face::PerformerModel::Workspace ws;
  face::FaceConfiguration cfg;
  for (const Clip& c : clips) {
    std::vector<Eigen::VectorXd> shapes;
    Eigen::MatrixXd train_rows(0, 136);
    std::vector<retarget::FrameRef> refs;
    for (std::size_t i = 0; i < c.frames.size(); ++i) {
      (void)p.t.face.configure_shape(c.frames[i].points, ws, cfg);
      shapes.push_back(ws.x);
      if (c.frames[i].train) {
        train_rows.conservativeResize(train_rows.rows() + 1, Eigen::NoChange);
        train_rows.row(train_rows.rows() - 1) = ws.x.transpose();
        refs.push_back({c.expression, static_cast<int>(i)});
      }
    }
    auto ks = retarget::select_keyshapes(c.expression, train_rows, refs);
    p.keyshapes.push_back(std::move(*ks));
    p.shapes.push_back(std::move(shapes));
  }
  auto km = retarget::suggest_keymorphs(p.keyshapes, "neutral");
  p.keymorphs = std::move(*km);
  return p;
}

inline std::vector<Clip> crema3() {
  const fs::path r = shared_data() / "crema-d/actor1001";
  std::vector<Clip> c;
  for (auto [code, name] : std::vector<std::pair<std::string, std::string>>{{"NEU", "neutral"}, {"HAP", "happy"}, {"ANG", "angry"}})
    c.push_back(track_clip(name, r / "video" / ("1001_DFA_" + code + "_XX.flv"), 0.6, r / "wav16k" / ("1001_DFA_" + code + "_XX.wav")));
  return c;
}

inline std::vector<Clip> mead3() {
  const fs::path r = shared_data() / "mead/M030/video";
  std::vector<Clip> c;
  c.push_back(track_clip("neutral", r / "M030_front_neutral_level1_001.mp4", 0.6));
  c.push_back(track_clip("happy", r / "M030_front_happy_level3_001.mp4", 0.6));
  c.push_back(track_clip("angry", r / "M030_front_angry_level3_001.mp4", 0.6));
  return c;
}

}  // namespace moodflow
