// Retiming on real speech (CREMA-D actor 1001: one sentence in six emotions, ../shared/data; skipped where absent).
// The neutral take is retimed onto each other take's audio; truth is that take's own mouth opening (inner-lip gap
// over the distance between the eye centres), tracked by face_tracker in its own video. The retimed neutral mouth
// must follow it, on average, with r ≥ 0.8, and better than a linear stretch to the new length on every take.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/data.hpp"
#include "io/model/av_reader.hpp"
#include "retime/model/retime.hpp"
#include "training_pipeline.hpp"

namespace moodflow {
namespace {

struct Mouth {
  std::vector<double> t, opening;  // tracked frames: time (s), opening
  double at(double s) const {      // linear between tracked frames, held at the ends
    if (s <= t.front()) return opening.front();
    if (s >= t.back()) return opening.back();
    const auto k = static_cast<std::size_t>(std::upper_bound(t.begin(), t.end(), s) - t.begin());
    const double f = (s - t[k - 1]) / (t[k] - t[k - 1]);
    return opening[k - 1] + f * (opening[k] - opening[k - 1]);
  }
};

Mouth track_mouth(const std::filesystem::path& video) {
  auto frames = training::decode_video(video.string());
  auto tracked = training::track("clip", frames);
  EXPECT_TRUE(tracked) << tracked.status().message();
  Mouth m;
  if (!tracked) return m;
  for (std::size_t i = 0; i < tracked->points.size(); ++i) {
    const auto& p = tracked->points[i];
    const double gap = ((p.row(61) - p.row(67)).norm() + (p.row(62) - p.row(66)).norm() + (p.row(63) - p.row(65)).norm()) / 3;
    const Eigen::RowVector2d le = p.middleRows(36, 6).colwise().mean(), re = p.middleRows(42, 6).colwise().mean();
    m.t.push_back(tracked->times[i]);
    m.opening.push_back(gap / (le - re).norm());
  }
  return m;
}

double correlation(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = static_cast<double>(a.size());
  double ma = 0, mb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) ma += a[i] / n, mb += b[i] / n;
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) sab += (a[i] - ma) * (b[i] - mb), saa += (a[i] - ma) * (a[i] - ma), sbb += (b[i] - mb) * (b[i] - mb);
  return sab / std::sqrt(saa * sbb);
}

const char* kEmotions[] = {"HAP", "SAD", "ANG", "FEA", "DIS"};

TEST(RetimeRealSpeech, TheRetimedNeutralMouthFollowsEachEmotionsOwn) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001");
  auto clip = [&](const char* e) { return dir / "video" / (std::string("1001_DFA_") + e + "_XX.flv"); };
  auto wav = [&](const char* e) { return dir / "wav16k" / (std::string("1001_DFA_") + e + "_XX.wav"); };
  const Mouth neutral = track_mouth(clip("NEU"));
  ASSERT_GT(neutral.t.size(), 30u);
  auto source = media::decode_audio_track(clip("NEU").string(), 16000);  // the take's own audio track
  ASSERT_TRUE(source) << source.status().message();
  double sum = 0;
  for (const char* e : kEmotions) {
    const Mouth truth = track_mouth(clip(e));
    auto target = media::decode_audio_track(wav(e).string(), 16000);
    ASSERT_TRUE(target) << target.status().message();
    auto a = retime::align_audio(source->samples, source->rate, target->samples, target->rate);
    ASSERT_TRUE(a) << a.status().message();
    const double stretch = neutral.t.back() / truth.t.back();
    std::vector<double> want, retimed, none, linear;
    for (std::size_t i = 0; i < truth.t.size(); ++i) {
      const double t = truth.t[i];
      want.push_back(truth.opening[i]);
      retimed.push_back(neutral.at(a->map.at(t - target->start_s) + source->start_s));
      none.push_back(neutral.at(t));
      linear.push_back(neutral.at(t * stretch));
    }
    const double r = correlation(retimed, want), r0 = correlation(none, want), rl = correlation(linear, want);
    std::printf("NEU -> %s: r %.2f (no retiming %.2f, linear stretch %.2f); cost %.3f\n", e, r, r0, rl, a->cost);
    EXPECT_GT(r, rl) << e;
    EXPECT_LT(a->cost, retime::kDifferentTextCost) << e;
    sum += r;
  }
  const double mean = sum / std::size(kEmotions);
  std::printf("mean r %.3f\n", mean);
  EXPECT_GE(mean, 0.8);
}

TEST(RetimeRealSpeech, ARoundTripIsWithin20MsOnSpeech) {
  MOODFLOW_SHARED_DATA(dir, "crema-d/actor1001/wav16k");
  auto read = [&](const char* e) { return media::decode_audio_track((dir / (std::string("1001_DFA_") + e + "_XX.wav")).string(), 16000); };
  auto neu = read("NEU");
  ASSERT_TRUE(neu);
  auto fa = retime::speech_features(neu->samples, neu->rate);
  ASSERT_TRUE(fa);
  double worst = 0;
  for (const char* e : kEmotions) {
    auto other = read(e);
    ASSERT_TRUE(other);
    auto fb = retime::speech_features(other->samples, other->rate);
    ASSERT_TRUE(fb);
    auto ab = retime::align(*fa, *fb), ba = retime::align(*fb, *fa);  // t_neu(t_e), t_e(t_neu)
    ASSERT_TRUE(ab && ba);
    double max_e = 0;
    for (int k = fa->speech_begin; k < fa->speech_end; ++k) {
      if (fa->pause[static_cast<std::size_t>(k)]) continue;
      const double t = k * retime::kStepS;
      max_e = std::max(max_e, std::abs(ab->map.at(ba->map.at(t)) - t));
    }
    std::printf("NEU -> %s -> NEU: max %.0f ms on speech frames\n", e, 1000 * max_e);
    worst = std::max(worst, max_e);
  }
  EXPECT_LE(worst, 0.020 + 1e-9);
}

TEST(RetimeRealSpeech, AnotherTextIsFlagged) {
  // Every same-text pair of the six takes: below the threshold. Above it: the neutral sentence against GRID
  // sentences (another speaker, another text, similar length), and pairs of LibriVox passages of one book (one
  // reader, another text). Each file's features are computed once.
  MOODFLOW_SHARED_DATA(crema, "crema-d/actor1001/wav16k");
  MOODFLOW_SHARED_DATA(grid, "grid");
  MOODFLOW_SHARED_DATA(librivox, "speech/librivox-pocketsphinx");
  auto features = [](const std::filesystem::path& p) {
    auto a = media::decode_audio_track(p.string(), 16000);
    EXPECT_TRUE(a) << a.status().message();
    auto f = a ? retime::speech_features(a->samples, a->rate) : Result<retime::SpeechFeatures>(invalid_argument("no audio"));
    EXPECT_TRUE(f) << p << ": " << f.status().message();
    return f ? *f : retime::SpeechFeatures{};
  };
  auto of_files = [&](const std::filesystem::path& dir, const char* ext) {
    std::vector<retime::SpeechFeatures> out;
    std::vector<std::filesystem::path> files;
    for (const auto& e : std::filesystem::directory_iterator(dir))
      if (e.path().extension() == ext) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) out.push_back(features(f));
    return out;
  };
  // The lowest cost of the pairs that align (a pair whose speech lengths differ by more than the slope allows is
  // refused outright), and how many did.
  auto lowest = [](const std::vector<retime::SpeechFeatures>& a, const std::vector<retime::SpeechFeatures>& b, bool all_pairs) {
    std::pair<double, int> out{1e9, 0};
    for (std::size_t i = 0; i < a.size(); ++i) {
      for (std::size_t j = all_pairs ? 0 : i + 1; j < b.size(); ++j) {
        if (auto r = retime::align(a[i], b[j])) out.first = std::min(out.first, r->cost), ++out.second;
      }
    }
    return out;
  };
  const auto takes = of_files(crema, ".wav");
  ASSERT_EQ(takes.size(), 6u);
  double worst_same = 0;
  for (std::size_t i = 0; i < takes.size(); ++i) {
    for (std::size_t j = i + 1; j < takes.size(); ++j) {
      auto a = retime::align(takes[i], takes[j]);
      ASSERT_TRUE(a);
      worst_same = std::max(worst_same, a->cost);
    }
  }
  const retime::SpeechFeatures neu = features(crema / "1001_DFA_NEU_XX.wav");
  const auto [best_other, aligned] = lowest({neu}, of_files(grid, ".mpg"), true);
  const auto passages = of_files(librivox, ".wav");
  const auto [best_reader, reader_pairs] = lowest(passages, passages, false);
  std::printf("same text: cost ≤ %.3f; another text: ≥ %.3f (%d GRID clips aligned), same reader ≥ %.3f (%d pairs); threshold %.2f\n",
              worst_same, best_other, aligned, best_reader, reader_pairs, retime::kDifferentTextCost);
  EXPECT_LT(worst_same, retime::kDifferentTextCost);
  ASSERT_GT(aligned, 0);
  EXPECT_GT(best_other, retime::kDifferentTextCost);
  ASSERT_GT(reader_pairs, 0);
  EXPECT_GT(best_reader, retime::kDifferentTextCost);
}

}  // namespace
}  // namespace moodflow
