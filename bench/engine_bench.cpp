// Engine benchmark, moodflow's side of bench/run_engine_bench.sh (peers: bench/peers/). The same three
// measurements as the peers, on chains of N passthrough nodes fed by synthetic_source (64-byte payloads):
//  inline: every stage on the producer's thread, per-hop cost = active time / (packets × N);
//  hop:    a 1 kHz paced source, every stage on the worker pool, end-to-end latency p50/p99/max;
//  burst:  as fast as possible through worker-pool stages (replay back-pressure), packets per second.
// Also: heap allocations per packet in steady state (this binary counts operator new, and its sink reads the count
// at 20% and 90% of a run) and the cost of the always-on statistics (stats on vs off, alternated, medians). Prints
// one JSON line per measurement. --run-to-completion 0 runs the old scheduling, for comparison.
#include <algorithm>
#include <cmath>
#include <limits>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fmt/format.h>
#include <new>
#include <sched.h>
#include <unistd.h>
#if defined(__x86_64__)
#include <x86intrin.h>
#endif
#include <string>
#include <vector>

#include "moodflow/clock.hpp"
#include "moodflow/graph.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/runtime.hpp"
#include "peers/peer_common.hpp"

namespace {
std::atomic<std::uint64_t> g_allocs{0};
}  // namespace

void* operator new(std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace moodflow {
namespace {

// The allocations made while the sink took packets [from, to) of a run: steady state, after warm-up, in one run.
struct AllocWindow {
  std::uint64_t at_from = 0, at_to = 0;
  std::int64_t packets = 0;
};
AllocWindow g_window;

class AllocWindowSink final : public Node {
 public:
  static constexpr std::string_view kDoc = "bench: counts the heap allocations made while it takes packets [from, to)";
  static constexpr In<AnyPacket> kIn{"in", "any packet"};
  static constexpr Param<std::int64_t> kFrom{"from", 0, Range{0, 1e12}, "first packet of the window"};
  static constexpr Param<std::int64_t> kTo{"to", 0, Range{0, 1e12}, "first packet after the window"};
  MOODFLOW_NODE_SPEC(kIn, kFrom, kTo);
  Status open(OpenContext& ctx) override {
    from_ = ctx.param(kFrom);
    to_ = ctx.param(kTo);
    g_window = {};
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    if (ctx.packet(kIn) == nullptr) return Status::ok();
    if (seen_ == from_) g_window.at_from = g_allocs.load();
    if (seen_ == to_) g_window.at_to = g_allocs.load(), g_window.packets = to_ - from_;
    ++seen_;
    return Status::ok();
  }

 private:
  std::int64_t from_ = 0, to_ = 0, seen_ = 0;
};

// hop: every packet's end-to-end latency (now − the time it entered the graph), as the peers' sinks record theirs;
// exact quantiles, where the runtime's own sink statistics sample a sink as cheap as this one.
std::vector<std::int64_t> g_latencies;

class LatencyRecordSink final : public Node {
 public:
  static constexpr std::string_view kDoc = "bench: keeps every packet's end-to-end latency after the first `warmup`";
  static constexpr In<AnyPacket> kIn{"in", "any packet"};
  static constexpr Param<std::int64_t> kCount{"count", 0, Range{0, 1e9}, "packets expected (the buffer is sized once)"};
  static constexpr Param<std::int64_t> kWarmup{"warmup", 0, Range{0, 1e9}, "packets left out at the start"};
  MOODFLOW_NODE_SPEC(kIn, kCount, kWarmup);
  Status open(OpenContext& ctx) override {
    warmup_ = ctx.param(kWarmup);
    g_latencies.clear();
    g_latencies.reserve(static_cast<std::size_t>(ctx.param(kCount)));
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    const Packet* p = ctx.packet(kIn);
    if (p != nullptr && seen_++ >= warmup_) g_latencies.push_back(monotonic_now_ns() - p->entry_ns());
    return Status::ok();
  }

 private:
  std::int64_t warmup_ = 0, seen_ = 0;
};

int g_capacity = 200;  // queue capacity, as the peers' (GStreamer queue's default max-size-buffers)
bool g_rtc = true;     // run-to-completion (RunOptions::run_to_completion)
bool g_stats = true;   // inline, burst: the always-on statistics (RunOptions::stats)

std::string chain_graph(const std::string& mode, int chain, long packets, double rate, bool inline_stages,
                        int threads, const std::string& sink = "type = \"latency_sink\"\nquiet = true\nwarmup = 100") {
  std::string g = fmt::format("mode = \"{}\"\nthreads = {}\ncapacity = {}\n[[node]]\nid = \"src\"\ntype = \"synthetic_source\"\n"
                              "rate = {}\ncount = {}\npayload_size = 48\n",
                              mode, threads, g_capacity, rate, packets);
  std::string prev = "src";
  for (int i = 1; i <= chain; ++i) {
    g += fmt::format("[[node]]\nid = \"p{}\"\ntype = \"passthrough\"\ninline = {}\nin = {{ in = \"{}.out\" }}\n", i,
                     inline_stages ? "true" : "false", prev);
    prev = fmt::format("p{}", i);
  }
  g += fmt::format("[[node]]\nid = \"sink\"\n{}\ninline = {}\nin = {{ in = \"{}.out\" }}\n", sink,
                   inline_stages ? "true" : "false", prev);
  return g;
}

Graph load(const std::string& text) {
  Diagnostics d;
  auto g = load_graph_string(text, "bench", {}, d);
  if (!g) {
    std::fprintf(stderr, "%s", d.format().c_str());
    std::exit(2);
  }
  return *g;
}

std::string num(double v) { return std::isfinite(v) ? fmt::format("{:.4g}", v) : "null"; }

void print(const char* mode, int chain, long packets, double per_hop_ns, double p50, double p99, double mx,
           double pps, const std::string& extra = "") {
  std::printf("{\"system\":\"%s\",\"mode\":\"%s\",\"chain\":%d,\"packets\":%ld,\"per_hop_ns\":%s,\"p50_us\":%s,"
              "\"p99_us\":%s,\"max_us\":%s,\"throughput_pps\":%s%s}\n",
              g_rtc ? "moodflow" : "moodflow-queued", mode, chain, packets, num(per_hop_ns).c_str(), num(p50).c_str(), num(p99).c_str(), num(mx).c_str(),
              num(pps).c_str(), extra.c_str());
  std::fflush(stdout);
}

double burst_pps(int chain, long packets, bool stats, int threads) {
  RunOptions o;
  o.stats = stats;
  o.run_to_completion = g_rtc;
  RunReport r = run_graph(load(chain_graph("replay", chain, packets, 1e6, false, threads)), o);
  return static_cast<double>(packets) / (static_cast<double>(r.stats.active_ns) * 1e-9);
}

double inline_ns(int chain, long packets, bool stats) {
  RunOptions o;
  o.stats = stats;
  // A null sink, as the peers' sinks only count: the hop cost without a sink's own clock read.
  RunReport r = run_graph(load(chain_graph("replay", chain, packets, 1e6, true, 1, "type = \"null_sink\"")), o);
  return static_cast<double>(r.stats.active_ns) / (static_cast<double>(packets) * chain);
}

// What one clock read costs on this host (ns, over a million back to back): the TSC the engine times calls with, and
// CLOCK_MONOTONIC (monotonic_now_ns) it stamps packets and measures a sink's latency with. The statistics' share of
// a trivial hop follows these.
std::pair<double, double> clock_read_ns() {
  constexpr int kReads = 1'000'000;
  std::uint64_t sink = 0;
  const std::int64_t t0 = monotonic_now_ns();
#if defined(__x86_64__)
  for (int i = 0; i < kReads; ++i) sink += __rdtsc();
#endif
  const std::int64_t t1 = monotonic_now_ns();
  for (int i = 0; i < kReads; ++i) sink += static_cast<std::uint64_t>(monotonic_now_ns());
  const std::int64_t t2 = monotonic_now_ns();
  if (sink == 42) std::puts("");  // keeps the loops
  return {static_cast<double>(t1 - t0) / kReads, static_cast<double>(t2 - t1) / kReads};
}

// Pins the calling thread to CPU 0 (on) or lets it run on every CPU again (off); false when it could not.
bool pin_to_cpu0(bool on) {
  cpu_set_t set;
  CPU_ZERO(&set);
  const long n = on ? 1 : sysconf(_SC_NPROCESSORS_ONLN);
  for (long i = 0; i < n; ++i) CPU_SET(static_cast<int>(i), &set);
  return sched_setaffinity(0, sizeof(set), &set) == 0;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

MOODFLOW_REGISTER_NODE(alloc_window_sink, AllocWindowSink);
MOODFLOW_REGISTER_NODE(latency_record_sink, LatencyRecordSink);

}  // namespace moodflow

int main(int argc, char** argv) {
  using namespace moodflow;
  std::string mode = "inline";
  int chain = 1, threads = 2;
  long packets = -1;
  double rate = 1000;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--mode") mode = v;
    else if (a == "--chain") chain = std::atoi(v.c_str());
    else if (a == "--packets") packets = std::atol(v.c_str());
    else if (a == "--rate") rate = std::atof(v.c_str());
    else if (a == "--threads") threads = std::atoi(v.c_str());
    else if (a == "--capacity") g_capacity = std::atoi(v.c_str());
    else if (a == "--run-to-completion") g_rtc = std::atoi(v.c_str()) != 0;
    else if (a == "--stats") g_stats = std::atoi(v.c_str()) != 0;
    else {
      std::fprintf(stderr, "usage: bench_engine --mode inline|hop|burst|allocs|stats --chain N --packets M [--rate HZ] [--threads T] [--capacity C] [--run-to-completion 0|1] [--stats 0|1]\n");
      return 2;
    }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (mode == "inline") {
    if (packets < 0) packets = 200000;
    inline_ns(chain, packets / 10, g_stats);  // warm-up
    print("inline", chain, packets, inline_ns(chain, packets, g_stats), nan, nan, nan, nan);
  } else if (mode == "hop") {
    if (packets < 0) packets = 2000;
    RunOptions o;
    o.run_to_completion = g_rtc;
    const std::string sink = fmt::format("type = \"latency_record_sink\"\ncount = {}\nwarmup = {}", packets, peer::kWarmup);
    RunReport r = run_graph(load(chain_graph("paced", chain, packets, rate, false, threads, sink)), o);
    if (!r.errors.empty() || g_latencies.empty()) {
      std::fprintf(stderr, "bench_engine: the hop run failed\n");
      return 1;
    }
    const peer::Result l = peer::latency_result(g_latencies, chain);
    print("hop", chain, packets, *l.per_hop_ns, *l.p50_us, *l.p99_us, *l.max_us, nan);
  } else if (mode == "burst") {
    if (packets < 0) packets = 200000;
    burst_pps(chain, packets / 10, g_stats, threads);
    const double pps = burst_pps(chain, packets, g_stats, threads);
    print("burst", chain, packets, nan, nan, nan, nan, pps);
  } else if (mode == "allocs") {
    // Steady-state allocations per packet: counted inside one run, while the sink takes packets 20% to 90% of the
    // run (the set-up, the pools' and queues' growth to the run's peak in flight, all before it), on an inline chain
    // and on a chain of worker stages.
    if (packets < 0) packets = 100000;
    for (bool inl : {true, false}) {
      const long from = packets / 5, to = packets * 9 / 10;
      Graph g = load(chain_graph("replay", chain, packets, 1e6, inl, threads,
                                 fmt::format("type = \"alloc_window_sink\"\nfrom = {}\nto = {}", from, to)));
      const std::uint64_t before = g_allocs.load();
      RunOptions o;
      o.run_to_completion = g_rtc;
      RunReport r = run_graph(g, o);
      const std::uint64_t total = g_allocs.load() - before;
      const std::uint64_t in_window = g_window.at_to - g_window.at_from;
      print(inl ? "allocs_inline" : "allocs_threaded", chain, packets, nan, nan, nan, nan, nan,
            fmt::format(",\"allocs_per_packet\":{:.6f},\"allocs_in_window\":{},\"window_packets\":{},\"allocs_run\":{},"
                        "\"run_to_completion\":{}",
                        static_cast<double>(in_window) / static_cast<double>(std::max<std::int64_t>(1, g_window.packets)),
                        in_window, g_window.packets, total, g_rtc ? "true" : "false"));
      (void)r;
    }
  } else if (mode == "stats") {
    // Always-on statistics: on vs off, alternated 21 times, each pair in the other order than the last (short runs
    // on a VM whose speed moves: the medians of seven in one order moved by ±3%), medians.
    if (packets < 0) packets = 200000;
    std::vector<double> on_b, off_b, on_i, off_i;
    for (int k = 0; k < 21; ++k) {
      for (const bool on : {k % 2 == 0, k % 2 != 0}) {
        (on ? on_b : off_b).push_back(burst_pps(chain, packets, on, threads));
      }
      // The inline runs on one core (the graph's source thread inherits this thread's affinity): a VM's two vCPUs
      // can differ in speed by a third, which would decide the comparison by where each run landed.
      const bool pinned = pin_to_cpu0(true);
      for (const bool on : {k % 2 == 0, k % 2 != 0}) {
        (on ? on_i : off_i).push_back(inline_ns(chain, packets, on));
      }
      if (pinned) pin_to_cpu0(false);
    }
    const auto [tsc_ns, clock_ns] = clock_read_ns();
    print("stats_overhead", chain, packets, nan, nan, nan, nan, nan,
          fmt::format(",\"burst_pps_on\":{:.0f},\"burst_pps_off\":{:.0f},\"burst_overhead_pct\":{:.2f},"
                      "\"inline_ns_on\":{:.2f},\"inline_ns_off\":{:.2f},\"inline_overhead_pct\":{:.2f},"
                      "\"tsc_read_ns\":{:.2f},\"clock_read_ns\":{:.2f}",
                      median(on_b), median(off_b), 100.0 * (median(off_b) / median(on_b) - 1.0), median(on_i),
                      median(off_i), 100.0 * (median(on_i) / median(off_i) - 1.0), tsc_ns, clock_ns));
  } else {
    std::fprintf(stderr, "unknown mode %s\n", mode.c_str());
    return 2;
  }
  return 0;
}
