// Prosody packets (paper §5): one pitch frame per 10 ms of speech. Plain struct.
#pragma once

#include "moodflow/packet.hpp"

namespace moodflow {

struct PitchSample {
  float f0 = 0;         // Hz; 0 = unvoiced
  float strength = 0;   // periodicity of the chosen candidate (≤ 1)
  float intensity = 0;  // local peak / loudest so far (0..1)
  std::int64_t frame = 0;
};

}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::PitchSample, "PitchSample");
