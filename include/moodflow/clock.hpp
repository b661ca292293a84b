// Clocks. Every source in a graph stamps entry times with the same monotonic clock (CLOCK_MONOTONIC,
// which V4L2 driver timestamps and ALSA/PortAudio monotonic times also use), so latency and A/V skew
// can be measured across sources. Thread-safe, allocation-free, lock-free.
//
// monotonic_now_ns() reads CLOCK_MONOTONIC off the CPU's time-stamp counter where the counter is invariant
// (x86-64), the way absl::Now() does: the kernel's clock is read once per kAnchorNs of ticks (the anchor), and a
// read in between is the anchor plus the ticks since, at the rate measured between the last two anchors. That is a
// TSC read and a multiply (~10 ns) where the kernel's vDSO read costs 25 ns in a VM. It stays within about a
// microsecond of CLOCK_MONOTONIC (tests/engine/clock_test.cpp asserts 2 µs on this machine), and like the kernel's
// clock it is one clock for every thread; it may step back by that error where it re-anchors. A change in the
// kernel's rate (NTP slewing it) is followed from the next anchor on. Elsewhere (no invariant TSC, other CPUs) it is
// clock_gettime.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <ctime>

#if defined(__x86_64__)
#include <cpuid.h>
#include <x86intrin.h>
#endif

namespace moodflow {

namespace detail {

// CLOCK_MONOTONIC from the kernel (the vDSO).
inline std::int64_t kernel_monotonic_ns() noexcept {
  timespec t{};
  clock_gettime(CLOCK_MONOTONIC, &t);
  return static_cast<std::int64_t>(t.tv_sec) * 1'000'000'000 + t.tv_nsec;
}

// True where the TSC runs at one rate in every power state (CPUID 0x80000007, EDX bit 8: the kernel's constant_tsc
// and nonstop_tsc), so ticks convert to time.
inline bool invariant_tsc() noexcept {
#if defined(__x86_64__)
  unsigned a = 0, b = 0, c = 0, d = 0;
  return __get_cpuid(0x80000007, &a, &b, &c, &d) != 0 && (d & (1u << 8)) != 0;
#else
  return false;
#endif
}

// Read before its dynamic initialisation (from another static initialiser), it is false: the kernel's clock.
inline const bool kInvariantTsc = invariant_tsc();

// The TSC clock's anchor: CLOCK_MONOTONIC read `ns` at tick `tsc`; `mult` is ns per tick in 32.32 fixed point,
// `span` the ticks the anchor serves (twice those its rate was measured over, up to kAnchorNs of them; 0 while the
// rate is not yet measured). A sequence lock: `seq` is odd while one thread re-anchors, and a read that saw it
// change is not used.
struct alignas(64) TscClock {
  static constexpr std::int64_t kAnchorNs = 10'000'000;   // re-anchor at least every 10 ms
  static constexpr std::int64_t kFirstRateNs = 1'000'000;  // the first rate is measured over at least 1 ms
  static constexpr std::uint64_t kMaxBracket = 1000;       // ticks around a kernel read to count it as an anchor
  std::atomic<std::uint64_t> seq{0};
  std::atomic<std::uint64_t> tsc{0};
  std::atomic<std::int64_t> ns{0};
  std::atomic<std::uint64_t> mult{0};
  std::atomic<std::uint64_t> span{0};
};
inline TscClock tsc_clock;

__extension__ typedef unsigned __int128 u128;

// The kernel's clock, bracketed by two TSC reads; when the bracket is tight and the anchor is due, this read becomes
// the new anchor (one thread: the others use their kernel read as it is).
[[gnu::noinline, gnu::cold]] inline std::int64_t monotonic_reanchor_ns() noexcept {
#if defined(__x86_64__)
  if (!kInvariantTsc) return kernel_monotonic_ns();
  const std::uint64_t a = __rdtsc();
  const std::int64_t now = kernel_monotonic_ns();
  const std::uint64_t b = __rdtsc();
  TscClock& c = tsc_clock;
  std::uint64_t s = c.seq.load(std::memory_order_acquire);
  if ((s & 1) != 0 || b - a > TscClock::kMaxBracket) return now;  // another thread anchors, or this read was slow
  const std::uint64_t mid = a + (b - a) / 2;
  const std::uint64_t base = c.tsc.load(std::memory_order_relaxed);
  const std::int64_t base_ns = c.ns.load(std::memory_order_relaxed);
  std::uint64_t mult = c.mult.load(std::memory_order_relaxed);
  std::uint64_t span = c.span.load(std::memory_order_relaxed);
  if (base != 0 && mid > base && now > base_ns) {
    // The rate over the ticks since the last anchor; it serves twice that many ticks, up to kAnchorNs' worth, so an
    // error in the two kernel reads' timing (tens of ns) is not extrapolated further than a few times over.
    const std::uint64_t interval = mid - base;
    if (mult == 0 ? now - base_ns < TscClock::kFirstRateNs : interval < span / 2) return now;  // too soon
    mult = static_cast<std::uint64_t>((static_cast<u128>(now - base_ns) << 32) / interval);
    if (mult == 0) return now;
    const auto most = static_cast<std::uint64_t>((static_cast<u128>(TscClock::kAnchorNs) << 32) / mult);
    span = std::min<std::uint64_t>(2 * interval, most);
  }  // else the first anchor, or the counter went back (a migrated VM): anchor again at the rate known
  if (!c.seq.compare_exchange_strong(s, s + 1, std::memory_order_relaxed)) return now;
  std::atomic_thread_fence(std::memory_order_release);
  c.tsc.store(mid, std::memory_order_relaxed);
  c.ns.store(now, std::memory_order_relaxed);
  c.mult.store(mult, std::memory_order_relaxed);
  c.span.store(span, std::memory_order_relaxed);
  c.seq.store(s + 2, std::memory_order_release);
  return now;
#else
  return kernel_monotonic_ns();
#endif
}

}  // namespace detail

// Nanoseconds on CLOCK_MONOTONIC.
inline std::int64_t monotonic_now_ns() noexcept {
#if defined(__x86_64__)
  if (detail::kInvariantTsc) {
    const detail::TscClock& c = detail::tsc_clock;
    const std::uint64_t s = c.seq.load(std::memory_order_acquire);
    const std::uint64_t base = c.tsc.load(std::memory_order_relaxed);
    const std::int64_t ns = c.ns.load(std::memory_order_relaxed);
    const std::uint64_t mult = c.mult.load(std::memory_order_relaxed);
    const std::uint64_t span = c.span.load(std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_acquire);
    const std::uint64_t d = __rdtsc() - base;  // wraps to huge if the counter is behind the anchor
    if ((s & 1) == 0 && d < span && c.seq.load(std::memory_order_relaxed) == s) {
      return ns + static_cast<std::int64_t>((d * mult) >> 32);  // d < span: d * mult < kAnchorNs * 2^32
    }
  }
#endif
  return detail::monotonic_reanchor_ns();
}

// Sleeps until the monotonic clock reads `deadline_ns` (returns at once if it has passed).
void sleep_until_ns(std::int64_t deadline_ns) noexcept;

}  // namespace moodflow
