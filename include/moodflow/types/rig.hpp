// Retargeting packets (paper §4): the keyshape weights of each expression for one frame (Eq. 8), and the rig's
// channel values (Eq. 9). Plain structs.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "moodflow/packet.hpp"

namespace moodflow {

struct KeyshapeWeights {
  bool valid = false;
  std::vector<std::vector<float>> weights;  // per expression (the bilinear model's order): w ≥ 0 per keyshape
  std::vector<float> alpha;                 // the frame's α over the same expressions (from the factoring)
  std::int64_t frame_index = 0;
  std::shared_ptr<const std::vector<std::string>> expressions;
};

struct RigFrame {
  bool valid = false;                                     // false: no face this frame (values hold the last ones)
  std::vector<float> values;                              // one per channel
  std::shared_ptr<const std::vector<std::string>> names;  // channel names, shared by every packet
  std::int64_t frame_index = 0;
};

}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::KeyshapeWeights, "KeyshapeWeights");
MOODFLOW_PACKET_TYPE(moodflow::RigFrame, "RigFrame");
