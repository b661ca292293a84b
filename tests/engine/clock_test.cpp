// monotonic_now_ns() (the TSC read between kernel anchors) against the kernel's CLOCK_MONOTONIC read around it: within
// 2 µs on every read, from two threads at once, across sleeps that cross anchors and a rate measured from scratch.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <random>
#include <thread>
#include <vector>

#include "moodflow/clock.hpp"

namespace moodflow {
namespace {

constexpr std::int64_t kTolNs = 2000;

struct Worst {
  std::int64_t ahead = 0;   // how far a read ran past the kernel's read after it
  std::int64_t behind = 0;  // how far it fell behind the kernel's read before it
  long reads = 0;
};

// `reads` reads, each between two kernel reads; every 256th read is followed by a sleep of 0-3 ms (so anchors expire
// while idle, as in a 30 fps graph), the rest back to back (as in replay).
Worst bracketed_reads(long reads, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> sleep_us(0, 3000);
  Worst w;
  for (long i = 0; i < reads; ++i) {
    const std::int64_t k0 = detail::kernel_monotonic_ns();
    const std::int64_t t = monotonic_now_ns();
    const std::int64_t k1 = detail::kernel_monotonic_ns();
    w.ahead = std::max(w.ahead, t - k1);
    w.behind = std::max(w.behind, k0 - t);
    ++w.reads;
    if (i % 256 == 255) std::this_thread::sleep_for(std::chrono::microseconds(sleep_us(rng)));
  }
  return w;
}

TEST(Clock, ReadsStayWithinTwoMicrosecondsOfTheKernelsClock) {
  // The rate measured from scratch, as at a process's start.
  detail::tsc_clock.seq.store(0);
  detail::tsc_clock.tsc.store(0);
  detail::tsc_clock.ns.store(0);
  detail::tsc_clock.mult.store(0);
  detail::tsc_clock.span.store(0);
  Worst a, b;
  std::thread other([&] { b = bracketed_reads(200'000, 2); });
  a = bracketed_reads(200'000, 1);
  other.join();
  for (const Worst& w : {a, b}) {
    EXPECT_LE(w.ahead, kTolNs) << "a read ran ahead of CLOCK_MONOTONIC";
    EXPECT_LE(w.behind, kTolNs) << "a read fell behind CLOCK_MONOTONIC";
    EXPECT_EQ(w.reads, 200'000);
  }
  std::printf("worst: %lld ns ahead, %lld ns behind (thread 1); %lld / %lld (thread 2)\n",
              static_cast<long long>(a.ahead), static_cast<long long>(a.behind), static_cast<long long>(b.ahead),
              static_cast<long long>(b.behind));
  // Where the counter is invariant, the reads above went through it: the clock has a rate and an anchor's span.
  if (detail::kInvariantTsc) {
    EXPECT_GT(detail::tsc_clock.mult.load(), 0u);
    EXPECT_GT(detail::tsc_clock.span.load(), 0u);
  }
}

TEST(Clock, AStampHandedToAnotherThreadIsNotAheadOfItsClock) {
  // A source stamps on its thread and a sink on another reads the clock after the hand-off: the difference is a
  // latency, never negative beyond the clock's error.
  std::atomic<std::int64_t> stamp{0};
  std::atomic<bool> done{false};
  std::int64_t worst = 0;
  std::thread sink([&] {
    while (!done.load(std::memory_order_acquire)) {
      const std::int64_t s = stamp.load(std::memory_order_acquire);
      if (s != 0) worst = std::min(worst, monotonic_now_ns() - s);
    }
  });
  for (int i = 0; i < 200'000; ++i) stamp.store(monotonic_now_ns(), std::memory_order_release);
  done.store(true, std::memory_order_release);
  sink.join();
  EXPECT_GE(worst, -kTolNs);
}

}  // namespace
}  // namespace moodflow
