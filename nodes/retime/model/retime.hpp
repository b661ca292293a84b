// Retiming: aligns two recordings of the same text (a take, and the same words spoken again, perhaps in another
// emotion) and gives the time map t_source(t_new) that plays the take on the new speech's timing (paper §6: "the
// timing of the final animation is warped to match the new speech").
//
// Features, per 10 ms frame: 12 MFCCs (common/mfcc.hpp), the frame's log energy, and the deltas of all 13 (a
// ±2-frame regression), each normalised to zero mean and unit variance over the recording's speech, so that a
// louder or brighter voice does not count as other words. Voice activity: a frame is speech when its energy is
// above floor + 30% of (peak − floor) (floor and peak: the 10th and 95th percentiles of the recording's frame
// energies); leading and trailing silence are trimmed (first and last run of 3 speech frames in 5, 30 ms kept
// outside), and a *pause* is a frame below floor + 20% of that range.
//
// Alignment: dynamic time warping of the two speech parts with symmetric steps (1,1), (1,2), (2,1), (1,3), (3,1)
// (local slope within [1/3, 3]: emotional speech draws a stressed vowel out to more than twice its neutral length,
// which the Sakoe–Chiba P = 1/2 pattern's [1/2, 2] cannot follow) inside a band on normalised time
// (|i/n − j/m| ≤ band). Where both takes pause, the path may also run horizontally or vertically,
// so a pause that is longer in one take than in the other is held (the face waits) or skipped; outside a pause
// it can never stall. Every step pays the distance of each frame it enters (the symmetric weights), and the
// path's mean distance per frame of both takes, over the mean distance of all the frame pairs in the band, is the
// alignment cost: 0 for identical recordings, near 1 for a path no better than chance. Time O(n × band × m), memory O(n × band × m) bytes
// for the path's steps plus a few rows.
//
// The map: for every 10 ms frame of the new recording (its whole length), the source time, the mean of the
// source frames the path pairs with it, smoothed over 50 ms; monotone non-decreasing. Before and after the speech
// it runs at slope 1 from the speech's ends, clamped to the source's length.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <string>
#include <vector>

#include "moodflow/status.hpp"

namespace moodflow::retime {

constexpr double kStepS = 0.01;  // the features' and the map's frame step

// The frame features of one recording, and where its speech is.
struct SpeechFeatures {
  Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> features;  // frames × 26, normalised
  std::vector<double> energy_db;
  std::vector<std::uint8_t> pause;  // 1 where the frame is a pause (see above)
  int speech_begin = 0, speech_end = 0;  // frames [begin, end) from the first to the last speech
  double duration_s = 0;
};

// Mono samples at `rate` Hz (8 kHz .. 192 kHz); `band_limit_hz` caps the mel bands (both takes of a pair must use
// the same: align_audio() takes the lower Nyquist of the two). Errors: an unusable rate, non-finite samples, less
// than 0.1 s of audio, no speech (silence, or a level too even to tell speech from silence).
Result<SpeechFeatures> speech_features(const std::vector<float>& mono, int rate, double band_limit_hz = 7600);

// t_source at t_new = new_start_s + k · kStepS, k = 0 .. size − 1. align() works in sample time (both recordings
// from 0); align_recordings() (recordings.hpp) puts the map into each file's own time base, where its frames and
// audio are stamped.
struct TimeMap {
  std::vector<double> source_s;
  double new_start_s = 0;                      // the new recording's first sample, in its time base
  double source_start_s = 0, source_end_s = 0;  // the source recording's first and last sample, in its time base
  double new_duration_s() const noexcept { return static_cast<double>(source_s.size()) * kStepS; }
  // Frames of the new recording at `fps` (at least 1): what the retime node emits.
  std::int64_t frames_at(double fps) const noexcept {
    return std::max<std::int64_t>(1, static_cast<std::int64_t>(new_duration_s() * fps + 1e-6));
  }
  // Linear between entries; before the first and after the last at slope 1, clamped to the source's span.
  double at(double t_new) const noexcept;
  // Moves the map from sample time into the recordings' own time bases.
  void shift(double source_start, double new_start) noexcept;
};

struct AlignOptions {
  double band = 0.25;  // Sakoe–Chiba band on normalised time (1: none)
};

struct Alignment {
  TimeMap map;
  double cost = 0;                 // the path's mean distance per frame over the band's mean distance (see above)
  double linear_deviation_ms = 0;  // mean |map − a linear stretch of the speech onto the speech|, over the speech
  double rate_p5 = 1, rate_p95 = 1;  // the source's local rate against the new speech (d t_source / d t_new) over 100 ms
  double longest_hold_s = 0;       // the longest time the source stands still (in pauses only)
  double source_speech_s[2] = {0, 0}, new_speech_s[2] = {0, 0};  // where each take's speech begins and ends
};

// Above this cost, the two recordings are most likely not the same text (measured on real speech: docs/retime.md).
constexpr double kDifferentTextCost = 0.78;

Result<Alignment> align(const SpeechFeatures& source, const SpeechFeatures& target, const AlignOptions& options = {});
Result<Alignment> align_audio(const std::vector<float>& source, int source_rate, const std::vector<float>& target,
                              int target_rate, const AlignOptions& options = {});

// The map as CSV: a header `t_new_s,t_source_s`, then one row per 10 ms (from the new recording's start, in its
// time base). Errors name the file (and the line).
Status write_map_csv(const TimeMap& map, const std::string& path);
Result<TimeMap> read_map_csv(const std::string& path);

}  // namespace moodflow::retime
