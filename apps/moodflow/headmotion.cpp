// `moodflow headmotion build --out BUNDLE AUDIO:POSE_CSV...`: the head-motion database of paper §5 from pairs of
// speech audio and head pose, with mirrored copies, into the performer bundle's [headmotion] table.
#include <fmt/format.h>

#include "commands.hpp"
#include "common/binary_file.hpp"
#include "headmotion/model/evaluate.hpp"
#include "headmotion/model/sources.hpp"

namespace moodflow::app {
namespace {

headmotion::BvhHeadOptions bvh_options(const BvhPoseArgs& a) { return {a.head, a.torso, a.forward, a.units}; }

}  // namespace

int cmd_headmotion_build(const HeadmotionBuildArgs& a) {
  const std::string& bundle = a.bundle;
  const bool mirror = a.mirror;
  const headmotion::BvhHeadOptions bo = bvh_options(a.bvh);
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

int cmd_headmotion_evaluate(const HeadmotionEvaluateArgs& a) {
  const headmotion::BvhHeadOptions bo = bvh_options(a.bvh);
  headmotion::EvaluationOptions o;
  o.min_piece_s = a.min_piece_s, o.max_piece_s = a.max_piece_s, o.block_s = a.block_s, o.resamples = a.resamples;
  if (a.phrases > 0) o.match.phrases = a.phrases;
  if (a.candidates > 0) o.match.candidates = a.candidates;
  if (!(a.max_piece_s >= 5) || !(a.min_piece_s > 0) || a.min_piece_s > a.max_piece_s) {
    fmt::print(stderr, "moodflow: --piece-min and --piece-max: need 0 < min <= max and max >= 5 s (a cut moves up to 2 s to a pause)\n");
    return 2;
  }
  std::vector<headmotion::SpeakerClip> pieces;
  for (const auto& spec : a.clips) {
    const auto eq = spec.find('=');
    const auto colon = spec.rfind(':');
    if (eq == std::string::npos || colon == std::string::npos || colon < eq) {
      fmt::print(stderr, "moodflow: '{}': expected SPEAKER=AUDIO:POSE\n", spec);
      return 2;
    }
    auto c = headmotion::load_motion_clip(spec.substr(eq + 1, colon - eq - 1), spec.substr(colon + 1), bo);
    if (!c) {
      fmt::print(stderr, "moodflow: {}\n", c.status().message());
      return 1;
    }
    for (auto& p : headmotion::cut_into_pieces({spec.substr(0, eq), std::move(*c)}, o)) pieces.push_back(std::move(p));
  }
  std::string md = fmt::format("{} pieces of {}-{} s; {} bootstrap resamples of {} s blocks; M = {}, K = {}\n\n", pieces.size(), o.min_piece_s,
                               o.max_piece_s, o.resamples, o.block_s, o.match.phrases, o.match.candidates);
  for (const std::string scheme : {"within", "across"}) {
    if (a.scheme != "both" && a.scheme != scheme) continue;
    auto e = headmotion::evaluate_head_motion(pieces, scheme, o);
    if (!e) {
      fmt::print(stderr, "moodflow: {}\n", e.status().message());
      return 1;
    }
    md += headmotion::evaluation_markdown(*e) + "\n";
  }
  fmt::print("{}", md);
  if (!a.out.empty()) {
    if (Status st = write_file_atomically(a.out, md, a.out + ": "); !st.is_ok()) {
      fmt::print(stderr, "moodflow: {}\n", st.message());
      return 1;
    }
  }
  return 0;
}

}  // namespace moodflow::app
