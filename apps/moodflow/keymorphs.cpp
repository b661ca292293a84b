// `moodflow keymorphs suggest|check BUNDLE`: keymorph suggestions from the keyshapes' geometry, and the consistency
// check of the paper's §7 (a linear map from keyshape geometry to keymorph values, and the entries that disagree).
#include <fmt/format.h>

#include <fstream>

#include "commands.hpp"
#include "retarget/model/keyshapes.hpp"

namespace moodflow::app {

int cmd_keymorphs_suggest(const std::string& bundle, const std::string& neutral, bool force) {
  auto sets = retarget::load_keyshapes(bundle);
  if (!sets) {
    fmt::print(stderr, "moodflow: {}\n", sets.status().message());
    return 1;
  }
  const std::string path = bundle + "/keymorphs.toml";
  if (!force && std::ifstream(path).good()) {
    fmt::print(stderr, "moodflow: {} exists (an artist may have edited it); --force replaces it\n", path);
    return 1;
  }
  auto morphs = retarget::suggest_keymorphs(*sets, neutral);
  if (!morphs) {
    fmt::print(stderr, "moodflow: {}\n", morphs.status().message());
    return 1;
  }
  if (Status st = retarget::save_keymorphs(bundle, *sets, *morphs, Rig::arkit()); !st.is_ok()) {
    fmt::print(stderr, "moodflow: {}\n", st.message());
    return 1;
  }
  int n = 0;
  for (const auto& s : *sets) n += static_cast<int>(s.keyshapes.size());
  fmt::print("wrote {}: ARKit keymorphs for {} keyshapes in {} expressions (baseline '{}')\n", path, n, sets->size(), neutral);
  return 0;
}

int cmd_keymorphs_check(const std::string& bundle, double threshold) {
  auto sets = retarget::load_keyshapes(bundle);
  if (!sets) {
    fmt::print(stderr, "moodflow: {}\n", sets.status().message());
    return 1;
  }
  const Rig& rig = Rig::arkit();
  auto morphs = retarget::load_keymorphs(bundle, *sets, rig);
  if (!morphs) {
    fmt::print(stderr, "moodflow: {}\n", morphs.status().message());
    return 1;
  }
  const auto issues = retarget::check_keymorphs(*sets, *morphs, rig, threshold);
  if (issues.empty()) {
    fmt::print("keymorphs are consistent: every value is within {} of the linear map from keyshape geometry fitted over all sets\n", threshold);
    return 0;
  }
  fmt::print("{} keymorph value(s) disagree with the map from keyshape geometry fitted over all sets (threshold {}):\n", issues.size(), threshold);
  for (const auto& i : issues) {
    std::string image;
    for (const auto& s : *sets)
      if (s.expression == i.expression) image = s.keyshapes[static_cast<std::size_t>(i.keyshape)].image;
    fmt::print("  {} keyshape {} ({}): {} = {:.2f}, but keyshapes that look like it have {:.2f}\n", i.expression, i.keyshape,
               image.empty() ? "no image" : image, i.channel, i.value, i.predicted);
  }
  return 3;
}

}  // namespace moodflow::app
