// sleep_until_ns: an absolute CLOCK_MONOTONIC sleep (no drift from repeated relative sleeps).
#include <cerrno>
#include <ctime>

#include <fstream>
#include <string>

#include "moodflow/clock.hpp"
#include "ticks.hpp"

namespace moodflow {

void sleep_until_ns(std::int64_t deadline_ns) noexcept {
  timespec t{};
  t.tv_sec = deadline_ns / 1'000'000'000;
  t.tv_nsec = deadline_ns % 1'000'000'000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, nullptr) == EINTR) {
  }
}

namespace detail {
bool tsc_usable() noexcept {
#if defined(__x86_64__)
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line)) {
    if (line.rfind("flags", 0) == 0) {
      return line.find(" constant_tsc") != std::string::npos && line.find(" nonstop_tsc") != std::string::npos;
    }
  }
#endif
  return false;
}
}  // namespace detail

}  // namespace moodflow
