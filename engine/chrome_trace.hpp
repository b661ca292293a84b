// --trace: one slice per node call, recorded into a buffer per thread (no locks, no allocation while the graph
// runs: a full buffer counts what it loses), written as Chrome trace JSON (Perfetto, chrome://tracing) after the
// run. Internal to engine/.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "moodflow/graph.hpp"

namespace moodflow::detail {

struct TraceEvent {
  std::int32_t node;   // negative: -(node + 1), the node's finish() call
  std::int64_t start;  // ticks
  std::int64_t duration;
  Timestamp ts;
};

struct TraceBuffer {
  std::string name;  // the thread's ("source video", "worker 0")
  std::vector<TraceEvent> events;
  std::uint64_t lost = 0;
  void add(const TraceEvent& e) noexcept {
    if (events.size() < events.capacity()) {
      events.push_back(e);
    } else {
      lost++;
    }
  }
};

class TraceBuffers {
 public:
  // A buffer for the calling thread, with room for `capacity` events. Thread-safe.
  TraceBuffer* add(std::string thread_name, std::size_t capacity);
  std::uint64_t lost() const;
  // The JSON: slices in µs from `t_start` (ticks), `unit_ns` ns per tick; names and categories from `g`.
  Status write(const std::string& path, const Graph& g, std::int64_t t_start, double unit_ns) const;

 private:
  mutable std::mutex mu_;
  std::vector<std::unique_ptr<TraceBuffer>> buffers_;
};

}  // namespace moodflow::detail
