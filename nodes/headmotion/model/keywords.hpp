// Spoken affirmations and negations, streaming: CMU PocketSphinx's keyword spotting (Debian libpocketsphinx-dev,
// the US English model of pocketsphinx-en-us) on mono speech at any rate, resampled to its 16 kHz by libsamplerate.
// Each hit gives the word, its gesture (affirmation → nod, negation → shake), and its start and end (seconds from the
// first sample pushed). PocketSphinx reports a keyword once its last phone has been decoded, 0.2-0.5 s after the
// word starts. Its segment frames are sometimes past the audio decoded so far, so a hit's start and end are held
// within [reported − max_word_s, reported]: a hit never starts more than `max_word_s` before the audio pushed so
// far (what the keyword_spotter node promises downstream).
#pragma once

#include <memory>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

#include "headmotion/model/gesture.hpp"

namespace moodflow::headmotion {

struct KeywordSpec {
  std::string word;  // in the model's dictionary (cmudict), lower case
  Gesture gesture = Gesture::kNone;
  double threshold = 1e-20;  // PocketSphinx's kws threshold: larger finds fewer (fewer false alarms)
};

// The default list: yes, yeah, right, exactly (nods); no, not, never (shakes), with thresholds
// (docs/headmotion.md says how they were chosen).
std::vector<KeywordSpec> default_keywords();

struct KeywordOptions {
  std::vector<KeywordSpec> keywords = default_keywords();
  std::string model_dir = "/usr/share/pocketsphinx/model/en-us";  // holds en-us/ (the acoustic model) and cmudict-en-us.dict
  double max_word_s = 1.0;
};

struct KeywordHit {
  std::string word;
  Gesture gesture = Gesture::kNone;
  double start_s = 0, end_s = 0;  // from the first sample pushed
  double found_s = 0;             // how much audio had been pushed when it was reported
};

class KeywordSpotter {
 public:
  static Result<std::unique_ptr<KeywordSpotter>> create(double sample_rate, const KeywordOptions& o = {});
  ~KeywordSpotter();
  KeywordSpotter(const KeywordSpotter&) = delete;
  KeywordSpotter& operator=(const KeywordSpotter&) = delete;

  // Mono samples in [−1, 1]; hits found are appended to `out`.
  Status push(const float* samples, std::size_t n, std::vector<KeywordHit>& out);
  // The end of the speech: what the decoder still holds.
  Status finish(std::vector<KeywordHit>& out);
  // Seconds of audio pushed so far.
  double pushed_s() const noexcept;
  // Every hit from now on starts at or after this time (pushed_s − max_word_s, never decreasing).
  double settled_s() const noexcept;

 private:
  struct Impl;
  explicit KeywordSpotter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace moodflow::headmotion
