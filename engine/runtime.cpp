// run_graph: build the run (topology.cpp), open every node in topological order, start the workers and one thread
// per source, wait until every node has finished (or an interrupt stops the sources), close every opened node
// (sinks flush), and report errors, statistics and the trace. The scheduler itself is in scheduler.cpp.
#include <filesystem>

#include "context_access.hpp"
#include "moodflow/clock.hpp"
#include "scheduler.hpp"

namespace moodflow {
namespace detail {

void Runtime::open_all() {
  const std::string dir = std::filesystem::path(g_.path).parent_path().string();
  auto live = opt_.stats ? std::make_shared<LiveStats>() : nullptr;
  for (int i : g_.topo_order) {
    NodeRt* c = nodes_[static_cast<std::size_t>(i)].get();
    Status st = guarded([&] {
      c->node = c->gn.spec->make();
      OpenContext oc(*c->gn.spec, c->gn.params, c->gn.id, g_.mode, dir);
      std::vector<bool> in_conn, out_conn;
      for (const auto& s : c->sync) in_conn.push_back(s.connected);
      for (const auto& t : c->targets) out_conn.push_back(!t.empty());
      ContextAccess::set_connected(oc, std::move(in_conn), std::move(out_conn));
      ContextAccess::set_live_stats(oc, live);
      Status s = c->node->open(oc);
      if (ContextAccess::live_stats_wanted(oc)) live_stats_ = live;
      return s;
    });
    c->opened = true;  // close() is called on every node whose open() was called
    if (!st.is_ok()) {
      record_error(c, st, ts::kUnset, "open");
      return;
    }
  }
  if (live_stats_) {
    std::vector<LiveStats::Row> rows;
    for (const auto& c : nodes_) rows.push_back({c->gn.id, c->gn.spec->type, c->gn.spec->is_source(), c->gn.spec->outputs.empty(), {}});
    live_stats_->init(std::move(rows));
  }
}

void Runtime::close_all() {
  for (int i : g_.topo_order) {
    NodeRt* c = nodes_[static_cast<std::size_t>(i)].get();
    if (!c->opened || !c->node) continue;
    Status st = guarded([&] { return c->node->close(); });
    if (!st.is_ok()) record_error(c, st, ts::kUnset, "close");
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
      std::int64_t figures_at = monotonic_now_ns();
      while (finished_count_.load() < static_cast<int>(nodes_.size())) {
        done_cv_.wait_for(lk, kInterruptPoll);
        if (live_stats_ && monotonic_now_ns() >= figures_at) {
          for (auto& c : nodes_) c->figures_due.store(true, std::memory_order_relaxed);
          figures_at = monotonic_now_ns() + kLiveStatsPeriodNs;
        }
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
  unit_ns_ =
      end_ticks > t_start_ ? static_cast<double>(rep.stats.wall_ns) / static_cast<double>(end_ticks - t_start_) : 1.0;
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
    rep.stats.trace_events_lost = traces_.lost();
    if (Status st = traces_.write(opt_.trace_path, g_, t_start_, unit_ns_); !st.is_ok()) {
      errors_.push_back({"", "", {opt_.trace_path, 0, 0}, ts::kUnset, st, "trace"});
    }
  }
  rep.errors = errors_;
  return rep;
}

}  // namespace detail

RunReport run_graph(const Graph& graph, const RunOptions& options) {
  detail::Runtime rt(graph, options);
  return rt.run();
}

}  // namespace moodflow
