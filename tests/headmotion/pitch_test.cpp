// The pitch tracker against Praat itself (Debian `praat`, run by tests/headmotion/praat_pitch.praat: "To Pitch (ac)"
// with Praat's defaults) on real speech: frame times identical, gross pitch error (> 20% off, on frames voiced in
// both) < 1%, voicing decision error ≤ 5%, per file; the streaming tracker (fixed-lag path finder, blocks of 10 ms)
// against the whole-utterance decision; and synthetic exact truth (a harmonic tone of known f0, silence).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sndfile.h>

#include "common/data.hpp"
#include "headmotion/model/pitch.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/prosody.hpp"

namespace moodflow::headmotion {
namespace {

namespace fs = std::filesystem;

struct Wav {
  std::vector<float> samples;
  int rate = 0;
};

Wav read_wav(const fs::path& p) {
  SF_INFO info{};
  SNDFILE* f = sf_open(p.c_str(), SFM_READ, &info);
  Wav w;
  if (f == nullptr) return w;
  std::vector<float> inter(static_cast<std::size_t>(info.frames * info.channels));
  sf_readf_float(f, inter.data(), info.frames);
  sf_close(f);
  w.rate = info.samplerate;
  w.samples.resize(static_cast<std::size_t>(info.frames));
  for (sf_count_t i = 0; i < info.frames; ++i) w.samples[static_cast<std::size_t>(i)] = inter[static_cast<std::size_t>(i * info.channels)];
  return w;
}

std::vector<PitchFrame> track(const Wav& w, int lag, std::size_t block) {
  PitchOptions o;
  o.lag_frames = lag;
  auto t = PitchTracker::create(w.rate, o);
  EXPECT_TRUE(t) << t.status().message();
  t->set_total_samples(static_cast<std::int64_t>(w.samples.size()));
  double mean = 0, peak = 0;
  for (float s : w.samples) mean += s;
  mean /= static_cast<double>(w.samples.size());
  for (float s : w.samples) peak = std::max(peak, std::abs(s - mean));
  t->set_global_peak(peak);
  std::vector<PitchFrame> out;
  for (std::size_t i = 0; i < w.samples.size(); i += block) t->push(w.samples.data() + i, std::min(block, w.samples.size() - i), out);
  t->finish(out);
  return out;
}

std::vector<std::pair<double, double>> praat(const fs::path& wav) {
  const fs::path out = fs::temp_directory_path() / ("moodflow_praat_" + std::to_string(::getpid()) + ".txt");
  const std::string cmd = "praat --run " + std::string(MOODFLOW_SOURCE_DIR) + "/tests/headmotion/praat_pitch.praat \"" +
                          wav.string() + "\" \"" + out.string() + "\"";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << "Praat (Debian package praat, installed by scripts/install-deps.sh): " << cmd;
  std::vector<std::pair<double, double>> r;
  std::ifstream in(out);
  double t, f;
  while (in >> t >> f) r.emplace_back(t, f);
  fs::remove(out);
  return r;
}

struct Score {
  double gpe = 0, vde = 0;
  int frames = 0, voiced_both = 0;
};

Score compare(const std::vector<PitchFrame>& ours, const std::vector<std::pair<double, double>>& ref) {
  Score s;
  EXPECT_EQ(ours.size(), ref.size());
  const std::size_t n = std::min(ours.size(), ref.size());
  int gross = 0, vmiss = 0;
  for (std::size_t i = 0; i < n; ++i) {
    EXPECT_NEAR(ours[i].time, ref[i].first, 1e-6) << i;
    const bool a = ours[i].f0 > 0, b = ref[i].second > 0;
    if (a != b) ++vmiss;
    if (a && b) {
      ++s.voiced_both;
      if (std::abs(ours[i].f0 - ref[i].second) > 0.2 * ref[i].second) ++gross;
    }
  }
  s.frames = static_cast<int>(n);
  s.gpe = s.voiced_both ? static_cast<double>(gross) / s.voiced_both : 0;
  s.vde = n ? static_cast<double>(vmiss) / static_cast<double>(n) : 0;
  return s;
}

void check_files(const std::vector<fs::path>& files) {
  for (const auto& f : files) {
    const Wav w = read_wav(f);
    ASSERT_GT(w.rate, 0) << f;
    const auto ref = praat(f);
    const auto ours = track(w, 20, 160);
    const Score s = compare(ours, ref);
    double fine = 0;
    int nfine = 0;
    for (std::size_t i = 0; i < std::min(ours.size(), ref.size()); ++i)
      if (ours[i].f0 > 0 && ref[i].second > 0 && std::abs(ours[i].f0 - ref[i].second) <= 0.2 * ref[i].second)
        fine += std::abs(ours[i].f0 - ref[i].second) / ref[i].second, ++nfine;
    std::printf("pitch vs Praat: %-28s %5d frames (%4d voiced in both): GPE %.2f%%, VDE %.2f%%, mean |df|/f %.3f%%\n",
                f.filename().c_str(), s.frames, s.voiced_both, 100 * s.gpe, 100 * s.vde, nfine ? 100 * fine / nfine : 0.0);
    EXPECT_LT(s.gpe, 0.01) << f;
    EXPECT_LE(s.vde, 0.05) << f;
  }
}

TEST(Pitch, AgreesWithPraatOnCremaD) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/wav16k");
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  check_files(files);
}

TEST(Pitch, AgreesWithPraatOnReadSpeech) {
  MOODFLOW_SHARED_DATA(dir, "speech/codec2");
  check_files({dir / "speech_orig_16k.wav", dir / "hts1a.wav", dir / "vk5qi.wav", dir / "morig.wav", dir / "forig.wav"});
}

TEST(Pitch, StreamingDecisionsMatchTheWholeUtterance) {
  MOODFLOW_SHARED_DATA(dir, "speech/codec2/speech_orig_16k.wav");
  const Wav w = read_wav(dir);
  const auto offline = track(w, 0, w.samples.size());
  for (int lag : {5, 10, 20}) {
    const auto live = track(w, lag, 160);
    ASSERT_EQ(live.size(), offline.size());
    int diff = 0;
    for (std::size_t i = 0; i < live.size(); ++i) diff += (live[i].f0 > 0) != (offline[i].f0 > 0) || std::abs(live[i].f0 - offline[i].f0) > 1e-9;
    std::printf("fixed-lag path finder, lag %2d frames: %d of %zu frames differ from the whole-utterance path\n", lag, diff, live.size());
    if (lag == 20) { EXPECT_LE(diff, static_cast<int>(live.size() / 200)); }  // ≤ 0.5% at the default lag
  }
}

TEST(Pitch, FindsTheF0OfAHarmonicToneAndNothingInSilence) {
  const int rate = 16000;
  for (double f0 : {90.0, 140.0, 220.0, 410.0}) {
    Wav w{std::vector<float>(rate), rate};
    for (int i = 0; i < rate; ++i) {
      double v = 0;
      for (int h = 1; h <= 5; ++h) v += std::sin(2 * std::numbers::pi * f0 * h * i / rate) / h;
      w.samples[static_cast<std::size_t>(i)] = static_cast<float>(0.3 * v);
    }
    std::fill(w.samples.begin() + rate / 2, w.samples.begin() + rate / 2 + rate / 5, 0.0f);  // 200 ms of silence
    const auto frames = track(w, 20, 256);
    int voiced = 0, wrong = 0, silent_voiced = 0;
    for (const auto& f : frames) {
      const bool in_silence = f.time > 0.5 + 0.03 && f.time < 0.7 - 0.03;
      if (in_silence) {
        silent_voiced += f.f0 > 0;
        continue;
      }
      if (f.time < 0.5 - 0.03 || f.time > 0.7 + 0.03) {
        ++voiced;
        wrong += !(std::abs(f.f0 - f0) < 0.002 * f0);
      }
    }
    EXPECT_EQ(wrong, 0) << f0 << " Hz: " << wrong << " of " << voiced;
    EXPECT_EQ(silent_voiced, 0) << f0;
  }
}


// The node: one packet per frame, stamped at the frame's centre on the audio's time base, non-decreasing; the same
// values as the library; a sample-rate change mid-stream is an error naming the time.
TEST(PitchTrackerNode, EmitsTheLibrarysFramesAtTheirTimes) {
  const int rate = 16000;
  Wav w{std::vector<float>(rate), rate};
  for (int i = 0; i < rate; ++i) w.samples[static_cast<std::size_t>(i)] = static_cast<float>(0.3 * std::sin(2 * std::numbers::pi * 150.0 * i / rate) + 0.1 * std::sin(2 * std::numbers::pi * 300.0 * i / rate));
  auto h = testing::NodeHarness::create("pitch_tracker", "");
  ASSERT_TRUE(h);
  ASSERT_TRUE((*h)->open().is_ok());
  const Timestamp start = 5'000'000;  // the stream starts at 5 s
  for (int b = 0; b < rate / 320; ++b) {
    AudioBlock a;
    a.sample_rate = rate;
    a.first_sample = b * 320;
    a.samples.assign(w.samples.begin() + b * 320, w.samples.begin() + (b + 1) * 320);
    (*h)->push("audio", Packet::make<AudioBlock>(start + ts::from_seconds(b * 320.0 / rate), std::move(a)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  const auto out = (*h)->output("pitch");
  // The library on the same samples (unknown length, as live).
  auto t = PitchTracker::create(rate);
  std::vector<PitchFrame> ref;
  t->push(w.samples.data(), w.samples.size(), ref);
  t->finish(ref);
  ASSERT_EQ(out.size(), ref.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    EXPECT_EQ(out[i].timestamp(), start + ts::from_seconds(ref[i].time)) << i;
    EXPECT_NEAR(out[i].get<PitchSample>().f0, ref[i].f0, 1e-3);
    if (i > 0) { EXPECT_GE(out[i].timestamp(), out[i - 1].timestamp()); }
  }
  int voiced = 0;
  for (const auto& p : out) voiced += std::abs(p.get<PitchSample>().f0 - 150.0f) < 1.0f;
  EXPECT_GT(voiced, static_cast<int>(out.size()) - 6);
  auto h2 = testing::NodeHarness::create("pitch_tracker", "");
  ASSERT_TRUE((*h2)->open().is_ok());
  AudioBlock first;
  first.sample_rate = rate;
  first.samples.assign(w.samples.begin(), w.samples.begin() + rate);
  (*h2)->push("audio", Packet::make<AudioBlock>(start, std::move(first)));
  ASSERT_TRUE((*h2)->run().is_ok());
  AudioBlock other;
  other.sample_rate = 8000;
  other.first_sample = rate;
  other.samples.assign(80, 0.0f);
  (*h2)->push("audio", Packet::make<AudioBlock>(start + 1'000'000, std::move(other)));
  const Status st = (*h2)->run();
  EXPECT_FALSE(st.is_ok());
  EXPECT_NE(st.message().find("6.000 s"), std::string::npos) << st.message();
}

// Samples lost on the way (a device's overflow: the next block's first_sample jumps) are analysed as silence, so
// every pitch frame stays at its time on the stream's clock: the same frames as the library on the samples with
// zeros in the gap. NaN in a block is an error naming the node and the time.
TEST(PitchTrackerNode, LostSamplesAreSilenceOnTheStreamClock) {
  const int rate = 16000;
  std::vector<float> tone(2 * rate);
  for (int i = 0; i < 2 * rate; ++i) tone[static_cast<std::size_t>(i)] = static_cast<float>(0.3 * std::sin(2 * std::numbers::pi * 150.0 * i / rate));
  const int lost_from = 8000, lost_to = 12800;  // 300 ms never delivered
  std::vector<float> with_gap = tone;
  std::fill(with_gap.begin() + lost_from, with_gap.begin() + lost_to, 0.0f);
  auto h = testing::NodeHarness::create("pitch_tracker", "");
  ASSERT_TRUE(h);
  ASSERT_TRUE((*h)->open().is_ok());
  for (int b = 0; b < 2 * rate / 320; ++b) {
    if (b * 320 >= lost_from && b * 320 < lost_to) continue;
    AudioBlock a;
    a.sample_rate = rate;
    a.first_sample = b * 320;
    a.samples.assign(tone.begin() + b * 320, tone.begin() + (b + 1) * 320);
    (*h)->push("audio", Packet::make<AudioBlock>(ts::from_seconds(b * 320.0 / rate), std::move(a)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  const auto out = (*h)->output("pitch");
  auto t = PitchTracker::create(rate);
  std::vector<PitchFrame> ref;
  t->push(with_gap.data(), with_gap.size(), ref);
  t->finish(ref);
  ASSERT_EQ(out.size(), ref.size());
  for (std::size_t i = 0; i < out.size(); ++i) {
    EXPECT_EQ(out[i].timestamp(), ts::from_seconds(ref[i].time)) << i;
    EXPECT_NEAR(out[i].get<PitchSample>().f0, ref[i].f0, 1e-3) << i;
  }
  auto h2 = testing::NodeHarness::create("pitch_tracker", "");
  ASSERT_TRUE((*h2)->open().is_ok());
  AudioBlock a;
  a.sample_rate = rate;
  a.samples.assign(tone.begin(), tone.begin() + 320);
  a.samples[160] = std::nanf("");
  (*h2)->push("audio", Packet::make<AudioBlock>(2'000'000, std::move(a)));
  const Status st = (*h2)->run();
  EXPECT_FALSE(st.is_ok());
  EXPECT_NE(st.message().find("2.010 s"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace moodflow::headmotion
