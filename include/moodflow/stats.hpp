// Statistics, always on and cheap: each node's compute time, queue wait, queue depth, drops and (at sinks)
// end-to-end latency go into fixed-size log-linear histograms written by the one thread that runs the node (no
// atomics, no allocation). The --stats table. (The Chrome trace is written by engine/chrome_trace.cpp.)
#pragma once

#include <array>
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

namespace moodflow {

// Log-linear histogram of non-negative int64 values (ns): 32 sub-buckets per power of two, so a reported
// quantile is within ~3% of the true value. 16 KiB, fixed; record() is a few instructions.
class Histogram {
 public:
  void record(std::int64_t v) noexcept;
  void merge(const Histogram& o) noexcept;
  std::uint64_t count() const noexcept { return count_; }
  std::int64_t max() const noexcept { return scaled(max_); }
  std::int64_t min() const noexcept { return count_ ? scaled(min_) : 0; }
  double mean() const noexcept {
    return count_ ? unit_ * static_cast<double>(sum_) / static_cast<double>(count_) : 0.0;
  }
  // q in [0, 1]; 0 when empty.
  std::int64_t quantile(double q) const noexcept;
  // Values were recorded in units of `unit` ns (e.g. CPU ticks); reported values are converted.
  void set_unit_ns(double unit) noexcept { unit_ = unit; }

 private:
  static constexpr int kSubBits = 5;
  static constexpr int kSub = 1 << kSubBits;
  static constexpr int kBuckets = (64 - kSubBits) * kSub + kSub;
  static int bucket_of(std::uint64_t v) noexcept;
  static std::int64_t bucket_mid(int b) noexcept;
  std::array<std::uint64_t, kBuckets> counts_{};
  std::uint64_t count_ = 0;
  std::int64_t sum_ = 0;
  std::int64_t max_ = 0;
  std::int64_t min_ = INT64_MAX;
  double unit_ = 1.0;
  std::int64_t scaled(std::int64_t v) const noexcept { return static_cast<std::int64_t>(static_cast<double>(v) * unit_ + 0.5); }
};

struct NodeStats {
  std::string id;
  std::string type;
  bool is_source = false;
  bool is_sink = false;
  std::uint64_t calls = 0;           // process() calls
  std::uint64_t emitted = 0;         // packets emitted
  std::uint64_t dropped = 0;         // packets dropped on this node's input queues (live/paced policies)
  std::uint64_t source_drops = 0;    // packets a source dropped at its in-flight limit
  std::uint64_t errors_dropped = 0;  // input sets dropped by on_error = "drop"
  std::int64_t max_queue_depth = 0;
  Histogram compute_ns;     // process() duration
  Histogram wait_ns;        // time from a packet entering this node's queue to its process() starting
  Histogram latency_ns;     // sinks: now - the input set's entry time (end-to-end latency)
};

struct RunStats {
  std::vector<NodeStats> nodes;
  std::int64_t wall_ns = 0;    // open to close
  std::int64_t active_ns = 0;  // sources started to every node finished
  std::uint64_t capacity_grows = 0;  // replay: edges grown to resolve a back-pressure deadlock
  std::uint64_t trace_events_lost = 0;
  // A fixed-width table, one row per node.
  std::string table() const;
};

// A node's figures as a running graph shows them (web_monitor): what the --stats table prints, taken while it runs.
struct NodeFigures {
  std::uint64_t calls = 0, emitted = 0;
  std::uint64_t dropped = 0;         // on its input queues + at its in-flight limit (a source)
  std::uint64_t errors_dropped = 0;  // input sets dropped by on_error = "drop"
  std::int64_t max_queue_depth = 0;
  std::int64_t compute_p50_ns = 0, compute_p99_ns = 0;
  std::int64_t wait_p50_ns = 0, wait_p99_ns = 0;
  std::int64_t latency_p50_ns = 0, latency_p99_ns = 0;  // sinks
};

// The statistics of a running graph, for a node that shows them while it runs. A node asks for them at open
// (OpenContext::live_stats()); the runtime then refreshes them about twice a second. Each node's figures are taken
// by the thread that runs the node, after one of its calls (the histograms are never read while written), so a node
// that has not run since keeps its last figures. A run in which no node asked costs one relaxed load per call.
class LiveStats {
 public:
  struct Row {
    std::string id, type;
    bool is_source = false, is_sink = false;
    NodeFigures figures;
  };
  // Every node, in the graph's order; and how many node figures have been taken so far (it grows with each refresh).
  std::vector<Row> rows() const {
    std::lock_guard lk(mu_);
    return rows_;
  }
  std::uint64_t version() const {
    std::lock_guard lk(mu_);
    return version_;
  }

  // The runtime's side.
  void init(std::vector<Row> rows) {
    std::lock_guard lk(mu_);
    rows_ = std::move(rows);
  }
  void set(std::size_t i, const NodeFigures& f) noexcept {
    std::lock_guard lk(mu_);
    if (i < rows_.size()) rows_[i].figures = f;
    version_++;
  }

 private:
  mutable std::mutex mu_;
  std::vector<Row> rows_;
  std::uint64_t version_ = 0;
};

}  // namespace moodflow
