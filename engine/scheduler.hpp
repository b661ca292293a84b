// The scheduler's state, shared by the files that implement it (internal to engine/):
//   scheduler.cpp     the core: notify/dispatch, a node's run, draining its queues, an input set's call,
//                     publishing bounds, delivering packets, the worker loop
//   sources.cpp       source threads: pacing, replay back-pressure (and its deadlock rule), the in-flight limit
//   topology.cpp      building the run's nodes and queues from a validated graph
//   runtime.cpp       open, run, close, and the report
//   context.cpp       the node contexts' engine side: emitting, undeclared ports, node messages, error text
//   chrome_trace.cpp  the trace buffers and the Chrome trace JSON
// How it works: each source runs on a thread of its own (it may block on a device); every other node runs on a
// small worker pool, or inline on its producer's thread when it is cheap; a worker runs the consumers it makes ready
// next, nested (run-to-completion, scheduler.cpp's succeeds_here). Threads meet only at moodycamel
// queues: one lock-free queue per connected input (single producer: a node is never re-entered) and the pool's
// blocking ready-queue, whose idle workers sleep on a semaphore. A node is scheduled at most once at a time
// (RunState). Timestamp bounds are published after packets, so a consumer that reads a bound has every packet
// below it. Replay back-pressure throttles sources (never intermediate nodes, so nothing blocks a worker); when
// throttling would deadlock (every node idle, every source waiting) the full queues grow, counted.
#pragma once

#include <concurrentqueue/blockingconcurrentqueue.h>
#include <concurrentqueue/concurrentqueue.h>
#include <algorithm>
#include <atomic>
#include <bit>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "chrome_trace.hpp"
#include "input_sync.hpp"
#include "moodflow/runtime.hpp"
#include "ticks.hpp"

namespace moodflow::detail {

struct NodeRt;
class Runtime;

// Room beyond an edge's capacity in its queue's preallocation (a consumer drains a few packets late).
constexpr std::size_t kQueueSlack = 64;
// Replay: a node publishes its bounds every this many input sets at most (fewer hand-offs).
constexpr int kMaxPublishBatch = 8;
// Statistics' sampling (every call and packet is still counted): a node's calls are timed, and the packets queued
// for it stamped for their wait, one in `sample_every`, sized from its last timed call so that the sampling costs
// about 1% of its compute: kSampleCostTicks (a timed call's and a stamped packet's three clock reads and two
// histogram records, ~60 ns of TSC ticks) × 100 over the call's ticks, rounded down to a power of two, at most
// kMaxSampleEvery in replay (throughput) and kLiveSampleEvery in live and paced runs (a cheap node at 30 fps is
// still timed every two seconds). A call of 6 µs or more is timed every time.
constexpr std::int64_t kSampleCostTicks = 128;
constexpr std::int64_t kMaxSampleEvery = 256;
constexpr std::int64_t kLiveSampleEvery = 64;
// Inline runs nest (a cheap consumer of a cheap consumer ...) at most this deep; deeper ones are queued.
constexpr int kMaxInlineDepth = 64;
// A paced source sleeps in slices of this length, so a stop request is seen within it.
constexpr std::int64_t kPaceSliceNs = 20'000'000;
// A throttled source re-checks its queues (and the deadlock rule) at least this often.
constexpr auto kBackPressurePoll = std::chrono::milliseconds(5);
// run() checks for an interrupt this often while the graph runs.
constexpr auto kInterruptPoll = std::chrono::milliseconds(20);
// Live statistics (LiveStats) are refreshed this often.
constexpr std::int64_t kLiveStatsPeriodNs = 500'000'000;

// A node's scheduling state: idle; scheduled or running; running and notified again (so it runs once more).
enum class RunState : int { kIdle, kScheduled, kRunAgain };

struct Stream {
  // Sized for the edge's capacity up front, so the queue allocates nothing while it runs.
  explicit Stream(const Edge& e)
      : q(static_cast<std::size_t>(e.capacity) + kQueueSlack), tok(q), capacity(e.capacity), policy(e.policy) {}
  moodycamel::ConcurrentQueue<QEntry> q;
  moodycamel::ProducerToken tok;
  std::atomic<Timestamp> bound{ts::kMin};
  // Packets handed to this stream and not yet taken from it by its consumer (queued, or in its input set's queue):
  // what back-pressure and the in-flight limit read. Each side is counted by one thread at a time (the producer's
  // owner, the consumer's owner; ownership moves through RunState's acquire/release), so neither count needs a
  // locked read-modify-write on the hot path.
  std::int64_t depth() const noexcept {
    const std::int64_t out = taken.load(std::memory_order_acquire);
    return std::max<std::int64_t>(0, given.load(std::memory_order_acquire) - out);
  }
  void give(std::int64_t n) noexcept { given.store(given.load(std::memory_order_relaxed) + n, std::memory_order_release); }
  void take(std::int64_t n) noexcept { taken.store(taken.load(std::memory_order_relaxed) + n, std::memory_order_release); }
  std::atomic<std::int64_t> given{0}, taken{0};
  std::atomic<std::int64_t> capacity;
  EdgePolicy policy;
  NodeRt* consumer = nullptr;
  int input = -1;
};

struct NodeRt final : EmitSink {
  NodeRt(Runtime& r, int i, const GraphNode& g, RunMode mode)
      : rt(r), index(i), gn(g), outs(g.spec->outputs.size()), ctx(*g.spec, outs, *this, mode, g.id) {}
  void deliver(int output, Packet&& p) noexcept override;

  Runtime& rt;
  int index;
  const GraphNode& gn;
  std::unique_ptr<Node> node;
  std::atomic<RunState> state{RunState::kIdle};
  bool opened = false;
  bool finished = false;  // touched only by the thread running the node
  NodeStats stats;
  std::atomic<bool> figures_due{false};  // live statistics: take this node's figures after its next call

  // Inputs: one queue per connected input (null when unconnected), drained into the sync state that forms
  // input sets.
  std::vector<std::unique_ptr<Stream>> streams;
  std::vector<SyncInput> sync;
  std::vector<Packet> set;
  std::vector<std::int64_t> popped_enq;  // enqueue times of the entries the current input set took (sized once)
  std::size_t popped = 0;                // ... how many of them
  bool drained = false;                  // acquired by its producer, which drained it already (skip once)

  // Outputs and their consumers.
  std::vector<OutputState> outs;
  std::vector<Timestamp> published;
  std::vector<std::vector<Stream*>> targets;  // per output
  ProcessContext ctx;
  std::vector<NodeRt*> pending;  // consumers to notify after this call
  std::vector<NodeRt*> held;     // inline consumers this node acquired while emitting: run after the call
  int unpublished = 0;           // replay: input sets handled since the last publish()
  int publish_batch = 1;         // replay: publish every this many sets (a quarter of the smallest queue, <= 8)
  // Time one call in this many, and stamp one packet in this many for its queue wait (kSampleCostTicks). Written by
  // the thread that runs the node, when it changes; read by its producers on every packet (a hint), so it has a
  // cache line of its own, away from what the node's thread writes on every call.
  alignas(64) std::atomic<std::int32_t> sample_every{1};
  char sample_every_pad_[64 - sizeof(std::atomic<std::int32_t>)];
  std::int64_t until_timed = 1;  // a source: calls until the next timed one (its thread)
  std::uint64_t warned = 0;      // on_error = "drop" warnings said so far

  // Sources.
  std::vector<Stream*> reachable;                 // every queue downstream of this source
  std::vector<NodeRt*> region;                    // every node downstream of this source
  std::vector<NodeRt*> related;                   // the sources (this one included) that feed a node of its region
  std::atomic<bool> waiting{false}, done{false};  // in wait_for_space; the source has finished
  bool paced = false;
  std::int64_t slept_ticks = 0;  // paced: time this call spent waiting for its packets' due time
  std::thread thread;
};

class Runtime {
 public:
  // The ready-queue preallocates room for every node several times over (its producers are the source threads and
  // the workers, each with blocks of its own), so a run allocates no blocks for it once started.
  Runtime(const Graph& g, const RunOptions& o)
      : g_(g), opt_(o), live_(g.mode != RunMode::kReplay), ready_(std::max<std::size_t>(1024, 64 * g.nodes.size())) {}
  RunReport run();

  // --- the scheduler core (scheduler.cpp) ---
  // Marks a consumer as having work: schedules it when idle, asks a running one to go again.
  void notify(NodeRt* c);
  // Called while emitting: takes ownership of an idle consumer so the packet can go straight into its input set
  // (no queue); it is dispatched when the producer publishes. Anything already queued for it is drained first.
  [[gnu::always_inline]] inline bool try_hold(NodeRt* producer, NodeRt* c);  // deliver()'s, in scheduler.cpp
  bool live() const noexcept { return live_; }
  void keep_to_policy(NodeRt* c, std::size_t i, Stream* s);
  void publish(NodeRt* c);
  void record(NodeRt* c, std::int64_t t0, std::int64_t t1, Timestamp t, bool is_call = true);
  // Live statistics (a node asked for them at open): the figures of `c`, on the thread that runs it.
  void take_figures(NodeRt* c);
  void handle_error(NodeRt* c, Status st, Timestamp t, const char* phase);
  void finish_node(NodeRt* c, bool call_finish);
  void worker_loop(int i);
  // This thread's trace buffer (none without --trace).
  void enter_thread(std::string name);

  // --- sources (sources.cpp) ---
  void source_loop(NodeRt* c);
  // Paced sources: waits until the packet is due (one clock for every source of the run).
  void pace(NodeRt* c, const Packet& p);
  // Live: packets queued downstream of this source have reached the graph's in_flight limit (the source drops
  // the packet, counted; its bound has advanced, so downstream does not wait for it).
  bool over_in_flight(const NodeRt* c) const noexcept {
    if (!live_ || g_.in_flight <= 0) return false;
    std::int64_t queued = 0;
    for (const Stream* s : c->reachable) queued += s->depth();
    return queued >= g_.in_flight;
  }
  void space_available() {
    if (waiting_sources_.load(std::memory_order_acquire) > 0) {
      std::lock_guard lk(space_mu_);
      space_cv_.notify_all();
    }
  }

  bool stop_requested() const noexcept { return stop_.load(std::memory_order_relaxed); }
  bool collect() const noexcept { return opt_.stats || tracing_; }
  // A node's calls are timed one in its sample_every; with --trace, every call. For a node with inputs the packets
  // decide: its producers stamp the packets they hand it for their queue wait (stamp_wait), and a call is timed when
  // its set holds a stamped one, so its wait and its compute start at the same clock read. A source, which has no
  // inputs, counts down its calls (by its thread).
  bool timed_set(const NodeRt* c) const noexcept { return c->popped != 0 || tracing_; }
  bool timed_call(NodeRt* c) const noexcept {
    if (!collect()) return false;
    if (--c->until_timed > 0 && !tracing_) return false;
    c->until_timed = c->sample_every.load(std::memory_order_relaxed);
    return true;
  }
  // Whether a packet a producer hands to `c` is stamped for its queue wait (and so times the call that takes it):
  // one in c's sample_every, by the packet's sequence number on its output (consecutive), so no state is kept per
  // stream and the consumers of one packet are sampled together.
  bool stamp_wait(const NodeRt* c, std::uint64_t seq) const noexcept {
    if (!opt_.stats) return false;
    const auto every = static_cast<std::uint64_t>(c->sample_every.load(std::memory_order_relaxed));
    return (seq & (every - 1)) == 0 || tracing_;
  }
  // After a timed call of `ticks`: the node's sampling period for the calls to come.
  void resample(NodeRt* c, std::int64_t ticks) const noexcept {
    const std::int64_t most = live_ ? kLiveSampleEvery : kMaxSampleEvery;
    const std::int64_t fit = std::clamp<std::int64_t>(kSampleCostTicks * 100 / std::max<std::int64_t>(1, ticks), 1,
                                                      most);
    const auto every = static_cast<std::int32_t>(std::bit_floor(static_cast<std::uint64_t>(fit)));
    if (every != c->sample_every.load(std::memory_order_relaxed)) {
      c->sample_every.store(every, std::memory_order_relaxed);
    }
  }
  // Durations (compute, queue wait, trace slices) in ticks; converted to ns at the end of the run.
  std::int64_t now() const noexcept { return ticks(); }

 private:
  void dispatch(NodeRt* c);
  bool succeeds_here() const noexcept;
  void run_inline(NodeRt* c);
  void run_node(NodeRt* c, bool counted);
  void work(NodeRt* c);
  void drain(NodeRt* c);
  void process_set(NodeRt* c, Timestamp t, std::int64_t entry);
  bool wait_for_space(NodeRt* c);
  std::pair<Timestamp, std::int64_t> pace_epoch(Timestamp ts, std::int64_t wall_ns);
  void request_stop() { stop_.store(true, std::memory_order_relaxed); }
  void record_error(NodeRt* c, const Status& st, Timestamp t, const char* phase) {
    std::lock_guard lk(err_mu_);
    errors_.push_back({c->gn.id, c->gn.spec->type, c->gn.pos, t, st, phase});
  }
  void node_finished();
  void build();  // topology.cpp
  void open_all();
  void close_all();

  const Graph& g_;
  RunOptions opt_;
  bool live_;
  bool tracing_ = false;
  std::vector<std::unique_ptr<NodeRt>> nodes_;
  moodycamel::BlockingConcurrentQueue<NodeRt*> ready_;
  std::vector<std::thread> workers_;
  std::atomic<bool> stop_{false};
  std::atomic<int> active_{0};  // pool runs in progress (the back-pressure deadlock check)
  std::atomic<int> finished_count_{0};
  // Pacing: media time pace_ts0_ is due at wall time pace_wall0_ for every source.
  std::mutex pace_mu_;
  std::atomic<bool> pace_ready_{false};
  Timestamp pace_ts0_ = 0;
  std::int64_t pace_wall0_ = 0;
  // Back-pressure.
  std::atomic<int> waiting_sources_{0};
  std::atomic<std::uint64_t> grows_{0};
  std::mutex space_mu_;
  std::condition_variable space_cv_;
  std::mutex done_mu_;
  std::condition_variable done_cv_;
  std::mutex err_mu_;
  std::vector<NodeError> errors_;
  TraceBuffers traces_;
  std::shared_ptr<LiveStats> live_stats_;  // null unless a node asked for them
  std::int64_t t_start_ = 0, t_active_ = 0, t_done_ = 0;  // ticks
  std::int64_t t_start_ns_ = 0;
  double unit_ns_ = 1.0;  // ns per tick, measured over the run
};

}  // namespace moodflow::detail
