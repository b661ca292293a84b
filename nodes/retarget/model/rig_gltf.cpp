// A target rig from a glTF/VRM model's morph targets (see rig_gltf.hpp).
#include "retarget/model/rig_gltf.hpp"

#include <tiny_gltf.h>

namespace moodflow::retarget {

Result<Rig> load_rig(const std::string& spec) {
  if (spec == "arkit") return Rig::arkit();
  return rig_from_gltf(spec);
}

Result<Rig> rig_from_gltf(const std::string& path) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model model;
  std::string err, warn;
  const bool binary =
      path.size() >= 4 && (path.substr(path.size() - 4) == ".glb" || path.substr(path.size() - 4) == ".vrm");
  const bool ok = binary ? loader.LoadBinaryFromFile(&model, &err, &warn, path)
                         : loader.LoadASCIIFromFile(&model, &err, &warn, path);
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
      add(g.Has("presetName") && g.Get("presetName").Get<std::string>() != "unknown"
              ? g.Get("presetName").Get<std::string>()
              : g.Get("name").Get<std::string>());
    }
  }
  if (ch.empty())
    return invalid_argument(path +
                            ": the model has no named morph targets (mesh extras.targetNames) or VRM blend shapes");
  std::string name = path.substr(path.find_last_of('/') + 1);
  return Rig(name, std::move(ch));
}

}  // namespace moodflow::retarget
