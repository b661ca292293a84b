// Pitch tracking speed (headmotion/model/pitch.hpp, Praat's defaults, streaming in 10 ms blocks with the fixed-lag
// path finder), one core: seconds of audio per second of compute, over every file given. Each file is tracked
// kReps times (the compute time summed over all of them); the audio and its frames are counted once per file, and
// the real-time ratio and the time per frame divide by the repetitions.
//
//   bench_pitch OUT_MD WAV...
#include <fmt/format.h>
#include <sndfile.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <vector>

#include "headmotion/model/pitch.hpp"

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s OUT_MD WAV...\n", argv[0]);
    return 2;
  }
  constexpr int kReps = 3;
  double audio_s = 0, compute_s = 0;
  std::size_t frames = 0, files = 0;
  for (int a = 2; a < argc; ++a) {
    SF_INFO info{};
    SNDFILE* f = sf_open(argv[a], SFM_READ, &info);
    if (f == nullptr) continue;
    std::vector<float> inter(static_cast<std::size_t>(info.frames * info.channels)), mono(static_cast<std::size_t>(info.frames));
    sf_readf_float(f, inter.data(), info.frames);
    sf_close(f);
    for (sf_count_t i = 0; i < info.frames; ++i) mono[static_cast<std::size_t>(i)] = inter[static_cast<std::size_t>(i * info.channels)];
    ++files;
    audio_s += static_cast<double>(info.frames) / info.samplerate;
    for (int rep = 0; rep < kReps; ++rep) {
      auto t = moodflow::headmotion::PitchTracker::create(info.samplerate);
      if (!t) return 1;
      std::vector<moodflow::headmotion::PitchFrame> out;
      const std::size_t block = static_cast<std::size_t>(info.samplerate / 100);
      const auto t0 = std::chrono::steady_clock::now();
      for (std::size_t i = 0; i < mono.size(); i += block) t->push(mono.data() + i, std::min(block, mono.size() - i), out);
      t->finish(out);
      compute_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (rep == 0) frames += out.size();
    }
  }
  const double per_pass = compute_s / kReps;
  const std::string md = fmt::format("Pitch tracking (Praat's defaults, 10 ms blocks, fixed lag 20 frames), one core: {:.1f} s of "
                                     "speech ({} files, {} frames), each tracked {} times: {:.3f} s per pass over all of it, "
                                     "{:.0f}× real time, {:.1f} µs per frame.\n",
                                     audio_s, files, frames, kReps, per_pass, audio_s / per_pass,
                                     1e6 * per_pass / static_cast<double>(frames));
  std::ofstream(argv[1]) << md;
  std::fputs(md.c_str(), stdout);
  return 0;
}
