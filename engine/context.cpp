// The node contexts' engine-side parts: emitting a packet (timestamp order checked, the packet stamped and handed
// to the runtime's edges or the harness), ports missing from a node's spec, node messages, and the text of a
// node's error.
#include <fmt/format.h>
#include <cstdio>
#include <stdexcept>

#include "moodflow/node.hpp"
#include "moodflow/runtime.hpp"

namespace moodflow {

void ProcessContext::emit_packet(int output, Packet&& p) noexcept {
  if (output < 0 || static_cast<std::size_t>(output) >= outs_.size()) return;  // output_of() has said why
  OutputState& o = outs_[static_cast<std::size_t>(output)];
  const Timestamp t = p.timestamp();
  if (t == ts::kUnset || t < o.bound || t > ts::kMax) {
    if (error_.is_ok()) {
      error_ = internal_error(
          fmt::format("output '{}': packet timestamp {} is not after the stream's previous one (bound {}); timestamps "
                      "must increase on every stream",
                      spec_.outputs[static_cast<std::size_t>(output)].name,
                      t == ts::kUnset ? std::string("unset") : std::to_string(t), o.bound));
    }
    return;
  }
  o.bound = t + 1;
  p.stamp(entry_ns_ != 0 ? entry_ns_ : p.entry_ns(), o.seq++, restart_);
  emitted_++;
  sink_.deliver(output, std::move(p));
}

namespace {
std::string undeclared_text(std::string_view what, std::string_view name, std::string_view type) {
  return fmt::format("{} '{}' is used by node type '{}' but not listed in its MOODFLOW_NODE_SPEC", what, name, type);
}
}  // namespace

void ProcessContext::set_undeclared(std::string_view what, std::string_view name) const noexcept {
  if (error_.is_ok()) error_ = internal_error(undeclared_text(what, name, spec_.type));
}

void undeclared(std::string_view what, std::string_view name, std::string_view type) {
  throw std::logic_error(undeclared_text(what, name, type));
}

NodeLog::NodeLog(std::string_view id, std::string_view type) : prefix_(fmt::format("node '{}' ({})", id, type)) {}

void NodeLog::info(std::string_view message) const {
  const std::string line = fmt::format("{}: {}\n", prefix_, message);
  std::fwrite(line.data(), 1, line.size(), stderr);
}

void NodeLog::warn(std::string_view message) const {
  const std::string line = fmt::format("warning: {}: {}\n", prefix_, message);
  std::fwrite(line.data(), 1, line.size(), stderr);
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

}  // namespace moodflow
