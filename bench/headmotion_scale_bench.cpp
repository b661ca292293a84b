// Head-motion database at scale: 2 minutes, 20 minutes and 2 hours of speech with head motion. Nothing that large
// with real head motion is at hand, so the database is the real clips of ../shared/data (HDTF's seven and BEAT2's
// take, 3.2 minutes) tiled with perturbations until it holds the size asked: each copy's pitch shifted by up to ±3
// semitones, its time stretched by 0.85-1.15, its angles scaled by 0.7-1.3 and offset by up to ±5°, mirrored at
// random (yaw, roll and x negated). Reported per size: the build (segmentation, statistics, the k-d tree; pitch analysis not included,
// given separately from its measured rate), the database's bytes and the process's RSS growth, and per test segment
// (the real clips' own, so in-sample) the stage-1 phrase search through the k-d tree and by a scan, and the whole streaming step (both
// matching stages and the decoder) at p50/p99. One core (bench/headmotion_scale.sh pins it).
//
//   bench_headmotion_scale OUT_MD
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>

#include "headmotion/model/motion.hpp"
#include "headmotion/model/sources.hpp"

using namespace moodflow::headmotion;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

double rss_mb() {
  std::ifstream in("/proc/self/statm");
  long pages = 0, resident = 0;
  in >> pages >> resident;
  return static_cast<double>(resident) * 4096.0 / 1e6;
}

MotionClip perturbed(const MotionClip& c, std::mt19937& g) {
  std::uniform_real_distribution<double> u(-1, 1);
  const double shift = std::pow(2.0, 3 * u(g) / 12), stretch = 1 + 0.15 * u(g), scale = 1 + 0.3 * u(g);
  const double offset = 5 * u(g), mirror = u(g) < 0 ? -1 : 1;
  const int n = static_cast<int>(c.f0.size()), m = std::max(2, static_cast<int>(n * stretch));
  MotionClip out;
  out.name = c.name + "~";
  out.f0.resize(static_cast<std::size_t>(m));
  const Eigen::MatrixXd pose = resample_rows(c.pose, m);
  out.pose = pose;
  for (int i = 0; i < m; ++i) {
    const auto src = static_cast<std::size_t>(std::min(n - 1, static_cast<int>(std::lround(static_cast<double>(i) * (n - 1) / (m - 1)))));
    out.f0[static_cast<std::size_t>(i)] = c.f0[src] * shift;
    out.pose.row(i).head(3) = pose.row(i).head(3) * scale;
    out.pose(i, 0) += offset;
    out.pose(i, 1) *= mirror, out.pose(i, 2) *= mirror, out.pose(i, 3) *= mirror;  // as the database mirrors
  }
  return out;
}

double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return 2;
  const fs::path data = fs::path(MOODFLOW_SOURCE_DIR) / ".." / "shared" / "data";
  if (!fs::exists(data / "hdtf" / "wav")) {
    std::fprintf(stderr, "needs ../shared/data/hdtf: not present\n");
    return 0;
  }
  std::vector<LoadedClip> real;
  std::vector<fs::path> wavs;
  for (const auto& e : fs::directory_iterator(data / "hdtf" / "wav")) wavs.push_back(e.path());
  std::sort(wavs.begin(), wavs.end());
  const auto t_pitch = Clock::now();
  double speech_s = 0;
  for (const auto& w : wavs) {
    auto c = load_motion_clip(w.string(), (data / "hdtf" / "headpose_3dmm" / (w.stem().string() + ".csv")).string());
    if (!c) return 1;
    real.push_back(std::move(*c));
  }
  if (fs::exists(data / "beat2" / "2_scott_0_1_1_body.bvh")) {
    auto c = load_motion_clip((data / "beat2" / "2_scott_0_1_1.flac").string(), (data / "beat2" / "2_scott_0_1_1_body.bvh").string());
    if (!c) return 1;
    real.push_back(std::move(*c));
  }
  const double pitch_s = std::chrono::duration<double>(Clock::now() - t_pitch).count();
  for (const auto& c : real) speech_s += static_cast<double>(c.clip.f0.size()) / 100.0;
  std::string md = fmt::format(
      "Tiled from {} real clips ({:.1f} min of speech with head motion). Loading them (audio decode + pitch analysis + "
      "pose) took {:.2f} s, {:.0f}× real time: for 2 h of speech that rate gives {:.0f} s more than the build below.\n\n",
      real.size(), speech_s / 60, pitch_s, speech_s / pitch_s, 7200 / (speech_s / pitch_s));
  md += "| database speech | phrases | segments (mirrored) | build s | database MB | RSS growth MB | stage 1 k-d tree p50 / p99 µs | stage 1 scan p50 / p99 µs | whole step p50 / p99 µs |\n";
  md += "|---|---|---|---|---|---|---|---|---|\n";
  std::vector<Segmentation> tests;
  for (const auto& c : real) tests.push_back(segment_pitch(clean_pitch(c.clip.f0), 100.0));
  const MatchOptions o;
  for (const double minutes : {2.0, 20.0, 120.0}) {
    std::mt19937 g(static_cast<unsigned>(minutes));
    std::vector<MotionClip> clips;
    double have = 0;
    for (std::size_t k = 0; have < minutes * 60; ++k) {
      const auto& c = real[k % real.size()].clip;
      clips.push_back(k < real.size() ? c : perturbed(c, g));
      have += static_cast<double>(clips.back().f0.size()) / 100.0;
    }
    const double rss0 = rss_mb();
    const auto t0 = Clock::now();
    auto db = MotionDatabase::build(clips);
    const double build_s = std::chrono::duration<double>(Clock::now() - t0).count();
    if (!db) return 1;
    clips.clear();
    clips.shrink_to_fit();
    const double rss1 = rss_mb();
    std::vector<double> kd, scan, step;
    std::size_t mismatches = 0;
    for (const auto& test : tests) {
      for (std::size_t p = 0; p < test.phrases.size(); ++p) {
        const auto& f = test.phrases[p].features;
        auto a0 = Clock::now();
        const auto x = db->top_phrases(f, o.phrases);
        kd.push_back(std::chrono::duration<double, std::micro>(Clock::now() - a0).count());
        a0 = Clock::now();
        const auto y = db->top_phrases_by_scan(f, o.phrases);
        scan.push_back(std::chrono::duration<double, std::micro>(Clock::now() - a0).count());
        mismatches += x != y;
        StreamingDecoder d(*db, o, o.candidates, kDefaultDecoderLag);
        for (int k = test.phrases[p].first_segment; k < test.phrases[p].last_segment; ++k) {
          const auto t1 = Clock::now();
          d.push(match_segment(*db, test.segments[static_cast<std::size_t>(k)], f, o));
          step.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t1).count());
        }
        d.finish();
      }
    }
    if (mismatches != 0) {
      std::fprintf(stderr, "k-d tree and scan disagree on %zu phrases\n", mismatches);
      return 1;
    }
    md += fmt::format("| {:.1f} min | {} | {} | {:.2f} | {:.0f} | {:.0f} | {:.1f} / {:.1f} | {:.1f} / {:.1f} | {:.1f} / {:.1f} |\n", have / 60, db->phrases().size(),
                      db->segments().size(), build_s, static_cast<double>(db->memory_bytes()) / 1e6, rss1 - rss0, quantile(kd, 0.5), quantile(kd, 0.99),
                      quantile(scan, 0.5), quantile(scan, 0.99), quantile(step, 0.5), quantile(step, 0.99));
    std::fprintf(stderr, "%.0f min done\n", minutes);
  }
  std::ofstream(argv[1]) << md;
  std::fputs(md.c_str(), stdout);
  return 0;
}
