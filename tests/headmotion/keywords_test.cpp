// Keyword spotting (headmotion/model/keywords.hpp) on speech with exact word times: sentences spoken word by word by
// espeak-ng (each word synthesised alone, its silence trimmed, the words joined with short gaps), so every word's
// start is known to the sample. The sentences hold the seven keywords and words that sound like them ("know", "note",
// "yet", "night", "now", "nevermore"…). Two voices: US English (the thresholds were set on it) and British English
// (held out). Streamed in 20 ms blocks at 22.05 kHz.
#include <gtest/gtest.h>

#include <sndfile.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "headmotion/model/keywords.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/prosody.hpp"

namespace moodflow::headmotion {
namespace {

namespace fs = std::filesystem;

struct Spoken {
  std::vector<float> samples;
  double rate = 22050;
  std::vector<std::pair<std::string, double>> words;  // word, start (s)
};

bool have_espeak() { return std::system("espeak-ng --version > /dev/null 2>&1") == 0; }

std::vector<float> say(const std::string& word, const std::string& voice, const fs::path& dir, double& rate) {
  const fs::path wav = dir / "w.wav";
  const std::string cmd = "espeak-ng -v " + voice + " -s 160 -w '" + wav.string() + "' '" + word + "'";
  if (std::system(cmd.c_str()) != 0) return {};
  SF_INFO info{};
  SNDFILE* f = sf_open(wav.c_str(), SFM_READ, &info);
  if (f == nullptr) return {};
  std::vector<float> s(static_cast<std::size_t>(info.frames));
  sf_readf_float(f, s.data(), info.frames);
  sf_close(f);
  rate = info.samplerate;
  // Trim silence: the first and last samples above 1% of the peak.
  float peak = 0;
  for (float v : s) peak = std::max(peak, std::abs(v));
  std::size_t b = 0, e = s.size();
  while (b < e && std::abs(s[b]) < 0.01f * peak) ++b;
  while (e > b && std::abs(s[e - 1]) < 0.01f * peak) --e;
  return {s.begin() + static_cast<std::ptrdiff_t>(b), s.begin() + static_cast<std::ptrdiff_t>(e)};
}

Spoken speak(const std::vector<std::string>& sentences, const std::string& voice) {
  const fs::path dir = fs::temp_directory_path() / ("moodflow_kws_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  Spoken out;
  for (const auto& sentence : sentences) {
    std::istringstream ws(sentence);
    std::string w;
    while (ws >> w) {
      const auto s = say(w, voice, dir, out.rate);
      out.words.emplace_back(w, static_cast<double>(out.samples.size()) / out.rate);
      out.samples.insert(out.samples.end(), s.begin(), s.end());
      out.samples.insert(out.samples.end(), static_cast<std::size_t>(0.06 * out.rate), 0.0f);  // between words
    }
    out.samples.insert(out.samples.end(), static_cast<std::size_t>(0.6 * out.rate), 0.0f);  // between sentences
  }
  fs::remove_all(dir);
  return out;
}

const std::vector<std::string> kSentences = {
    "yes I think so",         "I do not know",          "you are right about that", "that is exactly it",
    "no I would never say that", "yeah we can do it",   "I know the note",         "it is not yet night",
    "now we go home",         "he said yes",            "right then",              "never again",
    "no",                     "exactly",                "that is not true",        "the weather is nice today",
    "yeah",                   "nothing is known",       "a nice bright day",       "nevermore said the raven",
};

struct Score {
  int truth = 0, found = 0, hits = 0;
  double worst_start = 0, mean_latency = 0;
};

Score run(const Spoken& sp, std::vector<KeywordHit>& hits) {
  auto k = KeywordSpotter::create(sp.rate);
  EXPECT_TRUE(k) << k.status().message();
  if (!k) return {};
  const std::size_t block = static_cast<std::size_t>(0.02 * sp.rate);
  for (std::size_t i = 0; i < sp.samples.size(); i += block) {
    const std::size_t before = hits.size();
    EXPECT_TRUE((*k)->push(sp.samples.data() + i, std::min(block, sp.samples.size() - i), hits).is_ok());
    for (std::size_t h = before; h < hits.size(); ++h) EXPECT_GE(hits[h].start_s, (*k)->settled_s() - 1.0 - 1e-9);
  }
  EXPECT_TRUE((*k)->finish(hits).is_ok());
  Score s;
  const auto keywords = default_keywords();
  auto gesture_of = [&](const std::string& w) {
    for (const auto& k : keywords)
      if (k.word == w) return k.gesture;
    return Gesture::kNone;
  };
  std::vector<bool> used(hits.size(), false);
  for (const auto& [w, t] : sp.words) {
    const Gesture g = gesture_of(w);
    if (g == Gesture::kNone) continue;
    ++s.truth;
    // What the decoder bias needs: an affirmation or a negation at the word (yes heard as yeah still nods).
    for (std::size_t h = 0; h < hits.size(); ++h) {
      if (used[h] || hits[h].gesture != g || std::abs(hits[h].start_s - t) > 0.3) continue;
      used[h] = true;
      ++s.hits;
      s.worst_start = std::max(s.worst_start, std::abs(hits[h].start_s - t));
      s.mean_latency += hits[h].found_s - t;
      break;
    }
  }
  s.found = static_cast<int>(hits.size());
  if (s.hits > 0) s.mean_latency /= s.hits;
  return s;
}

TEST(KeywordSpotting, FindsAffirmationsAndNegationsInSpokenSentences) {
  if (!have_espeak()) GTEST_SKIP() << "needs espeak-ng (scripts/install-deps.sh installs it)";
  for (const std::string voice : {"en-us", "en-gb"}) {
    const Spoken sp = speak(kSentences, voice);
    if (const char* d = std::getenv("MOODFLOW_KWS_DUMP")) {
      SF_INFO info{};
      info.samplerate = static_cast<int>(sp.rate), info.channels = 1, info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_16;
      SNDFILE* f = sf_open((std::string(d) + "/" + voice + ".wav").c_str(), SFM_WRITE, &info);
      sf_writef_float(f, sp.samples.data(), static_cast<sf_count_t>(sp.samples.size()));
      sf_close(f);
    }
    std::vector<KeywordHit> hits;
    const Score s = run(sp, hits);
    std::printf("%s: %.2f s of speech;", voice.c_str(), static_cast<double>(sp.samples.size()) / sp.rate);
    for (const auto& [w, t] : sp.words) std::printf(" %s@%.2f", w.c_str(), t);
    std::printf("\n");
    const double recall = static_cast<double>(s.hits) / s.truth, precision = s.found ? static_cast<double>(s.hits) / s.found : 0;
    std::printf("%s: %d keywords spoken, %d found at their word (recall %.2f), %d reported (precision %.2f); start error up to %.3f s; "
                "reported %.2f s after the word starts on average\n",
                voice.c_str(), s.truth, s.hits, recall, s.found, precision, s.worst_start, s.mean_latency);
    for (const auto& h : hits) {
      std::printf("  %-8s %-5s %6.2f-%6.2f s (reported at %6.2f s)\n", h.word.c_str(), gesture_name(h.gesture), h.start_s, h.end_s, h.found_s);
      EXPECT_LE(h.start_s, h.end_s);
      EXPECT_LE(h.end_s, h.found_s + 1e-9);
      EXPECT_NE(h.gesture, Gesture::kNone) << h.word;
    }
    // Regression guards at the measured level (docs/headmotion.md: what PocketSphinx's spotting can and cannot do
    // here): en-us 6 of 15 found, 29 reported; en-gb 11 of 15, 34 reported. Not targets.
    EXPECT_GE(s.hits, voice == "en-us" ? 5 : 9) << voice;
    EXPECT_LE(s.found, 45) << voice;
    EXPECT_LE(s.mean_latency, 0.6) << voice;
  }
}

TEST(KeywordSpotting, RefusesWordsOutsideTheDictionaryAndBadRates) {
  KeywordOptions o;
  o.keywords = {{"yesss", Gesture::kNod, 1e-10}};
  auto k = KeywordSpotter::create(16000, o);
  ASSERT_FALSE(k);
  EXPECT_NE(k.status().message().find("'yesss' is not in"), std::string::npos) << k.status().message();
  EXPECT_FALSE(KeywordSpotter::create(100));
  o = {};
  o.model_dir = "/nonexistent";
  auto m = KeywordSpotter::create(16000, o);
  ASSERT_FALSE(m);
  EXPECT_NE(m.status().message().find("pocketsphinx-en-us"), std::string::npos);
}

}  // namespace
}  // namespace moodflow::headmotion

namespace moodflow::headmotion {
namespace {

// The keyword_spotter node: the espeak-ng sentences in 20 ms blocks give the library's hits as SpokenKeyword packets,
// stamped at their starts in order, each inside the audio, with the output's bound never past a later packet.
TEST(KeywordSpotterNode, EmitsTheSpottersHitsAtTheirStarts) {
  if (!have_espeak()) GTEST_SKIP() << "needs espeak-ng (scripts/install-deps.sh installs it)";
  const Spoken sp = speak({kSentences.begin(), kSentences.begin() + 8}, "en-gb");
  std::vector<KeywordHit> want;
  {
    auto k = KeywordSpotter::create(sp.rate);
    ASSERT_TRUE(k);
    const std::size_t block = static_cast<std::size_t>(0.02 * sp.rate);
    for (std::size_t i = 0; i < sp.samples.size(); i += block) ASSERT_TRUE((*k)->push(sp.samples.data() + i, std::min(block, sp.samples.size() - i), want).is_ok());
    ASSERT_TRUE((*k)->finish(want).is_ok());
  }
  ASSERT_GT(want.size(), 2u);
  auto node = testing::NodeHarness::create("keyword_spotter");
  ASSERT_TRUE(node) << node.status().message();
  ASSERT_TRUE((*node)->open().is_ok());
  const auto block = static_cast<std::int64_t>(0.02 * sp.rate);
  const Timestamp t0 = ts::from_seconds(5.0);  // a stream that does not start at 0
  for (std::int64_t at = 0; at < static_cast<std::int64_t>(sp.samples.size()); at += block) {
    AudioBlock a;
    a.sample_rate = static_cast<int>(sp.rate);
    a.first_sample = at;
    const auto n = std::min<std::int64_t>(block, static_cast<std::int64_t>(sp.samples.size()) - at);
    a.samples.assign(sp.samples.begin() + at, sp.samples.begin() + at + n);
    (*node)->push("audio", Packet::make<AudioBlock>(t0 + ts::from_seconds(static_cast<double>(at) / sp.rate), std::move(a)));
    const Status st = (*node)->run();
    ASSERT_TRUE(st.is_ok()) << st.message();
  }
  ASSERT_TRUE((*node)->finish().is_ok());
  const auto got = (*node)->output("keywords");
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    const auto& k = got[i].get<SpokenKeyword>();
    EXPECT_EQ(std::string(k.word), want[i].word);
    EXPECT_EQ(k.gesture, want[i].gesture == Gesture::kNod ? 1 : 2);
    EXPECT_NEAR(ts::to_seconds(k.start - t0), want[i].start_s, 1e-5);
    EXPECT_GE(got[i].timestamp(), k.start);
    if (i > 0) {
      EXPECT_GT(got[i].timestamp(), got[i - 1].timestamp());
    }
    EXPECT_LE(ts::to_seconds(k.end - t0), static_cast<double>(sp.samples.size()) / sp.rate + 1e-6);
  }
}

}  // namespace
}  // namespace moodflow::headmotion
