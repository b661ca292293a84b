// Shared by the peer benchmarks (tbb_peer.cpp, gst_peer.cpp): command line, the 64-byte message,
// CLOCK_MONOTONIC time and absolute-sleep pacing, order statistics and the one-line JSON report.
// The definitions here are the benchmark's, the same ones moodflow's own bench uses.
#pragma once

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <optional>
#include <string>
#include <vector>

namespace peer {

// The packet every system moves: an emission stamp plus payload, 64 bytes in all.
struct Msg {
  std::int64_t stamp_ns = 0;
  std::array<std::byte, 56> payload{};
};
static_assert(sizeof(Msg) == 64);

enum class Mode { inline_, hop, burst };

inline const char* mode_name(Mode m) {
  switch (m) {
    case Mode::inline_: return "inline";
    case Mode::hop: return "hop";
    case Mode::burst: return "burst";
  }
  return "?";
}

// hop: the first kWarmup packets are not counted in the latency statistics.
inline constexpr std::int64_t kWarmup = 100;
// burst: bound on packets in flight (GStreamer queue default is 200 buffers; TBB uses a limiter_node).
inline constexpr std::int64_t kInFlight = 200;

struct Options {
  Mode mode = Mode::inline_;
  std::int64_t chain = 1;
  std::int64_t packets = 0;  // 0 until parsed: then the mode's default
  double rate_hz = 1000.0;
};

[[noreturn]] inline void usage(const char* prog, const char* why) {
  std::fprintf(stderr,
               "%s: %s\n"
               "usage: %s --mode inline|hop|burst --chain N [--packets M] [--rate HZ]\n"
               "  defaults: --packets 200000 (inline, burst) or 2000 (hop), --rate 1000 (hop only)\n",
               prog, why, prog);
  std::exit(2);
}

inline std::int64_t parse_int(const char* prog, const char* flag, const char* s) {
  char* end = nullptr;
  errno = 0;
  long long v = std::strtoll(s, &end, 10);
  if (errno != 0 || end == s || *end != '\0' || v < 1)
    usage(prog, (std::string(flag) + " wants a positive integer").c_str());
  return v;
}

inline Options parse_args(int argc, char** argv) {
  const char* prog = argv[0];
  Options o;
  bool have_mode = false;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "-h" || flag == "--help") usage(prog, "help");
    if (i + 1 >= argc) usage(prog, (flag + " needs a value").c_str());
    const char* value = argv[++i];
    if (flag == "--mode") {
      const std::string m = value;
      if (m == "inline") o.mode = Mode::inline_;
      else if (m == "hop") o.mode = Mode::hop;
      else if (m == "burst") o.mode = Mode::burst;
      else usage(prog, "--mode is inline, hop or burst");
      have_mode = true;
    } else if (flag == "--chain") {
      o.chain = parse_int(prog, "--chain", value);
    } else if (flag == "--packets") {
      o.packets = parse_int(prog, "--packets", value);
    } else if (flag == "--rate") {
      char* end = nullptr;
      o.rate_hz = std::strtod(value, &end);
      if (end == value || *end != '\0' || !(o.rate_hz > 0)) usage(prog, "--rate wants a positive number");
    } else {
      usage(prog, ("unknown option " + flag).c_str());
    }
  }
  if (!have_mode) usage(prog, "--mode is required");
  if (o.packets == 0) o.packets = o.mode == Mode::hop ? 2000 : 200000;
  if (o.mode == Mode::hop && o.packets <= kWarmup)
    usage(prog, "hop needs more packets than the 100 warm-up ones");
  return o;
}

inline std::int64_t now_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return std::int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

// Sleeps until the absolute CLOCK_MONOTONIC time t_ns (no drift: the schedule is start + i * period).
inline void sleep_until_ns(std::int64_t t_ns) {
  timespec ts;
  ts.tv_sec = static_cast<time_t>(t_ns / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(t_ns % 1'000'000'000);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

// What one run reports; an empty field is printed as null (it does not apply to the mode).
struct Result {
  std::optional<double> per_hop_ns, p50_us, p99_us, max_us, throughput_pps;
};

// Latency statistics (hop mode) from end-to-end latencies in ns, warm-up already dropped.
// Exact order statistics, nearest-rank: the p-quantile is the ceil(p * n)-th smallest sample.
inline Result latency_result(std::vector<std::int64_t> lat_ns, std::int64_t chain) {
  std::sort(lat_ns.begin(), lat_ns.end());
  const auto rank = [&](double p) {
    auto k = static_cast<std::size_t>(std::ceil(p * static_cast<double>(lat_ns.size())));
    return lat_ns[std::clamp<std::size_t>(k, 1, lat_ns.size()) - 1];
  };
  const double p50 = static_cast<double>(rank(0.50));
  Result r;
  r.p50_us = p50 / 1e3;
  r.p99_us = static_cast<double>(rank(0.99)) / 1e3;
  r.max_us = static_cast<double>(lat_ns.back()) / 1e3;
  r.per_hop_ns = p50 / static_cast<double>(chain);
  return r;
}

inline void print_json(const char* system, const Options& o, const Result& r) {
  const auto num = [](const std::optional<double>& v) {
    if (!v) return std::string("null");
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.3f", *v);
    return std::string(buf);
  };
  std::printf(
      "{\"system\":\"%s\",\"mode\":\"%s\",\"chain\":%lld,\"packets\":%lld,\"per_hop_ns\":%s,"
      "\"p50_us\":%s,\"p99_us\":%s,\"max_us\":%s,\"throughput_pps\":%s}\n",
      system, mode_name(o.mode), static_cast<long long>(o.chain), static_cast<long long>(o.packets),
      num(r.per_hop_ns).c_str(), num(r.p50_us).c_str(), num(r.p99_us).c_str(), num(r.max_us).c_str(),
      num(r.throughput_pps).c_str());
  std::fflush(stdout);
}

}  // namespace peer
