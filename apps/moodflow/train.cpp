// `moodflow train TRAINING.toml --out BUNDLE`: one command from clips to a performer bundle — tracking, the face
// model (Eq. 1–3), time alignment and the bilinear model (Eq. 4), keyshapes with crops and contact sheets, suggested
// ARKit keymorphs, and (when the file lists speech + pose pairs) the head-motion database.
//
// Training file (TOML; every error names file:line):
//   performer = "name"                 # optional
//   reference = "neutral"              # the expression whose clip is the alignment timeline (default: the first)
//   [[clip]]                           # one per expression: the same script in each
//   expression = "neutral"
//   video = "path/to/clip.mp4"         # relative paths resolve against the training file's folder
//   audio = "path/to/clip.wav"         # optional: MFCCs join the visual features in the alignment
//   start = 0.0                        # optional time range (s); stop = 0 means the end
//   stop = 0.0
//   [[headmotion]]                     # optional, any number: speech and the head pose that went with it
//   audio = "talk.wav"
//   pose = "talk_pose.csv"             # frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz
//   [model]                            # optional settings (defaults shown)
//   shape_variance = 0.98
//   texture_variance = 0.95
//   variance = 0.95                    # bilinear dimensions by variance fraction...
//   expression_dims = 0                # ...or given (0: by variance)
//   content_dims = 0
//   keyshapes = 20
//
// Long loops show a progress bar on stderr when it is a terminal (progress.hpp); each step prints a one-line
// summary on stdout. At the end an HTML report with plots goes to BUNDLE/report/index.html (report.hpp); a report
// that cannot be written is a warning, not an error: the bundle is complete without it.
#include <fmt/format.h>

#include <chrono>
#include <exception>
#include <filesystem>
#include <optional>
#include <toml++/toml.h>

#include "bilinear/model/bilinear.hpp"
#include "bilinear/model/training.hpp"
#include "commands.hpp"
#include "common/frame_mat.hpp"
#include "headmotion/model/sources.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "progress.hpp"
#include "training_pipeline.hpp"
#include "report.hpp"
#include "retarget/model/contact_sheet.hpp"
#include "retarget/model/keyshapes.hpp"
#include "tracking/model/performer.hpp"

namespace moodflow::app {
namespace {

namespace fs = std::filesystem;

struct ClipSpec {
  std::string expression, video, audio;
  double start = 0, stop = 0;
  int line = 0;
};

std::string pos(const std::string& file, const toml::node* n) {
  return n != nullptr ? fmt::format("{}:{}:{}", file, n->source().begin.line, n->source().begin.column) : file;
}

double elapsed(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int cmd_train(const std::string& file, const std::string& bundle) {
  const auto t_all = std::chrono::steady_clock::now();
  toml::table doc;
  try {
    doc = toml::parse_file(file);
  } catch (const toml::parse_error& e) {
    fmt::print(stderr, "{}:{}:{}: error: {}\n", file, e.source().begin.line, e.source().begin.column, e.description());
    return 2;
  }
  const fs::path base = fs::path(file).parent_path();
  auto resolve = [&](const std::string& p) { return fs::path(p).is_absolute() ? p : (base / p).lexically_normal().string(); };
  std::vector<ClipSpec> clips;
  const toml::array* carr = doc.get_as<toml::array>("clip");
  if (carr == nullptr || carr->size() < 2) {
    fmt::print(stderr, "{}: error: needs at least two [[clip]] entries (the same script in two or more expressions)\n", file);
    return 2;
  }
  for (const toml::node& n : *carr) {
    const toml::table* t = n.as_table();
    ClipSpec c;
    c.line = static_cast<int>(n.source().begin.line);
    const auto* e = t ? t->get_as<std::string>("expression") : nullptr;
    const auto* v = t ? t->get_as<std::string>("video") : nullptr;
    if (e == nullptr || v == nullptr) {
      fmt::print(stderr, "{}: error: a [[clip]] needs 'expression' and 'video'\n", pos(file, &n));
      return 2;
    }
    c.expression = e->get();
    c.video = resolve(v->get());
    if (!fs::exists(c.video)) {
      fmt::print(stderr, "{}: error: no such video: {}\n", pos(file, v), c.video);
      return 2;
    }
    if (const auto* a = t->get_as<std::string>("audio")) {
      c.audio = resolve(a->get());
      if (!fs::exists(c.audio)) {
        fmt::print(stderr, "{}: error: no such audio: {}\n", pos(file, a), c.audio);
        return 2;
      }
    }
    if (const toml::node* s = t->get("start")) c.start = s->value<double>().value_or(0);
    if (const toml::node* s = t->get("stop")) c.stop = s->value<double>().value_or(0);
    for (const auto& other : clips) {
      if (other.expression == c.expression) {
        fmt::print(stderr, "{}: error: expression '{}' has two clips (line {} too)\n", pos(file, e), c.expression, other.line);
        return 2;
      }
    }
    clips.push_back(std::move(c));
  }
  const std::string reference = doc["reference"].value_or(clips[0].expression);
  face::PerformerOptions fo;
  bilinear::FitOptions bo;
  retarget::KeyshapeOptions ko;
  if (const toml::table* m = doc.get_as<toml::table>("model")) {
    fo.shape_variance = (*m)["shape_variance"].value_or(fo.shape_variance);
    fo.texture_variance = (*m)["texture_variance"].value_or(fo.texture_variance);
    bo.variance = (*m)["variance"].value_or(bo.variance);
    bo.expression_dims = static_cast<int>((*m)["expression_dims"].value_or(std::int64_t{0}));
    bo.content_dims = static_cast<int>((*m)["content_dims"].value_or(std::int64_t{0}));
    ko.count = static_cast<int>((*m)["keyshapes"].value_or(std::int64_t{20}));
  }

  // The report's record of each step: name, its one-line summary (printed too), seconds.
  std::vector<ReportStep> steps;
  auto summary = [&steps](const char* step, std::string name, std::string line, double seconds) {
    fmt::print("{} {}  ({:.1f} s)\n", step, line, seconds);
    steps.push_back({std::move(name), std::move(line), seconds});
  };

  // 1. Tracking.
  std::vector<training::TrackedClip> tracked;
  for (const ClipSpec& c : clips) {
    const auto t0 = std::chrono::steady_clock::now();
    Progress dbar(fmt::format("[1/5] decoding {}", c.expression), 0);
    const auto frames = training::decode_video(c.video, c.start, c.stop, [&] { dbar.tick(); });
    dbar.finish();
    if (frames.empty()) {
      fmt::print(stderr, "{}: error: {}: no video frames decoded\n", pos(file, nullptr), c.video);
      return 1;
    }
    Progress bar(fmt::format("[1/5] tracking {}", c.expression), frames.size());
    auto tr = training::track(c.expression, frames, [&] { bar.tick(); });
    bar.finish();
    if (!tr) {
      fmt::print(stderr, "moodflow: {}: {}\n", c.video, tr.status().message());
      return 1;
    }
    summary("[1/5]", "tracking " + c.expression, fmt::format("tracked {:<10} {:4} of {:4} frames with a face", c.expression, tr->frames.size(), frames.size()),
            elapsed(t0));
    if (tr->frames.size() < 4) {
      fmt::print(stderr, "moodflow: {}: a face on only {} frames: too few to train on\n", c.video, tr->frames.size());
      return 1;
    }
    if (!c.audio.empty()) {
      tr->audio = training::decode_audio(c.audio);
      tr->audio_offset = c.start;
    }
    tracked.push_back(std::move(*tr));
  }

  // 2. Face model.
  auto t0 = std::chrono::steady_clock::now();
  std::size_t total_frames = 0;
  for (const auto& t : tracked) total_frames += t.frames.size();
  Progress fbar("[2/5] face crops", total_frames);
  auto face_model = training::fit_face(tracked, {}, fo, [&] { fbar.tick(); });
  fbar.finish();
  if (!face_model) {
    fmt::print(stderr, "moodflow: {}\n", face_model.status().message());
    return 1;
  }
  if (Status st = face_model->save(bundle); !st.is_ok()) {
    fmt::print(stderr, "moodflow: {}\n", st.message());
    return 1;
  }
  summary("[2/5]", "face model",
          fmt::format("face model: {} shape + {} texture components, y has {} dims", face_model->shape_components(),
                      face_model->texture_components(), face_model->y_dims()),
          elapsed(t0));

  // 3. Alignment and the bilinear model.
  t0 = std::chrono::steady_clock::now();
  Progress cbar("[3/5] configuring frames", total_frames);
  auto configured = training::configure(*face_model, tracked, [&] { cbar.tick(); });
  cbar.finish();
  if (!configured) {
    fmt::print(stderr, "moodflow: {}\n", configured.status().message());
    return 1;
  }
  auto fitted = training::fit_bilinear(tracked, *configured, {}, reference, bo);
  if (!fitted) {
    fmt::print(stderr, "moodflow: {}\n", fitted.status().message());
    return 1;
  }
  const bilinear::BilinearModel* model = &fitted->model;
  const bilinear::AlignedTable* table = &fitted->table;
  if (Status st = model->save(bundle); !st.is_ok()) {
    fmt::print(stderr, "moodflow: {}\n", st.message());
    return 1;
  }
  summary("[3/5]", "bilinear model",
          fmt::format("bilinear model: {} expressions, e {} dims, c {} dims, {} content samples, explains {:.1f}% after {} iterations",
                      model->styles(), model->expression_dims(), model->content_dims(), table->table.contents(),
                      100 * (model->diagnostics().explained.empty() ? 0.0 : model->diagnostics().explained.back()), model->diagnostics().iterations),
          elapsed(t0));

  // 4. Keyshapes and keymorphs.
  t0 = std::chrono::steady_clock::now();
  std::vector<std::string> stems;
  for (const ClipSpec& c : clips) stems.push_back(fs::path(c.video).stem().string());
  auto selected = training::select_keyshapes(tracked, *configured, {}, stems, ko);
  if (!selected) {
    fmt::print(stderr, "moodflow: {}\n", selected.status().message());
    return 1;
  }
  std::vector<retarget::KeyshapeSet>& sets = *selected;
  Progress kbar("[4/5] keyshape images", tracked.size());
  for (std::size_t c = 0; c < tracked.size(); ++c) {
    std::vector<retarget::KeyshapeFrame> kf;
    for (const auto& k : sets[c].keyshapes) {
      retarget::KeyshapeFrame f{as_mat(tracked[c].frames[static_cast<std::size_t>(k.frame)].get<VideoFrame>()).clone(), {}};
      const face::Points2& p = tracked[c].points[static_cast<std::size_t>(k.frame)];
      for (int j = 0; j < kLandmarks; ++j) f.points.emplace_back(static_cast<float>(p(j, 0)), static_cast<float>(p(j, 1)));
      kf.push_back(std::move(f));
    }
    if (Status st = retarget::write_keyshape_images(bundle, sets[c], kf); !st.is_ok()) {
      kbar.finish();
      fmt::print(stderr, "moodflow: {}\n", st.message());
      return 1;
    }
    kbar.tick();
  }
  kbar.finish();
  if (Status st = retarget::save_keyshapes(bundle, sets); !st.is_ok()) {
    fmt::print(stderr, "moodflow: {}\n", st.message());
    return 1;
  }
  auto morphs = retarget::suggest_keymorphs(sets, reference);
  if (!morphs) {
    fmt::print(stderr, "moodflow: {}\n", morphs.status().message());
    return 1;
  }
  if (Status st = retarget::save_keymorphs(bundle, sets, *morphs, Rig::arkit()); !st.is_ok()) {
    fmt::print(stderr, "moodflow: {}\n", st.message());
    return 1;
  }
  std::size_t nk = 0;
  for (const auto& s : sets) nk += s.keyshapes.size();
  summary("[4/5]", "keyshapes",
          fmt::format("{} keyshapes in {} expressions, contact sheets in {}/keyshapes/, ARKit keymorphs suggested in keymorphs.toml", nk,
                      sets.size(), bundle),
          elapsed(t0));

  // 5. Head motion.
  t0 = std::chrono::steady_clock::now();
  std::vector<headmotion::MotionClip> hclips;
  std::optional<headmotion::MotionDatabase> hdb;
  if (const toml::array* harr = doc.get_as<toml::array>("headmotion"); harr != nullptr && !harr->empty()) {
    Progress bar("[5/5] speech + pose", harr->size());
    for (const toml::node& n : *harr) {
      const toml::table* t = n.as_table();
      const auto* a = t ? t->get_as<std::string>("audio") : nullptr;
      const auto* p = t ? t->get_as<std::string>("pose") : nullptr;
      if (a == nullptr || p == nullptr) {
        bar.finish();
        fmt::print(stderr, "{}: error: a [[headmotion]] needs 'audio' and 'pose'\n", pos(file, &n));
        return 2;
      }
      headmotion::BvhHeadOptions bo;
      bo.head = (*t)["head"].value_or(std::string{});
      bo.torso = (*t)["torso"].value_or(std::string{});
      bo.forward = (*t)["forward"].value_or(std::string{});
      bo.units = (*t)["units"].value_or(std::string{});
      auto c = headmotion::load_motion_clip(resolve(a->get()), resolve(p->get()), bo);
      if (!c) {
        bar.finish();
        fmt::print(stderr, "{}: error: {}\n", pos(file, &n), c.status().message());
        return 1;
      }
      hclips.push_back(std::move(c->clip));
      bar.tick();
    }
    bar.finish();
    auto db = headmotion::MotionDatabase::build(hclips);
    if (!db || !db->save(bundle).is_ok()) {
      fmt::print(stderr, "moodflow: head-motion database: {}\n", db ? "cannot save" : db.status().message());
      return 1;
    }
    summary("[5/5]", "head motion",
            fmt::format("head-motion database: {} clips, {} segments (mirrored), {} phrases", hclips.size(), db->segments().size(),
                        db->phrases().size()),
            elapsed(t0));
    hdb = std::move(*db);
  } else {
    fmt::print("[5/5] head motion: no [[headmotion]] entries, skipped\n");
    steps.push_back({"head motion", "no [[headmotion]] entries, skipped", 0.0});
  }

  // The report: only reads what was trained; failing to write it leaves a valid bundle (a warning, exit 0).
  t0 = std::chrono::steady_clock::now();
  ReportInput ri;
  ri.bundle = bundle;
  ri.training_file = file;
  ri.performer = doc["performer"].value_or(std::string());
  ri.steps = std::move(steps);
  for (std::size_t c = 0; c < tracked.size(); ++c) {
    const training::TrackedClip& t = tracked[c];
    ReportClip rc{t.expression, clips[c].video, t.decoded, static_cast<int>(t.frames.size()), {}, configured->y[c], t.times};
    const std::size_t n = t.frames.size();
    for (std::size_t i : {std::size_t{0}, n / 2, n - 1}) {
      if (!rc.samples.empty() && static_cast<std::size_t>(rc.samples.back().index) == i) continue;
      rc.samples.push_back({as_mat(t.frames[i].get<VideoFrame>()), t.points[i], static_cast<int>(i), t.times[i]});
    }
    ri.clips.push_back(std::move(rc));
  }
  ri.face = &*face_model;
  ri.bilinear = model;
  ri.aligned = table;
  ri.keyshapes = &sets;
  ri.motion = hdb ? &*hdb : nullptr;
  ri.motion_clips = &hclips;
  // The first clip's speech, for the report's pitch plot when there is no head-motion speech (moved: training is done).
  for (std::size_t c = 0; c < tracked.size(); ++c) {
    if (tracked[c].audio.rate <= 0) continue;
    ri.speech = std::move(tracked[c].audio.samples);
    ri.speech_rate = tracked[c].audio.rate;
    ri.speech_name = fs::path(clips[c].audio).filename().string();
    break;
  }
  Result<std::string> report = internal_error("not written");
  try {
    report = write_report(ri);
  } catch (const std::exception& e) {
    report = internal_error(fmt::format("{}/report: {}", bundle, e.what()));
  }
  fmt::print("wrote the performer bundle {} in {:.1f} s (the report {:.1f} s)\n", bundle, elapsed(t_all), elapsed(t0));
  if (report) {
    fmt::print("report: {}\n", *report);
  } else {
    fmt::print(stderr, "moodflow: warning: the training report was not written: {}\n", report.status().message());
  }
  return 0;
}

}  // namespace moodflow::app
