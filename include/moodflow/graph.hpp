// Graph files: loading (TOML, with source positions), validation against the node registry, and
// command-line overrides. Validation is complete before any node opens: unknown node types and
// parameters (with a "did you mean"), wrong types, out-of-range values, missing required parameters,
// dangling or mistyped connections, duplicate ids and cycles are all reported at once, each as
// `path:line:col: error: ...`.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "moodflow/node.hpp"
#include "moodflow/params.hpp"

namespace moodflow {

struct SourcePos {
  std::string file;
  int line = 0;
  int col = 0;
};

struct Diagnostic {
  SourcePos pos;
  std::string message;
  bool is_error = true;
  // "path:line:col: error: message" (line/col omitted where unknown)
  std::string format() const;
};

class Diagnostics {
 public:
  void error(const SourcePos& pos, std::string message);
  void warning(const SourcePos& pos, std::string message);
  bool has_errors() const noexcept;
  const std::vector<Diagnostic>& all() const noexcept { return items_; }
  // Sorted by file, line, column; one per line.
  std::string format() const;

 private:
  std::vector<Diagnostic> items_;
};

// What the queue between two nodes does when its consumer falls behind (live and paced modes; replay
// is always lossless).
enum class EdgePolicy { kBlock, kDropOldest, kLatest };
std::string_view to_string(EdgePolicy p) noexcept;
enum class ErrorPolicy { kStop, kDrop };

struct Edge {
  int from_node = -1;
  int from_output = -1;
  int to_node = -1;
  int to_input = -1;
  EdgePolicy policy = EdgePolicy::kBlock;
  int capacity = 16;
  SourcePos pos;
};

struct GraphNode {
  std::string id;
  const NodeSpec* spec = nullptr;
  std::vector<ParamValue> params;  // aligned with spec->params, defaults filled in
  std::vector<int> input_edges;    // per input: index into Graph::edges, or -1 when unconnected
  std::vector<std::vector<int>> output_edges;  // per output: edges fed by it
  std::vector<std::string> output_types;       // resolved (same_as followed)
  SyncPolicy sync = SyncPolicy::kExact;
  ErrorPolicy on_error = ErrorPolicy::kStop;
  bool run_inline = false;
  SourcePos pos;
};

// A graph argument: declared in the file's [args] table (`name = "default"`, or
// `name = { default = "...", doc = "..." }`; without a default it must be given), used in parameter values as
// "${name}" ("$${" writes a literal "${"), given on the command line with `--arg name=value`.
struct GraphArg {
  std::string name;
  std::string value;  // the value in force (the default, or the --arg)
  std::string doc;
  bool given = false;  // set by --arg
  SourcePos pos;       // its declaration
};

// A validated graph, ready to run.
struct Graph {
  std::string path;  // the graph file ("<string>" when parsed from text)
  std::string description;
  RunMode mode = RunMode::kReplay;
  int threads = 2;
  int capacity = 16;   // default edge capacity
  int in_flight = 0;   // live/paced: max packets queued downstream of a source before it drops (0: off)
  std::vector<GraphNode> nodes;
  std::vector<Edge> edges;
  std::vector<int> topo_order;  // sources first
  std::vector<GraphArg> args;   // declared in [args], by name

  int find_node(std::string_view id) const noexcept;
};

// One `--set key=value` override: `node_id.param=value`, or a graph-level key (`mode=live`).
// The value is read as a TOML value when it parses as one (`3`, `2.5`, `true`, `[1, 2]`, `"x"`), as a
// bare string otherwise. Or one `--arg name=value`: a value for an argument the graph declares in [args].
struct Override {
  enum class Kind { kSet, kArg };
  std::string key;
  std::string value;
  Kind kind = Kind::kSet;
};
Result<Override> parse_override(std::string_view text);
Result<Override> parse_arg(std::string_view text);


// Parses and validates. Returns std::nullopt when there were errors (all of them in `diags`).
std::optional<Graph> load_graph_file(const std::string& path, const std::vector<Override>& overrides,
                                     Diagnostics& diags);
std::optional<Graph> load_graph_string(std::string_view text, const std::string& name,
                                       const std::vector<Override>& overrides, Diagnostics& diags);

// Graphviz dot text for a validated graph.
std::string to_dot(const Graph& g);

// Closest candidate by edit distance, or "" when nothing is close enough to suggest.
std::string did_you_mean(std::string_view word, const std::vector<std::string_view>& candidates);

}  // namespace moodflow
