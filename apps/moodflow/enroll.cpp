// `moodflow enroll --out BUNDLE`: a performer bundle from a guided capture, one take per expression. Each take runs
// a graph of the camera and the microphone (or, in the scripted mode, files standing in for them), face_tracker, a
// recorder and the two nodes below. `enroll_view` shows the live image with its landmarks and a face-found light,
// the sentence to say and the expression to act, a 3-2-1 countdown, a recording dot and the microphone level. Space
// starts and stops a take; it also stops by itself 0.8 s after the voice ends. R retakes and Enter accepts.
// `enroll_audio` measures the voice and passes the take's audio to the recorder. A take is refused, with the reason,
// when the face is too dark to track, when there is no face for more than 2 s, or when the microphone is silent;
// then it is asked again. The accepted takes are trained (`moodflow train`, its progress bars); then a verdict: the
// tracked frames per take, each take recognised as its own expression on its held-out frames (the first 60% of each
// take trained, the rest recognised, as the expression tests do), and the command that starts the puppet. The
// takes' speech and tracked head pose make the bundle's head-motion database.
//
// Scripted mode (`--auto`, for CI and for users without a window): `--camera-file A.mp4,B.mp4,...` and
// `--mic-file A.wav,...` (one per expression) stand in for the devices, each take ends 0.8 s after the voice in its
// file ends (or after `--duration`, or at the file's end), and a refused take is an error (exit 1). Without `--auto`
// the same files stand in for the devices in the window, played in real time (the video looped), with the keys.
#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "commands.hpp"
#include "common/frame_mat.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "output/window.hpp"
#include "training_pipeline.hpp"

namespace moodflow::app {
namespace {

namespace fs = std::filesystem;

// The voice: a block is voiced when its level is 12 dB over the running noise floor and above −45 dBFS.
constexpr double kVoiceOverFloorDb = 12, kVoiceMinDb = -45;
constexpr double kEndAfterVoiceS = 0.8;  // a take ends this long after the voice
constexpr double kMinTakeS = 1.0;
constexpr double kCountdownS = 3.0;
// Refusals.
constexpr double kMaxNoFaceS = 2.0;
constexpr double kSilentDb = -50;  // the take's loudest block below this: the microphone is silent
constexpr double kDarkGray = 40;   // the face's (or, without one, the frame's) mean gray below this: too dark

double block_db(const AudioBlock& b) {
  double s = 0;
  for (float v : b.samples) s += static_cast<double>(v) * v;
  const double rms = b.samples.empty() ? 0 : std::sqrt(s / static_cast<double>(b.samples.size()));
  return 20 * std::log10(std::max(rms, 1e-9));
}

// A voice detector over block levels: the noise floor follows the quietest blocks (falls at once, rises 1 dB/s).
struct VoiceDetector {
  double floor_db = -60, last_t = -1;
  bool voiced(double t, double db) {
    if (last_t >= 0) floor_db = std::min(db, floor_db + (t - last_t) * 1.0);
    last_t = t;
    return db > std::max(floor_db + kVoiceOverFloorDb, kVoiceMinDb);
  }
};

// kQuit: Esc or q in the window; kClosed: the window closed on the screen. Both stop the enrolment.
enum class TakeResult { kNone, kAccepted, kRetake, kQuit, kClosed };

// What the command and the take's two nodes share (one take at a time).
struct Session {
  // Set by the command before each take.
  std::string expression, sentence;
  int index = 0, count = 0;
  bool scripted = false;
  output::Window* window = nullptr;  // the enrolment's window, open across its takes (cmd_enroll owns it), or null
  double max_s = 20;
  double planned_stop_s = -1;  // scripted: the take's end, from its audio file (−1: the file's end)
  std::string snapshots;       // a folder for PNGs of the window (the README's screenshots), or empty
  std::atomic<bool> stop{false};  // ends the take's graph (RunOptions::interrupt)
  // Live state.
  std::atomic<bool> recording{false};
  std::atomic<double> level_db{-120};
  // The recent block levels by time, so that the window shows the level of its own frame's moment (a replayed file's
  // audio runs ahead of its video).
  std::mutex levels_mu;
  std::deque<std::pair<double, double>> levels;
  double level_at(double t) {
    std::lock_guard lk(levels_mu);
    double v = level_db;
    for (const auto& [bt, db] : levels) {
      if (bt > t) break;
      v = db;
    }
    return v;
  }
  std::atomic<double> voice_start_s{-1}, last_voice_s{-1};
  // The take's measures (enroll_view's thread; read after the graph ends).
  TakeResult result = TakeResult::kNone;
  double take_start_s = -1, take_stop_s = -1;
  int frames = 0, with_face = 0;
  double longest_gap_s = 0, gap_from_s = -1, worst_gap_from_s = 0;
  double gray_sum = 0;
  int gray_n = 0;
  std::atomic<double> peak_db{-120};
  std::vector<std::array<double, 7>> poses;  // the tracked head pose: take time (s), pitch, yaw, roll (°), tx, ty, tz

  void reset_take() {
    stop = false;
    recording = false;
    level_db = -120;
    {
      std::lock_guard lk(levels_mu);
      levels.clear();
    }
    voice_start_s = -1;
    last_voice_s = -1;
    result = TakeResult::kNone;
    take_start_s = take_stop_s = -1;
    frames = with_face = 0;
    longest_gap_s = 0;
    gap_from_s = -1;
    worst_gap_from_s = 0;
    gray_sum = 0;
    gray_n = 0;
    peak_db = -120;
    poses.clear();
  }
};
Session g_session;

// enroll_audio: the microphone's level and voice for the window, and the take's audio to the recorder (only the
// blocks inside the take: in the scripted mode its planned span, live while recording).
class EnrollAudio final : public Node {
 public:
  static constexpr std::string_view kDoc = "moodflow enroll: the microphone's level and voice; passes a take's audio on.";
  static constexpr In<AudioBlock> kIn{"audio", "the microphone"};
  static constexpr Out<AudioBlock> kOut{"audio", "the take's audio"};
  MOODFLOW_NODE_SPEC(kIn, kOut);

  Status process(ProcessContext& ctx) override {
    const AudioBlock* b = ctx.get(kIn);
    if (b == nullptr) return Status::ok();
    Session& s = g_session;
    const double t = ts::to_seconds(ctx.timestamp());
    const double db = block_db(*b);
    s.level_db = db;
    {
      std::lock_guard lk(s.levels_mu);
      s.levels.emplace_back(t, db);
      while (!s.levels.empty() && s.levels.front().first < t - 30) s.levels.pop_front();
    }
    if (vad_.voiced(t, db)) {
      if (s.voice_start_s < 0) s.voice_start_s = t;
      s.last_voice_s = t;
    }
    const bool in_take = s.scripted ? (s.planned_stop_s < 0 || t <= s.planned_stop_s) : s.recording.load();
    if (in_take) {
      if (db > s.peak_db) s.peak_db = db;
      ctx.forward(kOut, *ctx.packet(kIn));
    }
    return Status::ok();
  }

 private:
  VoiceDetector vad_;
};

// enroll_view: the take's state machine and its window; passes the take's frames on to the recorder.
class EnrollView final : public Node {
 public:
  static constexpr std::string_view kDoc = "moodflow enroll: the capture window and the take's state; passes a take's frames on.";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kLatest};
  static constexpr In<VideoFrame> kFrames{"frames", "the camera"};
  static constexpr In<FaceObservation> kFace{"face", "face_tracker's observations"};
  static constexpr Out<VideoFrame> kOut{"frames", "the take's frames"};
  MOODFLOW_NODE_SPEC(kFrames, kFace, kOut);

  Status open(OpenContext&) override {
    state_ = g_session.scripted ? State::kRecording : State::kWaiting;
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const VideoFrame* f = ctx.get(kFrames);
    if (f == nullptr) return Status::ok();
    const FaceObservation* o = ctx.get(kFace);
    Session& s = g_session;
    const double t = ts::to_seconds(ctx.timestamp());
    const bool face = o != nullptr && o->success;
    int key = -1;
    if (s.window || !s.snapshots.empty()) draw(*f, o, t);
    if (s.window) {
      s.window->show(canvas_);
      key = s.window->key();
    }
    if (key == 27 || key == 'q') return finish_take(TakeResult::kQuit, t);
    if (s.window && s.window->closed()) return finish_take(TakeResult::kClosed, t);
    switch (state_) {
      case State::kWaiting:
        if (key == ' ') state_ = State::kCountdown, since_ = t;
        break;
      case State::kCountdown:
        if (t - since_ >= kCountdownS) start_recording(t);
        break;
      case State::kRecording: {
        if (s.take_start_s < 0) start_recording(t);
        measure(*f, o, face, t);
        ctx.forward(kOut, *ctx.packet(kFrames));
        const double length = t - s.take_start_s;
        const bool voice_over = s.voice_start_s >= 0 && s.voice_start_s >= s.take_start_s - 0.5 &&
                                t - s.last_voice_s >= kEndAfterVoiceS && length >= kMinTakeS;
        const bool planned_end = s.scripted && s.planned_stop_s >= 0 && t >= s.planned_stop_s;
        if (key == ' ' || planned_end || (!s.scripted && voice_over) || length >= s.max_s) {
          s.take_stop_s = t;
          s.recording = false;
          if (s.scripted) return finish_take(TakeResult::kAccepted, t);
          state_ = State::kReview;
        }
        break;
      }
      case State::kReview:
        if (key == 13 || key == 10) return finish_take(TakeResult::kAccepted, t);
        if (key == 'r' || key == 'R') return finish_take(TakeResult::kRetake, t);
        break;
    }
    snapshot(t);
    return Status::ok();
  }

  Status finish(ProcessContext&) override {
    // The input ended (a file): what was recorded is the take.
    Session& s = g_session;
    if (s.result == TakeResult::kNone && s.take_start_s >= 0) {
      if (s.take_stop_s < 0) s.take_stop_s = last_t_;
      s.result = TakeResult::kAccepted;
    }
    return Status::ok();
  }

 private:
  enum class State { kWaiting, kCountdown, kRecording, kReview };

  void start_recording(double t) {
    g_session.take_start_s = t;
    g_session.recording = true;
    state_ = State::kRecording;
    since_ = t;
  }

  Status finish_take(TakeResult r, double t) {
    Session& s = g_session;
    if (s.take_stop_s < 0 && s.take_start_s >= 0) s.take_stop_s = t;
    s.result = r;
    s.recording = false;
    s.stop = true;
    return Status::ok();
  }

  // Frames, faces, the longest run without a face, and the face's brightness.
  void measure(const VideoFrame& f, const FaceObservation* o, bool face, double t) {
    Session& s = g_session;
    last_t_ = t;
    ++s.frames;
    if (face) {
      ++s.with_face;
      s.gap_from_s = -1;
      const HeadPose& p = o->pose;
      if (p.valid) s.poses.push_back({t - s.take_start_s, p.pitch_deg, p.yaw_deg, p.roll_deg, p.tx, p.ty, p.tz});
    } else {
      if (s.gap_from_s < 0) s.gap_from_s = t;
      if (t - s.gap_from_s > s.longest_gap_s) s.longest_gap_s = t - s.gap_from_s, s.worst_gap_from_s = s.gap_from_s;
    }
    if (s.frames % 5 != 1) return;  // brightness on every fifth frame is plenty
    const cv::Mat m = as_mat(f);
    cv::Rect r(0, 0, m.cols, m.rows);
    if (face) {
      r = cv::Rect(static_cast<int>(o->box[0]), static_cast<int>(o->box[1]), static_cast<int>(o->box[2]), static_cast<int>(o->box[3])) &
          cv::Rect(0, 0, m.cols, m.rows);
      if (r.area() == 0) r = cv::Rect(0, 0, m.cols, m.rows);
    }
    const cv::Scalar mean = cv::mean(m(r));
    s.gray_sum += f.format == PixelFormat::kGray8 ? mean[0] : 0.114 * mean[0] + 0.587 * mean[1] + 0.299 * mean[2];
    ++s.gray_n;
  }

  void draw(const VideoFrame& f, const FaceObservation* o, double t) {
    const Session& s = g_session;
    const cv::Mat src = as_mat(f);
    if (f.format == PixelFormat::kGray8) {
      cv::cvtColor(src, canvas_, cv::COLOR_GRAY2BGR);
    } else if (f.format == PixelFormat::kRgb8) {
      cv::cvtColor(src, canvas_, cv::COLOR_RGB2BGR);
    } else {
      src.copyTo(canvas_);
    }
    const double k = canvas_.rows / 480.0;
    const auto at = [&](double x, double y) { return cv::Point(static_cast<int>(x * k), static_cast<int>(y * k)); };
    const bool face = o != nullptr && o->success;
    if (face) {
      for (int i = 0; i < kLandmarks; ++i) {
        cv::circle(canvas_, cv::Point(static_cast<int>(o->landmarks[static_cast<std::size_t>(2 * i)]), static_cast<int>(o->landmarks[static_cast<std::size_t>(2 * i + 1)])),
                   std::max(1, static_cast<int>(k * 1.5)), cv::Scalar(80, 255, 80), cv::FILLED, cv::LINE_AA);
      }
      for (int e = 0; e < 2; ++e) {
        const float x = o->pupils[static_cast<std::size_t>(2 * e)], y = o->pupils[static_cast<std::size_t>(2 * e + 1)];
        if (std::isfinite(x) && std::isfinite(y)) cv::circle(canvas_, cv::Point(static_cast<int>(x), static_cast<int>(y)), std::max(2, static_cast<int>(3 * k)), cv::Scalar(255, 255, 0), 1, cv::LINE_AA);
      }
    }
    // A band at the top: the face light, the step, the expression and the sentence.
    cv::rectangle(canvas_, cv::Rect(0, 0, canvas_.cols, static_cast<int>(74 * k)), cv::Scalar(30, 30, 30), cv::FILLED);
    cv::circle(canvas_, at(22, 22), static_cast<int>(10 * k), face ? cv::Scalar(60, 200, 60) : cv::Scalar(60, 60, 220), cv::FILLED, cv::LINE_AA);
    const auto text = [&](const std::string& str, double x, double y, double size, cv::Scalar c, int w = 1) {
      cv::putText(canvas_, str, at(x, y), cv::FONT_HERSHEY_SIMPLEX, size * k, c, std::max(1, static_cast<int>(w * k)), cv::LINE_AA);
    };
    text(fmt::format("{} of {}: look {}", s.index + 1, s.count, s.expression), 42, 30, 0.75, cv::Scalar(255, 255, 255), 2);
    text(face ? "face found" : "no face", canvas_.cols / k - 120, 30, 0.55, face ? cv::Scalar(60, 200, 60) : cv::Scalar(60, 60, 220));
    text("say: \"" + s.sentence + "\"", 14, 62, 0.55, cv::Scalar(220, 220, 220));
    // The microphone level, at the bottom: −60 .. 0 dBFS.
    const double level = std::clamp((g_session.level_at(t) + 60) / 60, 0.0, 1.0);
    const int bar_y = canvas_.rows - static_cast<int>(22 * k);
    cv::rectangle(canvas_, cv::Rect(at(14, 0).x, bar_y, static_cast<int>(200 * k), static_cast<int>(10 * k)), cv::Scalar(60, 60, 60), cv::FILLED);
    cv::rectangle(canvas_, cv::Rect(at(14, 0).x, bar_y, static_cast<int>(200 * k * level), static_cast<int>(10 * k)),
                  level > 0.9 ? cv::Scalar(60, 60, 220) : cv::Scalar(60, 200, 60), cv::FILLED);
    text("mic", 220, canvas_.rows / k - 12, 0.45, cv::Scalar(220, 220, 220));
    // The state.
    const cv::Point mid(canvas_.cols / 2, canvas_.rows / 2);
    switch (state_) {
      case State::kWaiting:
        text("space: start the take", canvas_.cols / k / 2 - 130, canvas_.rows / k - 40, 0.7, cv::Scalar(255, 255, 255), 2);
        break;
      case State::kCountdown: {
        const int n = std::max(1, static_cast<int>(std::ceil(kCountdownS - (t - since_))));
        cv::putText(canvas_, std::to_string(n), mid + cv::Point(static_cast<int>(-30 * k), static_cast<int>(40 * k)), cv::FONT_HERSHEY_DUPLEX,
                    4 * k, cv::Scalar(255, 255, 255), static_cast<int>(6 * k), cv::LINE_AA);
        break;
      }
      case State::kRecording:
        cv::circle(canvas_, at(canvas_.cols / k - 30, 100), static_cast<int>(11 * k), cv::Scalar(40, 40, 230), cv::FILLED, cv::LINE_AA);
        text(fmt::format("REC {:.1f} s", t - s.take_start_s), canvas_.cols / k - 150, 106, 0.6, cv::Scalar(40, 40, 230), 2);
        text("space: stop (or stay silent)", canvas_.cols / k / 2 - 150, canvas_.rows / k - 40, 0.6, cv::Scalar(255, 255, 255), 1);
        break;
      case State::kReview:
        text("Enter: accept    R: retake", canvas_.cols / k / 2 - 150, canvas_.rows / k - 40, 0.7, cv::Scalar(255, 255, 255), 2);
        break;
    }
  }

  // One PNG per state the first time it is shown (recording: 1 s in), for the README's screenshots: the window's
  // image, drawn also without a window (the scripted mode).
  void snapshot(double t) {
    const Session& s = g_session;
    if (s.snapshots.empty()) return;
    const char* names[] = {"waiting", "countdown", "recording", "review"};
    const int i = static_cast<int>(state_);
    if (saved_[i] || (state_ == State::kRecording && t - s.take_start_s < 1.0)) return;
    saved_[i] = true;
    cv::imwrite((fs::path(s.snapshots) / fmt::format("enroll_{}_{}.png", s.expression, names[i])).string(), canvas_);
  }

  State state_ = State::kWaiting;
  double since_ = 0, last_t_ = 0;
  bool saved_[4] = {};
  cv::Mat canvas_;
};

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) {
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

std::string quoted(const std::string& s) {
  std::string o = "\"";
  for (char c : s) o += (c == '"' || c == '\\') ? std::string("\\") + c : std::string(1, c);
  return o + "\"";
}

// The take's graph: the devices (or the files), the tracker, the recorder and the two enroll nodes.
std::string take_graph(const EnrollArgs& a, std::size_t i, const fs::path& dir) {
  const bool files = !a.camera_files.empty();
  const bool replay = files && a.scripted;  // files with the window: live, as the devices would be
  std::string g = fmt::format("description = \"moodflow enroll: one take\"\nmode = \"{}\"\n", replay ? "replay" : "live");
  if (files) {
    g += fmt::format("[[node]]\nid = \"cam\"\ntype = \"video_file\"\npath = {}\nloop = {}\n", quoted(a.camera_files[i]),
                     replay ? "false" : "true");
    g += fmt::format("[[node]]\nid = \"mic\"\ntype = \"audio_file\"\npath = {}\n", quoted(a.mic_files[i]));
  } else {
    g += fmt::format("[[node]]\nid = \"cam\"\ntype = \"v4l2_camera\"\ndevice = {}\nwidth = 640\nheight = 480\nfps = 30\n", quoted(a.camera));
    g += fmt::format("[[node]]\nid = \"mic\"\ntype = \"portaudio_input\"\n{}", a.mic.empty() ? "" : "device = " + quoted(a.mic) + "\n");
  }
  g += "[[node]]\nid = \"track\"\ntype = \"face_tracker\"\n";
  g += replay ? "in = { frames = \"cam.frames\" }\n" : "cascade_levels = 7\nin = { frames = { from = \"cam.frames\", policy = \"latest\" } }\n";
  g += "[[node]]\nid = \"view\"\ntype = \"enroll_view\"\nin = { frames = \"cam.frames\", face = \"track.face\" }\n";
  g += "[[node]]\nid = \"voice\"\ntype = \"enroll_audio\"\nin = { audio = \"mic.audio\" }\n";
  g += fmt::format("[[node]]\nid = \"rec\"\ntype = \"recorder\"\ndir = {}\naudio_format = \"pcm16\"\nin = {{ video = \"view.frames\", audio = \"voice.audio\" }}\n",
                   quoted(dir.string()));
  return g;
}

// Scripted mode: where the take ends — 0.8 s after the voice in the audio file ends (the same detector as live).
double planned_stop(const std::string& wav, double max_s) {
  const training::Audio au = training::decode_audio(wav);
  if (au.rate <= 0) return -1;
  VoiceDetector vad;
  const std::size_t block = static_cast<std::size_t>(au.rate / 50);  // 20 ms
  double first = -1, last = -1;
  for (std::size_t i = 0; i + block <= au.samples.size(); i += block) {
    AudioBlock b;
    b.samples.assign(au.samples.begin() + static_cast<std::ptrdiff_t>(i), au.samples.begin() + static_cast<std::ptrdiff_t>(i + block));
    const double t = static_cast<double>(i) / au.rate;
    if (vad.voiced(t, block_db(b))) {
      if (first < 0) first = t;
      last = t;
    }
  }
  if (last < 0) return std::min(max_s, static_cast<double>(au.samples.size()) / au.rate);
  return std::min(max_s, std::max(last + kEndAfterVoiceS, kMinTakeS));
}

// Why a take cannot be trained on, or "".
std::string refusal(const Session& s) {
  const double gray = s.gray_n > 0 ? s.gray_sum / s.gray_n : 255;
  if (s.frames == 0) return "no frames came from the camera";
  if (gray < kDarkGray) return fmt::format("the face is too dark to track (mean gray {:.0f} of 255): add light in front of you", gray);
  if (s.with_face == 0) return "no face was found: face the camera, the whole face in the image";
  if (s.longest_gap_s > kMaxNoFaceS) {
    return fmt::format("no face for {:.1f} s (from {:.1f} s into the take): stay in view", s.longest_gap_s, s.worst_gap_from_s - s.take_start_s);
  }
  if (s.peak_db < kSilentDb) return fmt::format("the microphone is silent (its loudest moment {:.0f} dBFS): check it is the right one and not muted", s.peak_db.load());
  return "";
}

// The verdict's recognition: train on the first 60% of each take's frames, recognise the rest by their mean e.
struct Recognised {
  std::vector<int> predicted;  // per take
  std::vector<int> held_out;   // frames recognised
};
Result<Recognised> recognise_held_out(const std::vector<std::pair<std::string, std::string>>& takes, const std::string& reference) {
  std::vector<training::TrackedClip> clips;
  training::Use use;
  for (const auto& [expr, video] : takes) {
    const auto frames = training::decode_video(video);
    auto t = training::track(expr, frames);
    if (!t) return t.status();
    const int n_train = static_cast<int>(0.6 * static_cast<double>(frames.size()));
    use.emplace_back();
    for (int d : t->decoded_index) use.back().push_back(d < n_train);
    clips.push_back(std::move(*t));
  }
  auto fm = training::fit_face(clips, use);
  if (!fm) return fm.status();
  auto configured = training::configure(*fm, clips);
  if (!configured) return configured.status();
  auto b = training::fit_bilinear(clips, *configured, use, reference);
  if (!b) return b.status();
  Recognised r;
  for (std::size_t c = 0; c < clips.size(); ++c) {
    std::vector<Eigen::VectorXd> ys;
    for (std::size_t i = 0; i < use[c].size(); ++i)
      if (!use[c][i]) ys.push_back(configured->y[c].row(static_cast<Eigen::Index>(i)).transpose());
    const training::Recognition rec = training::recognise(b->model, ys, 1.0);
    r.predicted.push_back(rec.predicted);
    r.held_out.push_back(rec.frames);
  }
  return r;
}

std::atomic<bool>* g_take_stop = nullptr;
void on_stop_signal(int sig) {
  g_signal = sig;
  if (g_interrupt.exchange(true)) _exit(128 + sig);
  if (g_take_stop != nullptr) g_take_stop->store(true);
}

}  // namespace

MOODFLOW_REGISTER_NODE(enroll_view, EnrollView);
MOODFLOW_REGISTER_NODE(enroll_audio, EnrollAudio);

int cmd_enroll(const EnrollArgs& a) {
  // Each step's line as it happens, also into a pipe or a log (a script waits for "take 2 of 3").
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  const std::vector<std::string> expressions = split(a.expressions);
  const auto fail = [](int code, const std::string& msg) {
    fmt::print(stderr, "moodflow enroll: {}\n", msg);
    return code;
  };
  if (expressions.size() < 2) return fail(2, "--expressions needs two or more (the same sentence in each)");
  for (std::size_t i = 0; i < expressions.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (expressions[i] == expressions[j]) return fail(2, fmt::format("--expressions names '{}' twice", expressions[i]));
  const bool files = !a.camera_files.empty() || !a.mic_files.empty();
  const bool replay = files && a.scripted;  // the files as a replay; with the window they play live
  if (files && (a.camera_files.size() != expressions.size() || a.mic_files.size() != expressions.size())) {
    return fail(2, fmt::format("--camera-file and --mic-file need one file each per expression ({}: {})", expressions.size(), a.expressions));
  }
  for (const auto& f : a.camera_files) if (!inputs_exist("enroll", {{"--camera-file", f}})) return 2;
  for (const auto& f : a.mic_files) if (!inputs_exist("enroll", {{"--mic-file", f}})) return 2;
  const bool window = !a.scripted || a.window;
  if (const std::string why = window ? output::display_problem() : ""; !why.empty()) {
    return fail(2, fmt::format("no display for the enrolment window ({}): run it in a desktop session, or use --auto with "
                               "--camera-file and --mic-file", why));
  }
  const fs::path bundle(a.out);
  const fs::path takes_dir = bundle / "takes";
  std::error_code ec;
  fs::create_directories(takes_dir, ec);
  if (ec) return fail(1, fmt::format("{}: cannot create: {}", takes_dir.string(), ec.message()));
  if (!a.snapshots.empty()) fs::create_directories(a.snapshots, ec);

  Session& s = g_session;
  s.sentence = a.sentence;
  s.count = static_cast<int>(expressions.size());
  s.scripted = a.scripted;
  // Closed on every way out of this function, before the display thread ends with the process's statics.
  std::unique_ptr<output::Window> window_owner;
  if (window) window_owner = std::make_unique<output::Window>("moodflow enroll");
  s.window = window_owner.get();
  s.max_s = a.duration > 0 ? a.duration : 20;
  s.snapshots = a.snapshots;
  g_take_stop = &s.stop;
  install_stop_handler(on_stop_signal);

  struct Take {
    std::string expression;
    fs::path dir;
    int frames = 0, with_face = 0;
    double seconds = 0;
  };
  std::vector<Take> takes;
  fmt::print("enrolling {} expressions: {}\nthe sentence: \"{}\"\n", expressions.size(), a.expressions, a.sentence);
  for (std::size_t i = 0; i < expressions.size();) {
    s.reset_take();
    s.expression = expressions[i];
    s.index = static_cast<int>(i);
    s.planned_stop_s = replay ? planned_stop(a.mic_files[i], s.max_s) : -1;
    const fs::path dir = takes_dir / expressions[i];
    fs::remove_all(dir, ec);
    Diagnostics d;
    auto g = load_graph_string(take_graph(a, i, dir), "enroll take", {}, d);
    if (!g) return fail(1, "the take's graph: " + d.format());
    RunOptions opt;
    opt.interrupt = &s.stop;
    fmt::print("take {} of {}: {}{}\n", i + 1, expressions.size(), expressions[i],
               replay ? fmt::format(" ({}, until {:.2f} s)", a.camera_files[i], s.planned_stop_s) : " (space to start)");
    const RunReport rep = run_graph(*g, opt);
    if (!report_run(rep)) return fail(1, fmt::format("take {} ({}) failed", i + 1, expressions[i]));
    if (g_interrupt.load()) return fail(128 + g_signal.load(), "interrupted; the takes so far are in " + takes_dir.string());
    if (s.result == TakeResult::kQuit || s.result == TakeResult::kClosed) {
      return fail(1, fmt::format("stopped ({}); the takes so far are in {}",
                                 s.result == TakeResult::kClosed ? "the window was closed" : "Esc", takes_dir.string()));
    }
    if (s.result == TakeResult::kRetake || s.result == TakeResult::kNone) {
      fmt::print("  retake\n");
      continue;
    }
    if (const std::string why = refusal(s); !why.empty()) {
      if (a.scripted) return fail(1, fmt::format("take {} ({}) refused: {}", i + 1, expressions[i], why));
      fmt::print("  refused: {}; again\n", why);
      continue;
    }
    takes.push_back({expressions[i], dir, s.frames, s.with_face, s.take_stop_s - s.take_start_s});
    {  // The take's head pose, for the head-motion database (with its speech).
      std::ofstream pose(dir / "pose.csv");
      pose << "frame,time_s,pitch_deg,yaw_deg,roll_deg,tx,ty,tz\n";
      for (std::size_t k = 0; k < s.poses.size(); ++k) {
        const auto& p = s.poses[k];
        pose << fmt::format("{},{:.6f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f}\n", k, p[0], p[1], p[2], p[3], p[4], p[5], p[6]);
      }
    }
    fmt::print("  accepted: {:.1f} s, a face on {} of {} frames\n", takes.back().seconds, s.with_face, s.frames);
    ++i;
  }
  install_signal_handlers();
  g_take_stop = nullptr;
  s.window = nullptr;  // the takes are done: training and the verdict are in the terminal
  window_owner.reset();

  // The training file, then training.
  const fs::path training = takes_dir / "training.toml";
  {
    std::ofstream f(training);
    f << "# written by moodflow enroll; `moodflow train " << training.string() << " --out DIR` trains it again\n";
    f << "reference = " << quoted(takes.front().expression) << "\n";
    for (const Take& t : takes) {
      f << "[[clip]]\nexpression = " << quoted(t.expression) << "\nvideo = " << quoted(t.expression + "/video.mkv")
        << "\naudio = " << quoted(t.expression + "/audio.wav") << "\n";
    }
    for (const Take& t : takes) {  // the takes' speech and head pose: the head-motion database
      f << "[[headmotion]]\naudio = " << quoted(t.expression + "/audio.wav") << "\npose = " << quoted(t.expression + "/pose.csv") << "\n";
    }
  }
  if (const int rc = cmd_train(training.string(), bundle.string()); rc != 0) return rc;

  // The verdict.
  std::vector<std::pair<std::string, std::string>> tv;
  for (const Take& t : takes) tv.emplace_back(t.expression, (t.dir / "video.mkv").string());
  auto rec = recognise_held_out(tv, takes.front().expression);
  fmt::print("\nverdict:\n");
  int recognised = 0;
  for (std::size_t i = 0; i < takes.size(); ++i) {
    const Take& t = takes[i];
    std::string r = "not checked";
    if (rec && i < rec->predicted.size()) {
      const int p = rec->predicted[i];
      const bool own = p == static_cast<int>(i);
      recognised += own;
      r = own ? fmt::format("recognised as {} on its held-out {} frames", t.expression, rec->held_out[i])
              : fmt::format("recognised as {} on its held-out {} frames: act it more strongly and enrol again", p >= 0 ? takes[static_cast<std::size_t>(p)].expression : "nothing",
                            rec->held_out[i]);
    }
    fmt::print("  {:10} {:5.1f} s, tracked {:4} of {:4} frames, {}\n", t.expression, t.seconds, t.with_face, t.frames, r);
  }
  if (!rec) fmt::print("  (the held-out check failed: {})\n", rec.status().message());
  fmt::print("{} of {} takes recognised as their own expression\n", recognised, takes.size());
  fmt::print("\nstart the puppet with this bundle:\n  moodflow run graphs/webcam_puppet.toml --arg performer={}\n", bundle.string());
  return 0;
}

}  // namespace moodflow::app
