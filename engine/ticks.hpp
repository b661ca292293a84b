// Cheap time stamps for the engine's own statistics: the CPU's time-stamp counter where it is invariant
// (x86-64 with constant_tsc and nonstop_tsc), CLOCK_MONOTONIC ns elsewhere. Only differences are used,
// converted to ns with the ratio measured over the run. Thread-safe, allocation-free.
#pragma once

#include <cstdint>

#include "moodflow/clock.hpp"

namespace moodflow::detail {

// kInvariantTsc (clock.hpp, false off x86-64) is decided at static initialisation, so a read needs no guard (a
// function-local static's check kept ticks() out of line on the hot path).
inline std::int64_t ticks() noexcept {
#if defined(__x86_64__)
  if (kInvariantTsc) return static_cast<std::int64_t>(__rdtsc());
#endif
  return monotonic_now_ns();
}

}  // namespace moodflow::detail
