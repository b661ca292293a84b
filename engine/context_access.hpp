// The engine's side of the node contexts, shared by the runtime and the test harness: the context methods a
// node must not call (begin an input set, collect the error a call recorded), and the one rule for calling a
// node: an exception escaping it becomes its error, and an error its context recorded (an emit on a bad port, a
// timestamp that goes back) stands behind the call's own status. Internal to engine/.
#pragma once

#include <fmt/format.h>
#include <atomic>
#include <exception>
#include <utility>
#include <vector>

#include "moodflow/node.hpp"

namespace moodflow::detail {

struct ContextAccess {
  static void begin(ProcessContext& c, Timestamp t, Packet* inputs, std::int64_t entry_ns) noexcept {
    c.begin(t, inputs, entry_ns);
  }
  static void set_stop_flag(ProcessContext& c, std::atomic<bool>* stop) noexcept { c.stop_ = stop; }
  static bool has_error(const ProcessContext& c) noexcept { return !c.error_.is_ok(); }
  static Status take_error(ProcessContext& c) noexcept { return std::exchange(c.error_, Status::ok()); }
  static void set_connected(OpenContext& c, std::vector<bool> inputs, std::vector<bool> outputs) {
    c.connected_ = std::move(inputs);
    c.out_connected_ = std::move(outputs);
  }
  static void set_live_stats(OpenContext& c, std::shared_ptr<LiveStats> live) { c.live_ = std::move(live); }
  static bool live_stats_wanted(const OpenContext& c) noexcept { return c.live_wanted_; }
};

// Runs `f` (a node method returning Status) with exceptions turned into the node's error.
template <class F>
[[gnu::always_inline]] inline Status guarded(F&& f) noexcept {
  try {
    return f();
  } catch (const std::exception& e) {
    return internal_error(fmt::format("exception: {}", e.what()));
  } catch (...) {
    return internal_error("unknown exception");
  }
}

// One process() or finish() call (after Node::restart() when the input set starts a new pass): the call's own
// status, else the error its context recorded. (The recorded error is looked at only when there is one: this runs
// once per input set.)
inline Status call_node(Node& node, ProcessContext& ctx, bool finish_call) noexcept {
  Status st = guarded([&] {
    if (finish_call) return node.finish(ctx);
    if (ctx.restart()) [[unlikely]] node.restart();
    return node.process(ctx);
  });
  if (ContextAccess::has_error(ctx)) [[unlikely]] {
    Status recorded = ContextAccess::take_error(ctx);
    if (st.is_ok()) st = std::move(recorded);
  }
  return st;  // one named result: returned in place
}

}  // namespace moodflow::detail
