// A synchronous harness that drives one node, as GStreamer's GstHarness does: push packets into its
// inputs, run it, pull what it emitted. No threads, no queues; input sets form by the same rule as in
// the runtime (engine/input_sync.hpp). For tests.
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "moodflow/graph.hpp"
#include "moodflow/node.hpp"

namespace moodflow::testing {

class NodeHarness {
 public:
  // A node of registered `type` with parameters given as TOML `key = value` lines, validated exactly as
  // a graph file's; errors come back as the diagnostics' text. Every input counts as connected unless
  // named in `unconnected`.
  static Result<std::unique_ptr<NodeHarness>> create(std::string_view type, std::string_view params = "",
                                                     RunMode mode = RunMode::kReplay,
                                                     std::vector<std::string> unconnected = {});
  ~NodeHarness();
  NodeHarness(const NodeHarness&) = delete;
  NodeHarness& operator=(const NodeHarness&) = delete;

  Status open();
  void push(std::string_view input, Packet p);
  template <class T>
  void push(std::string_view input, Timestamp t, T value) {
    push(input, Packet::make<T>(t, std::move(value)));
  }
  // Nothing more will arrive on `input` before `bound`.
  void advance(std::string_view input, Timestamp bound);
  void end(std::string_view input);
  // A source: one process() call. Others: every input set that is ready.
  Status run();
  // Ends every input, runs what is ready, then finish().
  Status finish();
  Status close();

  std::vector<Packet>& output(std::string_view name);
  Timestamp output_bound(std::string_view name) const;
  // Timestamps of the input sets processed so far.
  const std::vector<Timestamp>& processed() const noexcept;
  Node& node();

 private:
  struct Impl;
  explicit NodeHarness(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace moodflow::testing
