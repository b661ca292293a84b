// Rig channel naming and ARKit's 52 blendshapes (see rig.hpp).
#include "common/rig.hpp"

#include <algorithm>
#include <cctype>

namespace moodflow {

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
    const char* names[] = {"eyeBlinkLeft",      "eyeLookDownLeft",    "eyeLookInLeft",
                           "eyeLookOutLeft",    "eyeLookUpLeft",      "eyeSquintLeft",
                           "eyeWideLeft",       "eyeBlinkRight",      "eyeLookDownRight",
                           "eyeLookInRight",    "eyeLookOutRight",    "eyeLookUpRight",
                           "eyeSquintRight",    "eyeWideRight",       "jawForward",
                           "jawLeft",           "jawRight",           "jawOpen",
                           "mouthClose",        "mouthFunnel",        "mouthPucker",
                           "mouthLeft",         "mouthRight",         "mouthSmileLeft",
                           "mouthSmileRight",   "mouthFrownLeft",     "mouthFrownRight",
                           "mouthDimpleLeft",   "mouthDimpleRight",   "mouthStretchLeft",
                           "mouthStretchRight", "mouthRollLower",     "mouthRollUpper",
                           "mouthShrugLower",   "mouthShrugUpper",    "mouthPressLeft",
                           "mouthPressRight",   "mouthLowerDownLeft", "mouthLowerDownRight",
                           "mouthUpperUpLeft",  "mouthUpperUpRight",  "browDownLeft",
                           "browDownRight",     "browInnerUp",        "browOuterUpLeft",
                           "browOuterUpRight",  "cheekPuff",          "cheekSquintLeft",
                           "cheekSquintRight",  "noseSneerLeft",      "noseSneerRight",
                           "tongueOut"};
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

}  // namespace moodflow
