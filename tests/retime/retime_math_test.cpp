// The engine-free retiming library against synthetic speech whose time warp is known: a "text" is a chain of
// formant glides (each segment moves F1–F3 from one vowel-like target to the next, voiced by a harmonic source)
// with pauses; saying it again stretches every segment and pause by its own random factor, at another pitch and
// level. The true map t_source(t_new) is piecewise linear through the segment boundaries.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>

#include "common/mfcc.hpp"
#include "retime/model/retime.hpp"

namespace moodflow::retime {
namespace {

constexpr int kRate = 16000;

struct Segment {
  double f_from[3], f_to[3];
  bool pause = false;
};

struct Text {
  std::vector<Segment> segments;
};

Text random_text(std::mt19937& rng, int segments) {
  std::uniform_real_distribution<double> f1(300, 850), f2(900, 2300), f3(2400, 3300), u(0, 1);
  Text t;
  double prev[3] = {f1(rng), f2(rng), f3(rng)};
  for (int s = 0; s < segments; ++s) {
    Segment g;
    g.pause = s > 0 && s + 1 < segments && u(rng) < 0.12;
    const double next[3] = {f1(rng), f2(rng), f3(rng)};
    for (int k = 0; k < 3; ++k) g.f_from[k] = prev[k], g.f_to[k] = next[k], prev[k] = next[k];
    t.segments.push_back(g);
  }
  return t;
}

struct Spoken {
  std::vector<float> samples;
  std::vector<double> bounds;  // segment boundaries (s), lead silence before bounds[0]
  std::vector<bool> pause;
};

// Says `text` with the given segment durations, after `lead` s of silence and before `tail` s.
Spoken say(const Text& text, const std::vector<double>& durations, double f0, double level, double lead, double tail,
           std::mt19937& rng) {
  std::normal_distribution<double> noise(0, 1);
  Spoken out;
  double total = lead + tail;
  for (double d : durations) total += d;
  out.samples.assign(static_cast<std::size_t>(total * kRate), 0.0f);
  double t0 = lead;
  std::vector<double> phase(64, 0.0);
  out.bounds.push_back(t0);
  for (std::size_t s = 0; s < text.segments.size(); ++s) {
    const Segment& g = text.segments[s];
    const double d = durations[s];
    const long a = std::lround(t0 * kRate), b = std::lround((t0 + d) * kRate);
    for (long q = a; q < b; ++q) {
      const double x = static_cast<double>(q - a) / static_cast<double>(b - a);
      double v = 0;
      if (!g.pause) {
        double f[3];
        for (int k = 0; k < 3; ++k) f[k] = g.f_from[k] + x * (g.f_to[k] - g.f_from[k]);
        const double pitch = f0 * (1 + 0.05 * std::sin(2 * std::numbers::pi * 3 * q / kRate));
        for (int h = 1; h < 64 && h * pitch < 5000; ++h) {
          phase[static_cast<std::size_t>(h)] += 2 * std::numbers::pi * h * pitch / kRate;
          double amp = 0;
          for (int k = 0; k < 3; ++k) amp += std::exp(-0.5 * std::pow((h * pitch - f[k]) / 90.0, 2)) / (1 + k);
          v += amp * std::sin(phase[static_cast<std::size_t>(h)]);
        }
        v *= 0.1;
      }
      out.samples[static_cast<std::size_t>(q)] = static_cast<float>(level * v + 1e-4 * noise(rng));
    }
    t0 += d;
    out.bounds.push_back(t0);
    out.pause.push_back(g.pause);
  }
  for (long q = std::lround(t0 * kRate); q < static_cast<long>(out.samples.size()); ++q) out.samples[static_cast<std::size_t>(q)] = static_cast<float>(1e-4 * noise(rng));
  for (long q = 0; q < std::lround(lead * kRate); ++q) out.samples[static_cast<std::size_t>(q)] = static_cast<float>(1e-4 * noise(rng));
  return out;
}

// The true source time for new time t (inside the text).
double truth(const Spoken& src, const Spoken& tgt, double t) {
  for (std::size_t s = 0; s + 1 < tgt.bounds.size(); ++s) {
    if (t >= tgt.bounds[s] && t < tgt.bounds[s + 1]) {
      const double x = (t - tgt.bounds[s]) / (tgt.bounds[s + 1] - tgt.bounds[s]);
      return src.bounds[s] + x * (src.bounds[s + 1] - src.bounds[s]);
    }
  }
  return -1;
}

bool in_speech(const Spoken& s, double t) {
  for (std::size_t k = 0; k + 1 < s.bounds.size(); ++k) {
    if (t >= s.bounds[k] && t < s.bounds[k + 1]) return !s.pause[k];
  }
  return false;
}

struct Pair {
  Spoken src, tgt;
};

Pair make_pair(unsigned seed, double stretch_lo = 0.6, double stretch_hi = 1.6) {
  std::mt19937 rng(seed);
  const Text text = random_text(rng, 28);
  std::uniform_real_distribution<double> dur(0.06, 0.18), stretch(stretch_lo, stretch_hi);
  std::vector<double> a, b;
  for (const Segment& g : text.segments) {
    const double d = g.pause ? 2 * dur(rng) : dur(rng);
    a.push_back(d);
    b.push_back(d * stretch(rng));
  }
  Pair p;
  p.src = say(text, a, 120, 0.3, 0.35, 0.3, rng);
  p.tgt = say(text, b, 165, 0.9, 0.6, 0.2, rng);
  return p;
}

struct MapError {
  double mean_ms = 0, p95_ms = 0;
};

MapError error_of(const Pair& p, const TimeMap& map) {
  std::vector<double> e;
  for (double t = p.tgt.bounds.front(); t < p.tgt.bounds.back(); t += kStepS) {
    if (!in_speech(p.tgt, t)) continue;
    e.push_back(std::abs(map.at(t) - truth(p.src, p.tgt, t)) * 1000);
  }
  MapError out;
  for (double v : e) out.mean_ms += v;
  out.mean_ms /= static_cast<double>(e.size());
  std::sort(e.begin(), e.end());
  out.p95_ms = e[static_cast<std::size_t>(0.95 * static_cast<double>(e.size() - 1))];
  return out;
}

TEST(Retime, RecoversAKnownTimeWarp) {
  // Five texts, each said again with every segment stretched by 0.6–1.6×, 2.7× louder, at 165 Hz instead of 120.
  // A linear stretch of the whole is the baseline the alignment must beat by far.
  double worst_mean = 0, worst_p95 = 0;
  for (unsigned seed = 1; seed <= 5; ++seed) {
    const Pair p = make_pair(seed);
    auto a = align_audio(p.src.samples, kRate, p.tgt.samples, kRate);
    ASSERT_TRUE(a) << a.status().message();
    const MapError e = error_of(p, a->map);
    TimeMap linear;
    linear.source_end_s = a->map.source_end_s;
    for (std::size_t k = 0; k < a->map.source_s.size(); ++k) {
      const double t = static_cast<double>(k) * kStepS, x = (t - p.tgt.bounds.front()) / (p.tgt.bounds.back() - p.tgt.bounds.front());
      linear.source_s.push_back(std::clamp(p.src.bounds.front() + x * (p.src.bounds.back() - p.src.bounds.front()), 0.0, linear.source_end_s));
    }
    const MapError l = error_of(p, linear);
    std::printf("seed %u: mean %.1f ms, p95 %.1f ms (linear stretch: mean %.1f, p95 %.1f); cost %.3f\n", seed, e.mean_ms, e.p95_ms, l.mean_ms, l.p95_ms, a->cost);
    EXPECT_LT(e.mean_ms, 15.0) << "seed " << seed;
    EXPECT_LT(e.p95_ms, 35.0) << "seed " << seed;
    EXPECT_LT(e.mean_ms, 0.3 * l.mean_ms) << "seed " << seed;
    worst_mean = std::max(worst_mean, e.mean_ms), worst_p95 = std::max(worst_p95, e.p95_ms);
    // Where the speech is, trimmed (30 ms kept outside, and half a 25 ms window): within 70 ms (80 at the end) of the true ends.
    EXPECT_NEAR(a->new_speech_s[0], p.tgt.bounds.front(), 0.07);
    EXPECT_NEAR(a->new_speech_s[1], p.tgt.bounds.back(), 0.08);  // end: one past the last frame
    EXPECT_NEAR(a->source_speech_s[0], p.src.bounds.front(), 0.07);
  }
  std::printf("worst: mean %.1f ms, p95 %.1f ms\n", worst_mean, worst_p95);
}

TEST(Retime, TheMapIsMonotoneAndHoldsOnlyInPauses) {
  const Pair p = make_pair(7);
  auto a = align_audio(p.src.samples, kRate, p.tgt.samples, kRate);
  ASSERT_TRUE(a);
  const auto& s = a->map.source_s;
  for (std::size_t k = 1; k < s.size(); ++k) ASSERT_GE(s[k], s[k - 1]) << k;
  // The longest hold is no longer than the new take's longest pause.
  double longest_pause = 0;
  for (std::size_t k = 0; k + 1 < p.tgt.bounds.size(); ++k)
    if (p.tgt.pause[k]) longest_pause = std::max(longest_pause, p.tgt.bounds[k + 1] - p.tgt.bounds[k]);
  EXPECT_LE(a->longest_hold_s, longest_pause + 0.01);
  // In speech, the source never stands still for more than 30 ms.
  int still = 0, worst = 0;
  for (std::size_t k = 1; k < s.size(); ++k) {
    const double t = static_cast<double>(k) * kStepS;
    still = in_speech(p.tgt, t) && s[k] - s[k - 1] < 1e-6 ? still + 1 : 0;
    worst = std::max(worst, still);
  }
  EXPECT_LE(worst, 3);
  EXPECT_NEAR(a->map.new_duration_s(), p.tgt.samples.size() / static_cast<double>(kRate), 0.011);
}

TEST(Retime, ARoundTripIsTheIdentity) {
  // A→B composed with B→A: within 20 ms of the identity on speech frames.
  for (unsigned seed : {2u, 3u}) {
    const Pair p = make_pair(seed);
    auto ab = align_audio(p.src.samples, kRate, p.tgt.samples, kRate);  // t_src(t_new)
    auto ba = align_audio(p.tgt.samples, kRate, p.src.samples, kRate);  // t_new(t_src)
    ASSERT_TRUE(ab && ba);
    double worst = 0, sum = 0;
    int n = 0;
    for (double t = p.src.bounds.front(); t < p.src.bounds.back(); t += kStepS) {
      if (!in_speech(p.src, t)) continue;
      const double e = std::abs(ab->map.at(ba->map.at(t)) - t);
      worst = std::max(worst, e), sum += e, ++n;
    }
    std::printf("seed %u: round trip mean %.1f ms, max %.1f ms\n", seed, 1000 * sum / n, 1000 * worst);
    EXPECT_LT(sum / n, 0.010);
    EXPECT_LT(worst, 0.020 + 1e-9);
  }
}

TEST(Retime, AnotherTextCostsFarMore) {
  // Same text (a retake) against another text said by the same synthetic voice.
  std::vector<double> same, other;
  for (unsigned seed = 11; seed <= 14; ++seed) {
    const Pair p = make_pair(seed), q = make_pair(seed + 100);
    auto s = align_audio(p.src.samples, kRate, p.tgt.samples, kRate);
    auto o = align_audio(p.src.samples, kRate, q.tgt.samples, kRate, {.band = 1.0});
    ASSERT_TRUE(s);
    same.push_back(s->cost);
    if (o) other.push_back(o->cost);
  }
  ASSERT_FALSE(other.empty());
  const double worst_same = *std::max_element(same.begin(), same.end()), best_other = *std::min_element(other.begin(), other.end());
  std::printf("same text cost ≤ %.3f, other text ≥ %.3f\n", worst_same, best_other);
  EXPECT_GT(best_other, 1.5 * worst_same);
}

TEST(Retime, BadAudioIsRefusedWithTheReason) {
  std::vector<float> tone(16000);
  for (std::size_t q = 0; q < tone.size(); ++q) tone[q] = static_cast<float>(0.3 * std::sin(0.1 * q) * (q > 4000 && q < 12000));
  auto low = speech_features(tone, 4000);
  ASSERT_FALSE(low);
  EXPECT_NE(low.status().message().find("4000 Hz cannot be used"), std::string::npos);
  std::vector<float> nan = tone;
  nan[100] = std::nanf("");
  auto n = speech_features(nan, kRate);
  ASSERT_FALSE(n);
  EXPECT_NE(n.status().message().find("non-finite"), std::string::npos);
  auto silent = speech_features(std::vector<float>(16000, 0.0f), kRate);
  ASSERT_FALSE(silent);
  EXPECT_NE(silent.status().message().find("no speech"), std::string::npos);
  EXPECT_TRUE(speech_features(tone, kRate));
  auto both = align_audio(tone, kRate, std::vector<float>(16000, 0.0f), kRate);
  ASSERT_FALSE(both);
  EXPECT_NE(both.status().message().find("the new speech"), std::string::npos);
}

TEST(Retime, TheMapCsvRoundTripsAndBadRowsNameTheLine) {
  const auto dir = std::filesystem::temp_directory_path() / "moodflow_retime_csv";
  std::filesystem::create_directories(dir);
  TimeMap m;
  m.source_end_s = 1.0;
  for (int k = 0; k < 50; ++k) m.source_s.push_back(std::min(1.0, 0.013 * k));
  ASSERT_TRUE(write_map_csv(m, (dir / "m.csv").string()).is_ok());
  auto r = read_map_csv((dir / "m.csv").string());
  ASSERT_TRUE(r) << r.status().message();
  ASSERT_EQ(r->source_s.size(), m.source_s.size());
  for (std::size_t k = 0; k < m.source_s.size(); ++k) EXPECT_NEAR(r->source_s[k], m.source_s[k], 1e-5);
  EXPECT_NEAR(r->at(0.125), 0.013 * 12.5, 1e-5);
  {
    std::ofstream f(dir / "bad.csv");
    f << "t_new_s,t_source_s\n0.00,0.0\n0.01,0.02\n0.02,0.01\n";
  }
  auto bad = read_map_csv((dir / "bad.csv").string());
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.status().message().find("bad.csv:4:"), std::string::npos) << bad.status().message();
  {
    std::ofstream f(dir / "gap.csv");
    f << "t_new_s,t_source_s\n0.00,0.0\n0.05,0.02\n";
  }
  auto gap = read_map_csv((dir / "gap.csv").string());
  ASSERT_FALSE(gap);
  EXPECT_NE(gap.status().message().find("gap.csv:3:"), std::string::npos) << gap.status().message();
  std::filesystem::remove_all(dir);
}

TEST(Mfcc, PureTonesDifferByBandAndNotByLevel) {
  // Two tones far apart give clearly different cepstra; the same tone at another level differs only in c0,
  // which is dropped: identical c1..c12.
  const int rate = 16000;
  auto tone = [&](double f, double amp) {
    std::vector<float> s(rate);
    for (int i = 0; i < rate; ++i) s[i] = static_cast<float>(amp * std::sin(2 * std::numbers::pi * f * i / rate));
    return s;
  };
  const std::vector<double> times = {0.3, 0.5, 0.7};
  const Eigen::MatrixXd a = mfcc_at(tone(300, 0.5), rate, times), b = mfcc_at(tone(300, 0.05), rate, times);
  const Eigen::MatrixXd c = mfcc_at(tone(3000, 0.5), rate, times);
  EXPECT_LT((a - b).norm() / a.norm(), 1e-6);
  EXPECT_GT((a - c).norm() / a.norm(), 0.3);
  EXPECT_EQ(a.cols(), 12);
}

}  // namespace
}  // namespace moodflow::retime
