// Engine benchmark, moodflow's side of bench/run_engine_bench.sh (peers: bench/peers/). The same three
// measurements as the peers, on chains of N passthrough nodes fed by synthetic_source (64-byte payloads):
//  inline: every stage on the producer's thread, per-hop cost = active time / (packets × N);
//  hop:    a 1 kHz paced source, every stage on the worker pool, end-to-end latency p50/p99/max;
//  burst:  as fast as possible through worker-pool stages (replay back-pressure), packets per second.
// Also: heap allocations per packet in steady state (this binary counts operator new) and the cost of the
// always-on statistics (stats on vs off, alternated, medians). Prints one JSON line per measurement.
#include <algorithm>
#include <cmath>
#include <limits>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fmt/format.h>
#include <new>
#include <string>
#include <vector>

#include "moodflow/graph.hpp"
#include "moodflow/runtime.hpp"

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

int g_capacity = 200;  // queue capacity, as the peers' (GStreamer queue's default max-size-buffers)
bool g_rtc = true;     // run-to-completion (RunOptions::run_to_completion)

std::string chain_graph(const std::string& mode, int chain, long packets, double rate, bool inline_stages,
                        int threads) {
  std::string g = fmt::format("mode = \"{}\"\nthreads = {}\ncapacity = {}\n[[node]]\nid = \"src\"\ntype = \"synthetic_source\"\n"
                              "rate = {}\ncount = {}\npayload_size = 48\n",
                              mode, threads, g_capacity, rate, packets);
  std::string prev = "src";
  for (int i = 1; i <= chain; ++i) {
    g += fmt::format("[[node]]\nid = \"p{}\"\ntype = \"passthrough\"\ninline = {}\nin = {{ in = \"{}.out\" }}\n", i,
                     inline_stages ? "true" : "false", prev);
    prev = fmt::format("p{}", i);
  }
  g += fmt::format("[[node]]\nid = \"sink\"\ntype = \"latency_sink\"\nquiet = true\nwarmup = 100\ninline = {}\n"
                   "in = {{ in = \"{}.out\" }}\n",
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

const NodeStats& sink_stats(const RunReport& r) {
  for (const auto& n : r.stats.nodes) {
    if (n.id == "sink") return n;
  }
  std::abort();
}

std::string num(double v) { return std::isfinite(v) ? fmt::format("{:.4g}", v) : "null"; }

void print(const char* mode, int chain, long packets, double per_hop_ns, double p50, double p99, double mx,
           double pps, const std::string& extra = "") {
  std::printf("{\"system\":\"moodflow\",\"mode\":\"%s\",\"chain\":%d,\"packets\":%ld,\"per_hop_ns\":%s,\"p50_us\":%s,"
              "\"p99_us\":%s,\"max_us\":%s,\"throughput_pps\":%s%s}\n",
              mode, chain, packets, num(per_hop_ns).c_str(), num(p50).c_str(), num(p99).c_str(), num(mx).c_str(),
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
  RunReport r = run_graph(load(chain_graph("replay", chain, packets, 1e6, true, 1)), o);
  return static_cast<double>(r.stats.active_ns) / (static_cast<double>(packets) * chain);
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace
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
    else {
      std::fprintf(stderr, "usage: bench_engine --mode inline|hop|burst|allocs|stats --chain N --packets M [--rate HZ] [--threads T] [--capacity C] [--run-to-completion 0|1]\n");
      return 2;
    }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (mode == "inline") {
    if (packets < 0) packets = 200000;
    inline_ns(chain, packets / 10, true);  // warm-up
    print("inline", chain, packets, inline_ns(chain, packets, true), nan, nan, nan, nan);
  } else if (mode == "hop") {
    if (packets < 0) packets = 2000;
    RunOptions o;
    o.run_to_completion = g_rtc;
    RunReport r = run_graph(load(chain_graph("paced", chain, packets, rate, false, threads)), o);
    const auto& s = sink_stats(r);
    // End-to-end latency of every packet, as the engine's sink statistics record it.
    const double p50 = static_cast<double>(s.latency_ns.quantile(0.5)) / 1e3;
    print("hop", chain, packets, p50 * 1e3 / chain, p50, static_cast<double>(s.latency_ns.quantile(0.99)) / 1e3,
          static_cast<double>(s.latency_ns.max()) / 1e3, nan);
  } else if (mode == "burst") {
    if (packets < 0) packets = 200000;
    burst_pps(chain, packets / 10, true, threads);
    const double pps = burst_pps(chain, packets, true, threads);
    print("burst", chain, packets, nan, nan, nan, nan, pps);
  } else if (mode == "allocs") {
    // Steady-state allocations per packet: the difference between a long and a short run of the same graph,
    // divided by the difference in packets (set-up allocations cancel out). The short run is made twice: how much
    // two identical runs differ is the set-up's own run-to-run variation, the noise the difference is read against.
    if (packets < 0) packets = 100000;
    for (bool inl : {true, false}) {
      auto count = [&](long n) {
        Graph g = load(chain_graph("replay", chain, n, 1e6, inl, threads));
        const std::uint64_t before = g_allocs.load();
        RunReport r = run_graph(g, {});
        (void)r;
        return g_allocs.load() - before;
      };
      const std::uint64_t a1 = count(packets / 10), a2 = count(packets), a1b = count(packets / 10);
      const double per = static_cast<double>(static_cast<std::int64_t>(a2) - static_cast<std::int64_t>(a1)) /
                         static_cast<double>(packets - packets / 10);
      print(inl ? "allocs_inline" : "allocs_threaded", chain, packets, nan, nan, nan, nan, nan,
            fmt::format(",\"allocs_per_packet\":{:.6f},\"allocs_short\":{},\"allocs_long\":{},\"allocs_short_again\":{}", per, a1,
                        a2, a1b));
    }
  } else if (mode == "stats") {
    // Always-on statistics: on vs off, alternated five times, medians.
    if (packets < 0) packets = 200000;
    std::vector<double> on_b, off_b, on_i, off_i;
    for (int k = 0; k < 5; ++k) {
      on_b.push_back(burst_pps(chain, packets, true, threads));
      off_b.push_back(burst_pps(chain, packets, false, threads));
      on_i.push_back(inline_ns(chain, packets, true));
      off_i.push_back(inline_ns(chain, packets, false));
    }
    print("stats_overhead", chain, packets, nan, nan, nan, nan, nan,
          fmt::format(",\"burst_pps_on\":{:.0f},\"burst_pps_off\":{:.0f},\"burst_overhead_pct\":{:.2f},"
                      "\"inline_ns_on\":{:.2f},\"inline_ns_off\":{:.2f},\"inline_overhead_pct\":{:.2f}",
                      median(on_b), median(off_b), 100.0 * (median(off_b) / median(on_b) - 1.0), median(on_i),
                      median(off_i), 100.0 * (median(on_i) / median(off_i) - 1.0)));
  } else {
    std::fprintf(stderr, "unknown mode %s\n", mode.c_str());
    return 2;
  }
  return 0;
}
