// Clocks. Every source in a graph stamps entry times with the same monotonic clock (CLOCK_MONOTONIC,
// which V4L2 driver timestamps and ALSA/PortAudio monotonic times also use), so latency and A/V skew
// can be measured across sources. Thread-safe, allocation-free.
#pragma once

#include <cstdint>
#include <ctime>

namespace moodflow {

// Nanoseconds on CLOCK_MONOTONIC.
inline std::int64_t monotonic_now_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

// Sleeps until the monotonic clock reads `deadline_ns` (returns at once if it has passed).
void sleep_until_ns(std::int64_t deadline_ns) noexcept;

}  // namespace moodflow
