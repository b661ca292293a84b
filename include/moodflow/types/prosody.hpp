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

// A spoken affirmation or negation (keyword_spotter), stamped at the word's start (or at its spotter's bound, if
// later); plain struct.
struct SpokenKeyword {
  char word[16] = {};       // as listed ("yes", "no", …), NUL-terminated
  int gesture = 0;          // 1: a nod (affirmation), 2: a shake (negation)
  Timestamp start = 0, end = 0;  // the word on the audio's time base
};

}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::PitchSample, "PitchSample");
MOODFLOW_PACKET_TYPE(moodflow::SpokenKeyword, "SpokenKeyword");
