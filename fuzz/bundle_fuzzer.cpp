// A performer bundle's text files from any bytes: performer.toml (the manifest every capability reads its table
// from: face, bilinear, keyshapes, headmotion) or keymorphs.toml (the human-edited keymorphs), chosen by the first
// byte. The other files are absent, so every loader must fail cleanly at them or at the manifest.
#include <cstdint>
#include <filesystem>

#include "bilinear/model/bilinear.hpp"
#include "common/bundle_manifest.hpp"
#include "fuzz_util.hpp"
#include "headmotion/model/motion.hpp"
#include "retarget/model/keyshapes.hpp"
#include "common/rig.hpp"
#include "tracking/model/performer.hpp"

namespace {

// Keyshape sets as a trained bundle has them (three expressions of 20), for the keymorph reader to check against.
const std::vector<moodflow::retarget::KeyshapeSet>& sets() {
  static const auto s = [] {
    std::vector<moodflow::retarget::KeyshapeSet> v;
    for (const char* e : {"neutral", "happy", "angry"}) {
      moodflow::retarget::KeyshapeSet k;
      k.expression = e;
      k.keyshapes.resize(20);
      v.push_back(std::move(k));
    }
    return v;
  }();
  return s;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const std::string dir = moodflow::fuzz::scratch_dir() + "/bundle";
  std::filesystem::create_directories(dir);
  const bool manifest = (data[0] & 1) == 0;
  std::filesystem::remove(dir + (manifest ? "/keymorphs.toml" : "/performer.toml"));
  moodflow::fuzz::write_input(manifest ? "bundle/performer.toml" : "bundle/keymorphs.toml", data + 1, size - 1);
  if (manifest) {
    (void)moodflow::load_bundle_manifest(dir);
    (void)moodflow::face::PerformerModel::load(dir);
    (void)moodflow::bilinear::BilinearModel::load(dir);
    (void)moodflow::retarget::load_keyshapes(dir);
    (void)moodflow::headmotion::MotionDatabase::load(dir);
  } else {
    (void)moodflow::retarget::load_keymorphs(dir, sets(), moodflow::Rig::arkit());
  }
  return 0;
}
