// Keyword spotting with PocketSphinx (see keywords.hpp).
#include "headmotion/model/keywords.hpp"

#include <pocketsphinx.h>
#include <samplerate.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <unistd.h>

namespace moodflow::headmotion {

std::vector<KeywordSpec> default_keywords() {
  return {{"yes", Gesture::kNod, 1e-10},   {"yeah", Gesture::kNod, 1e-10}, {"right", Gesture::kNod, 1e-10},
          {"exactly", Gesture::kNod, 1e-20}, {"no", Gesture::kShake, 1e-5},   {"not", Gesture::kShake, 1e-10},
          {"never", Gesture::kShake, 1e-15}};
}

struct KeywordSpotter::Impl {
  KeywordOptions o;
  double rate = 16000;
  cmd_ln_t* config = nullptr;
  ps_decoder_t* ps = nullptr;
  SRC_STATE* src = nullptr;
  std::string list_path;
  std::vector<float> in16;       // resampled, not yet decoded
  std::vector<float> out16;      // libsamplerate's output buffer (reused)
  std::vector<int16_t> pcm;
  std::int64_t decoded = 0;      // 16 kHz samples given to the decoder
  double pushed = 0, settled = 0;
  ~Impl() {
    if (ps != nullptr) ps_free(ps);
    if (config != nullptr) cmd_ln_free_r(config);
    if (src != nullptr) src_delete(src);
    if (!list_path.empty()) std::filesystem::remove(list_path);
  }
  // A hit from the decoder's segment: its frames (10 ms) count from the start of the stream, not of the utterance
  // (kws mode keeps counting across ps_start_utt); the word as listed (PocketSphinx pads it with spaces).
  KeywordHit hit(const char* word, int sf, int ef) const {
    KeywordHit h;
    h.word = word;
    while (!h.word.empty() && h.word.back() == ' ') h.word.pop_back();
    for (const auto& k : o.keywords)
      if (k.word == h.word) h.gesture = k.gesture;
    // The segment's frames are not always the audio's: this PocketSphinx (5prealpha) sometimes reports frames past
    // the audio decoded so far (tests/headmotion/keywords_test.cpp prints the raw hits). A word ends by the time it
    // is reported and starts at most max_word_s before, so both are held to that window.
    h.found_s = static_cast<double>(decoded) / 16000.0;
    const double lo = std::max(settled, h.found_s - o.max_word_s);
    h.end_s = std::clamp((ef + 1) * 0.01, lo, h.found_s);
    h.start_s = std::clamp(sf * 0.01, lo, h.end_s);
    return h;
  }
  // The words of the decoder's hypothesis, if it has one.
  bool collect(std::vector<KeywordHit>& out) const {
    int32 score = 0;
    if (ps_get_hyp(ps, &score) == nullptr) return false;
    for (ps_seg_t* g = ps_seg_iter(ps); g != nullptr; g = ps_seg_next(g)) {
      int sf = 0, ef = 0;
      ps_seg_frames(g, &sf, &ef);
      out.push_back(hit(ps_seg_word(g), sf, ef));
    }
    return true;
  }
  // Resamples n samples (end: and flushes the resampler) onto in16.
  Status resample(const float* samples, std::size_t n, bool end) {
    const double ratio = 16000.0 / rate;
    out16.resize(std::max<std::size_t>(4096, static_cast<std::size_t>(static_cast<double>(n) * ratio) + 64));
    SRC_DATA d{};
    float none = 0;
    d.data_in = n > 0 ? samples : &none;
    d.input_frames = static_cast<long>(n);
    d.end_of_input = end ? 1 : 0;
    d.src_ratio = ratio;
    for (;;) {
      d.data_out = out16.data();
      d.output_frames = static_cast<long>(out16.size());
      if (int e = src_process(src, &d); e != 0) return internal_error(std::string("libsamplerate: ") + src_strerror(e));
      in16.insert(in16.end(), out16.begin(), out16.begin() + d.output_frames_gen);
      d.data_in += d.input_frames_used;
      d.input_frames -= d.input_frames_used;
      if (d.output_frames_gen == 0 && (end || d.input_frames_used == 0)) break;  // flushed, or no progress
      if (!end && d.input_frames <= 0) break;
    }
    return Status::ok();
  }
  // Decodes what is buffered; a hit restarts the utterance (kws mode reports each keyword once that way).
  Status decode(std::vector<KeywordHit>& out, bool last) {
    const std::size_t block = 160;  // 10 ms
    std::size_t at = 0;
    for (; at + block <= in16.size() || (last && at < in16.size()); at += block) {
      const std::size_t n = std::min(block, in16.size() - at);
      pcm.resize(n);
      for (std::size_t i = 0; i < n; ++i) pcm[i] = static_cast<int16_t>(std::lround(std::clamp(in16[at + i], -1.0f, 1.0f) * 32767.0f));
      if (ps_process_raw(ps, pcm.data(), n, FALSE, FALSE) < 0) return internal_error("pocketsphinx: decoding failed");
      decoded += static_cast<std::int64_t>(n);
      if (collect(out)) {
        ps_end_utt(ps);
        ps_start_utt(ps);
      }
    }
    in16.erase(in16.begin(), in16.begin() + static_cast<std::ptrdiff_t>(std::min(at, in16.size())));
    settled = std::max(settled, static_cast<double>(decoded) / 16000.0 - o.max_word_s);
    return Status::ok();
  }
};

KeywordSpotter::KeywordSpotter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
KeywordSpotter::~KeywordSpotter() = default;

Result<std::unique_ptr<KeywordSpotter>> KeywordSpotter::create(double sample_rate, const KeywordOptions& o) {
  if (!(sample_rate >= 8000 && sample_rate <= 384000)) return invalid_argument("keyword spotting needs speech at 8-384 kHz");
  if (o.keywords.empty()) return invalid_argument("keyword spotting: no keywords");
  namespace fs = std::filesystem;
  const fs::path hmm = fs::path(o.model_dir) / "en-us", dict = fs::path(o.model_dir) / "cmudict-en-us.dict";
  if (!fs::exists(hmm / "mdef") || !fs::exists(dict))
    return not_found("keyword spotting: no PocketSphinx model in " + o.model_dir + " (Debian: pocketsphinx-en-us)");
  auto impl = std::make_unique<Impl>();
  impl->o = o;
  impl->rate = sample_rate;
  // The keyword list: one "word /threshold/" per line, each checked against the dictionary first (PocketSphinx
  // would only log an unknown word).
  {
    std::ifstream d(dict);
    std::vector<bool> found(o.keywords.size(), false);
    std::string line;
    while (std::getline(d, line)) {
      const std::string w = line.substr(0, line.find(' '));
      for (std::size_t k = 0; k < o.keywords.size(); ++k) found[k] = found[k] || w == o.keywords[k].word;
    }
    for (std::size_t k = 0; k < o.keywords.size(); ++k)
      if (!found[k]) return invalid_argument("keyword '" + o.keywords[k].word + "' is not in " + dict.string());
  }
  impl->list_path = (fs::temp_directory_path() / ("moodflow-kws-" + std::to_string(::getpid()) + "-" +
                                                   std::to_string(reinterpret_cast<std::uintptr_t>(impl.get())) + ".list")).string();
  {
    std::ofstream l(impl->list_path);
    for (const auto& k : o.keywords) {
      char t[32];
      std::snprintf(t, sizeof t, "%g", k.threshold);
      l << k.word << " /" << t << "/\n";
    }
    if (!l) return io_error("keyword spotting: cannot write " + impl->list_path);
  }
  impl->config = cmd_ln_init(nullptr, ps_args(), TRUE, "-hmm", hmm.c_str(), "-dict", dict.c_str(), "-kws", impl->list_path.c_str(),
                             "-logfn", "/dev/null", nullptr);
  if (impl->config == nullptr) return internal_error("pocketsphinx: bad configuration");
  impl->ps = ps_init(impl->config);
  if (impl->ps == nullptr) return internal_error("pocketsphinx: cannot load the model in " + o.model_dir);
  int err = 0;
  impl->src = src_new(SRC_SINC_FASTEST, 1, &err);
  if (impl->src == nullptr) return internal_error(std::string("libsamplerate: ") + src_strerror(err));
  if (ps_start_utt(impl->ps) < 0) return internal_error("pocketsphinx: cannot start");
  return std::unique_ptr<KeywordSpotter>(new KeywordSpotter(std::move(impl)));
}

Status KeywordSpotter::push(const float* samples, std::size_t n, std::vector<KeywordHit>& out) {
  Impl& m = *impl_;
  m.pushed += static_cast<double>(n) / m.rate;
  if (Status st = m.resample(samples, n, false); !st.is_ok()) return st;
  return m.decode(out, false);
}

Status KeywordSpotter::finish(std::vector<KeywordHit>& out) {
  Impl& m = *impl_;
  if (Status st = m.resample(nullptr, 0, true); !st.is_ok()) return st;
  if (Status st = m.decode(out, true); !st.is_ok()) return st;
  ps_end_utt(m.ps);
  m.collect(out);
  return Status::ok();
}

double KeywordSpotter::pushed_s() const noexcept { return impl_->pushed; }
double KeywordSpotter::settled_s() const noexcept { return impl_->settled; }

}  // namespace moodflow::headmotion
