// Running a validated graph. One call runs it to the end (every source ended, or stop/interrupt/error),
// then closes every node (sinks flush) and returns what happened: per-node errors with their graph line
// and timestamp, statistics, and the exit code the command line uses.
//  replay: virtual clock from packet timestamps, lossless back-pressure (sources wait when a queue
//          downstream of them is full), output identical for any thread count and any run.
//  live:   wall clock; media sources are paced by their timestamps, device sources by their hardware;
//          per-edge policy block | drop_oldest | latest with a capacity; optional in-flight limit at
//          sources; every drop counted.
//  paced:  live, with every source (devices too) paced by its timestamps: recordings at their real rate.
// Thread-safety: run_graph may be called from any thread; the interrupt flag may be set from a signal
// handler.
#pragma once

#include <atomic>
#include <string>
#include <vector>

#include "moodflow/graph.hpp"
#include "moodflow/stats.hpp"

namespace moodflow {

struct RunOptions {
  int threads = 0;                                 // worker threads; 0: the graph's `threads`
  const std::atomic<bool>* interrupt = nullptr;    // when it becomes true: stop the sources, drain, close
  std::string trace_path;                          // write a Chrome trace JSON here ("" = none)
  bool stats = true;                               // per-node histograms (cheap; off only to measure them)
  bool run_to_completion = true;                   // a worker runs a consumer it makes ready next, nested
                                                   // (off only to measure it)
  std::size_t trace_events_per_thread = 1u << 20;  // trace buffer size; events past it are counted as lost
};

struct NodeError {
  std::string node_id;
  std::string type;
  SourcePos pos;
  Timestamp timestamp = ts::kUnset;
  Status status;
  std::string phase;  // "open", "process", "finish", "close"
  // "graphs/x.toml:12:1: error: node 'track' (face_tracker) at t=1.234567 s: <message>"
  std::string format() const;
};

struct RunReport {
  bool interrupted = false;
  std::vector<NodeError> errors;
  RunStats stats;
  // 0 ok, 1 runtime error, 128 + signal number when interrupted (set by the caller), as documented.
  int exit_code() const noexcept { return errors.empty() ? 0 : 1; }
};

RunReport run_graph(const Graph& graph, const RunOptions& options = {});

}  // namespace moodflow
