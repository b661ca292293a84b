// `moodflow headmotion build --out BUNDLE AUDIO:POSE_CSV...`: the head-motion database of paper §5 from pairs of
// speech audio and head pose, with mirrored copies, into the performer bundle's [headmotion] table.
#include <fmt/format.h>

#include "commands.hpp"
#include "headmotion/model/sources.hpp"

namespace moodflow::app {

int cmd_headmotion_build(const HeadmotionBuildArgs& a) {
  const std::string& bundle = a.bundle;
  const bool mirror = a.mirror;
  headmotion::BvhHeadOptions bo{a.head, a.torso, a.forward, a.units};
  std::vector<headmotion::MotionClip> clips;
  for (const auto& p : a.pairs) {
    const auto colon = p.rfind(':');
    if (colon == std::string::npos) {
      fmt::print(stderr, "moodflow: '{}': expected AUDIO:POSE_CSV\n", p);
      return 2;
    }
    auto c = headmotion::load_motion_clip(p.substr(0, colon), p.substr(colon + 1), bo);
    if (!c) {
      fmt::print(stderr, "moodflow: {}\n", c.status().message());
      return 1;
    }
    if (!c->pose_source.empty()) fmt::print("{}: {}\n", p.substr(colon + 1), c->pose_source);
    clips.push_back(std::move(c->clip));
  }
  auto db = headmotion::MotionDatabase::build(clips, {}, mirror);
  if (!db) {
    fmt::print(stderr, "moodflow: {}\n", db.status().message());
    return 1;
  }
  if (Status st = db->save(bundle); !st.is_ok()) {
    fmt::print(stderr, "moodflow: {}\n", st.message());
    return 1;
  }
  fmt::print("wrote the head-motion database to {}: {} clips, {} segments{}, {} phrases\n", bundle, clips.size(), db->segments().size(),
             mirror ? " (with mirrored copies)" : "", db->phrases().size());
  return 0;
}

}  // namespace moodflow::app
