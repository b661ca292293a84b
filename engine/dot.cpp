// Graphviz output for `moodflow dot`.
#include <fmt/format.h>

#include "moodflow/graph.hpp"

namespace moodflow {

std::string to_dot(const Graph& g) {
  std::string s = "digraph moodflow {\n  rankdir=LR;\n  node [shape=record, fontname=\"Helvetica\"];\n";
  for (const auto& n : g.nodes) {
    std::string ins, outs;
    for (const auto& p : n.spec->inputs) ins += fmt::format("{}<i_{}> {}", ins.empty() ? "" : "|", p.name, p.name);
    for (const auto& p : n.spec->outputs) {
      outs += fmt::format("{}<o_{}> {}", outs.empty() ? "" : "|", p.name, p.name);
    }
    std::string label = fmt::format("{}\\n({})", n.id, n.spec->type);
    if (!ins.empty()) label = fmt::format("{{{}}}|{}", ins, label);
    if (!outs.empty()) label = fmt::format("{}|{{{}}}", label, outs);
    s += fmt::format("  \"{}\" [label=\"{{{}}}\"];\n", n.id, label);
  }
  for (const auto& e : g.edges) {
    const auto& a = g.nodes[static_cast<std::size_t>(e.from_node)];
    const auto& b = g.nodes[static_cast<std::size_t>(e.to_node)];
    std::string attrs = fmt::format("label=\"{}\"", a.output_types[static_cast<std::size_t>(e.from_output)]);
    if (e.policy != EdgePolicy::kBlock) attrs += fmt::format(", style=dashed, taillabel=\"{}\"", to_string(e.policy));
    s += fmt::format("  \"{}\":o_{} -> \"{}\":i_{} [{}];\n", a.id, a.spec->outputs[static_cast<std::size_t>(e.from_output)].name,
                     b.id, b.spec->inputs[static_cast<std::size_t>(e.to_input)].name, attrs);
  }
  s += "}\n";
  return s;
}

}  // namespace moodflow
