// Target rigs (paper §4): a named list of channels (blendshapes) with value ranges, and the naming rules every
// capability that reads or writes rig channels shares. Built in: ARKit's 52 blendshapes, with the common spellings
// of their names (`eyeBlinkLeft`, `eyeBlink_L`, `EyeBlinkLeft`, `eye_blink_left`) resolved to the canonical one.
// A glTF 2.0 / VRM model's morph targets are read by retarget::rig_from_gltf (retarget/model/rig_gltf.hpp).
#pragma once

#include <string>
#include <vector>

namespace moodflow {

struct Channel {
  std::string name;
  float min = 0.0f;
  float max = 1.0f;
};

class Rig {
 public:
  Rig() = default;
  Rig(std::string name, std::vector<Channel> channels) : name_(std::move(name)), channels_(std::move(channels)) {}

  // ARKit's 52 face blendshapes (Apple ARFaceAnchor.BlendShapeLocation), each in [0, 1].
  static const Rig& arkit();

  const std::string& name() const { return name_; }
  int size() const { return static_cast<int>(channels_.size()); }
  const std::vector<Channel>& channels() const { return channels_; }
  // The index of `name` or of a common alias of it (case-insensitive, `_L`/`_R`, `Left`/`Right`, snake_case),
  // or −1.
  int index_of(const std::string& name) const;

 private:
  std::string name_;
  std::vector<Channel> channels_;
};

// Canonical form for matching: lower-case, without '_' and ' ', with a trailing "l"/"r" side marker expanded to
// "left"/"right" ("eyeBlink_L" → "eyeblinkleft").
std::string channel_key(const std::string& name);

}  // namespace moodflow
