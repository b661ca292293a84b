// Retiming speed: a pair of 60 s takes aligned (features of both, then the DTW) on one core. The pair: 60 s of real
// read speech and the same recording time-warped by a known, smoothly varying rate (0.65–1.35×) at another level, so
// the map's error is reported too. Usage: bench_retime OUT.md SPEECH_FILE [SECONDS]
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "io/model/av_reader.hpp"
#include "retime/model/retime.hpp"

using namespace moodflow;

int main(int argc, char** argv) {
  if (argc < 3) {
    fmt::print(stderr, "usage: bench_retime OUT.md SPEECH_FILE [SECONDS]\n");
    return 2;
  }
  const double seconds = argc > 3 ? std::atof(argv[3]) : 60.0;
  auto audio = media::decode_audio_track(argv[2], 16000);
  if (!audio) {
    fmt::print(stderr, "{}\n", audio.status().message());
    return 1;
  }
  const int rate = audio->rate;
  std::vector<float> src(audio->samples.begin(), audio->samples.begin() + std::min<std::size_t>(audio->samples.size(), static_cast<std::size_t>(seconds * rate)));
  // The new take: t_source(t_new) with rate 1 + 0.35 sin(2π t / 7 s) (0.65..1.35), linear interpolation of samples.
  auto warp = [](double t) { return t + 0.35 * 7.0 / (2 * std::numbers::pi) * (1 - std::cos(2 * std::numbers::pi * t / 7.0)); };
  std::vector<float> tgt;
  const double dur = static_cast<double>(src.size()) / rate;
  for (double t = 0;; t += 1.0 / rate) {
    const double s = warp(t) * rate;
    if (s >= static_cast<double>(src.size() - 1)) break;
    const auto k = static_cast<std::size_t>(s);
    const double f = s - static_cast<double>(k);
    tgt.push_back(static_cast<float>(0.5 * ((1 - f) * src[k] + f * src[k + 1])));
  }
  using clock = std::chrono::steady_clock;
  std::vector<double> feat_ms, dtw_ms;
  retime::Alignment last;
  retime::SpeechFeatures last_new;  // the new take's features (for the error on its speech frames)
  for (int round = 0; round < 5; ++round) {
    const auto t0 = clock::now();
    auto a = retime::speech_features(src, rate);
    auto b = retime::speech_features(tgt, rate);
    const auto t1 = clock::now();
    if (!a || !b) return 1;
    auto r = retime::align(*a, *b);
    const auto t2 = clock::now();
    if (!r) {
      fmt::print(stderr, "{}\n", r.status().message());
      return 1;
    }
    feat_ms.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    dtw_ms.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    last = std::move(*r);
    last_new = std::move(*b);
  }
  std::sort(feat_ms.begin(), feat_ms.end());
  std::sort(dtw_ms.begin(), dtw_ms.end());
  const double total = feat_ms[2] + dtw_ms[2], new_dur = static_cast<double>(tgt.size()) / rate;
  std::vector<double> err;  // on the new take's speech frames, not in its pauses (where any time of the pause will do)
  for (int k = last_new.speech_begin; k < last_new.speech_end; ++k) {
    const double t = k * retime::kStepS;
    if (!last_new.pause[static_cast<std::size_t>(k)]) err.push_back(std::abs(last.map.at(t) - warp(t)) * 1000);
  }
  std::sort(err.begin(), err.end());
  // The path's steps: one byte per cell of the band.
  const double n = (last.new_speech_s[1] - last.new_speech_s[0]) / retime::kStepS;
  const double m = (last.source_speech_s[1] - last.source_speech_s[0]) / retime::kStepS;
  const double cells = n * std::min(1.0, 2 * retime::AlignOptions{}.band) * m;
  std::string md = fmt::format(
      "# Retiming speed\n\n`bench/retime.sh` (bench/retime_bench.cpp), one core (taskset), median of 5 rounds.\n\n"
      "Source: {:.1f} s of {}; the new take: the same, time-warped by a known rate 0.65–1.35× ({:.1f} s), at half the level.\n\n"
      "| step | time (ms) |\n|---|---|\n| features, both takes | {:.0f} |\n| DTW (band 0.25) and the map | {:.0f} |\n| total | {:.0f} ({:.0f}× real time of the new take) |\n\n"
      "Memory: the path's steps, one byte per band cell: about {:.0f} MB (n × band × m).\n\n"
      "Map error against the known warp, on the speech frames (not in pauses): median {:.1f} ms, p95 {:.1f} ms, max {:.1f} ms. Alignment cost {:.3f}.\n",
      dur, argv[2], new_dur, feat_ms[2], dtw_ms[2], total, new_dur * 1000 / total, cells / 1e6, err[err.size() / 2],
      err[static_cast<std::size_t>(0.95 * static_cast<double>(err.size() - 1))], err.back(), last.cost);
  std::FILE* f = std::fopen(argv[1], "w");
  if (f == nullptr) return 1;
  std::fputs(md.c_str(), f);
  std::fclose(f);
  std::fputs(md.c_str(), stdout);
  return 0;
}
