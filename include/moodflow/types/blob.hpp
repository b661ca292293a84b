// Blob: the engine's generic payload (bytes plus an index), used by the synthetic source, tests and
// benchmarks. Plain struct.
#pragma once

#include <cstdint>
#include <vector>

#include "moodflow/packet.hpp"

namespace moodflow {

struct Blob {
  std::uint64_t index = 0;          // position in the source's sequence
  std::uint64_t value = 0;          // a number nodes may compute on
  std::vector<std::uint8_t> bytes;  // payload_size bytes
};

}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::Blob, "Blob");
