// bench_peer_tbb: oneTBB's flow graph as moodflow's peer. The main thread try_puts into N serial
// passthrough function_nodes and a serial sink node: `lightweight` nodes for inline (bodies run in the
// pushing thread), default queueing nodes for hop/burst (tasks on the default arena's workers).

#include <oneapi/tbb/flow_graph.h>

#include <memory>
#include <stdexcept>
#include <thread>

#include "peer_common.hpp"

namespace {

namespace flow = tbb::flow;
using peer::Msg;

// N passthrough stages, each a serial function_node with the given policy, edged in a line.
// Bodies are noexcept: oneTBB honours `lightweight` only for bodies that cannot throw (otherwise
// it silently spawns a task per message, as for the queueing policy).
template <typename Policy>
class Chain {
 public:
  using Stage = flow::function_node<Msg, Msg, Policy>;

  Chain(flow::graph& g, std::int64_t n) {
    for (std::int64_t i = 0; i < n; ++i) {
      stages_.push_back(std::make_unique<Stage>(g, flow::serial, [](const Msg& m) noexcept { return m; }));
      if (i > 0) flow::make_edge(*stages_[i - 1], *stages_[i]);
    }
  }
  Stage& front() { return *stages_.front(); }
  Stage& back() { return *stages_.back(); }

 private:
  std::vector<std::unique_ptr<Stage>> stages_;
};

// inline: M packets as fast as possible through lightweight nodes, all in the main thread.
peer::Result run_inline(const peer::Options& o) {
  flow::graph g;
  Chain<flow::lightweight> chain(g, o.chain);
  std::int64_t received = 0;
  flow::function_node<Msg, flow::continue_msg, flow::lightweight> sink(
      g, flow::serial, [&](const Msg&) noexcept {
        ++received;
        return flow::continue_msg{};
      });
  flow::make_edge(chain.back(), sink);

  Msg msg;
  const std::int64_t t0 = peer::now_ns();
  for (std::int64_t i = 0; i < o.packets; ++i) {
    msg.stamp_ns = i;
    chain.front().try_put(msg);
  }
  g.wait_for_all();
  const std::int64_t t1 = peer::now_ns();

  if (received != o.packets) throw std::runtime_error("sink lost packets");
  peer::Result r;
  r.per_hop_ns = static_cast<double>(t1 - t0) / static_cast<double>(o.packets * o.chain);
  return r;
}

// hop: M packets paced at rate Hz, stamped at emission; the sink records now - stamp.
peer::Result run_hop(const peer::Options& o) {
  flow::graph g;  // attaches to the default arena (default concurrency)
  Chain<flow::queueing> chain(g, o.chain);
  std::vector<std::int64_t> latency_ns;
  latency_ns.reserve(static_cast<std::size_t>(o.packets));
  flow::function_node<Msg, flow::continue_msg> sink(g, flow::serial, [&](const Msg& m) noexcept {
    latency_ns.push_back(peer::now_ns() - m.stamp_ns);
    return flow::continue_msg{};
  });
  flow::make_edge(chain.back(), sink);

  const double period_ns = 1e9 / o.rate_hz;
  const std::int64_t start = peer::now_ns() + 1'000'000;
  for (std::int64_t i = 0; i < o.packets; ++i) {
    peer::sleep_until_ns(start + std::llround(static_cast<double>(i) * period_ns));
    Msg msg;
    msg.stamp_ns = peer::now_ns();
    chain.front().try_put(msg);
  }
  g.wait_for_all();

  if (static_cast<std::int64_t>(latency_ns.size()) != o.packets) throw std::runtime_error("sink lost packets");
  latency_ns.erase(latency_ns.begin(), latency_ns.begin() + peer::kWarmup);
  return peer::latency_result(std::move(latency_ns), o.chain);
}

// burst: M packets as fast as possible; a limiter_node bounds the packets in flight to 200,
// the sink decrements it. The source retries (yielding) while the limiter rejects.
peer::Result run_burst(const peer::Options& o) {
  flow::graph g;
  flow::limiter_node<Msg> gate(g, peer::kInFlight);
  Chain<flow::queueing> chain(g, o.chain);
  std::int64_t received = 0;
  std::int64_t last_ns = 0;
  flow::function_node<Msg, flow::continue_msg> sink(g, flow::serial, [&](const Msg&) noexcept {
    if (++received == o.packets) last_ns = peer::now_ns();
    return flow::continue_msg{};
  });
  flow::make_edge(gate, chain.front());
  flow::make_edge(chain.back(), sink);
  flow::make_edge(sink, gate.decrementer());

  Msg msg;
  const std::int64_t t0 = peer::now_ns();
  for (std::int64_t i = 0; i < o.packets; ++i) {
    msg.stamp_ns = i;
    while (!gate.try_put(msg)) std::this_thread::yield();
  }
  g.wait_for_all();

  if (received != o.packets) throw std::runtime_error("sink lost packets");
  peer::Result r;
  r.throughput_pps = static_cast<double>(o.packets) / (static_cast<double>(last_ns - t0) / 1e9);
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const peer::Options o = peer::parse_args(argc, argv);
  try {
    peer::Result r;
    switch (o.mode) {
      case peer::Mode::inline_: r = run_inline(o); break;
      case peer::Mode::hop: r = run_hop(o); break;
      case peer::Mode::burst: r = run_burst(o); break;
    }
    peer::print_json("tbb", o, r);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_peer_tbb: %s\n", e.what());
    return 1;
  }
  return 0;
}
