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

// The performer as `moodflow train` builds it (training_pipeline's steps), from each clip's training frames:
// keyshapes per expression (FrameRef::clip is the expression) and the suggested keymorphs.
inline Performer build(std::vector<Clip>& clips) {
  auto t = train(clips, "neutral");
  if (!t) std::fprintf(stderr, "training failed: %s\n", t.status().message().c_str());
  std::vector<training::TrackedClip> tracked;
  std::vector<std::string> names;
  for (const Clip& c : clips) tracked.push_back(c.tracked), names.push_back(c.expression);
  training::Configured configured;
  configured.shapes = t->shapes;
  auto ks = training::select_keyshapes(tracked, configured, training_frames(clips), names);
  if (!ks) std::fprintf(stderr, "keyshapes failed: %s\n", ks.status().message().c_str());
  auto km = retarget::suggest_keymorphs(*ks, "neutral");
  std::vector<std::vector<Eigen::VectorXd>> shapes = t->shapes;
  return Performer{std::move(*t), std::move(*ks), std::move(*km), std::move(shapes)};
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
