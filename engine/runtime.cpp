// The scheduler. Each source runs on a thread of its own (it may block on a device); every other node
// runs on a small worker pool, or inline on its producer's thread when it is cheap. Threads meet only at
// moodycamel queues: one lock-free queue per connected input (single producer: a node is never
// re-entered) and the pool's blocking ready-queue, whose idle workers sleep on a semaphore.
// A node is scheduled at most once at a time: state 0 idle, 1 scheduled/running, 2 running and notified
// again. Timestamp bounds are published after packets, so a consumer that reads a bound has every packet
// below it. Replay back-pressure throttles sources (never intermediate nodes, so nothing blocks a worker);
// when throttling would deadlock (every node idle, every source waiting) the full queues grow, counted.
#include <algorithm>
#include <cerrno>
#include <cstring>
#include <condition_variable>
#include <concurrentqueue/blockingconcurrentqueue.h>
#include <concurrentqueue/concurrentqueue.h>
#include <cstdio>
#include <filesystem>
#include <fmt/format.h>
#include <mutex>
#include <spdlog/spdlog.h>
#include <thread>

#include "input_sync.hpp"
#include "ticks.hpp"
#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/runtime.hpp"

namespace moodflow {

void ProcessContext::emit_packet(int output, Packet&& p) noexcept {
  if (output < 0 || static_cast<std::size_t>(output) >= outs_.size()) {
    if (error_.is_ok()) error_ = internal_error("emit on a port the node did not declare in MOODFLOW_NODE_SPEC");
    return;
  }
  OutputState& o = outs_[static_cast<std::size_t>(output)];
  const Timestamp t = p.timestamp();
  if (t == ts::kUnset || t < o.bound || t > ts::kMax) {
    if (error_.is_ok()) {
      error_ = internal_error(fmt::format(
          "output '{}': packet timestamp {} is not after the stream's previous one (bound {}); timestamps "
          "must increase on every stream",
          spec_.outputs[static_cast<std::size_t>(output)].name, t == ts::kUnset ? std::string("unset") : std::to_string(t),
          o.bound));
    }
    return;
  }
  o.bound = t + 1;
  p.stamp(entry_ns_ != 0 ? entry_ns_ : p.entry_ns(), o.seq++);
  emitted_++;
  sink_.deliver(output, std::move(p));
}

std::string NodeError::format() const {
  std::string where;
  if (pos.line > 0) {
    where = fmt::format("{}:{}:{}: ", pos.file, pos.line, pos.col);
  } else if (!pos.file.empty()) {
    where = pos.file + ": ";
  }
  std::string when = timestamp == ts::kUnset ? std::string() : fmt::format(" at t={:.6f} s", ts::to_seconds(timestamp));
  if (node_id.empty()) return fmt::format("{}error: {}", where, status.to_string());  // the run's own files (the trace)
  std::string what = phase == "process" ? std::string() : fmt::format(" {} failed:", phase);
  return fmt::format("{}error: node '{}' ({}){}:{} {}", where, node_id, type, when, what, status.to_string());
}

namespace {

using detail::QEntry;
using detail::SyncInput;

struct NodeRt;
class Runtime;

struct Stream {
  // Sized for the edge's capacity up front, so the queue allocates nothing while it runs.
  explicit Stream(const Edge& e)
      : q(static_cast<std::size_t>(e.capacity) + 64), tok(q), capacity(e.capacity), policy(e.policy) {}
  moodycamel::ConcurrentQueue<QEntry> q;
  moodycamel::ProducerToken tok;
  std::atomic<Timestamp> bound{ts::kMin};
  std::atomic<std::int64_t> depth{0};
  std::atomic<std::int64_t> capacity;
  EdgePolicy policy;
  NodeRt* consumer = nullptr;
  int input = -1;
};

struct TraceEvent {
  std::int32_t node;  // negative: -(node + 1), the node's finish() call
  std::int64_t start_ns;
  std::int64_t dur_ns;
  Timestamp ts;
};
struct TraceBuffer {
  std::string name;
  std::vector<TraceEvent> events;
  std::uint64_t lost = 0;
};
thread_local TraceBuffer* tls_trace = nullptr;
thread_local int tls_inline_depth = 0;
constexpr int kMaxPublishBatch = 8;
constexpr std::int64_t kCheapTicks = 4096;  // ~1.5-2 µs of TSC ticks (4 µs where ticks are ns)
// A worker's next task: the first consumer a node run on this worker makes ready runs here next, without
// waking another worker (a hop between two sleeping workers costs an OS wake-up, ~7 µs on a VM).
thread_local bool tls_worker = false;
thread_local NodeRt* tls_next = nullptr;

struct NodeRt final : EmitSink {
  NodeRt(Runtime& r, int i, const GraphNode& g, RunMode mode)
      : rt(r), index(i), gn(g), outs(g.spec->outputs.size()), ctx(*g.spec, outs, *this, mode) {}
  void deliver(int output, Packet&& p) noexcept override;

  Runtime& rt;
  int index;
  const GraphNode& gn;
  std::unique_ptr<Node> node;
  std::vector<std::unique_ptr<Stream>> streams;  // per input; null when unconnected
  std::vector<SyncInput> sync;
  std::vector<Packet> set;
  std::vector<OutputState> outs;
  std::vector<Timestamp> published;
  std::vector<std::vector<Stream*>> targets;  // per output
  ProcessContext ctx;
  std::atomic<int> state{0};
  bool finished = false;  // touched only by the thread running the node
  bool opened = false;
  NodeStats stats;
  std::vector<NodeRt*> pending;  // consumers to notify after this call
  std::vector<NodeRt*> held;     // inline consumers this node acquired while emitting: run after the call
  bool drained = false;          // held: its queues were drained when it was acquired (skip once)
  int unpublished = 0;           // replay: input sets handled since the last publish()
  int publish_batch = 1;         // replay: publish every this many sets (a quarter of the smallest queue, <= 8)
  bool cheap_calls = false;      // the last timed call was short: time one call in 16
  std::vector<std::int64_t> popped_enq;  // enqueue times of the entries the current input set took
  // sources
  std::vector<Stream*> reachable;
  std::vector<NodeRt*> region;   // every node downstream of this source
  std::vector<NodeRt*> related;  // the sources (this one included) that feed a node of its region
  std::atomic<bool> waiting{false}, done{false};  // in wait_for_space; the source has finished
  bool paced = false;
  std::int64_t slept_ticks = 0;  // paced: time this call spent waiting for its packets' due time
  std::thread thread;
  std::uint64_t warned = 0;
};

class Runtime {
 public:
  Runtime(const Graph& g, const RunOptions& o) : g_(g), opt_(o), live_(g.mode != RunMode::kReplay) {}
  RunReport run();

  // --- used by NodeRt ---
  void notify(NodeRt* c) {
    int s = c->state.load(std::memory_order_acquire);
    for (;;) {
      if (s == 0) {
        if (c->state.compare_exchange_weak(s, 1, std::memory_order_acq_rel)) {
          dispatch(c);
          return;
        }
      } else if (s == 1) {
        if (c->state.compare_exchange_weak(s, 2, std::memory_order_acq_rel)) return;
      } else {
        return;
      }
    }
  }
  // Paced runs: the media time and wall time (ns) that every source's packets are due relative to; set by the
  // first packet of any source.
  std::pair<Timestamp, std::int64_t> pace_epoch(Timestamp ts, std::int64_t wall_ns) {
    if (!pace_ready_.load(std::memory_order_acquire)) {
      std::lock_guard lk(pace_mu_);
      if (!pace_ready_.load(std::memory_order_relaxed)) {
        pace_ts0_ = ts;
        pace_wall0_ = wall_ns;
        pace_ready_.store(true, std::memory_order_release);
      }
    }
    return {pace_ts0_, pace_wall0_};
  }
  void space_available() {
    if (waiting_sources_.load(std::memory_order_acquire) > 0) {
      std::lock_guard lk(space_mu_);
      space_cv_.notify_all();
    }
  }
  bool stop_requested() const noexcept { return stop_.load(std::memory_order_relaxed); }
  const std::atomic<bool>* stop_flag() const noexcept { return &stop_; }
  bool collect() const noexcept { return opt_.stats || tracing_; }
  // Calls that last about as long as two clock reads (under ~2 µs) are timed one in 16 (they are all
  // counted); longer ones every time; with --trace, every call.
  bool timed_call(const NodeRt* c) const noexcept {
    return collect() && (tracing_ || !c->cheap_calls || (c->stats.calls & 15) == 0);
  }
  // Durations (compute, queue wait, trace slices) in ticks; converted to ns at the end of the run.
  std::int64_t now() const noexcept { return detail::ticks(); }
  int in_flight() const noexcept { return g_.in_flight; }
  bool live() const noexcept { return live_; }

 private:
  // An inline run happens inside a running producer (a counted worker run, or a source that is not
  // waiting), so only pool runs count as active for the back-pressure deadlock check.
  bool can_inline(const NodeRt* c) const noexcept { return c->gn.run_inline && tls_inline_depth < 64; }
  // Runs or schedules a node this thread has just taken ownership of (state 0 -> 1).
  void dispatch(NodeRt* c) {
    if (can_inline(c)) {
      run_inline(c);
    } else {
      active_.fetch_add(1, std::memory_order_acq_rel);
      if (tls_worker && tls_next == nullptr) {
        tls_next = c;
      } else {
        ready_.enqueue(c);
      }
    }
  }
  void run_inline(NodeRt* c) {
    ++tls_inline_depth;
    run_node(c, false);
    --tls_inline_depth;
  }
  // Runs a node this thread owns (state >= 1) until nobody has asked for another pass.
  void run_node(NodeRt* c, bool counted) {
    for (;;) {
      work(c);
      int expected = 1;
      if (c->state.compare_exchange_strong(expected, 0, std::memory_order_acq_rel)) {
        if (counted) active_.fetch_sub(1, std::memory_order_acq_rel);
        return;
      }
      c->state.store(1, std::memory_order_release);  // was 2: notified while running, go again
    }
  }
  // Called while emitting: takes ownership of an idle consumer so the packet can go straight into its
  // input set (no queue); it is dispatched when the producer publishes. Anything already queued for it
  // is drained first, keeping order.
  bool try_hold(NodeRt* producer, NodeRt* c) {
    if (std::find(producer->held.begin(), producer->held.end(), c) != producer->held.end()) return true;
    if (live_ && !can_inline(c)) return false;  // live: a worker-run consumer is woken through its queue
    int expected = 0;
    if (!c->state.compare_exchange_strong(expected, 1, std::memory_order_acq_rel)) return false;
    drain(c);
    c->drained = true;
    producer->held.push_back(c);
    return true;
  }
  void work(NodeRt* c);
  friend struct NodeRt;
  void drain(NodeRt* c);
  void process_set(NodeRt* c, Timestamp t, std::int64_t entry);
  Status call(NodeRt* c, bool finish_call);
  void record(NodeRt* c, std::int64_t t0, std::int64_t t1, Timestamp t, bool is_call = true);
  void handle_error(NodeRt* c, Status st, Timestamp t, const char* phase);
  void finish_node(NodeRt* c, bool call_finish);
  void publish(NodeRt* c);
  void source_loop(NodeRt* c);
  bool wait_for_space(NodeRt* c);
  void worker_loop(int i);
  TraceBuffer* register_thread(std::string name);
  void request_stop() { stop_.store(true, std::memory_order_relaxed); }
  void record_error(NodeRt* c, const Status& st, Timestamp t, const char* phase) {
    std::lock_guard lk(err_mu_);
    errors_.push_back({c->gn.id, c->gn.spec->type, c->gn.pos, t, st, phase});
  }
  void node_finished() {
    if (finished_count_.fetch_add(1, std::memory_order_acq_rel) + 1 == static_cast<int>(nodes_.size())) {
      std::lock_guard lk(done_mu_);
      t_done_ = now();
      done_cv_.notify_all();
    }
  }
  bool build();
  void open_all();
  void close_all();
  void write_trace();

  friend struct NodeRt;
  const Graph& g_;
  RunOptions opt_;
  bool live_;
  bool tracing_ = false;
  std::vector<std::unique_ptr<NodeRt>> nodes_;
  moodycamel::BlockingConcurrentQueue<NodeRt*> ready_;
  std::vector<std::thread> workers_;
  std::atomic<bool> stop_{false};
  std::atomic<int> active_{0};
  std::atomic<int> finished_count_{0};
  std::mutex pace_mu_;
  std::atomic<bool> pace_ready_{false};
  Timestamp pace_ts0_ = 0;
  std::int64_t pace_wall0_ = 0;
  std::atomic<int> waiting_sources_{0};
  std::atomic<int> running_sources_{0};
  std::atomic<std::uint64_t> grows_{0};
  std::mutex space_mu_;
  std::condition_variable space_cv_;
  std::mutex done_mu_;
  std::condition_variable done_cv_;
  std::mutex err_mu_;
  std::vector<NodeError> errors_;
  std::mutex trace_mu_;
  std::vector<std::unique_ptr<TraceBuffer>> traces_;
  std::int64_t t_start_ = 0, t_active_ = 0, t_done_ = 0;  // ticks
  std::int64_t t_start_ns_ = 0;
  double unit_ns_ = 1.0;  // ns per tick, measured over the run
};

void NodeRt::deliver(int output, Packet&& p) noexcept {
  const bool source = gn.spec->is_source();
  if (source && paced) {
    const std::int64_t now = monotonic_now_ns();
    // One clock for the run: media time ts0 is due at wall time wall0 for every source (a video and an audio file
    // of one take stay together even when one of them was slower to open or decode its first packet).
    const auto [ts0, wall0] = rt.pace_epoch(p.timestamp(), now);
    const std::int64_t due = wall0 + (p.timestamp() - ts0) * 1000;
    // Sleep in slices so that a stop request is seen within 20 ms. Not the source's compute time.
    const std::int64_t s0 = detail::ticks();
    for (std::int64_t t = now; t < due && !rt.stop_requested(); t = monotonic_now_ns()) {
      sleep_until_ns(std::min(due, t + 20'000'000));
    }
    slept_ticks += detail::ticks() - s0;
  }
  if (p.entry_ns() == 0) p.stamp(monotonic_now_ns(), p.seq());
  if (source && rt.live() && rt.in_flight() > 0) {
    std::int64_t queued = 0;
    for (const Stream* s : reachable) queued += s->depth.load(std::memory_order_relaxed);
    if (queued >= rt.in_flight()) {
      stats.source_drops++;
      return;  // the bound has advanced: downstream does not wait for it
    }
  }
  stats.emitted++;
  std::int64_t enq = 0;
  auto& tg = targets[static_cast<std::size_t>(output)];
  for (std::size_t k = 0; k < tg.size(); ++k) {
    Stream* s = tg[k];
    NodeRt* c = s->consumer;
    s->depth.fetch_add(1, std::memory_order_relaxed);
    Packet pk = k + 1 < tg.size() ? Packet(p) : std::move(p);
    if (rt.try_hold(this, c)) {
      if (c->finished) {
        s->depth.fetch_sub(1, std::memory_order_relaxed);
      } else {
        // Straight into the held consumer's inputs: it runs after this call; its wait is measured from here too.
        c->sync[static_cast<std::size_t>(s->input)].push(QEntry{std::move(pk), rt.collect() ? detail::ticks() : 0});
      }
      continue;
    }
    if (enq == 0 && rt.collect()) enq = detail::ticks();
    s->q.enqueue(s->tok, QEntry{std::move(pk), enq});
    if (std::find(pending.begin(), pending.end(), c) == pending.end()) pending.push_back(c);
  }
}

void Runtime::publish(NodeRt* c) {
  c->unpublished = 0;
  for (std::size_t o = 0; o < c->outs.size(); ++o) {
    const Timestamp b = c->outs[o].bound;
    if (b <= c->published[o]) continue;
    c->published[o] = b;
    for (Stream* s : c->targets[o]) {
      s->bound.store(b, std::memory_order_release);
      NodeRt* x = s->consumer;
      if (std::find(c->held.begin(), c->held.end(), x) != c->held.end()) {
        auto& in = x->sync[static_cast<std::size_t>(s->input)];  // held: this thread owns it
        if (b > in.bound) in.bound = b;
      } else if (std::find(c->pending.begin(), c->pending.end(), x) == c->pending.end()) {
        c->pending.push_back(x);
      }
    }
  }
  for (std::size_t i = 0; i < c->pending.size(); ++i) notify(c->pending[i]);
  c->pending.clear();
  for (std::size_t i = 0; i < c->held.size(); ++i) dispatch(c->held[i]);
  c->held.clear();
}

void Runtime::drain(NodeRt* c) {
  for (std::size_t i = 0; i < c->streams.size(); ++i) {
    Stream* s = c->streams[i].get();
    if (s == nullptr) continue;
    SyncInput& in = c->sync[i];
    const Timestamp b = s->bound.load(std::memory_order_acquire);
    QEntry e;
    while (s->q.try_dequeue_from_producer(s->tok, e)) in.push(std::move(e));
    if (b > in.bound) in.bound = b;
    if (c->finished) {
      // A finished (or failed) node discards what still arrives, so its producers are never held up.
      const auto n = static_cast<std::int64_t>(in.queue.size());
      in.queue.clear();
      if (n) s->depth.fetch_sub(n, std::memory_order_acq_rel);
      space_available();
      continue;
    }
    if (live_ && s->policy != EdgePolicy::kBlock) {
      const std::size_t keep = s->policy == EdgePolicy::kLatest ? 1 : static_cast<std::size_t>(s->capacity.load());
      std::int64_t dropped = 0;
      while (in.queue.size() > keep) {
        in.queue.pop_front();
        dropped++;
      }
      if (dropped) {
        c->stats.dropped += static_cast<std::uint64_t>(dropped);
        s->depth.fetch_sub(dropped, std::memory_order_acq_rel);
      }
    }
    c->stats.max_queue_depth = std::max(c->stats.max_queue_depth, static_cast<std::int64_t>(in.queue.size()));
  }
}

void Runtime::work(NodeRt* c) {
  if (c->drained) {
    c->drained = false;  // acquired by its producer, which drained it and handed over the new bounds
  } else {
    drain(c);
  }
  if (c->finished) return;
  Timestamp t = ts::kUnset;
  std::int64_t entry = 0;
  auto on_pop = [&](int i, const QEntry& e) {
    Stream* s = c->streams[static_cast<std::size_t>(i)].get();
    const std::int64_t before = s->depth.fetch_sub(1, std::memory_order_acq_rel);
    if (before - 1 == s->capacity.load(std::memory_order_relaxed) / 2) space_available();
    if (e.enq_ns != 0 && c->popped_enq.size() < c->popped_enq.capacity()) c->popped_enq.push_back(e.enq_ns);
  };
  while (!c->finished && detail::next_input_set(c->sync, c->gn.sync, live_, c->set.data(), t, entry, on_pop)) {
    // A consumer parked in this worker's next slot must not wait behind a backlog here: hand it over.
    if (tls_next != nullptr) {
      ready_.enqueue(tls_next);
      tls_next = nullptr;
    }
    process_set(c, t, entry);
  }
  if (c->unpublished) publish(c);
  if (!c->finished && detail::inputs_finished(c->sync, c->gn.sync)) finish_node(c, true);
}

Status Runtime::call(NodeRt* c, bool finish_call) {
  try {
    return finish_call ? c->node->finish(c->ctx) : c->node->process(c->ctx);
  } catch (const std::exception& e) {
    return internal_error(fmt::format("exception: {}", e.what()));
  } catch (...) {
    return internal_error("unknown exception");
  }
}

void Runtime::record(NodeRt* c, std::int64_t t0, std::int64_t t1, Timestamp t, bool is_call) {
  if (is_call) {
    c->stats.calls++;
    if (opt_.stats && t1 != 0) c->stats.compute_ns.record(t1 - t0);
    if (t1 != 0) c->cheap_calls = t1 - t0 < kCheapTicks;
  }
  if (tracing_ && tls_trace != nullptr && t1 != 0) {
    if (tls_trace->events.size() < tls_trace->events.capacity()) {
      tls_trace->events.push_back({is_call ? c->index : -(c->index + 1), t0, t1 - t0, t});
    } else {
      tls_trace->lost++;
    }
  }
}

void Runtime::process_set(NodeRt* c, Timestamp t, std::int64_t entry) {
  c->ctx.begin(t, c->set.data(), entry);
  const bool timed = timed_call(c);
  const std::int64_t t0 = timed ? now() : 0;
  if (timed && opt_.stats) {
    for (std::int64_t enq : c->popped_enq) c->stats.wait_ns.record(std::max<std::int64_t>(0, t0 - enq));
  }
  c->popped_enq.clear();
  Status st = call(c, false);
  const std::int64_t t1 = timed ? now() : 0;
  record(c, t0, t1, t);
  if (c->ctx.has_error()) {
    Status e = c->ctx.take_error();
    if (st.is_ok()) st = std::move(e);
  }
  for (auto& p : c->set) p = Packet{};
  if (!st.is_ok()) handle_error(c, std::move(st), t, "process");
  if (!c->finished && !c->gn.spec->traits.holds_back) {
    for (auto& o : c->outs) o.bound = std::max(o.bound, t + 1);
  }
  // A sink's latency on every call (one clock read), also when its compute time is sampled one call in 16.
  if (c->outs.empty() && entry != 0 && opt_.stats) c->stats.latency_ns.record(monotonic_now_ns() - entry);
  // Replay favours throughput: consumers hear of a node's output once per few input sets (fewer
  // hand-offs); live and paced favour latency: at once.
  if (live_ || ++c->unpublished >= c->publish_batch) publish(c);
}

void Runtime::handle_error(NodeRt* c, Status st, Timestamp t, const char* phase) {
  if (st.is_end_of_stream()) {
    finish_node(c, false);
    return;
  }
  if (c->gn.on_error == ErrorPolicy::kDrop) {
    c->stats.errors_dropped++;
    if (c->warned++ < 5 || c->warned % 1000 == 0) {
      NodeError ne{c->gn.id, c->gn.spec->type, c->gn.pos, t, st, phase};
      spdlog::warn("{} (dropped, on_error = \"drop\"; {} so far)", ne.format(), c->stats.errors_dropped);
    }
    return;
  }
  record_error(c, st, t, phase);
  request_stop();
  finish_node(c, false);
}

void Runtime::finish_node(NodeRt* c, bool call_finish) {
  if (c->finished) return;
  if (call_finish) {
    c->ctx.begin(ts::kUnset, nullptr, 0);
    const std::int64_t t0 = collect() ? now() : 0;
    Status st = call(c, true);
    const std::int64_t t1 = collect() ? now() : 0;
    record(c, t0, t1, ts::kUnset, false);
    Status e = c->ctx.take_error();
    if (st.is_ok() && !e.is_ok()) st = std::move(e);
    if (!st.is_ok() && !st.is_end_of_stream()) {
      record_error(c, st, ts::kUnset, "finish");
      request_stop();
    }
  }
  c->finished = true;
  for (auto& o : c->outs) o.bound = ts::kDone;
  publish(c);
  // Release what is still queued (a failed node's inputs, a nearest/latest node's secondaries).
  drain(c);
  for (auto& s : c->sync) s.last = Packet{};
  node_finished();
}

bool Runtime::wait_for_space(NodeRt* c) {
  // A source stops when a queue downstream of it is full and resumes when every such queue has drained
  // to half its capacity (consumers signal that crossing), so a throttled source wakes once per half
  // queue, not once per packet.
  auto above = [&](bool low) {
    for (const Stream* s : c->reachable) {
      const std::int64_t cap = s->capacity.load(std::memory_order_relaxed);
      if (s->depth.load(std::memory_order_acquire) > (low ? cap / 2 : cap - 1)) return true;
    }
    return false;
  };
  if (!above(false)) return true;
  if (c->unpublished) publish(c);  // let the consumers know before waiting on them
  auto full = [&] { return above(true); };
  // Stuck: every node downstream of this source is idle and every source that feeds them waits too (or has
  // finished), so nothing but more room can make progress (e.g. a join whose other input is behind, fed by this
  // same source). Decided for this source's part of the graph only: an unrelated source or node that keeps
  // running elsewhere must not keep it stuck. Seen on two timeouts in a row before queues grow.
  auto stuck = [&] {
    for (const NodeRt* x : c->region)
      if (x->state.load(std::memory_order_acquire) != 0) return false;
    for (const NodeRt* r : c->related)
      if (!r->waiting.load(std::memory_order_acquire) && !r->done.load(std::memory_order_acquire)) return false;
    return true;
  };
  std::unique_lock lk(space_mu_);
  waiting_sources_.fetch_add(1, std::memory_order_acq_rel);
  c->waiting.store(true, std::memory_order_release);
  int stuck_seen = 0;
  while (full() && !stop_requested()) {
    space_cv_.wait_for(lk, std::chrono::milliseconds(5));
    stuck_seen = full() && stuck() ? stuck_seen + 1 : 0;
    if (stuck_seen >= 2) {
      for (Stream* s : c->reachable) {
        if (s->depth.load() > s->capacity.load() / 2) {  // the ones this source waits on: grow them, and count it
          s->capacity.store(s->capacity.load() * 2);
          grows_.fetch_add(1);
        }
      }
      stuck_seen = 0;
    }
  }
  c->waiting.store(false, std::memory_order_release);
  waiting_sources_.fetch_sub(1, std::memory_order_acq_rel);
  return !stop_requested();
}

void Runtime::source_loop(NodeRt* c) {
  tls_trace = register_thread("source " + c->gn.id);
  while (!stop_requested()) {
    if (!live_ && !wait_for_space(c)) break;
    c->ctx.begin(ts::kUnset, nullptr, 0);
    const bool timed = timed_call(c);
    c->slept_ticks = 0;
    const std::int64_t t0 = timed ? now() : 0;
    Status st = call(c, false);
    const std::int64_t t1 = timed ? std::max(t0, now() - c->slept_ticks) : 0;  // pacing sleeps are not compute
    record(c, t0, t1, ts::kUnset);
    Status e = c->ctx.take_error();
    if (st.is_ok() && !e.is_ok()) st = std::move(e);
    if (!st.is_ok()) {
      if (st.is_end_of_stream()) break;
      if (c->gn.on_error == ErrorPolicy::kDrop) {
        handle_error(c, std::move(st), ts::kUnset, "process");
      } else {
        record_error(c, st, c->outs.empty() ? ts::kUnset : c->outs[0].bound - 1, "process");
        request_stop();
        publish(c);
        break;
      }
    }
    if (live_ || ++c->unpublished >= c->publish_batch) publish(c);
  }
  active_.fetch_add(1);  // the finish below may run consumers inline
  finish_node(c, true);
  active_.fetch_sub(1);
  c->done.store(true, std::memory_order_release);
  running_sources_.fetch_sub(1, std::memory_order_acq_rel);
  {
    std::lock_guard lk(space_mu_);
    space_cv_.notify_all();
  }
}

void Runtime::worker_loop(int i) {
  tls_trace = register_thread(fmt::format("worker {}", i));
  tls_worker = true;
  NodeRt* c = nullptr;
  for (;;) {
    if (tls_next != nullptr) {
      c = std::exchange(tls_next, nullptr);
    } else {
      ready_.wait_dequeue(c);
      if (c == nullptr) break;
    }
    run_node(c, true);
  }
  tls_worker = false;
}

TraceBuffer* Runtime::register_thread(std::string name) {
  if (!tracing_) return nullptr;
  auto b = std::make_unique<TraceBuffer>();
  b->name = std::move(name);
  b->events.reserve(opt_.trace_events_per_thread);
  std::lock_guard lk(trace_mu_);
  traces_.push_back(std::move(b));
  return traces_.back().get();
}

bool Runtime::build() {
  const std::size_t n = g_.nodes.size();
  for (std::size_t i = 0; i < n; ++i) {
    const GraphNode& gn = g_.nodes[i];
    auto c = std::make_unique<NodeRt>(*this, static_cast<int>(i), gn, g_.mode);
    c->ctx.set_stop_flag(&stop_);
    c->streams.resize(gn.spec->inputs.size());
    c->sync.resize(gn.spec->inputs.size());
    c->set.resize(gn.spec->inputs.size());
    c->published.assign(gn.spec->outputs.size(), ts::kMin);
    c->targets.resize(gn.spec->outputs.size());
    c->stats.id = gn.id;
    c->stats.type = gn.spec->type;
    c->stats.is_source = gn.spec->is_source();
    c->stats.is_sink = gn.spec->outputs.empty();
    c->paced = gn.spec->is_source() &&
               (g_.mode == RunMode::kPaced || (g_.mode == RunMode::kLive && gn.spec->traits.clock == SourceClock::kMedia));
    nodes_.push_back(std::move(c));
  }
  for (const Edge& e : g_.edges) {
    NodeRt* to = nodes_[static_cast<std::size_t>(e.to_node)].get();
    auto s = std::make_unique<Stream>(e);
    s->consumer = to;
    s->input = e.to_input;
    nodes_[static_cast<std::size_t>(e.from_node)]->targets[static_cast<std::size_t>(e.from_output)].push_back(s.get());
    to->sync[static_cast<std::size_t>(e.to_input)].connected = true;
    to->streams[static_cast<std::size_t>(e.to_input)] = std::move(s);
  }
  for (auto& c : nodes_) {
    std::size_t consumers = 0;
    for (auto& t : c->targets) consumers += t.size();
    c->pending.reserve(consumers + 1);
    std::int64_t min_cap = kMaxPublishBatch * 4;
    for (auto& t : c->targets) {
      for (Stream* s : t) min_cap = std::min(min_cap, s->capacity.load());
    }
    c->publish_batch = static_cast<int>(std::clamp<std::int64_t>(min_cap / 4, 1, kMaxPublishBatch));
    c->held.reserve(consumers + 1);
    c->popped_enq.reserve(c->sync.size() * 4 + 4);
    if (!c->gn.spec->is_source()) continue;
    // Every queue downstream of the source (back-pressure and in-flight limits look at these).
    std::vector<NodeRt*> frontier{c.get()};
    std::vector<bool> seen(n, false);
    while (!frontier.empty()) {
      NodeRt* x = frontier.back();
      frontier.pop_back();
      for (auto& t : x->targets) {
        for (Stream* s : t) {
          c->reachable.push_back(s);
          if (!seen[static_cast<std::size_t>(s->consumer->index)]) {
            seen[static_cast<std::size_t>(s->consumer->index)] = true;
            frontier.push_back(s->consumer);
            c->region.push_back(s->consumer);
          }
        }
      }
    }
  }
  // Sources whose regions meet: a join in one can wait on the other (the back-pressure deadlock check).
  for (auto& a : nodes_) {
    if (!a->gn.spec->is_source()) continue;
    std::vector<bool> in_a(n, false);
    for (const NodeRt* x : a->region) in_a[static_cast<std::size_t>(x->index)] = true;
    for (auto& b : nodes_) {
      if (!b->gn.spec->is_source()) continue;
      bool meets = a.get() == b.get();
      for (const NodeRt* x : b->region) meets = meets || in_a[static_cast<std::size_t>(x->index)];
      if (meets) a->related.push_back(b.get());
    }
  }
  return true;
}

void Runtime::open_all() {
  for (int i : g_.topo_order) {
    NodeRt* c = nodes_[static_cast<std::size_t>(i)].get();
    Status st;
    try {
      c->node = c->gn.spec->make();
      std::string dir = std::filesystem::path(g_.path).parent_path().string();
      OpenContext oc(*c->gn.spec, c->gn.params, c->gn.id, g_.mode, dir);
      std::vector<bool> conn;
      for (const auto& s : c->sync) conn.push_back(s.connected);
      oc.set_connected(std::move(conn));
      std::vector<bool> out_conn;
      for (const auto& t : c->targets) out_conn.push_back(!t.empty());
      oc.set_outputs_connected(std::move(out_conn));
      st = c->node->open(oc);
    } catch (const std::exception& e) {
      st = internal_error(fmt::format("exception: {}", e.what()));
    }
    c->opened = true;  // close() is called on every node whose open() was called
    if (!st.is_ok()) {
      record_error(c, st, ts::kUnset, "open");
      return;
    }
  }
}

void Runtime::close_all() {
  for (int i : g_.topo_order) {
    NodeRt* c = nodes_[static_cast<std::size_t>(i)].get();
    if (!c->opened || !c->node) continue;
    Status st;
    try {
      st = c->node->close();
    } catch (const std::exception& e) {
      st = internal_error(fmt::format("exception: {}", e.what()));
    }
    if (!st.is_ok()) record_error(c, st, ts::kUnset, "close");
  }
}

void Runtime::write_trace() {
  std::FILE* f = std::fopen(opt_.trace_path.c_str(), "w");
  if (f == nullptr) {
    errors_.push_back({"", "", {opt_.trace_path, 0, 0}, ts::kUnset, io_error(fmt::format("cannot write the trace file: {}", std::strerror(errno))), "trace"});
    return;
  }
  std::fputs("{\"displayTimeUnit\":\"ns\",\"traceEvents\":[\n", f);
  bool first = true;
  auto sep = [&] {
    if (!first) std::fputs(",\n", f);
    first = false;
  };
  for (std::size_t tid = 0; tid < traces_.size(); ++tid) {
    sep();
    std::fprintf(f, R"({"name":"thread_name","ph":"M","pid":1,"tid":%zu,"args":{"name":"%s"}})", tid + 1,
                 traces_[tid]->name.c_str());
  }
  for (std::size_t tid = 0; tid < traces_.size(); ++tid) {
    for (const auto& ev : traces_[tid]->events) {
      const bool fin = ev.node < 0;
      const auto& gn = g_.nodes[static_cast<std::size_t>(fin ? -ev.node - 1 : ev.node)];
      sep();
      std::fprintf(f, R"({"name":"%s%s","cat":"%s","ph":"X","pid":1,"tid":%zu,"ts":%.3f,"dur":%.3f)", gn.id.c_str(),
                   fin ? " finish" : "",
                   gn.spec->type.c_str(), tid + 1,
                   static_cast<double>(ev.start_ns - t_start_) * unit_ns_ / 1000.0,
                   static_cast<double>(ev.dur_ns) * unit_ns_ / 1000.0);
      if (ev.ts != ts::kUnset) std::fprintf(f, R"(,"args":{"media_ts_us":%lld})", static_cast<long long>(ev.ts));
      std::fputs("}", f);
    }
  }
  std::fputs("\n]}\n", f);
  if (std::fclose(f) != 0) {
    errors_.push_back({"", "", {opt_.trace_path, 0, 0}, ts::kUnset, io_error("writing the trace file failed"), "trace"});
  }
}

RunReport Runtime::run() {
  RunReport rep;
  tracing_ = !opt_.trace_path.empty();
  t_start_ = now();
  t_start_ns_ = monotonic_now_ns();
  build();
  open_all();
  if (errors_.empty()) {
    const int threads = std::max(1, opt_.threads > 0 ? opt_.threads : g_.threads);
    for (int i = 0; i < threads; ++i) workers_.emplace_back([this, i] { worker_loop(i); });
    int sources = 0;
    for (auto& c : nodes_) sources += c->gn.spec->is_source() ? 1 : 0;
    running_sources_.store(sources);
    // Nodes with nothing connected finish at once; the rest wait for packets.
    for (auto& c : nodes_) {
      if (!c->gn.spec->is_source()) notify(c.get());
    }
    t_active_ = now();
    for (auto& c : nodes_) {
      if (c->gn.spec->is_source()) {
        NodeRt* p = c.get();
        c->thread = std::thread([this, p] { source_loop(p); });
      }
    }
    {
      std::unique_lock lk(done_mu_);
      while (finished_count_.load() < static_cast<int>(nodes_.size())) {
        done_cv_.wait_for(lk, std::chrono::milliseconds(20));
        if (finished_count_.load() == static_cast<int>(nodes_.size())) break;
        if (opt_.interrupt != nullptr && opt_.interrupt->load() && !stop_requested()) {
          rep.interrupted = true;
          request_stop();
        }
      }
    }
    for (auto& c : nodes_) {
      if (c->thread.joinable()) c->thread.join();
    }
    for (std::size_t i = 0; i < workers_.size(); ++i) ready_.enqueue(nullptr);
    for (auto& w : workers_) w.join();
  }
  close_all();
  const std::int64_t end_ticks = now();
  rep.stats.wall_ns = monotonic_now_ns() - t_start_ns_;
  unit_ns_ = end_ticks > t_start_ ? static_cast<double>(rep.stats.wall_ns) / static_cast<double>(end_ticks - t_start_) : 1.0;
  {
    std::lock_guard lk(done_mu_);
    rep.stats.active_ns =
        t_done_ > t_active_ ? static_cast<std::int64_t>(static_cast<double>(t_done_ - t_active_) * unit_ns_) : 0;
  }
  rep.stats.capacity_grows = grows_.load();
  for (auto& c : nodes_) {
    c->stats.compute_ns.set_unit_ns(unit_ns_);
    c->stats.wait_ns.set_unit_ns(unit_ns_);
    rep.stats.nodes.push_back(c->stats);
  }
  if (tracing_) {
    for (auto& b : traces_) rep.stats.trace_events_lost += b->lost;
    write_trace();
  }
  rep.errors = errors_;
  return rep;
}

}  // namespace

RunReport run_graph(const Graph& graph, const RunOptions& options) {
  Runtime rt(graph, options);
  return rt.run();
}

}  // namespace moodflow
