// The synchronous node harness (see include/moodflow/testing/harness.hpp).
#include "moodflow/testing/harness.hpp"

#include <fmt/format.h>

#include "context_access.hpp"
#include "input_sync.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace detail {
std::optional<std::vector<ParamValue>> validate_params_text(const NodeSpec& spec, std::string_view text,
                                                           const std::string& name, Diagnostics& diags);
}

namespace testing {

struct NodeHarness::Impl final : EmitSink {
  Impl(const NodeSpec& s, RunMode m) : spec(s), mode(m), outs(s.outputs.size()), ctx(s, outs, *this, m, "node") {}
  void deliver(int output, Packet&& p) noexcept override {
    if (p.entry_ns() == 0) p.stamp(1, p.seq());
    emitted[static_cast<std::size_t>(output)].push_back(std::move(p));
  }
  int in(std::string_view name) const {
    const int i = spec.find_input(name);
    if (i < 0) throw std::invalid_argument(fmt::format("node type '{}' has no input '{}'", spec.type, name));
    return i;
  }
  const NodeSpec& spec;
  RunMode mode;
  std::vector<ParamValue> params;
  std::unique_ptr<Node> node;
  std::vector<detail::SyncInput> sync;
  std::vector<Packet> set;
  std::vector<OutputState> outs;
  std::vector<std::vector<Packet>> emitted;
  std::vector<Timestamp> processed;
  ProcessContext ctx;
  bool finished = false;
};

NodeHarness::NodeHarness(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
NodeHarness::~NodeHarness() = default;

Result<std::unique_ptr<NodeHarness>> NodeHarness::create(std::string_view type, std::string_view params, RunMode mode,
                                                         std::vector<std::string> unconnected) {
  const NodeSpec* spec = Registry::instance().find(type);
  if (spec == nullptr) return not_found(fmt::format("no node type '{}'", type));
  Diagnostics d;
  auto values = detail::validate_params_text(*spec, params, fmt::format("<{} params>", type), d);
  if (!values) return invalid_argument(d.format());
  auto impl = std::make_unique<Impl>(*spec, mode);
  impl->params = std::move(*values);
  impl->sync.resize(spec->inputs.size());
  impl->set.resize(spec->inputs.size());
  impl->emitted.resize(spec->outputs.size());
  for (std::size_t i = 0; i < spec->inputs.size(); ++i) {
    impl->sync[i].connected =
        std::find(unconnected.begin(), unconnected.end(), spec->inputs[i].name) == unconnected.end();
  }
  impl->node = spec->make();
  return std::unique_ptr<NodeHarness>(new NodeHarness(std::move(impl)));
}

// Each call goes through the runtime's own rule (engine/context_access.hpp): exceptions become the node's error,
// an error its context recorded stands behind the call's status.
Status NodeHarness::open() {
  OpenContext oc(impl_->spec, impl_->params, "node", impl_->mode, ".");
  std::vector<bool> conn;
  for (const auto& s : impl_->sync) conn.push_back(s.connected);
  // Every output is captured by the harness, so every output counts as connected.
  detail::ContextAccess::set_connected(oc, std::move(conn), std::vector<bool>(impl_->spec.outputs.size(), true));
  return detail::guarded([&] { return impl_->node->open(oc); });
}

void NodeHarness::push(std::string_view input, Packet p) {
  if (p.entry_ns() == 0) p.stamp(1, p.seq());
  impl_->sync[static_cast<std::size_t>(impl_->in(input))].push({std::move(p), 0});
}

void NodeHarness::advance(std::string_view input, Timestamp bound) {
  auto& s = impl_->sync[static_cast<std::size_t>(impl_->in(input))];
  s.bound = std::max(s.bound, bound);
}

void NodeHarness::end(std::string_view input) { advance(input, ts::kDone); }

Status NodeHarness::run() {
  Impl& m = *impl_;
  if (m.finished) return Status::ok();
  if (m.spec.is_source()) {
    detail::ContextAccess::begin(m.ctx, ts::kUnset, nullptr, 0);
    return detail::call_node(*m.node, m.ctx, false);
  }
  Timestamp t = ts::kUnset;
  std::int64_t entry = 0;
  while (detail::next_input_set(m.sync, m.spec.traits.sync, m.mode != RunMode::kReplay, m.set.data(), t, entry,
                                [](int, const detail::QEntry&) {})) {
    detail::ContextAccess::begin(m.ctx, t, m.set.data(), entry);
    Status st = detail::call_node(*m.node, m.ctx, false);
    for (auto& p : m.set) p = Packet{};
    m.processed.push_back(t);
    if (!m.spec.traits.holds_back) {
      for (auto& o : m.outs) o.bound = std::max(o.bound, t + 1);
    }
    if (!st.is_ok()) return st;
  }
  return Status::ok();
}

Status NodeHarness::finish() {
  Impl& m = *impl_;
  for (auto& s : m.sync) s.bound = ts::kDone;
  Status st = run();
  if (!st.is_ok()) return st;
  if (m.finished) return Status::ok();
  m.finished = true;
  detail::ContextAccess::begin(m.ctx, ts::kUnset, nullptr, 0);
  st = detail::call_node(*m.node, m.ctx, true);
  for (auto& o : m.outs) o.bound = ts::kDone;
  return st;
}

Status NodeHarness::close() {
  return detail::guarded([&] { return impl_->node->close(); });
}

std::vector<Packet>& NodeHarness::output(std::string_view name) {
  const int i = impl_->spec.find_output(name);
  if (i < 0) throw std::invalid_argument(fmt::format("node type '{}' has no output '{}'", impl_->spec.type, name));
  return impl_->emitted[static_cast<std::size_t>(i)];
}

Timestamp NodeHarness::output_bound(std::string_view name) const {
  const int i = impl_->spec.find_output(name);
  return i < 0 ? ts::kUnset : impl_->outs[static_cast<std::size_t>(i)].bound;
}

const std::vector<Timestamp>& NodeHarness::processed() const noexcept { return impl_->processed; }
Node& NodeHarness::node() { return *impl_->node; }

}  // namespace testing
}  // namespace moodflow
