// sleep_until_ns: an absolute CLOCK_MONOTONIC sleep (no drift from repeated relative sleeps).
#include <cerrno>
#include <ctime>

#include "moodflow/clock.hpp"

namespace moodflow {

void sleep_until_ns(std::int64_t deadline_ns) noexcept {
  timespec t{};
  t.tv_sec = deadline_ns / 1'000'000'000;
  t.tv_nsec = deadline_ns % 1'000'000'000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, nullptr) == EINTR) {
  }
}

}  // namespace moodflow
