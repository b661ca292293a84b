// A target rig from a glTF 2.0 / VRM model: its morph targets by name (tinygltf).
#pragma once

#include <string>

#include "common/rig.hpp"
#include "moodflow/status.hpp"

namespace moodflow::retarget {

// The morph targets of a .gltf / .glb / .vrm file: names from each mesh's `extras.targetNames` (the glTF convention
// Blender and three.js use), or the VRM 0.x blend-shape groups; ranges [0, 1]. Errors name the file.
Result<Rig> rig_from_gltf(const std::string& path);

// A node's `rig` parameter: "arkit" (Rig::arkit()) or a model file (rig_from_gltf).
Result<Rig> load_rig(const std::string& spec);

}  // namespace moodflow::retarget
