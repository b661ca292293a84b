// Micro-benchmarks of the engine's per-packet primitives (Google Benchmark): packet copy, pool
// acquire/release, histogram record, input-set formation for the three sync policies.
#include <benchmark/benchmark.h>

#include "input_sync.hpp"
#include "moodflow/stats.hpp"
#include "moodflow/types/blob.hpp"

namespace moodflow {
namespace {

void BM_PacketCopy(benchmark::State& st) {
  Packet p = Packet::make<Blob>(1);
  for (auto _ : st) {
    Packet q = p;
    benchmark::DoNotOptimize(q);
  }
}
BENCHMARK(BM_PacketCopy);

void BM_PoolAcquireRelease(benchmark::State& st) {
  PacketPool<Blob> pool;
  for (auto _ : st) {
    Packet p = pool.acquire().to_packet(1);
    benchmark::DoNotOptimize(p);
  }
}
BENCHMARK(BM_PoolAcquireRelease);

void BM_HistogramRecord(benchmark::State& st) {
  Histogram h;
  std::int64_t v = 12345;
  for (auto _ : st) {
    h.record(v);
    v = (v * 1103515245 + 12345) & 0xFFFFFF;
  }
  benchmark::DoNotOptimize(h);
}
BENCHMARK(BM_HistogramRecord);

void BM_InputSet(benchmark::State& st) {
  const auto policy = static_cast<SyncPolicy>(st.range(0));
  std::vector<detail::SyncInput> in(2);
  for (auto& s : in) s.connected = true;
  std::vector<Packet> set(2);
  Packet a = Packet::make<Blob>(0), b = Packet::make<Blob>(0);
  Timestamp t = 0;
  for (auto _ : st) {
    in[0].push({a.at(t), 0});
    in[1].push({b.at(t), 0});
    Timestamp out;
    std::int64_t entry;
    benchmark::DoNotOptimize(
        detail::next_input_set(in, policy, false, set.data(), out, entry, [](int, const detail::QEntry&) {}));
    t += 10;
  }
}
BENCHMARK(BM_InputSet)->Arg(0)->Arg(1)->Arg(2);

}  // namespace
}  // namespace moodflow
