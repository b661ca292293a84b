// The `moodflow` subcommands. Each returns the process exit code: 0 ok, 1 runtime error,
// 2 invalid graph or usage, 128 + signal when a run was interrupted (after draining and closing).
#pragma once

#include <atomic>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "moodflow/graph.hpp"
#include "moodflow/runtime.hpp"

namespace moodflow::app {

// SIGINT/SIGTERM set g_interrupt (the runtime drains and closes); a second one exits at once. g_signal: which.
extern std::atomic<bool> g_interrupt;
extern std::atomic<int> g_signal;
void install_signal_handlers();
// SIGINT and SIGTERM to `handler` (what install_signal_handlers and `moodflow batch`'s own handling share).
void install_stop_handler(void (*handler)(int));

// What the commands that run a graph share: load it with --set/--arg (diagnostics printed; nullopt on errors), say
// which inputs are missing (false, "moodflow COMMAND: WHAT: PATH: no such file"), print a run's node errors (false
// when there were any).
struct GraphOptions;
std::optional<Graph> load(const std::string& path, const GraphOptions& opts);
// The same, with the diagnostics (errors and warnings) returned in `diagnostics` instead of printed.
std::optional<Graph> load(const std::string& path, const GraphOptions& opts, std::string& diagnostics);
bool inputs_exist(std::string_view command, std::initializer_list<std::pair<std::string_view, std::string>> files);
bool report_run(const RunReport& rep);

// What every command that loads a graph takes: `--set node.param=value` and `--arg name=value`.
struct GraphOptions {
  std::vector<std::string> sets;
  std::vector<std::string> args;
};

struct RunArgs {
  std::string graph;
  GraphOptions opts;
  bool stats = false;
  std::string trace;
  std::string report;  // a JSON report of the run: exit code, frames, seconds, errors, per-node counts (`moodflow batch`)
  int threads = 0;
};

int cmd_run(const RunArgs& a);
int cmd_validate(const std::vector<std::string>& graphs, const GraphOptions& opts);
// nodes: the catalogue (one line per type), one type described, or the catalogue as a Markdown table (the
// README's copy is generated with it).
int cmd_nodes(const std::string& type, bool markdown);
int cmd_devices();
// keymorphs suggest: writes BUNDLE/keymorphs.toml for the ARKit rig (refuses to replace one unless `force`).
int cmd_keymorphs_suggest(const std::string& bundle, const std::string& neutral, bool force);
// keymorphs check: 0 consistent, 3 with a report of the disagreeing entries, 1 on error.
int cmd_keymorphs_check(const std::string& bundle, double threshold);
// headmotion build: the head-motion database from AUDIO:POSE_CSV pairs into BUNDLE.
// How BVH pose files are read (headmotion/model/bvh.hpp's BvhHeadOptions), for headmotion build and evaluate.
struct BvhPoseArgs {
  std::string head, torso, forward, units;
};
struct HeadmotionBuildArgs {
  std::string bundle;
  std::vector<std::string> pairs;
  bool mirror = true;
  BvhPoseArgs bvh;
};
int cmd_headmotion_build(const HeadmotionBuildArgs& a);
struct HeadmotionEvaluateArgs {
  std::vector<std::string> clips;  // SPEAKER=AUDIO:POSE
  std::string scheme = "both", out;
  double min_piece_s = 10, max_piece_s = 20, block_s = 3;
  int resamples = 1000, phrases = 0, candidates = 0;
  BvhPoseArgs bvh;
};
int cmd_headmotion_evaluate(const HeadmotionEvaluateArgs& a);
// view: a glTF/VRM animation (with its speech) in the browser, served on 127.0.0.1 until Ctrl-C.
struct ViewArgs {
  std::string file, audio, bind = "127.0.0.1";
  int port = 0;
};
int cmd_view(const ViewArgs& a);
// enroll: a performer bundle from a guided capture, one take per expression, then training and a verdict
// (enroll.cpp). Scripted: --auto with files standing in for the camera and the microphone.
struct EnrollArgs {
  std::string out, camera = "/dev/video0", mic, sentence = "The same sentence, said in every expression.";
  std::string expressions = "neutral,happy,angry";
  bool scripted = false, window = false;
  std::vector<std::string> camera_files, mic_files;
  double duration = 0;  // s: the longest take (0: 20 s)
  std::string snapshots;
};
int cmd_enroll(const EnrollArgs& a);
// train: a performer bundle from a training file (see train.cpp for its format).
int cmd_train(const std::string& training_file, const std::string& bundle);
// retime: the time map of a take onto new speech of the same text (retime.cpp).
struct RetimeArgs {
  std::string source, target, out;
  double band = 0.25;
};
int cmd_retime(const RetimeArgs& a);
// animate: the paper's experiment (§6) — a take retimed onto new speech, re-expressed, with head motion from the
// new speech — through graphs/animate.toml into a folder (animate.cpp).
struct AnimateArgs {
  std::string performer, take, take_audio, speech, expression, schedule, rig = "arkit", out, graph;
  double band = 0.25;
};
int cmd_animate(const AnimateArgs& a);
// batch: one graph run per take (batch.cpp), here or as a Slurm job array (batch_slurm.cpp).
struct BatchArgs {
  std::string graph;
  std::vector<std::string> inputs;  // media files, globs, LIST files
  std::string out;
  GraphOptions opts;
  int jobs = 0;          // runs at once (0: one per CPU this process may use; 1 per Slurm task)
  int threads = 0;       // each run's worker threads (0: the graph's)
  bool retry = false;    // run failed takes again
  double timeout_s = 0;  // a run stopped after this long (0: never)
  std::string chunk;     // "I/K": only the I-th of K chunks (Slurm array tasks, Kubernetes indexed jobs)
  bool summarize = false;
  bool plan = false;
  bool slurm = false;
  std::string partition, time_limit;
  int max_parallel = 0, per_task = 1, cpus_per_task = 0;
  bool dry_run = false;
};
int cmd_batch(const BatchArgs& a);
int cmd_dot(const std::string& graph, const GraphOptions& opts, const std::string& out);

}  // namespace moodflow::app
