// The `moodflow` subcommands: run, validate, nodes, dot. SIGINT/SIGTERM during a run stop the sources,
// drain what is in flight and close every node (sinks flush) before exit; a second signal exits at once.
#include "commands.hpp"

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <fmt/format.h>
#include <unistd.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "common/binary_file.hpp"
#include "io/model/devices.hpp"
#include "moodflow/graph.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/runtime.hpp"

namespace moodflow::app {

std::atomic<bool> g_interrupt{false};
std::atomic<int> g_signal{0};

namespace {

void on_signal(int sig) {
  if (g_interrupt.exchange(true)) _exit(128 + sig);  // second signal: leave now
  g_signal.store(sig);
}

}  // namespace

void install_stop_handler(void (*handler)(int)) {
  struct sigaction sa {};
  sa.sa_handler = handler;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

void install_signal_handlers() {
  install_stop_handler(on_signal);
  // A file-size limit (ulimit -f) must be a write error that the sink reports, naming its file, with every other
  // output finalised — not SIGXFSZ killing the process. Likewise a closed pipe.
  std::signal(SIGXFSZ, SIG_IGN);
  std::signal(SIGPIPE, SIG_IGN);
}

std::optional<Graph> load(const std::string& path, const GraphOptions& opts) {
  std::string diagnostics;
  auto g = load(path, opts, diagnostics);
  std::fputs(diagnostics.c_str(), stderr);
  return g;
}

std::optional<Graph> load(const std::string& path, const GraphOptions& opts, std::string& diagnostics) {
  diagnostics.clear();
  std::vector<Override> ov;
  for (const auto* texts : {&opts.args, &opts.sets}) {
    for (const auto& t : *texts) {
      auto o = texts == &opts.args ? parse_arg(t) : parse_override(t);
      if (!o) {
        diagnostics += fmt::format("error: {}\n", o.status().message());
        return std::nullopt;
      }
      ov.push_back(*o);
    }
  }
  Diagnostics d;
  auto g = load_graph_file(path, ov, d);
  diagnostics += d.format();
  return g;
}

bool inputs_exist(std::string_view command, std::initializer_list<std::pair<std::string_view, std::string>> files) {
  for (const auto& [what, path] : files) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      std::fprintf(stderr, "moodflow %.*s: %.*s: %s: no such file\n", static_cast<int>(command.size()), command.data(),
                   static_cast<int>(what.size()), what.data(), path.c_str());
      return false;
    }
  }
  return true;
}

bool report_run(const RunReport& rep) {
  for (const auto& e : rep.errors) std::fprintf(stderr, "%s\n", e.format().c_str());
  return rep.errors.empty();
}

namespace {

// `moodflow run --report FILE`: the run as JSON, written through a temporary name. "frames": the packets emitted by
// the sources whose outputs are all video frames (null when no source is one).
void write_run_report(const std::string& path, const Graph& g, const RunReport& rep, int exit_code) {
  using nlohmann::json;
  json nodes = json::array();
  std::optional<long long> frames;
  for (const NodeStats& n : rep.stats.nodes) {
    nodes.push_back({{"id", n.id}, {"type", n.type}, {"calls", n.calls}, {"emitted", n.emitted}, {"dropped", n.dropped},
                     {"errors_dropped", n.errors_dropped}});
    if (!n.is_source) continue;
    const auto it = std::find_if(g.nodes.begin(), g.nodes.end(), [&](const GraphNode& gn) { return gn.id == n.id; });
    if (it == g.nodes.end() || it->spec->outputs.empty()) continue;
    const bool video = std::all_of(it->spec->outputs.begin(), it->spec->outputs.end(), [](const PortSpec& p) { return p.type == "VideoFrame"; });
    if (video) frames = frames.value_or(0) + static_cast<long long>(n.emitted);
  }
  json errors = json::array();
  for (const auto& e : rep.errors) errors.push_back(e.format());
  json j = {{"graph", g.path}, {"exit_code", exit_code}, {"interrupted", rep.interrupted},
            {"seconds", static_cast<double>(rep.stats.wall_ns) * 1e-9}, {"errors", errors}, {"nodes", nodes}};
  j["frames"] = frames ? json(*frames) : json();
  if (Status st = write_file_atomically(path, j.dump(2) + "\n", path + ": "); !st.is_ok()) {
    std::fprintf(stderr, "error: cannot write the run report: %s\n", st.message().c_str());
  }
}

}  // namespace

int cmd_run(const RunArgs& a) {
  auto g = load(a.graph, a.opts);
  if (!g) return 2;
  install_signal_handlers();
  // The trace is written after the run: find out now that it cannot be (before anything runs).
  if (!a.trace.empty()) {
    std::FILE* f = std::fopen(a.trace.c_str(), "w");
    if (f == nullptr) {
      std::fprintf(stderr, "%s: error: cannot write the trace file: %s\n", a.trace.c_str(), std::strerror(errno));
      return 2;
    }
    std::fclose(f);
  }
  RunOptions opt;
  opt.threads = a.threads;
  opt.interrupt = &g_interrupt;
  opt.trace_path = a.trace;
  // Measurement only: MOODFLOW_RUN_TO_COMPLETION=0 runs the scheduling without run-to-completion (docs/engine.md).
  if (const char* e = std::getenv("MOODFLOW_RUN_TO_COMPLETION"); e != nullptr && std::string_view(e) == "0") {
    opt.run_to_completion = false;
  }
  RunReport rep = run_graph(*g, opt);
  if (a.stats) std::fputs(rep.stats.table().c_str(), stderr);
  const bool ok = report_run(rep);
  if (!a.report.empty()) write_run_report(a.report, *g, rep, !ok ? 1 : rep.interrupted ? 128 + g_signal.load() : 0);
  const bool trace_failed = std::any_of(rep.errors.begin(), rep.errors.end(), [](const NodeError& e) { return e.phase == "trace"; });
  if (!a.trace.empty() && !trace_failed) std::fprintf(stderr, "trace written to %s\n", a.trace.c_str());
  if (!ok) return 1;
  if (rep.interrupted) {
    std::fprintf(stderr, "interrupted: sources stopped, in-flight packets drained, every node closed\n");
    return 128 + g_signal.load();
  }
  return 0;
}

int cmd_validate(const std::vector<std::string>& graphs, const GraphOptions& opts) {
  int bad = 0;
  for (const auto& path : graphs) {
    auto g = load(path, opts);
    if (g) {
      std::string args;
      for (const auto& a : g->args) args += fmt::format("{}{}={}", args.empty() ? "; args " : ", ", a.name, a.value);
      std::printf("%s: ok (%zu nodes, %zu connections, mode %s%s)\n", path.c_str(), g->nodes.size(), g->edges.size(),
                  std::string(to_string(g->mode)).c_str(), args.c_str());
    } else {
      ++bad;
    }
  }
  return bad ? 2 : 0;
}

// One Markdown table of every node type (the README's catalogue): type, kind, ports, what it does.
std::string nodes_markdown() {
  std::string out = "| type | kind | inputs | outputs | what it does |\n|---|---|---|---|---|\n";
  auto ports = [](const std::vector<PortSpec>& ps) {
    std::string t;
    for (const auto& p : ps) t += fmt::format("{}`{}`{}", t.empty() ? "" : ", ", p.name, p.optional ? " (opt.)" : "");
    return t.empty() ? std::string("—") : t;
  };
  for (const auto* s : Registry::instance().all()) {
    const std::string kind = s->is_source() ? "source" : s->outputs.empty() ? "sink" : "filter";
    std::string doc(s->doc);
    for (auto& ch : doc) {
      if (ch == '|') ch = '/';
    }
    out += fmt::format("| `{}` | {} | {} | {} | {} |\n", s->type, kind, ports(s->inputs), ports(s->outputs), doc);
  }
  return out;
}

int cmd_nodes(const std::string& type, bool markdown) {
  const auto& reg = Registry::instance();
  if (markdown) {
    std::fputs(nodes_markdown().c_str(), stdout);
    return 0;
  }
  if (type.empty()) {
    for (const auto* s : reg.all()) std::printf("%-20s %s\n", s->type.c_str(), std::string(s->doc).c_str());
    return 0;
  }
  const NodeSpec* s = reg.find(type);
  if (s == nullptr) {
    std::vector<std::string_view> names;
    for (const auto* x : reg.all()) names.push_back(x->type);
    const std::string dym = did_you_mean(type, names);
    std::fprintf(stderr, "error: unknown node type '%s'%s\n", type.c_str(),
                 dym.empty() ? "" : fmt::format(" (did you mean '{}'?)", dym).c_str());
    return 2;
  }
  std::string out = fmt::format("{}\n  {}\n\n  file:   {}\n", s->type, s->doc, s->file);
  std::string kind = s->is_source() ? (s->traits.clock == SourceClock::kDevice ? "source (device clock)"
                                                                               : "source (media clock; paced in live mode)")
                                    : (s->outputs.empty() ? "sink" : "filter");
  out += fmt::format("  kind:   {}{}\n", kind, s->traits.cheap ? ", cheap (runs inline on its producer's thread)" : "");
  if (!s->is_source()) out += fmt::format("  sync:   {} (default; `sync = ...` in a graph overrides)\n", to_string(s->traits.sync));
  out += "\nInputs:\n";
  if (s->inputs.empty()) out += "  (none)\n";
  for (const auto& p : s->inputs) {
    out += fmt::format("  {:<16} {:<16} {}{}\n", p.name, p.type, p.doc, p.optional ? " (optional)" : "");
  }
  out += "\nOutputs (what it emits):\n";
  if (s->outputs.empty()) out += "  (none)\n";
  for (const auto& p : s->outputs) {
    std::string t(p.type);
    if (!p.same_as.empty()) t = fmt::format("as '{}'", p.same_as);
    out += fmt::format("  {:<16} {:<16} {}\n", p.name, t, p.doc);
  }
  out += "\nParameters:\n";
  if (s->params.empty()) out += "  (none)\n";
  for (const auto& p : s->params) {
    out += fmt::format("  {:<16} {:<12} default {:<12} {:<22} {}\n", p.name, to_string(p.type), p.default_text(),
                       p.constraint().empty() ? "" : (p.type == ParamType::kChoice ? "one of " : "range ") + p.constraint(), p.doc);
  }
  out += "\nEvery node also takes: id, type, in = { input = \"node.output\" }, sync = \"exact|nearest|latest\",\n"
         "on_error = \"stop|drop\", inline = true|false.\n";
  std::fputs(out.c_str(), stdout);
  return 0;
}

int cmd_devices() {
  std::printf("Cameras (V4L2):\n%s\nAudio inputs (PortAudio):\n%s", io::list_cameras().c_str(),
              io::list_audio_inputs().c_str());
  return 0;
}

int cmd_dot(const std::string& graph, const GraphOptions& opts, const std::string& out) {
  auto g = load(graph, opts);
  if (!g) return 2;
  const std::string text = to_dot(*g);
  if (out.empty()) {
    std::fputs(text.c_str(), stdout);
    return 0;
  }
  std::FILE* f = std::fopen(out.c_str(), "w");
  if (f == nullptr || std::fputs(text.c_str(), f) < 0 || std::fclose(f) != 0) {
    std::fprintf(stderr, "error: cannot write %s\n", out.c_str());
    return 1;
  }
  return 0;
}

}  // namespace moodflow::app
