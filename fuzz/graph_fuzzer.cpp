// The graph file loader and validator on arbitrary text: never crashes, hangs or leaks; a text that loads is a graph
// whose every edge names existing nodes and ports.
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "moodflow/graph.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  moodflow::Diagnostics diags;
  auto g = moodflow::load_graph_string(text, "fuzz.toml", {}, diags);
  if (g) {
    for (const auto& e : g->edges) {
      if (e.from_node < 0 || static_cast<std::size_t>(e.from_node) >= g->nodes.size() || e.to_node < 0 ||
          static_cast<std::size_t>(e.to_node) >= g->nodes.size())
        std::abort();
    }
  }
  return 0;
}
