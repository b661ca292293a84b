// Keyword spotting on real speech (headmotion/model/keywords.hpp). There are no word times for the shared speech, so
// the reference is PocketSphinx's own full recognition (the US English language model, per utterance) of every
// shared recording with speech: the words it transcribes, and their times. Against it: how many affirmations and
// negations the speech holds, how many of them the streaming keyword spotter finds (same gesture within 0.5 s), how
// many of its reports are not in the transcript, and what both cost (one core). The transcript is itself a
// recogniser's guess, so the figures say how the two agree, not how either matches what was said.
//
//   bench_keywords OUT_MD                      the table (and OUT_MD.tsv: the transcript's keywords, file/time/word)
//   bench_keywords OUT_MD SCALE TSV            thresholds × SCALE, against the transcript cached in TSV (no recognition)
#include <fmt/format.h>
#include <pocketsphinx.h>
#include <samplerate.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <cstdlib>
#include <map>

#include "headmotion/model/keywords.hpp"
#include "io/model/av_reader.hpp"

using namespace moodflow::headmotion;
namespace fs = std::filesystem;

namespace {

struct Word {
  std::string w;
  double t;
};

// Full recognition, utterances cut where PocketSphinx's voice activity ends.
std::vector<Word> transcribe(const std::vector<float>& s, int rate) {
  std::vector<float> r(static_cast<std::size_t>(static_cast<double>(s.size()) * 16000.0 / rate) + 16);
  SRC_DATA d{};
  d.data_in = s.data(), d.input_frames = static_cast<long>(s.size()), d.data_out = r.data(), d.output_frames = static_cast<long>(r.size());
  d.src_ratio = 16000.0 / rate;
  src_simple(&d, SRC_SINC_FASTEST, 1);
  r.resize(static_cast<std::size_t>(d.output_frames_gen));
  std::vector<int16_t> pcm(r.size());
  for (std::size_t i = 0; i < r.size(); ++i) pcm[i] = static_cast<int16_t>(std::lround(std::clamp(r[i], -1.0f, 1.0f) * 32767));
  const std::string m = "/usr/share/pocketsphinx/model/en-us";
  cmd_ln_t* c = cmd_ln_init(nullptr, ps_args(), TRUE, "-hmm", (m + "/en-us").c_str(), "-dict", (m + "/cmudict-en-us.dict").c_str(), "-lm",
                            (m + "/en-us.lm.bin").c_str(), "-logfn", "/dev/null", nullptr);
  ps_decoder_t* ps = ps_init(c);
  std::vector<Word> out;
  ps_start_utt(ps);
  bool in = false;
  auto collect = [&] {
    for (ps_seg_t* g = ps_seg_iter(ps); g != nullptr; g = ps_seg_next(g)) {
      int sf = 0, ef = 0;
      ps_seg_frames(g, &sf, &ef);
      std::string w = ps_seg_word(g);
      if (w.empty() || w[0] == '<' || w[0] == '[') continue;
      if (const auto p = w.find('('); p != std::string::npos) w.resize(p);  // "the(2)": a pronunciation variant
      out.push_back({w, sf * 0.01});
    }
  };
  for (std::size_t i = 0; i < pcm.size(); i += 160) {
    ps_process_raw(ps, pcm.data() + i, std::min<std::size_t>(160, pcm.size() - i), FALSE, FALSE);
    const bool sp = ps_get_in_speech(ps);
    if (sp) in = true;
    if (!sp && in) {
      ps_end_utt(ps);
      collect();
      ps_start_utt(ps);
      in = false;
    }
  }
  ps_end_utt(ps);
  collect();
  ps_free(ps);
  cmd_ln_free_r(c);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2 && argc != 4) return 2;
  const double scale = argc == 4 ? std::atof(argv[2]) : 1.0;
  std::map<std::string, std::vector<Word>> cached;
  if (argc == 4) {
    std::ifstream in(argv[3]);
    std::string f, w;
    double t;
    while (in >> f >> t >> w) cached[f].push_back({w, t});
  }
  std::string tsv;
  const fs::path data = fs::path(MOODFLOW_SOURCE_DIR) / ".." / "shared" / "data";
  if (!fs::exists(data / "speech")) {
    std::fprintf(stderr, "needs ../shared/data/speech: not present\n");
    return 0;
  }
  std::vector<std::pair<std::string, fs::path>> files;
  for (const char* set : {"speech/codec2", "speech/evp", "speech/librivox-pocketsphinx", "speech/alsa-words", "hdtf/wav", "beat2"}) {
    std::vector<fs::path> v;
    for (const auto& e : fs::directory_iterator(data / set))
      if (e.path().extension() == ".wav" || e.path().extension() == ".flac") v.push_back(e.path());
    std::sort(v.begin(), v.end());
    for (const auto& p : v) files.emplace_back(set, p);
  }
  auto keywords = default_keywords();
  for (auto& k : keywords) k.threshold *= scale;
  KeywordOptions ko;
  ko.keywords = keywords;
  auto gesture_of = [&](const std::string& w) {
    for (const auto& k : keywords)
      if (k.word == w) return k.gesture;
    return Gesture::kNone;
  };
  struct Tally {
    double seconds = 0, lm_cpu = 0, kws_cpu = 0;
    int words = 0, in_transcript = 0, found = 0, reported = 0;
    std::map<std::string, int> per_word;
  };
  std::map<std::string, Tally> sets;
  Tally all;
  std::string detail;
  for (const auto& [set, p] : files) {
    auto audio = moodflow::media::decode_audio_track(p.string());
    if (!audio || audio->samples.empty() || audio->rate < 8000) continue;
    const std::vector<float>& s = audio->samples;
    const int rate = audio->rate;
    Tally t;
    t.seconds = static_cast<double>(s.size()) / rate;
    auto t0 = std::chrono::steady_clock::now();
    const auto words = argc == 4 ? cached[p.filename().string()] : transcribe(s, rate);
    t.lm_cpu = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    t0 = std::chrono::steady_clock::now();
    auto k = KeywordSpotter::create(rate, ko);
    if (!k) {
      std::fprintf(stderr, "%s\n", k.status().message().c_str());
      return 1;
    }
    std::vector<KeywordHit> hits;
    const std::size_t block = static_cast<std::size_t>(rate / 50);
    for (std::size_t i = 0; i < s.size(); i += block)
      if (!(*k)->push(s.data() + i, std::min(block, s.size() - i), hits).is_ok()) return 1;
    if (!(*k)->finish(hits).is_ok()) return 1;
    t.kws_cpu = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    t.words = static_cast<int>(words.size());
    t.reported = static_cast<int>(hits.size());
    std::vector<bool> used(hits.size(), false);
    for (const auto& w : words) {
      const Gesture g = gesture_of(w.w);
      if (g == Gesture::kNone) continue;
      ++t.in_transcript, ++t.per_word[w.w];
      tsv += fmt::format("{} {:.2f} {}\n", p.filename().string(), w.t, w.w);
      detail += fmt::format("{} {:.2f} s '{}'", p.filename().string(), w.t, w.w);
      for (std::size_t h = 0; h < hits.size(); ++h) {
        if (used[h] || hits[h].gesture != g || std::abs(hits[h].start_s - w.t) > 0.5) continue;
        used[h] = true, ++t.found;
        detail += fmt::format(": found ('{}' at {:.2f} s)", hits[h].word, hits[h].start_s);
        break;
      }
      detail += "\n";
    }
    Tally& st = sets[set];
    for (Tally* x : {&st, &all}) {
      x->seconds += t.seconds, x->lm_cpu += t.lm_cpu, x->kws_cpu += t.kws_cpu, x->words += t.words;
      x->in_transcript += t.in_transcript, x->found += t.found, x->reported += t.reported;
      for (const auto& [w, n] : t.per_word) x->per_word[w] += n;
    }
    std::fprintf(stderr, "%s: %.1f s, %d words, %d keywords in the transcript, %d found, %d reported\n", p.filename().c_str(), t.seconds, t.words,
                 t.in_transcript, t.found, t.reported);
  }
  std::string md = "| recordings | speech | words transcribed | keywords in the transcript | found by the spotter | spotter reports | reports not in the transcript | recognition cpu / real time | spotting cpu / real time |\n|---|---|---|---|---|---|---|---|---|\n";
  auto row = [&](const std::string& name, const Tally& t) {
    std::string words;
    for (const auto& [w, n] : t.per_word) words += fmt::format("{}{} {}", words.empty() ? "" : ", ", w, n);
    md += fmt::format("| {} | {:.0f} s | {} | {}{} | {} | {} | {} | {:.2f} | {:.3f} |\n", name, t.seconds, t.words, t.in_transcript,
                      words.empty() ? "" : " (" + words + ")", t.found, t.reported, t.reported - t.found, t.lm_cpu / t.seconds, t.kws_cpu / t.seconds);
  };
  for (const auto& [name, t] : sets) row(name, t);
  row("**all**", all);
  md += "\nKeywords in the transcript, and whether the spotter found them:\n\n~~~\n" + detail + "~~~\n";
  std::ofstream(argv[1]) << md;
  if (argc == 2) std::ofstream(std::string(argv[1]) + ".tsv") << tsv;
  std::fputs(md.c_str(), stdout);
  return 0;
}
