// Node: the unit of work. A node declares its ports and parameters as data (MOODFLOW_NODE_SPEC), opens
// its resources in open() (may allocate, may fail), handles one timestamp-synchronised input set per
// process() call (never re-entered; should not allocate in steady state), may emit last packets in
// finish() when every input has ended, and flushes and releases in close() (called once, also after an
// error). Errors are Status values; an exception escaping a node is caught by the engine and reported
// as the node's error.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "moodflow/packet.hpp"
#include "moodflow/params.hpp"
#include "moodflow/ports.hpp"
#include "moodflow/status.hpp"

namespace moodflow {

class Node;
namespace detail {
struct ContextAccess;  // the engine's and the harness's way into the contexts (engine/context_access.hpp)
}

enum class RunMode { kReplay, kLive, kPaced };
std::string_view to_string(RunMode m) noexcept;

// How a node with several inputs forms its input set at timestamp t (t is always the primary input's
// packet, the first connected input, for kNearest and kLatest).
//  kExact   : the packets of every input stamped exactly t (absent where a stream has none at t); waits
//             until each input's timestamp bound has passed t.
//  kNearest : primary at t, each other input's packet nearest in time to t (waits until that is settled).
//  kLatest  : primary at t, each other input's most recent packet at or before t. Replay: settled (waits
//             for the bound to pass t, so it is deterministic); live: whatever has arrived, never waits.
enum class SyncPolicy { kExact, kNearest, kLatest };
std::string_view to_string(SyncPolicy p) noexcept;

// Where a source's timestamps come from. Media sources (files, generators) are paced by the engine in
// live and paced modes; device sources (cameras, microphones) are paced by their hardware.
enum class SourceClock { kMedia, kDevice };

struct NodeTraits {
  bool cheap = false;  // may run inline on its producer's thread (a hop of a few ns, no queue)
  SourceClock clock = SourceClock::kMedia;
  SyncPolicy sync = SyncPolicy::kExact;  // default input policy (a graph file may override it)
  // false: outputs are stamped at their input set's timestamp, so after each input set at t the engine
  // advances every output's bound to t + 1. true: the node emits behind its inputs (a decoder with a
  // lag) and advances its outputs' bounds itself with ProcessContext::advance().
  bool holds_back = false;
};

struct PortSpec {
  std::string_view name;
  std::string_view type;  // PacketTypeTraits<T>::kName, "any" for AnyPacket
  std::string_view doc;
  std::string_view same_as;  // Out<AnyPacket>: forwards the type of this input
  bool optional = false;
  const void* key = nullptr;  // address of the static In/Out object
};

struct ParamSpec {
  std::string_view name;
  ParamType type = ParamType::kString;
  ParamValue def;
  bool required = false;
  Range range{};
  bool has_range = false;
  std::string choices;  // kChoice: "a|b|c"
  std::string_view doc;
  const void* key = nullptr;
  // "1 .. 10000", "sleep|spin", "" when unconstrained
  std::string constraint() const;
  // The default as a graph file would write it ("64", "\"sleep\"", "required").
  std::string default_text() const;
};

struct NodeSpec {
  std::string type;
  std::string_view doc;
  std::string file;  // the node's source file from nodes/ on ("nodes/io/video_file.cpp"); tests' files as compiled
  std::vector<PortSpec> inputs;
  std::vector<PortSpec> outputs;
  std::vector<ParamSpec> params;
  NodeTraits traits;
  std::function<std::unique_ptr<Node>()> make;

  bool is_source() const noexcept { return inputs.empty(); }
  // By the address of the static In/Out/Param object (what the contexts use); -1 when absent.
  // (Inline: every emit and input read looks its port up; a node has a few ports.)
  int input_index(const void* key) const noexcept { return port_index(inputs, key); }
  int output_index(const void* key) const noexcept { return port_index(outputs, key); }
  int param_index(const void* key) const noexcept;
  int find_input(std::string_view name) const noexcept;   // by name; -1 when absent
  int find_output(std::string_view name) const noexcept;
  int find_param(std::string_view name) const noexcept;

 private:
  static int port_index(const std::vector<PortSpec>& v, const void* key) noexcept {
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (v[i].key == key) return static_cast<int>(i);
    }
    return -1;
  }
};

class SpecBuilder {
 public:
  explicit SpecBuilder(NodeSpec& s) : s_(s) {}
  template <class T>
  void add(const In<T>& p) {
    s_.inputs.push_back({p.name, PacketTypeTraits<T>::kName, p.doc, {}, p.optional(), &p});
  }
  template <class T>
  void add(const Out<T>& p) {
    s_.outputs.push_back({p.name, PacketTypeTraits<T>::kName, p.doc, p.same_as, false, &p});
  }
  template <class T>
  void add(const Param<T>& p) {
    ParamSpec ps;
    ps.name = p.name;
    ps.type = Param<T>::Traits::kType;
    if (!p.required) ps.def = to_value<T>(p.def);
    ps.required = p.required;
    ps.range = p.range;
    ps.has_range = p.has_range;
    ps.doc = p.doc;
    ps.key = &p;
    s_.params.push_back(std::move(ps));
  }
  template <class E, std::size_t N>
  void add(const ChoiceParam<E, N>& p) {
    ParamSpec ps;
    ps.name = p.name;
    ps.type = ParamType::kChoice;
    ps.def = std::string(p.word(p.def));
    for (const auto& o : p.options) ps.choices += (ps.choices.empty() ? "" : "|") + std::string(o.name);
    ps.doc = p.doc;
    ps.key = &p;
    s_.params.push_back(std::move(ps));
  }
  template <class... A>
  void add_all(const A&... a) {
    (add(a), ...);
  }

 private:
  template <class T, class D>
  static ParamValue to_value(const D& d) {
    if constexpr (std::is_same_v<D, std::monostate>) {
      return typename Param<T>::Value{};
    } else if constexpr (std::is_same_v<D, std::string_view>) {
      return std::string(d);
    } else {
      return d;
    }
  }
  NodeSpec& s_;
};

// Declares the node's ports and parameters, in the order `moodflow nodes TYPE` lists them.
#define MOODFLOW_NODE_SPEC(...) \
  static void describe(::moodflow::SpecBuilder& b) { b.add_all(__VA_ARGS__); }

// A node's messages on stderr, prefixed like its errors: "node 'ID' (TYPE): ..." and "warning: node 'ID' (TYPE):
// ...". Copyable (keep one from open() for messages in close()); each message is one write, so lines from
// several threads do not interleave.
class NodeLog {
 public:
  NodeLog() = default;
  NodeLog(std::string_view id, std::string_view type);
  void info(std::string_view message) const;
  void warn(std::string_view message) const;
  const std::string& prefix() const noexcept { return prefix_; }  // "node 'ID' (TYPE)"

 private:
  std::string prefix_ = "node";
};

// A port or parameter used by a node but not listed in its MOODFLOW_NODE_SPEC (a programming error: the
// registry test finds these in the sources; at run time it is the node's error, naming the port).
[[noreturn]] void undeclared(std::string_view what, std::string_view name, std::string_view type);

// What a node sees in open(): its validated parameters and where it sits in the graph.
class LiveStats;  // stats.hpp

class OpenContext {
 public:
  OpenContext(const NodeSpec& spec, const std::vector<ParamValue>& values, std::string node_id, RunMode mode,
              std::string graph_dir)
      : spec_(spec), values_(values), id_(std::move(node_id)), mode_(mode), graph_dir_(std::move(graph_dir)) {}

  template <class T>
  const typename Param<T>::Value& param(const Param<T>& p) const {
    return std::get<typename Param<T>::Value>(values_[index_of(&p, p.name)]);
  }
  template <class E, std::size_t N>
  E param(const ChoiceParam<E, N>& p) const {
    return p.value(std::get<std::string>(values_[index_of(&p, p.name)]), p.def);
  }
  const std::string& node_id() const noexcept { return id_; }
  NodeLog log() const { return NodeLog(id_, spec_.type); }
  RunMode mode() const noexcept { return mode_; }
  // The directory of the graph file (relative paths in parameters resolve against the working directory).
  const std::string& graph_dir() const noexcept { return graph_dir_; }
  // Is this input connected in the graph? (Optional inputs may be left unconnected.)
  template <class T>
  bool connected(const In<T>& p) const noexcept {
    const int i = spec_.input_index(&p);
    return i >= 0 && static_cast<std::size_t>(i) < connected_.size() && connected_[static_cast<std::size_t>(i)];
  }
  // Does anything consume this output? (A node may skip work for an output nobody reads.)
  template <class T>
  bool connected(const Out<T>& p) const noexcept {
    const int i = spec_.output_index(&p);
    return i >= 0 && static_cast<std::size_t>(i) < out_connected_.size() && out_connected_[static_cast<std::size_t>(i)];
  }
  // The run's statistics while it runs (stats.hpp's LiveStats), refreshed from now on; nullptr outside a run (the
  // test harness) or with statistics off.
  std::shared_ptr<const LiveStats> live_stats() const {
    if (live_ == nullptr) return nullptr;
    live_wanted_ = true;
    return live_;
  }

 private:
  friend struct detail::ContextAccess;
  std::size_t index_of(const void* key, std::string_view name) const {
    const int i = spec_.param_index(key);
    if (i < 0) undeclared("parameter", name, spec_.type);
    return static_cast<std::size_t>(i);
  }
  const NodeSpec& spec_;
  const std::vector<ParamValue>& values_;
  std::string id_;
  RunMode mode_;
  std::string graph_dir_;
  std::vector<bool> connected_;
  std::vector<bool> out_connected_;
  std::shared_ptr<LiveStats> live_;
  mutable bool live_wanted_ = false;
};

// Where emitted packets go: the runtime's edges, or a test harness's buffers.
class EmitSink {
 public:
  virtual ~EmitSink() = default;
  virtual void deliver(int output, Packet&& p) noexcept = 0;
};

struct OutputState {
  Timestamp bound = ts::kMin;  // the next packet on this output must have timestamp >= bound
  std::uint64_t seq = 0;
};

// What a node sees in process() and finish(): one input set and its outputs. Used by one thread at a
// time; emit() allocates nothing beyond what the payload itself needs.
class ProcessContext {
 public:
  ProcessContext(const NodeSpec& spec, std::vector<OutputState>& outs, EmitSink& sink, RunMode mode,
                 std::string_view node_id = "node")
      : spec_(spec), outs_(outs), sink_(sink), mode_(mode), log_(node_id, spec.type) {}

  // The input set's timestamp (ts::kUnset in a source's process()).
  Timestamp timestamp() const noexcept { return ts_; }
  // This input set starts a new pass over the media (a packet in it has Packet::restart()): Node::restart() has
  // just been called, and what this call emits carries the bit on.
  bool restart() const noexcept { return restart_; }
  // Whether what this call emits starts a new pass: a source marks the first packet of each pass after the first (a
  // loop); a node that makes a timeline of its own (retime) clears it.
  void mark_restart(bool on = true) noexcept { restart_ = on; }
  RunMode mode() const noexcept { return mode_; }
  bool stop_requested() const noexcept { return stop_ != nullptr && stop_->load(std::memory_order_relaxed); }
  // Ends the run as an interrupt does, without an error: the sources stop, what is in flight drains, every node
  // finishes and closes (outputs flushed). For a user's quit, such as q in a window. (A test harness ignores it.)
  void request_stop() noexcept {
    if (stop_ != nullptr) stop_->store(true, std::memory_order_relaxed);
  }
  const NodeLog& log() const noexcept { return log_; }

  template <class T>
  const T* get(const In<T>& port) const noexcept {
    const Packet* p = packet(port);
    if (p == nullptr) return nullptr;
    if constexpr (std::is_same_v<T, AnyPacket>) {
      return nullptr;
    } else {
      return p->get_if<T>();
    }
  }
  // The packet on `port` in this input set, or nullptr where the input has none at this timestamp.
  template <class T>
  const Packet* packet(const In<T>& port) const noexcept {
    const int i = input_of(&port, port.name);
    if (i < 0 || inputs_ == nullptr || inputs_[i].empty()) return nullptr;
    return &inputs_[i];
  }
  const Packet* packet(int input) const noexcept {
    return (inputs_ == nullptr || input < 0 || inputs_[input].empty()) ? nullptr : &inputs_[input];
  }

  // Emits a value at the input set's timestamp (sources: pass one). Allocates the payload.
  template <class T>
  void emit(const Out<T>& port, T value) {
    emit_at(port, std::move(value), ts_);
  }
  template <class T>
  void emit_at(const Out<T>& port, T value, Timestamp t) {
    emit_packet(output_of(&port, port.name), Packet::make<T>(t, std::move(value)));
  }
  // Emits a pooled payload (no allocation in steady state).
  template <class T>
  void emit(const Out<T>& port, Writable<T>&& w) {
    emit_packet(output_of(&port, port.name), std::move(w).to_packet(ts_));
  }
  template <class T>
  void emit_at(const Out<T>& port, Writable<T>&& w, Timestamp t) {
    emit_packet(output_of(&port, port.name), std::move(w).to_packet(t));
  }
  // Moves the packet out of this input set (no reference-count traffic); empty where absent.
  template <class T>
  Packet take(const In<T>& port) noexcept {
    const int i = input_of(&port, port.name);
    if (i < 0 || inputs_ == nullptr) return {};
    return std::move(inputs_[i]);
  }
  // Emits an existing packet as it is (its own timestamp), e.g. one taken from the input set.
  template <class T>
  void forward(const Out<T>& port, Packet&& p) {
    emit_packet(output_of(&port, port.name), std::move(p));
  }
  // Forwards an existing packet (shares its payload) at the input set's timestamp.
  template <class T>
  void forward(const Out<T>& port, const Packet& p) {
    emit_packet(output_of(&port, port.name), p.at(ts_));
  }
  // Promises that nothing more will be emitted on `port` before `bound` (so joins downstream can settle).
  template <class T>
  void advance(const Out<T>& port, Timestamp bound) noexcept {
    const int i = output_of(&port, port.name);
    if (i < 0) return;
    auto& o = outs_[static_cast<std::size_t>(i)];
    if (bound > o.bound) o.bound = bound;
  }
  // The monotonic time (ns, clock.hpp) the input set entered the graph (its source's capture or emission time); 0
  // when unknown. A sink's end-to-end latency is monotonic_now_ns() - entry_ns().
  std::int64_t entry_ns() const noexcept { return entry_ns_; }
  // Sources: the monotonic time (ns) the next emitted packets entered the world (e.g. a driver's capture
  // timestamp); defaults to the time of emission.
  void set_entry_ns(std::int64_t ns) noexcept { entry_ns_ = ns; }

 private:
  friend struct detail::ContextAccess;
  void emit_packet(int output, Packet&& p) noexcept;
  // The index of a port, or -1 with the node's error set (a port missing from MOODFLOW_NODE_SPEC).
  int input_of(const void* key, std::string_view name) const noexcept {
    const int i = spec_.input_index(key);
    if (i < 0) [[unlikely]] set_undeclared("input", name);
    return i;
  }
  int output_of(const void* key, std::string_view name) const noexcept {
    const int i = spec_.output_index(key);
    if (i < 0) [[unlikely]] set_undeclared("output", name);
    return i;
  }
  void set_undeclared(std::string_view what, std::string_view name) const noexcept;
  void begin(Timestamp t, Packet* inputs, std::int64_t entry_ns) noexcept {
    ts_ = t;
    inputs_ = inputs;
    entry_ns_ = entry_ns;
    restart_ = false;
    if (inputs != nullptr) {
      for (std::size_t i = 0; i < spec_.inputs.size(); ++i) restart_ = restart_ || inputs[i].restart();
    }
  }
  const NodeSpec& spec_;
  std::vector<OutputState>& outs_;
  EmitSink& sink_;
  RunMode mode_;
  Timestamp ts_ = ts::kUnset;
  Packet* inputs_ = nullptr;
  std::int64_t entry_ns_ = 0;
  bool restart_ = false;
  std::atomic<bool>* stop_ = nullptr;
  mutable Status error_;
  std::size_t emitted_ = 0;
  NodeLog log_;
};

class Node {
 public:
  virtual ~Node() = default;
  virtual Status open(OpenContext& ctx) {
    (void)ctx;
    return Status::ok();
  }
  // Sources: produce the next packet(s) (may block briefly on a device, should check stop_requested());
  // return Status::end_of_stream() when there is no more. Others: handle the input set at ctx.timestamp().
  virtual Status process(ProcessContext& ctx) = 0;
  // A new pass over the media begins with the next input set (a looped file: a packet of it has
  // Packet::restart()): forget what carries from one input set to the next (tracking, warm starts, filters), so the
  // pass comes out as the first one did. Called just before that set's process(); what it emits carries the bit on
  // (the runtime sets it), so nodes downstream start again too. Default: nothing.
  virtual void restart() {}
  // Every input has ended: emit what is still held back (e.g. a decoder's lag). Default: nothing.
  virtual Status finish(ProcessContext& ctx) {
    (void)ctx;
    return Status::ok();
  }
  // Flush and release; called once for every opened node, also after errors and interrupts.
  virtual Status close() { return Status::ok(); }
};

}  // namespace moodflow
