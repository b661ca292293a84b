// Source threads: one per source, calling process() until it ends, is stopped or fails. Paced sources (live media
// files, paced mode) wait until each packet is due on one clock shared by every source of the run. In replay a
// source waits while a queue downstream of it is full (lossless back-pressure), and grows the full queues when
// waiting could never end (the deadlock rule in wait_for_space).
#include <algorithm>

#include "context_access.hpp"
#include "moodflow/clock.hpp"
#include "scheduler.hpp"

namespace moodflow::detail {

std::pair<Timestamp, std::int64_t> Runtime::pace_epoch(Timestamp ts, std::int64_t wall_ns) {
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

void Runtime::pace(NodeRt* c, const Packet& p) {
  const std::int64_t now_ns = monotonic_now_ns();
  // One clock for the run: media time ts0 is due at wall time wall0 for every source (a video and an audio file
  // of one take stay together even when one of them was slower to open or decode its first packet).
  const auto [ts0, wall0] = pace_epoch(p.timestamp(), now_ns);
  const std::int64_t due = wall0 + (p.timestamp() - ts0) * 1000;
  // Sleep in slices so that a stop request is seen soon. Not the source's compute time.
  const std::int64_t s0 = ticks();
  for (std::int64_t t = now_ns; t < due && !stop_requested(); t = monotonic_now_ns()) {
    sleep_until_ns(std::min(due, t + kPaceSliceNs));
  }
  c->slept_ticks += ticks() - s0;
}

bool Runtime::wait_for_space(NodeRt* c) {
  // A source stops when a queue downstream of it is full and resumes when every such queue has drained
  // to half its capacity (consumers signal that crossing), so a throttled source wakes once per half
  // queue, not once per packet.
  auto above = [&](bool low) {
    for (const Stream* s : c->reachable) {
      const std::int64_t cap = s->capacity.load(std::memory_order_relaxed);
      if (s->depth() > (low ? cap / 2 : cap - 1)) return true;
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
      if (x->state.load(std::memory_order_acquire) != RunState::kIdle) return false;
    for (const NodeRt* r : c->related)
      if (!r->waiting.load(std::memory_order_acquire) && !r->done.load(std::memory_order_acquire)) return false;
    return true;
  };
  std::unique_lock lk(space_mu_);
  waiting_sources_.fetch_add(1, std::memory_order_acq_rel);
  c->waiting.store(true, std::memory_order_release);
  int stuck_seen = 0;
  while (full() && !stop_requested()) {
    space_cv_.wait_for(lk, kBackPressurePoll);
    stuck_seen = full() && stuck() ? stuck_seen + 1 : 0;
    if (stuck_seen >= 2) {
      for (Stream* s : c->reachable) {
        if (s->depth() > s->capacity.load() / 2) {  // the ones this source waits on: grow them, and count it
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
  enter_thread("source " + c->gn.id);
  while (!stop_requested()) {
    if (!live_ && !wait_for_space(c)) break;
    ContextAccess::begin(c->ctx, ts::kUnset, nullptr, 0);
    const bool timed = timed_call(c);
    c->slept_ticks = 0;
    const std::int64_t t0 = timed ? now() : 0;
    Status st = call_node(*c->node, c->ctx, false);
    const std::int64_t t1 = timed ? std::max(t0, now() - c->slept_ticks) : 0;  // pacing sleeps are not compute
    record(c, t0, t1, ts::kUnset);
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
  {
    std::lock_guard lk(space_mu_);
    space_cv_.notify_all();
  }
}

}  // namespace moodflow::detail
