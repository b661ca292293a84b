// `moodflow animate`: the paper's experiment (§6) as one command. A take of the performer is analysed (tracking,
// factoring, retargeting), retimed onto new speech of the same text (retime/model/retime.hpp), re-expressed (a fixed
// expression or a schedule), given head motion synthesised from the new speech, and written to a folder through the
// shipped graph graphs/animate.toml (`--graph` for a changed copy): animation.glb, head.bvh, animation.csv,
// preview.mp4, timing.csv (the time map) and summary.txt. Everything is written to DIR.partial-PID and renamed to DIR
// at the end, so a failed or interrupted run leaves no half-written DIR (an existing DIR is replaced only then).
// Exit: 0 ok, 1 a failure while running, 2 bad arguments (a missing file, a bundle without a model a step needs).
#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "commands.hpp"
#include "common/bundle_manifest.hpp"
#include "io/model/av_reader.hpp"
#include "moodflow/graph.hpp"
#include "moodflow/runtime.hpp"
#include "progress.hpp"
#include "retime/model/retime.hpp"

namespace moodflow::app {
namespace {

namespace fs = std::filesystem;

int fail(int code, const std::string& message) {
  fmt::print(stderr, "moodflow animate: {}\n", message);
  return code;
}

// The shipped graph: beside the sources this binary was built from, or installed under share/moodflow.
std::string find_graph(const std::string& given) {
  if (!given.empty()) return given;
  for (const fs::path p : {fs::path("graphs/animate.toml"), fs::path(MOODFLOW_GRAPHS_DIR) / "animate.toml",
                           fs::path("/usr/share/moodflow/graphs/animate.toml"), fs::path("/usr/local/share/moodflow/graphs/animate.toml")}) {
    std::error_code ec;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return "";
}

// What the graph's steps need from the bundle: the face model (tracking with y), the bilinear model (factoring),
// keyshapes and keymorphs (retargeting, blending), the head-motion database (head motion from speech).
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
  std::string list;
  for (const auto& s : missing) list += (list.empty() ? "" : ", ") + s;
  return fmt::format("the performer bundle {} has no {} (train it with `moodflow train`, and `moodflow headmotion build` for [headmotion])",
                     bundle, list);
}

// Lines of a growing file, counted from where the last call stopped.
class LineCounter {
 public:
  explicit LineCounter(fs::path p) : path_(std::move(p)) {}
  std::size_t count() {
    std::ifstream f(path_, std::ios::binary);
    if (!f) return lines_;
    f.seekg(static_cast<std::streamoff>(offset_));
    char buf[65536];
    while (f.read(buf, sizeof buf) || f.gcount() > 0) {
      const auto n = static_cast<std::size_t>(f.gcount());
      lines_ += static_cast<std::size_t>(std::count(buf, buf + n, '\n'));
      offset_ += n;
    }
    return lines_;
  }

 private:
  fs::path path_;
  std::size_t offset_ = 0, lines_ = 0;
};

}  // namespace

int cmd_animate(const AnimateArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::string take_audio = a.take_audio.empty() ? a.take : a.take_audio;
  std::error_code ec;
  for (const auto& [what, path] : {std::pair{"the take", a.take}, {"the take's audio", take_audio}, {"the new speech", a.speech}}) {
    if (!fs::is_regular_file(path, ec)) return fail(2, fmt::format("{}: {}: no such file", what, path));
  }
  if (a.rig != "arkit" && !fs::is_regular_file(a.rig, ec)) return fail(2, fmt::format("the rig: {}: no such file", a.rig));
  if (!a.expression.empty() && !a.schedule.empty()) return fail(2, "give --expression or --schedule, not both");
  if (std::string m = missing_models(a.performer); !m.empty()) return fail(2, m);
  const std::string graph = find_graph(a.graph);
  if (graph.empty()) return fail(2, "graphs/animate.toml not found (run from the source tree, or give --graph FILE)");

  // 1. The time map (here rather than in the graph, so that the summary has the alignment and a different text is
  //    said before anything runs).
  auto src = media::decode_audio_track(take_audio, 16000);
  if (!src) return fail(2, "the take's audio: " + src.status().message());
  auto tgt = media::decode_audio_track(a.speech, 16000);
  if (!tgt) return fail(2, "the new speech: " + tgt.status().message());
  auto al = retime::align_audio(src->samples, src->rate, tgt->samples, tgt->rate, {.band = a.band});
  if (!al) return fail(1, al.status().message());
  fmt::print("aligned: {:.2f} s of take onto {:.2f} s of new speech, cost {:.3f}; {:.0f} ms mean from a linear stretch\n",
             al->map.source_duration_s, al->map.new_duration_s(), al->cost, al->linear_deviation_ms);
  if (al->cost > retime::kDifferentTextCost) {
    fmt::print(stderr, "moodflow animate: warning: alignment cost {:.3f} is above {:.2f}: the new speech is most likely not the take's text; "
               "the timing will not follow it\n", al->cost, retime::kDifferentTextCost);
  }

  // 2. The graph, into DIR.partial-PID.
  const fs::path out = fs::path(a.out).lexically_normal();
  const fs::path tmp = out.string() + fmt::format(".partial-{}", ::getpid());
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) return fail(1, fmt::format("{}: cannot create: {}", tmp.string(), ec.message()));
  auto cleanup = [&] { fs::remove_all(tmp, ec); };
  if (Status s = retime::write_map_csv(al->map, (tmp / "timing.csv").string()); !s.is_ok()) return cleanup(), fail(1, s.message());
  std::vector<Override> ov;
  auto arg = [&](const std::string& name, const std::string& value) { ov.push_back({name, value, Override::Kind::kArg}); };
  arg("performer", a.performer), arg("take", a.take), arg("take_audio", take_audio), arg("speech", a.speech);
  arg("map", (tmp / "timing.csv").string()), arg("expression", a.expression), arg("schedule", a.schedule), arg("rig", a.rig);
  arg("out", tmp.string());
  Diagnostics d;
  auto g = load_graph_file(graph, ov, d);
  std::fputs(d.format().c_str(), stderr);
  if (!g) return cleanup(), 2;
  install_signal_handlers();
  RunOptions opt;
  opt.interrupt = &g_interrupt;
  const auto frames = static_cast<std::size_t>(al->map.new_duration_s() * 30);
  RunReport rep;
  {
    Progress bar("animating", frames);
    std::atomic<bool> done{false};
    std::thread runner([&] {
      rep = run_graph(*g, opt);
      done = true;
    });
    LineCounter rows(tmp / "animation.csv");
    while (!done) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      const std::size_t n = rows.count();
      bar.update(n > 0 ? n - 1 : 0);  // less the header
    }
    runner.join();
  }
  for (const auto& e : rep.errors) std::fprintf(stderr, "%s\n", e.format().c_str());
  if (!rep.errors.empty()) return cleanup(), fail(1, fmt::format("failed; nothing written to {}", out.string()));
  if (rep.interrupted) return cleanup(), fail(128 + g_signal.load(), fmt::format("interrupted; nothing written to {}", out.string()));

  // 3. The summary, then DIR in place.
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::size_t written = LineCounter(tmp / "animation.csv").count();
  const std::string expression = !a.expression.empty() ? a.expression : !a.schedule.empty() ? "schedule \"" + a.schedule + "\"" : "the take's own";
  const std::string summary = fmt::format(
      "frames         {} at 30 fps ({:.2f} s, the new speech)\n"
      "take           {} ({:.2f} s)\n"
      "new speech     {}\n"
      "alignment cost {:.3f} (above {:.2f}: another text); {:.0f} ms mean from a linear stretch; the take's local rate {:.2f}..{:.2f}\n"
      "expression     {}\n"
      "rig            {}\n"
      "time taken     {:.1f} s ({:.1f}x real time)\n",
      written > 0 ? written - 1 : 0, al->map.new_duration_s(), a.take, al->map.source_duration_s, a.speech, al->cost, retime::kDifferentTextCost,
      al->linear_deviation_ms, al->rate_p5, al->rate_p95, expression, a.rig == "arkit" ? "ARKit on the reference head" : a.rig, took,
      al->map.new_duration_s() / took);
  {
    std::ofstream f(tmp / "summary.txt");
    f << summary;
  }
  const fs::path old = out.string() + fmt::format(".old-{}", ::getpid());
  if (fs::exists(out, ec)) fs::rename(out, old, ec);
  if (ec) return cleanup(), fail(1, fmt::format("{}: cannot replace: {}", out.string(), ec.message()));
  fs::rename(tmp, out, ec);
  if (ec) return fail(1, fmt::format("{}: cannot rename {} to it: {}", out.string(), tmp.string(), ec.message()));
  fs::remove_all(old, ec);
  fmt::print("{}", summary);
  fmt::print("wrote {}: animation.glb, head.bvh, animation.csv, preview.mp4, timing.csv, summary.txt\n", out.string());
  return 0;
}

}  // namespace moodflow::app
