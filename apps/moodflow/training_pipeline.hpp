// The training pipeline of `moodflow train`, step by step, as a library: the command (train.cpp) runs it with
// progress bars and writes the bundle; the expression and retargeting tests and benches run the same steps on a
// part of each clip's frames and keep the rest for evaluation, so what they measure is what the command trains.
//
// Steps: decode a clip's video (video_file) and its audio (audio_file, mono 16 kHz); track it (face_tracker,
// defaults), keeping the frames with a face; fit the face model (Eq. 1–3) on the selected frames; configure every
// tracked frame (y, and the aligned shape for keyshapes); align the clips' selected frames on the reference clip
// (visual features, plus MFCCs where there is audio) and fit the bilinear model (Eq. 4); select keyshapes per clip.
// A selection (`Use`) is per clip, per tracked frame; empty means every frame.
#pragma once

#include <Eigen/Core>
#include <functional>
#include <moodflow/packet.hpp>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "bilinear/model/bilinear.hpp"
#include "bilinear/model/training.hpp"
#include "retarget/model/keyshapes.hpp"
#include "tracking/model/performer.hpp"

namespace moodflow::training {

using Tick = std::function<void()>;  // called once per unit of work (a frame; a decode step)

// Runs a source node to its end; returns what it sent on `port`.
std::vector<Packet> run_source(const std::string& type, const std::string& params, const char* port, const Tick& tick = {});
// Video frames between start and stop (s; stop 0: to the end).
std::vector<Packet> decode_video(const std::string& video, double start = 0, double stop = 0, const Tick& tick = {});

struct Audio {
  std::vector<float> samples;  // mono
  int rate = 0;                // 0: none decoded
};
Audio decode_audio(const std::string& path, int rate = 16000);

struct TrackedClip {
  std::string expression;
  int decoded = 0;                    // frames decoded
  std::vector<Packet> frames;         // the decoded frames with a face, in order
  std::vector<face::Points2> points;  // their landmarks
  std::vector<double> times;          // s: the frames' timestamps (from the container's start, less the clip's start)
  std::vector<int> decoded_index;     // each one's index among the decoded frames
  Audio audio;                        // the clip's speech (optional)
  double audio_offset = 0;            // s in the audio at timestamp 0 (the clip's start)
};

// face_tracker (defaults) over `frames`. Errors: the tracker does not open, or fails on a frame (named).
Result<TrackedClip> track(const std::string& expression, const std::vector<Packet>& frames, const Tick& tick = {});

using Use = std::vector<std::vector<bool>>;  // per clip, per tracked frame; empty: all

Result<face::PerformerModel> fit_face(const std::vector<TrackedClip>& clips, const Use& use, const face::PerformerOptions& options = {},
                                      const Tick& tick = {});

struct Configured {
  std::vector<Eigen::MatrixXd> y;                    // per clip: tracked frames × y dims
  std::vector<std::vector<Eigen::VectorXd>> shapes;  // per clip, per tracked frame: the aligned shape
};
Result<Configured> configure(const face::PerformerModel& face, const std::vector<TrackedClip>& clips, const Tick& tick = {});

struct Bilinear {
  bilinear::BilinearModel model;
  bilinear::AlignedTable table;
  std::vector<bilinear::Sequence> sequences;  // the selected frames' y (and MFCCs) per clip, as aligned
};
Result<Bilinear> fit_bilinear(const std::vector<TrackedClip>& clips, const Configured& configured, const Use& use, const std::string& reference,
                              const bilinear::FitOptions& options = {});

// Keyshapes per clip from the selected frames' shapes; FrameRef::clip is `names[c]` and FrameRef::frame the tracked
// frame's index.
Result<std::vector<retarget::KeyshapeSet>> select_keyshapes(const std::vector<TrackedClip>& clips, const Configured& configured, const Use& use,
                                                            const std::vector<std::string>& names, const retarget::KeyshapeOptions& options = {});

// The expression of a run of frames: each y factored in order (warm-started, with `prior`), e averaged over them,
// then the nearest of the model's expression vectors; also the mean ‖Δe‖ per frame (jitter). What the expression tests
// measure a held-out clip by, and `moodflow enroll`'s verdict.
struct Recognition {
  int predicted = -1;  // an expression of the model, or -1 (no frame solved)
  double jitter = 0;
  int frames = 0;
};
Recognition recognise(const bilinear::BilinearModel& model, const std::vector<Eigen::VectorXd>& ys, double prior);

}  // namespace moodflow::training
