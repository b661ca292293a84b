// The `moodflow` subcommands. Each returns the process exit code: 0 ok, 1 runtime error,
// 2 invalid graph or usage, 128 + signal when a run was interrupted (after draining and closing).
#pragma once

#include <string>
#include <vector>

namespace moodflow::app {

struct RunArgs {
  std::string graph;
  std::vector<std::string> sets;
  bool stats = false;
  std::string trace;
  int threads = 0;
};

int cmd_run(const RunArgs& a);
int cmd_validate(const std::vector<std::string>& graphs, const std::vector<std::string>& sets);
int cmd_nodes(const std::string& type);
int cmd_devices();
int cmd_dot(const std::string& graph, const std::vector<std::string>& sets, const std::string& out);

}  // namespace moodflow::app
