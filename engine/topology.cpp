// Building a run from a validated graph: a NodeRt per node, a Stream (queue + bound) per edge, each node's publish
// batch, and for each source the queues and nodes downstream of it and the sources whose regions meet its own
// (what back-pressure, the in-flight limit and the deadlock rule look at).
#include <algorithm>

#include "context_access.hpp"
#include "scheduler.hpp"

namespace moodflow::detail {

void Runtime::build() {
  const std::size_t n = g_.nodes.size();
  for (std::size_t i = 0; i < n; ++i) {
    const GraphNode& gn = g_.nodes[i];
    auto c = std::make_unique<NodeRt>(*this, static_cast<int>(i), gn, g_.mode);
    ContextAccess::set_stop_flag(c->ctx, &stop_);
    c->streams.resize(gn.spec->inputs.size());
    c->sync.resize(gn.spec->inputs.size());
    c->set.resize(gn.spec->inputs.size());
    c->published.assign(gn.spec->outputs.size(), ts::kMin);
    c->targets.resize(gn.spec->outputs.size());
    c->stats.id = gn.id;
    c->stats.type = gn.spec->type;
    c->stats.is_source = gn.spec->is_source();
    c->stats.is_sink = gn.spec->outputs.empty();
    c->paced = gn.spec->is_source() && (g_.mode == RunMode::kPaced ||
                                        (g_.mode == RunMode::kLive && gn.spec->traits.clock == SourceClock::kMedia));
    nodes_.push_back(std::move(c));
  }
  for (const Edge& e : g_.edges) {
    NodeRt* to = nodes_[static_cast<std::size_t>(e.to_node)].get();
    auto s = std::make_unique<Stream>(e);
    s->consumer = to;
    s->input = e.to_input;
    nodes_[static_cast<std::size_t>(e.from_node)]->targets[static_cast<std::size_t>(e.from_output)].push_back(s.get());
    to->sync[static_cast<std::size_t>(e.to_input)].connected = true;
    to->streams[static_cast<std::size_t>(e.to_input)] = std::move(s);
  }
  for (auto& c : nodes_) {
    std::size_t consumers = 0;
    for (auto& t : c->targets) consumers += t.size();
    c->pending.reserve(consumers + 1);
    std::int64_t min_cap = kMaxPublishBatch * 4;
    for (auto& t : c->targets) {
      for (Stream* s : t) min_cap = std::min(min_cap, s->capacity.load());
    }
    c->publish_batch = static_cast<int>(std::clamp<std::int64_t>(min_cap / 4, 1, kMaxPublishBatch));
    c->held.reserve(consumers + 1);
    c->popped_enq.assign(c->sync.size() * 4 + 4, 0);
    if (!c->gn.spec->is_source()) continue;
    // Every queue downstream of the source (back-pressure and in-flight limits look at these).
    std::vector<NodeRt*> frontier{c.get()};
    std::vector<bool> seen(n, false);
    while (!frontier.empty()) {
      NodeRt* x = frontier.back();
      frontier.pop_back();
      for (auto& t : x->targets) {
        for (Stream* s : t) {
          c->reachable.push_back(s);
          if (!seen[static_cast<std::size_t>(s->consumer->index)]) {
            seen[static_cast<std::size_t>(s->consumer->index)] = true;
            frontier.push_back(s->consumer);
            c->region.push_back(s->consumer);
          }
        }
      }
    }
  }
  // Sources whose regions meet: a join in one can wait on the other (the back-pressure deadlock check).
  for (auto& a : nodes_) {
    if (!a->gn.spec->is_source()) continue;
    std::vector<bool> in_a(n, false);
    for (const NodeRt* x : a->region) in_a[static_cast<std::size_t>(x->index)] = true;
    for (auto& b : nodes_) {
      if (!b->gn.spec->is_source()) continue;
      bool meets = a.get() == b.get();
      for (const NodeRt* x : b->region) meets = meets || in_a[static_cast<std::size_t>(x->index)];
      if (meets) a->related.push_back(b.get());
    }
  }
}

}  // namespace moodflow::detail
