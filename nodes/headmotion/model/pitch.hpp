// Pitch by Boersma's autocorrelation method (Boersma 1993, "Accurate short-term analysis of the fundamental
// frequency and the harmonics-to-noise ratio of a sampled sound"), as Praat's "To Pitch (ac)" with its defaults:
// per 10 ms frame, a Hanning window of 3 periods of the floor (local mean removed), the autocorrelation by FFT
// normalised by the window's own autocorrelation, local maxima above half the voicing threshold as candidates
// (frequency by parabolic interpolation, strength by windowed-sinc interpolation, refined by maximising the sinc
// interpolation), octave cost favouring high candidates, an unvoiced candidate whose strength grows with silence,
// and the path finder (Viterbi over the candidates with octave-jump and voiced/unvoiced transition costs).
//
// Streaming: PitchTracker takes samples in blocks of any size and emits frames as they are decided. The path
// finder runs fixed-lag: a frame is decided when `lag_frames` later frames have been seen (the backtrace from the
// best current state; default 20 frames = 200 ms), which on speech almost always equals the whole-utterance
// Viterbi decision (measured in the tests). Intensity is the frame's peak relative to the loudest sample so far
// (Praat uses the whole sound's: `set_global_peak` gives the same when it is known, as for files).
// Scratch is reused across frames; the frames awaiting the path finder's decision (at most lag + 1) each hold
// their candidate list.
#pragma once

#include <complex>
#include <cstdint>
#include <deque>
#include <moodflow/status.hpp>
#include <vector>

namespace moodflow::headmotion {

struct PitchOptions {
  double time_step = 0.01;        // s
  double floor = 75.0;            // Hz
  double ceiling = 600.0;         // Hz
  int max_candidates = 15;
  double silence_threshold = 0.03;
  double voicing_threshold = 0.45;
  double octave_cost = 0.01;
  double octave_jump_cost = 0.35;
  double voiced_unvoiced_cost = 0.14;
  int lag_frames = 20;            // fixed-lag path finder (streaming); ≤ 0: decide only at finish()
};

struct PitchFrame {
  double time = 0;        // s, centre of the frame, on the samples' time base (first sample at 0)
  double f0 = 0;          // Hz, 0 = unvoiced
  double strength = 0;    // the chosen candidate's strength (correlation, ≤ 1)
  double intensity = 0;   // local peak / global peak, 0..1
};

class PitchTracker;

// A whole recording at once, as Praat's "To Pitch (ac)" on a file: frames centred on its length, intensity against
// its own peak. What the head-motion database and the training report analyse.
Result<std::vector<PitchFrame>> pitch_of_utterance(const float* mono, std::size_t n, double sample_rate, const PitchOptions& options = {});

class PitchTracker {
 public:
  // Needs rate > 2 × ceiling... (the ceiling is clipped to the Nyquist frequency, as Praat does).
  static Result<PitchTracker> create(double sample_rate, const PitchOptions& options = {});

  // Frames are centred as Praat centres them on a sound of `total_samples` samples (Sampled_shortTermAnalysis:
  // as many frames as fit, placed symmetrically). Unknown length (live): frames start at half a window.
  void set_total_samples(std::int64_t n);
  void set_global_peak(double peak) { global_peak_ = peak; fixed_peak_ = peak > 0; }

  // Appends samples; decided frames are appended to `out`.
  void push(const float* samples, std::size_t n, std::vector<PitchFrame>& out);
  // No more samples: decides every remaining frame.
  void finish(std::vector<PitchFrame>& out);

  double window_seconds() const { return nwin_ / rate_; }
  // The time of the next frame to be emitted: nothing earlier will come (for a stream's timestamp bound).
  double next_time() const { return t1_ + static_cast<double>(first_pending_) * o_.time_step; }
  // The delay from a frame's centre to when it is emitted: half a window plus the path finder's lag.
  double latency_seconds() const { return 0.5 * nwin_ / rate_ + o_.lag_frames * o_.time_step; }

 private:
  struct Candidate {
    double f = 0, strength = 0;
  };
  struct Frame {
    double time = 0, intensity = 0;
    std::vector<Candidate> cands;
  };
  PitchTracker() = default;
  void analyse(double t, Frame& fr);   // candidates of one frame from the buffered samples
  void advance_viterbi(const Frame& fr);
  void emit(std::int64_t upto, std::vector<PitchFrame>& out);  // decide frames < upto by backtracking

  PitchOptions o_;
  double rate_ = 0, ceiling_ = 0;
  int nwin_ = 0, half_win_ = 0, nperiod_ = 0, half_period_ = 0, max_lag_ = 0, min_lag_ = 0, nfft_ = 0, brent_ixmax_ = 0;
  std::vector<double> window_, window_r_;
  std::vector<double> buf_;          // samples not yet consumed by every future frame
  std::int64_t buf_start_ = 0;       // index of buf_[0]
  std::int64_t total_ = -1;          // samples in the whole sound (−1 unknown)
  double t1_ = 0;                    // centre of frame 0
  std::int64_t next_frame_ = 0, frames_total_ = -1;
  double global_peak_ = 0;
  bool fixed_peak_ = false;
  // Viterbi state over frames not yet emitted.
  std::deque<Frame> frames_;         // frames_[0] is frame `first_pending_`
  std::deque<std::vector<double>> delta_;
  std::deque<std::vector<int>> psi_;
  std::int64_t first_pending_ = 0;
  // FFT scratch.
  std::vector<double> frame_, ac_, r_buf_;
  std::vector<std::complex<double>> spec_;
  std::vector<int> imax_, chosen_;  // per-frame scratch: candidate lags, backtracked choices
};

}  // namespace moodflow::headmotion
