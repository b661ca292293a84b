// The expression estimate per frame (paper §3.3): the bilinear factoring of y into expression e and content c,
// and e's barycentric weights α over the performer's training expressions (Eq. 9's α). Plain struct.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "moodflow/packet.hpp"

namespace moodflow {

struct ExpressionEstimate {
  bool valid = false;          // false: no face (or no y) in this frame
  std::vector<float> e;        // expression vector (I)
  std::vector<float> c;        // content vector (J)
  std::vector<float> alpha;    // weights over the training expressions, ≥ 0, sum 1
  int label = -1;              // argmax α (index into *names), −1 when not valid
  float confidence = 0;        // α[label]
  float residual = 0;          // ‖y − ŷ‖ / ‖y‖
  int iterations = 0;          // ALS iterations this frame
  std::int64_t frame_index = 0;
  std::shared_ptr<const std::vector<std::string>> names;  // the training expressions, shared by every packet
};

}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::ExpressionEstimate, "ExpressionEstimate");
