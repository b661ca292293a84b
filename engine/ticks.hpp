// Cheap time stamps for the engine's own statistics: the CPU's time-stamp counter where it is invariant
// (x86-64 with constant_tsc and nonstop_tsc), CLOCK_MONOTONIC ns elsewhere. Only differences are used,
// converted to ns with the ratio measured over the run. Thread-safe, allocation-free.
#pragma once

#include <cstdint>

#include "moodflow/clock.hpp"

namespace moodflow::detail {

inline std::uint64_t rdtsc() noexcept {
#if defined(__x86_64__)
  std::uint32_t lo, hi;
  asm volatile("rdtsc" : "=a"(lo), "=d"(hi));
  return (static_cast<std::uint64_t>(hi) << 32) | lo;
#else
  return static_cast<std::uint64_t>(monotonic_now_ns());
#endif
}

// kInvariantTsc (clock.hpp) is decided at static initialisation, so a read needs no guard (a function-local static's
// check kept ticks() out of line on the hot path).
inline std::int64_t ticks() noexcept {
  return kInvariantTsc ? static_cast<std::int64_t>(rdtsc()) : monotonic_now_ns();
}

}  // namespace moodflow::detail
