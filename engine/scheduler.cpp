// The scheduler core (see scheduler.hpp for the design): scheduling a node at most once at a time, running it over
// every input set that is ready, handing packets to consumers (straight into an idle consumer's input set, else its
// queue), publishing bounds after packets, and the worker loop. The hot path of every packet lives in this file.
#include <spdlog/spdlog.h>
#include <algorithm>

#include "context_access.hpp"
#include "moodflow/clock.hpp"
#include "scheduler.hpp"

namespace moodflow::detail {
namespace {
thread_local TraceBuffer* tls_trace = nullptr;
thread_local int tls_inline_depth = 0;
// A worker's next task: the first consumer a node run on this worker makes ready runs here next, without
// waking another worker (a hop between two sleeping workers costs an OS wake-up, ~7 µs on a VM).
thread_local bool tls_worker = false;
thread_local NodeRt* tls_next = nullptr;
// Run-to-completion: while a worker's publish() dispatches the consumers a call made ready, the one it will run next
// itself (nested, after the loop), null until one is chosen; no slot outside publish().
thread_local NodeRt** tls_successor = nullptr;

// An inline run happens inside a running producer (a counted worker run, or a source that is not waiting), so
// only pool runs count as active for the back-pressure deadlock check.
bool can_inline(const NodeRt* c) noexcept { return c->gn.run_inline && tls_inline_depth < kMaxInlineDepth; }
}  // namespace

// Run-to-completion: on a worker, the first consumer a call makes ready runs next on the same worker, nested in the
// producer's run, the way a task scheduler hands its successor on: the packet goes down the chain on one core, with
// no ready-queue hop and no wake-up. Only one: the other consumers (a fan-out's other branches) go to the pool first,
// where an idle worker takes them, so no branch waits behind another. The nesting is bounded (kMaxInlineDepth,
// shared with inline runs); deeper, the consumer goes to the pool too. Sources never run worker nodes: their threads
// wait on devices and clocks.
bool Runtime::succeeds_here() const noexcept {
  return tls_worker && opt_.run_to_completion && tls_successor != nullptr && *tls_successor == nullptr &&
         tls_inline_depth < kMaxInlineDepth;
}

void Runtime::notify(NodeRt* c) {
  RunState s = c->state.load(std::memory_order_acquire);
  for (;;) {
    if (s == RunState::kIdle) {
      if (c->state.compare_exchange_weak(s, RunState::kScheduled, std::memory_order_acq_rel)) {
        dispatch(c);
        return;
      }
    } else if (s == RunState::kScheduled) {
      if (c->state.compare_exchange_weak(s, RunState::kRunAgain, std::memory_order_acq_rel)) return;
    } else {
      return;
    }
  }
}

// Runs or schedules a node this thread has just taken ownership of (idle -> scheduled).
void Runtime::dispatch(NodeRt* c) {
  if (can_inline(c)) {
    run_inline(c);
  } else if (succeeds_here()) {
    *tls_successor = c;  // publish() runs it once the others are dispatched
  } else {
    active_.fetch_add(1, std::memory_order_acq_rel);
    // Without run-to-completion a worker keeps the first for itself; a sibling of its successor goes to the pool.
    const bool sibling = opt_.run_to_completion && tls_successor != nullptr;
    if (tls_worker && tls_next == nullptr && !sibling) {
      tls_next = c;
    } else {
      ready_.enqueue(c);
    }
  }
}

void Runtime::run_inline(NodeRt* c) {
  ++tls_inline_depth;
  run_node(c, false);
  --tls_inline_depth;
}

// Runs a node this thread owns (scheduled or run-again) until nobody has asked for another pass.
void Runtime::run_node(NodeRt* c, bool counted) {
  for (;;) {
    work(c);
    RunState expected = RunState::kScheduled;
    if (c->state.compare_exchange_strong(expected, RunState::kIdle, std::memory_order_acq_rel)) {
      if (counted) active_.fetch_sub(1, std::memory_order_acq_rel);
      return;
    }
    c->state.store(RunState::kScheduled, std::memory_order_release);  // notified while running: go again
  }
}

bool Runtime::try_hold(NodeRt* producer, NodeRt* c) {
  if (std::find(producer->held.begin(), producer->held.end(), c) != producer->held.end()) return true;
  // Live: a worker-run consumer is held only by a worker that runs successors (run-to-completion), where it runs
  // next on this worker as it would from its queue; a source's thread never runs it, and without run-to-completion
  // it is woken through its queue.
  if (live_ && !can_inline(c) && !(tls_worker && opt_.run_to_completion)) return false;
  RunState expected = RunState::kIdle;
  if (!c->state.compare_exchange_strong(expected, RunState::kScheduled, std::memory_order_acq_rel)) return false;
  drain(c);
  c->drained = true;
  producer->held.push_back(c);
  return true;
}

void NodeRt::deliver(int output, Packet&& p) noexcept {
  const bool source = gn.spec->is_source();
  if (source && paced) rt.pace(this, p);
  if (p.entry_ns() == 0) p.stamp(monotonic_now_ns(), p.seq());
  if (source && rt.over_in_flight(this)) {
    stats.source_drops++;
    return;  // the bound has advanced: downstream does not wait for it
  }
  stats.emitted++;
  std::int64_t enq = 0;
  auto& tg = targets[static_cast<std::size_t>(output)];
  for (std::size_t k = 0; k < tg.size(); ++k) {
    Stream* s = tg[k];
    NodeRt* c = s->consumer;
    Packet pk = k + 1 < tg.size() ? Packet(p) : std::move(p);
    // Stamped for its queue wait or not (stamp_wait); one clock read serves every consumer of this packet.
    const bool stamp = rt.stamp_wait(c, pk.seq());
    if (stamp && enq == 0) enq = ticks();
    if (rt.try_hold(this, c)) {
      if (!c->finished) {
        // Straight into the held consumer's inputs: it runs after this call; its wait is measured from here too.
        s->give(1);
        c->sync[static_cast<std::size_t>(s->input)].push(QEntry{std::move(pk), stamp ? enq : 0});
        if (rt.live()) rt.keep_to_policy(c, static_cast<std::size_t>(s->input), s);
      }
      continue;
    }
    s->give(1);
    s->q.enqueue(s->tok, QEntry{std::move(pk), stamp ? enq : 0});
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
      NodeRt* consumer = s->consumer;
      if (std::find(c->held.begin(), c->held.end(), consumer) != c->held.end()) {
        auto& in = consumer->sync[static_cast<std::size_t>(s->input)];  // held: this thread owns it
        if (b > in.bound) in.bound = b;
      } else if (std::find(c->pending.begin(), c->pending.end(), consumer) == c->pending.end()) {
        c->pending.push_back(consumer);
      }
    }
  }
  NodeRt* successor = nullptr;
  NodeRt** const outer = std::exchange(tls_successor, &successor);
  for (std::size_t i = 0; i < c->pending.size(); ++i) notify(c->pending[i]);
  c->pending.clear();
  for (std::size_t i = 0; i < c->held.size(); ++i) dispatch(c->held[i]);
  c->held.clear();
  tls_successor = outer;
  if (successor != nullptr) run_inline(successor);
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
      if (n) s->take(n);
      space_available();
      continue;
    }
    keep_to_policy(c, i, s);
  }
}

// Live: an input's queued packets beyond what its edge's policy keeps (latest: one; drop-oldest: its capacity) are
// dropped, oldest first; then the deepest queue seen is updated. Run as packets reach the input set: from its queue
// (drain, every mode) or, live, straight from a producer that holds the consumer.
void Runtime::keep_to_policy(NodeRt* c, std::size_t i, Stream* s) {
  SyncInput& in = c->sync[i];
  if (live_ && s->policy != EdgePolicy::kBlock) {
    const std::size_t keep = s->policy == EdgePolicy::kLatest ? 1 : static_cast<std::size_t>(s->capacity.load());
    std::int64_t dropped = 0;
    while (in.queue.size() > keep) {
      in.queue.pop_front();
      dropped++;
    }
    if (dropped) {
      c->stats.dropped += static_cast<std::uint64_t>(dropped);
      s->take(dropped);
    }
  }
  c->stats.max_queue_depth = std::max(c->stats.max_queue_depth, static_cast<std::int64_t>(in.queue.size()));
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
  auto on_pop = [&](int i, const QEntry& e) __attribute__((always_inline)) {
    Stream* s = c->streams[static_cast<std::size_t>(i)].get();
    s->take(1);
    // A throttled source resumes once its queues are down to half: signalled at the crossing. The depth falls by at
    // most one per pop (only this thread takes), so a crossing is always seen at equality.
    if (s->depth() == s->capacity.load(std::memory_order_relaxed) / 2) space_available();
    if (e.enq_ns != 0 && c->popped < c->popped_enq.size()) c->popped_enq[c->popped++] = e.enq_ns;
  };
  while (!c->finished && next_input_set(c->sync, c->gn.sync, live_, c->set.data(), t, entry, on_pop)) {
    // A consumer parked in this worker's next slot must not wait behind a backlog here: hand it over.
    if (tls_next != nullptr) {
      ready_.enqueue(tls_next);
      tls_next = nullptr;
    }
    process_set(c, t, entry);
  }
  if (c->unpublished) publish(c);
  if (!c->finished && inputs_finished(c->sync, c->gn.sync)) finish_node(c, true);
}

void Runtime::record(NodeRt* c, std::int64_t t0, std::int64_t t1, Timestamp t, bool is_call) {
  if (is_call) {
    c->stats.calls++;
    if (opt_.stats && t1 != 0) c->stats.compute_ns.record(t1 - t0);
    if (t1 != 0) resample(c, t1 - t0);
  }
  if (tracing_ && tls_trace != nullptr && t1 != 0)
    tls_trace->add({is_call ? c->index : -(c->index + 1), t0, t1 - t0, t});
  if (c->figures_due.load(std::memory_order_relaxed)) [[unlikely]] take_figures(c);
}

void Runtime::take_figures(NodeRt* c) {
  c->figures_due.store(false, std::memory_order_relaxed);
  const std::int64_t ticks = now() - t_start_;
  const double unit = ticks > 0 ? static_cast<double>(monotonic_now_ns() - t_start_ns_) / static_cast<double>(ticks) : 1.0;
  const NodeStats& s = c->stats;
  auto ns = [unit](std::int64_t v) { return static_cast<std::int64_t>(static_cast<double>(v) * unit); };
  NodeFigures f;
  f.calls = s.calls;
  f.emitted = s.emitted;
  f.dropped = s.dropped + s.source_drops;
  f.errors_dropped = s.errors_dropped;
  f.max_queue_depth = s.max_queue_depth;
  f.compute_p50_ns = ns(s.compute_ns.quantile(0.5));
  f.compute_p99_ns = ns(s.compute_ns.quantile(0.99));
  f.wait_p50_ns = ns(s.wait_ns.quantile(0.5));
  f.wait_p99_ns = ns(s.wait_ns.quantile(0.99));
  f.latency_p50_ns = s.latency_ns.quantile(0.5);  // recorded in ns
  f.latency_p99_ns = s.latency_ns.quantile(0.99);
  live_stats_->set(static_cast<std::size_t>(c->index), f);
}

void Runtime::process_set(NodeRt* c, Timestamp t, std::int64_t entry) {
  ContextAccess::begin(c->ctx, t, c->set.data(), entry);
  const bool timed = timed_set(c);
  const std::int64_t t0 = timed ? now() : 0;
  if (c->popped) {  // the set's stamped packets (stamp_wait): their queue wait, up to this call
    for (std::size_t i = 0; i < c->popped; ++i) {
      c->stats.wait_ns.record(std::max<std::int64_t>(0, t0 - c->popped_enq[i]));
    }
    c->popped = 0;
  }
  Status st = call_node(*c->node, c->ctx, false);
  const std::int64_t t1 = timed ? now() : 0;
  record(c, t0, t1, t);
  for (auto& p : c->set) p.reset();
  if (!st.is_ok()) handle_error(c, std::move(st), t, "process");
  if (!c->finished && !c->gn.spec->traits.holds_back) {
    for (auto& o : c->outs) o.bound = std::max(o.bound, t + 1);
  }
  // A sink's latency: in live and paced runs on every call (it is what they are judged by); in replay, where it is
  // only queueing, on its timed calls (sample_every: a cheap sink's clock read would cost as much as the call).
  if ((timed || live_) && opt_.stats && c->outs.empty() && entry != 0) {
    c->stats.latency_ns.record(monotonic_now_ns() - entry);
  }
  // Replay favours throughput: consumers hear of a node's output once per few input sets (fewer hand-offs);
  // live and paced favour latency: at once.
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
    ContextAccess::begin(c->ctx, ts::kUnset, nullptr, 0);
    const std::int64_t t0 = collect() ? now() : 0;
    Status st = call_node(*c->node, c->ctx, true);
    const std::int64_t t1 = collect() ? now() : 0;
    record(c, t0, t1, ts::kUnset, false);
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

void Runtime::node_finished() {
  if (finished_count_.fetch_add(1, std::memory_order_acq_rel) + 1 == static_cast<int>(nodes_.size())) {
    std::lock_guard lk(done_mu_);
    t_done_ = now();
    done_cv_.notify_all();
  }
}

void Runtime::worker_loop(int i) {
  enter_thread(fmt::format("worker {}", i));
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

void Runtime::enter_thread(std::string name) {
  tls_trace = tracing_ ? traces_.add(std::move(name), opt_.trace_events_per_thread) : nullptr;
}

}  // namespace moodflow::detail
