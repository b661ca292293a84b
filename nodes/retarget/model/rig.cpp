// Rigs: ARKit's 52 blendshapes and glTF/VRM morph targets (see rig.hpp).
#include "retarget/model/rig.hpp"

#include <algorithm>
#include <cctype>
#include <tiny_gltf.h>

namespace moodflow::retarget {

std::string channel_key(const std::string& name) {
  std::string k;
  for (char ch : name) {
    if (ch == '_' || ch == ' ' || ch == '-' || ch == '.') continue;
    k += static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  }
  // A trailing side marker written as one letter after a separator: "eyeBlink_L", "eye_blink_l".
  const bool sep = name.size() >= 2 && (name[name.size() - 2] == '_' || name[name.size() - 2] == '.');
  if (sep && (k.back() == 'l' || k.back() == 'r')) {
    const char side = k.back();
    k.pop_back();
    k += side == 'l' ? "left" : "right";
  }
  return k;
}

const Rig& Rig::arkit() {
  static const Rig rig = [] {
    const char* names[] = {
        "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft", "eyeSquintLeft",
        "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight",
        "eyeSquintRight", "eyeWideRight", "jawForward", "jawLeft", "jawRight", "jawOpen", "mouthClose",
        "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight", "mouthSmileLeft", "mouthSmileRight",
        "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft",
        "mouthStretchRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
        "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft",
        "mouthUpperUpRight", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
        "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut"};
    std::vector<Channel> ch;
    for (const char* n : names) ch.push_back({n, 0.0f, 1.0f});
    return Rig("arkit", std::move(ch));
  }();
  return rig;
}

int Rig::index_of(const std::string& name) const {
  const std::string k = channel_key(name);
  for (std::size_t i = 0; i < channels_.size(); ++i) {
    if (channel_key(channels_[i].name) == k) return static_cast<int>(i);
  }
  return -1;
}

Result<Rig> Rig::from_gltf(const std::string& path) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string err, warn;
  const bool binary = path.size() >= 4 && (path.substr(path.size() - 4) == ".glb" || path.substr(path.size() - 4) == ".vrm");
  const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, path) : loader.LoadASCIIFromFile(&model, &err, &warn, path);
  if (!ok) return invalid_argument(path + ": not a readable glTF/VRM file: " + (err.empty() ? warn : err));
  std::vector<Channel> ch;
  auto add = [&](const std::string& n) {
    if (n.empty()) return;
    for (const auto& c : ch)
      if (c.name == n) return;
    ch.push_back({n, 0.0f, 1.0f});
  };
  for (const auto& mesh : model.meshes) {
    if (mesh.extras.Has("targetNames")) {
      const auto& names = mesh.extras.Get("targetNames");
      for (std::size_t i = 0; i < names.ArrayLen(); ++i) add(names.Get(static_cast<int>(i)).Get<std::string>());
    }
  }
  if (auto it = model.extensions.find("VRM"); it != model.extensions.end() && it->second.Has("blendShapeMaster")) {
    const auto& groups = it->second.Get("blendShapeMaster").Get("blendShapeGroups");
    for (std::size_t i = 0; i < groups.ArrayLen(); ++i) {
      const auto& g = groups.Get(static_cast<int>(i));
      add(g.Has("presetName") && g.Get("presetName").Get<std::string>() != "unknown" ? g.Get("presetName").Get<std::string>()
                                                                                    : g.Get("name").Get<std::string>());
    }
  }
  if (ch.empty()) return invalid_argument(path + ": the model has no named morph targets (mesh extras.targetNames) or VRM blend shapes");
  std::string name = path.substr(path.find_last_of('/') + 1);
  return Rig(name, std::move(ch));
}

}  // namespace moodflow::retarget
