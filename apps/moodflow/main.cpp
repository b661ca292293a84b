// moodflow: the command line. Parses arguments (CLI11) and hands each subcommand to commands.cpp.
#include <CLI/CLI.hpp>

#include "commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"moodflow: a real-time streaming dataflow engine for expressive facial animation"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "moodflow 0.1.0");

  moodflow::app::RunArgs run;
  auto* r = app.add_subcommand("run", "Run a graph file until its sources end (Ctrl-C drains and stops)");
  r->add_option("graph", run.graph, "graph file (TOML)")->required();
  auto graph_options = [](CLI::App* c, moodflow::app::GraphOptions& o) {
    c->add_option("--set", o.sets, "override: node_id.param=value or a graph setting (mode=live)")
        ->type_name("KEY=VALUE");
    c->add_option("--arg", o.args, "a graph argument declared in its [args]: name=value")->type_name("NAME=VALUE");
  };
  graph_options(r, run.opts);
  r->add_flag("--stats", run.stats, "print per-node statistics at the end");
  r->add_option("--trace", run.trace, "write a Chrome trace JSON (Perfetto, chrome://tracing)")->type_name("FILE");
  r->add_option("--report", run.report, "write a JSON report at the end: exit code, video frames decoded, seconds, errors, per-node counts")
      ->type_name("FILE");
  r->add_option("--threads", run.threads, "worker threads (default: the graph's `threads`)")->check(CLI::Range(1, 64));

  std::vector<std::string> vgraphs;
  moodflow::app::GraphOptions vopts;
  auto* v = app.add_subcommand("validate", "Validate graph files without opening any node or device");
  v->add_option("graphs", vgraphs, "graph files")->required();
  graph_options(v, vopts);

  std::string type;
  bool markdown = false;
  auto* n = app.add_subcommand("nodes", "List node types, or describe one: ports, parameters, what it emits");
  n->add_option("type", type, "node type");
  n->add_flag("--markdown", markdown, "the catalogue as a Markdown table (the README's node catalogue)");

  std::string dgraph, dout;
  moodflow::app::GraphOptions dopts;
  auto* d = app.add_subcommand("dot", "Print a graph as Graphviz dot");
  d->add_option("graph", dgraph, "graph file")->required();
  graph_options(d, dopts);
  d->add_option("-o,--output", dout, "write to this file instead of stdout");

  auto* dev = app.add_subcommand("devices", "List cameras (formats, sizes, rates) and audio inputs");

  std::string kbundle, kneutral = "neutral";
  bool kforce = false;
  double kthreshold = 0.3;
  auto* km = app.add_subcommand("keymorphs", "Keymorphs of a performer bundle: suggest them, or check their consistency");
  km->require_subcommand(1);
  auto* ks = km->add_subcommand("suggest", "Write keymorphs.toml for the ARKit rig from the keyshapes' geometry");
  ks->add_option("bundle", kbundle, "performer bundle directory")->required();
  ks->add_option("--neutral", kneutral, "the baseline expression (default: neutral)");
  ks->add_flag("--force", kforce, "replace an existing keymorphs.toml");
  auto* kc = km->add_subcommand("check", "Flag keymorph values that disagree with the others (exit 3 when any do)");
  kc->add_option("bundle", kbundle, "performer bundle directory")->required();
  kc->add_option("--threshold", kthreshold, "allowed difference from the fitted map, in rig units (default 0.3)");

  std::string tfile, tout;
  auto* tr = app.add_subcommand("train", "Train a performer bundle: tracking, face model, bilinear model, keyshapes, keymorphs, head motion");
  tr->add_option("training", tfile, "training file (TOML)")->required();
  tr->add_option("--out", tout, "performer bundle directory (created)")->required();

  moodflow::app::EnrollArgs ea;
  auto* en = app.add_subcommand("enroll", "A performer bundle from a guided capture: one take per expression in a window, then training and a verdict");
  en->add_option("--out", ea.out, "performer bundle directory (created; the takes go in its takes/)")->required();
  en->add_option("--camera", ea.camera, "V4L2 camera (default /dev/video0; `moodflow devices` lists them)");
  en->add_option("--mic", ea.mic, "PortAudio input device (default: the system's)");
  en->add_option("--sentence", ea.sentence, "the sentence to say in every take");
  en->add_option("--expressions", ea.expressions, "the expressions, comma-separated (default neutral,happy,angry)");
  en->add_flag("--auto", ea.scripted, "scripted: no keys; each take ends 0.8 s after the voice (or --duration, or the file's end)");
  en->add_flag("--window", ea.window, "with --auto: show the window anyway");
  en->add_option("--camera-file", ea.camera_files, "a video per expression standing in for the camera (A.mp4,B.mp4,...; without --auto: played live, looped)")->delimiter(',');
  en->add_option("--mic-file", ea.mic_files, "an audio file per expression standing in for the microphone (without --auto: played live)")->delimiter(',');
  en->add_option("--duration", ea.duration, "the longest take, s (default 20)");
  en->add_option("--snapshots", ea.snapshots, "save a PNG of the window in each state to this folder");

  moodflow::app::HeadmotionBuildArgs hba;
  bool hno_mirror = false;
  auto* hm = app.add_subcommand("headmotion", "Head motion from speech: build the motion database of a performer bundle");
  hm->require_subcommand(1);
  auto* hb = hm->add_subcommand("build", "Segment speech + head pose pairs and store them (with mirrored copies) in the bundle");
  hb->add_option("--out", hba.bundle, "performer bundle directory")->required();
  hb->add_option("pairs", hba.pairs, "AUDIO:POSE pairs (POSE: CSV frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz, or .bvh)")->required();
  hb->add_flag("--no-mirror", hno_mirror, "do not add mirrored copies (yaw and roll negated)");
  // How BVH pose files are read (headmotion/model/bvh.hpp), the same for build and evaluate.
  const auto add_bvh_options = [](CLI::App* c, moodflow::app::BvhPoseArgs& o) {
    c->add_option("--head", o.head, "BVH: the head joint (default: the joint named Head, else Neck)");
    c->add_option("--torso", o.torso, "BVH: the joint the head is read relative to (default: the nearest spine/chest ancestor)");
    c->add_option("--forward", o.forward, "BVH: the skeleton's forward axis (default: from its left/right joints, else +z)")
        ->check(CLI::IsMember({"+x", "-x", "+y", "-y", "+z", "-z"}));
    c->add_option("--units", o.units, "BVH: the unit of its positions (default: from the skeleton's height)")->check(CLI::IsMember({"m", "cm", "mm", "in"}));
  };
  add_bvh_options(hb, hba.bvh);

  moodflow::app::HeadmotionEvaluateArgs hea;
  auto* he = hm->add_subcommand("evaluate", "Held-out synthesis from speech pooled over clips and speakers, with bootstrap intervals (docs/headmotion.md)");
  he->add_option("clips", hea.clips, "SPEAKER=AUDIO:POSE clips (POSE: CSV or .bvh)")->required();
  he->add_option("--scheme", hea.scheme, "within (leave one piece out per speaker), across (leave one speaker out) or both")
      ->check(CLI::IsMember({"within", "across", "both"}));
  he->add_option("--piece-min", hea.min_piece_s, "clips longer than --piece-max are cut into pieces of at least this many seconds (10)");
  he->add_option("--piece-max", hea.max_piece_s, "… and at most this many (20)");
  he->add_option("--block", hea.block_s, "bootstrap block length, seconds (3)")->check(CLI::Range(0.1, 60.0));
  he->add_option("--resamples", hea.resamples, "bootstrap resamples (1000)")->check(CLI::Range(10, 100000));
  he->add_option("--phrases", hea.phrases, "matching: top M phrases (default 10)")->check(CLI::Range(1, 1000));
  he->add_option("--candidates", hea.candidates, "matching: top K segments (default 10)")->check(CLI::Range(1, 1000));
  he->add_option("--out", hea.out, "also write the tables to this Markdown file");
  add_bvh_options(he, hea.bvh);

  moodflow::app::RetimeArgs rt;
  auto* rtc = app.add_subcommand("retime", "Align a take's speech with the same text spoken again: the time map t_source(t_new), 10 ms");
  rtc->add_option("source", rt.source, "the take's audio (or a video with its audio track)")->required();
  rtc->add_option("new", rt.target, "the new speech (audio or video)")->required();
  rtc->add_option("-o,--output", rt.out, "the map CSV to write (t_new_s,t_source_s)")->required();
  rtc->add_option("--band", rt.band, "DTW band on normalised time (default 0.25)")->check(CLI::Range(0.01, 1.0));

  moodflow::app::AnimateArgs an;
  auto* anc = app.add_subcommand("animate", "A take retimed onto new speech of the same text, re-expressed, with head motion from that speech (paper §6)");
  anc->add_option("--performer", an.performer, "the performer bundle (moodflow train)")->required();
  anc->add_option("--take", an.take, "the take: a video of the performer")->required();
  anc->add_option("--take-audio", an.take_audio, "the take's speech, when not in its video");
  anc->add_option("--speech", an.speech, "the new speech: the same text spoken again (audio or video)")->required();
  auto* ex = anc->add_option("--expression", an.expression, "the expression applied: NAME[:AMOUNT] or a mix \"happy:0.5, neutral:0.5\"");
  anc->add_option("--schedule", an.schedule, "or a schedule over the new speech's time: \"0: neutral; 2.5: happy\"")->excludes(ex);
  anc->add_option("--rig", an.rig, "the character (.glb/.gltf/.vrm); default: ARKit on the reference head");
  anc->add_option("--out", an.out, "the output folder (replaced when the run succeeds)")->required();
  anc->add_option("--graph", an.graph, "a changed copy of graphs/animate.toml");
  anc->add_option("--band", an.band, "DTW band on normalised time (default 0.25)")->check(CLI::Range(0.01, 1.0));

  moodflow::app::ViewArgs va;
  auto* vw = app.add_subcommand("view", "Play a glTF/VRM animation on its model in the browser, with its speech (prints the URL)");
  vw->add_option("file", va.file, "the animation: .glb, .gltf or .vrm (gltf_export's, moodflow animate's)")->required();
  vw->add_option("--audio", va.audio, "the speech to play in sync (any audio or video file)");
  vw->add_option("--port", va.port, "TCP port (default: a free one)")->check(CLI::Range(0, 65535));
  vw->add_option("--bind", va.bind, "address to listen on (default 127.0.0.1; anything else is said)");

  moodflow::app::BatchArgs ba;
  auto* bc = app.add_subcommand("batch", "Run a graph once per take (replay), N at a time, resumable; here or as a Slurm job array");
  bc->add_option("graph", ba.graph, "graph file: declares the arguments `input` (the take) and `out` (its folder)")->required();
  bc->add_option("--inputs", ba.inputs, "the takes: media files, globs ('clips/*.mp4'), LIST files (.txt: a path per line; .csv: "
                                          "columns input[,take][,ARG...])")->required()->expected(1, -1);
  bc->add_option("--out", ba.out, "the output folder: DIR/<take>/ per take, DIR/batch.csv the summary")->required();
  graph_options(bc, ba.opts);
  bc->add_option("-j,--jobs", ba.jobs, "runs at once (default: one per CPU it may use; --slurm: per task, default 1)")->check(CLI::Range(1, 256));
  bc->add_option("--threads", ba.threads, "worker threads of each run (default: the graph's `threads`)")->check(CLI::Range(1, 64));
  bc->add_flag("--retry", ba.retry, "run the takes that failed before again (a rerun skips them otherwise)");
  bc->add_option("--timeout", ba.timeout_s, "stop a take's run after this many seconds (it fails)")->check(CLI::Range(0.0, 1e7));
  bc->add_option("--chunk", ba.chunk, "run only chunk I of K of the takes (every K-th from the I-th): array tasks, indexed jobs")
      ->type_name("I/K");
  bc->add_flag("--summarize", ba.summarize, "run nothing: write DIR/batch.csv and print the counts (exit 1 unless every take is done)");
  bc->add_flag("--plan", ba.plan, "run nothing: check every take's graph and write the batch's list DIR/.batch/takes.csv");
  bc->add_flag("--slurm", ba.slurm, "submit the takes still to run as a Slurm job array (sbatch) and a summary job");
  bc->add_option("--partition", ba.partition, "--slurm: the partition");
  bc->add_option("--time", ba.time_limit, "--slurm: each task's time limit (sbatch --time)");
  bc->add_option("--max-parallel", ba.max_parallel, "--slurm: array tasks at once (default: as Slurm schedules)")->check(CLI::Range(1, 100000));
  bc->add_option("--takes-per-task", ba.per_task, "--slurm: takes per array task (default 1)")->check(CLI::Range(1, 1000000));
  bc->add_option("--cpus-per-task", ba.cpus_per_task, "--slurm: CPUs per task (default: --jobs x the graph's threads)")->check(CLI::Range(1, 1024));
  bc->add_flag("--dry-run", ba.dry_run, "--slurm: write the scripts and print the sbatch commands; submit nothing");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : 2;
  }
  if (*r) return moodflow::app::cmd_run(run);
  if (*v) return moodflow::app::cmd_validate(vgraphs, vopts);
  if (*n) return moodflow::app::cmd_nodes(type, markdown);
  if (*d) return moodflow::app::cmd_dot(dgraph, dopts, dout);
  if (*dev) return moodflow::app::cmd_devices();
  if (*ks) return moodflow::app::cmd_keymorphs_suggest(kbundle, kneutral, kforce);
  if (*kc) return moodflow::app::cmd_keymorphs_check(kbundle, kthreshold);
  if (*tr) return moodflow::app::cmd_train(tfile, tout);
  if (*en) return moodflow::app::cmd_enroll(ea);
  if (*bc) return moodflow::app::cmd_batch(ba);
  if (*anc) return moodflow::app::cmd_animate(an);
  if (*vw) return moodflow::app::cmd_view(va);
  if (*rtc) return moodflow::app::cmd_retime(rt);
  if (*he) return moodflow::app::cmd_headmotion_evaluate(hea);
  if (*hb) {
    hba.mirror = !hno_mirror;
    return moodflow::app::cmd_headmotion_build(hba);
  }
  return 2;
}
