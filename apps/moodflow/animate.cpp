// `moodflow animate`: the paper's experiment (§6) as one command. A take of the performer is analysed (tracking,
// factoring, retargeting), retimed onto new speech of the same text (retime/model/retime.hpp), re-expressed (a fixed
// expression or a schedule), given head motion synthesised from the new speech, and written to a folder through the
// shipped graph graphs/animate.toml (`--graph` for a changed copy): animation.glb, head.bvh, animation.csv,
// preview.mp4, timing.csv (the time map) and summary.txt. Everything is written to DIR.partial-PID and renamed to DIR
// at the end, so a failed or interrupted run leaves no half-written DIR (an existing DIR is replaced only then; a
// second Ctrl-C, which exits at once, leaves DIR.partial-PID behind).
// Exit: 0 ok, 1 a failure while running, 2 bad arguments (a missing file, a bundle without a model a step needs).
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "commands.hpp"
#include "common/bundle_manifest.hpp"
#include "progress.hpp"
#include "retime/model/recordings.hpp"

namespace moodflow::app {
namespace {

namespace fs = std::filesystem;

int fail(int code, const std::string& message) {
  fmt::print(stderr, "moodflow animate: {}\n", message);
  return code;
}

// The shipped graph: beside the sources this binary was built from (or from the working directory).
std::string find_graph(const std::string& given) {
  if (!given.empty()) return given;
  for (const fs::path& p : {fs::path("graphs/animate.toml"), fs::path(MOODFLOW_GRAPHS_DIR) / "animate.toml"}) {
    std::error_code ec;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return "";
}

// What the graph's steps need from the bundle: the face model (tracking with y), the bilinear model (factoring),
// keyshapes and keymorphs (retargeting, blending), the head-motion database (head motion from speech). The nodes
// would each say so at open; this says it once, before anything runs.
std::string missing_models(const std::string& bundle) {
  auto m = load_bundle_manifest(bundle);
  if (!m) return m.status().message();
  std::vector<std::string> missing;
  for (const char* t : {"face", "bilinear", "keyshapes", "headmotion"}) {
    if (!m->contains(t)) missing.push_back(fmt::format("[{}]", t));
  }
  std::error_code ec;
  if (!fs::is_regular_file(fs::path(bundle) / "keymorphs.toml", ec)) missing.push_back("keymorphs.toml");
  if (missing.empty()) return "";
  return fmt::format("the performer bundle {} has no {} (train it with `moodflow train`, and `moodflow headmotion build` for [headmotion])",
                     bundle, fmt::join(missing, ", "));
}

// The frame rate the graph's retime node emits at (graphs/animate.toml: 30).
double retime_fps(const Graph& g) {
  for (const GraphNode& n : g.nodes) {
    if (n.spec->type != "retime") continue;
    if (const int i = n.spec->find_param("fps"); i >= 0) return std::get<double>(n.params[static_cast<std::size_t>(i)]);
  }
  return 30.0;
}

// The data rows of a growing CSV (lines less the header), counted from where the last call stopped.
class RowCounter {
 public:
  explicit RowCounter(fs::path p) : path_(std::move(p)) {}
  std::size_t rows() {
    std::ifstream f(path_, std::ios::binary);
    if (f) {
      f.seekg(static_cast<std::streamoff>(offset_));
      char buf[65536];
      while (f.read(buf, sizeof buf) || f.gcount() > 0) {
        const auto n = static_cast<std::size_t>(f.gcount());
        lines_ += static_cast<std::size_t>(std::count(buf, buf + n, '\n'));
        offset_ += n;
      }
    }
    return lines_ > 0 ? lines_ - 1 : 0;
  }

 private:
  fs::path path_;
  std::size_t offset_ = 0, lines_ = 0;
};

}  // namespace

int cmd_animate(const AnimateArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  install_signal_handlers();  // before DIR.partial exists: a Ctrl-C from here on drains and removes it
  const std::string take_audio = a.take_audio.empty() ? a.take : a.take_audio;
  if (!inputs_exist("animate", {{"the take", a.take}, {"the take's audio", take_audio}, {"the new speech", a.speech}})) return 2;
  if (a.rig != "arkit" && !inputs_exist("animate", {{"the rig", a.rig}})) return 2;
  if (std::string m = missing_models(a.performer); !m.empty()) return fail(2, m);
  const std::string graph = find_graph(a.graph);
  if (graph.empty()) return fail(2, "graphs/animate.toml not found (run from the source tree, or give --graph FILE)");
  fs::path out = fs::path(a.out).lexically_normal();
  if (!out.has_filename()) out = out.parent_path();  // "res/" is "res"
  const fs::path tmp = out.string() + fmt::format(".partial-{}", ::getpid());
  const fs::path map = tmp / "timing.csv";
  GraphOptions opts;
  for (const auto& [name, value] : {std::pair<const char*, std::string>{"performer", a.performer}, {"take", a.take}, {"take_audio", take_audio},
                                    {"speech", a.speech}, {"map", map.string()}, {"expression", a.expression}, {"schedule", a.schedule},
                                    {"rig", a.rig}, {"out", tmp.string()}}) {
    opts.args.push_back(std::string(name) + "=" + value);
  }
  auto g = load(graph, opts);
  if (!g) return 2;

  // 1. The time map (here rather than in the graph, so that the summary has the alignment and a different text is
  //    said before anything runs).
  auto al = retime::align_recordings(take_audio, a.speech, {.band = a.band});
  if (!al) return fail(1, al.status().message());
  fmt::print("aligned: {:.2f} s of take onto {:.2f} s of new speech, cost {:.3f}; {:.0f} ms mean from a linear stretch\n",
             al->map.source_end_s - al->map.source_start_s, al->map.new_duration_s(), al->cost, al->linear_deviation_ms);
  if (std::string w = retime::different_text_warning(al->cost); !w.empty()) {
    fmt::print(stderr, "moodflow animate: warning: {}; the timing will not follow it\n", w);
  }

  // 2. The graph, into DIR.partial-PID.
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) return fail(1, fmt::format("{}: cannot create: {}", tmp.string(), ec.message()));
  auto cleanup = [&] { fs::remove_all(tmp, ec); };
  if (Status s = retime::write_map_csv(al->map, map.string()); !s.is_ok()) return cleanup(), fail(1, s.message());
  RunOptions opt;
  opt.interrupt = &g_interrupt;
  const double fps = retime_fps(*g);
  RowCounter rows(tmp / "animation.csv");
  RunReport rep;
  {
    Progress bar("animating", static_cast<std::size_t>(al->map.frames_at(fps)));
    if (!bar.enabled()) {
      rep = run_graph(*g, opt);
    } else {  // the CSV's rows, one per frame, as the progress
      std::atomic<bool> done{false};
      std::thread runner([&] {
        rep = run_graph(*g, opt);
        done = true;
      });
      while (!done) {
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
        bar.update(rows.rows());
      }
      runner.join();
    }
  }
  if (!report_run(rep)) return cleanup(), fail(1, fmt::format("failed; nothing written to {}", out.string()));
  if (rep.interrupted) return cleanup(), fail(128 + g_signal.load(), fmt::format("interrupted; nothing written to {}", out.string()));

  // 3. The summary, then DIR in place.
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string expression = !a.expression.empty() ? a.expression : !a.schedule.empty() ? "schedule \"" + a.schedule + "\"" : "the take's own";
  const std::string summary = fmt::format(
      "frames         {} at {:g} fps ({:.2f} s, the new speech)\n"
      "take           {} ({:.2f} s)\n"
      "new speech     {}\n"
      "alignment cost {:.3f} (above {:.2f}: another text); {:.0f} ms mean from a linear stretch; the take's local rate {:.2f}..{:.2f}\n"
      "expression     {}\n"
      "rig            {}\n"
      "time taken     {:.1f} s ({:.1f}x real time)\n",
      rows.rows(), fps, al->map.new_duration_s(), a.take, al->map.source_end_s - al->map.source_start_s, a.speech, al->cost,
      retime::kDifferentTextCost, al->linear_deviation_ms, al->rate_p5, al->rate_p95, expression,
      a.rig == "arkit" ? "ARKit on the reference head" : a.rig, took, al->map.new_duration_s() / took);
  {
    std::ofstream f(tmp / "summary.txt");
    f << summary;
    f.close();
    if (!f) return cleanup(), fail(1, fmt::format("{}: cannot write the summary", (tmp / "summary.txt").string()));
  }
  const fs::path old = out.string() + fmt::format(".old-{}", ::getpid());
  if (fs::exists(out, ec)) fs::rename(out, old, ec);
  if (ec) return cleanup(), fail(1, fmt::format("{}: cannot replace: {}", out.string(), ec.message()));
  fs::rename(tmp, out, ec);
  if (ec) {
    const std::string why = ec.message();
    std::error_code back;
    if (fs::exists(old, back)) fs::rename(old, out, back);  // the previous DIR as it was
    cleanup();
    return fail(1, fmt::format("{}: cannot rename {} to it: {}", out.string(), tmp.string(), why));
  }
  fs::remove_all(old, ec);
  fmt::print("{}", summary);
  fmt::print("wrote {}: animation.glb, head.bvh, animation.csv, preview.mp4, timing.csv, summary.txt\n", out.string());
  return 0;
}

}  // namespace moodflow::app
