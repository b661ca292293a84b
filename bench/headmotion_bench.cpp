// Head-motion decoding cost (paper §5.2–5.3) per test segment: stage-1 phrase match + stage-2 segment match (the
// trellis stage) + the streaming decoder's step, with a database the size of the paper's (67 phrases, mirrored)
// and with all of HDTF, leave-one-out. One core.
//
//   bench_headmotion OUT_MD   (needs ../shared/data/hdtf)
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "headmotion/model/motion.hpp"
#include "headmotion/model/sources.hpp"

using namespace moodflow::headmotion;
namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc < 2) return 2;
  const fs::path root = fs::path(MOODFLOW_SOURCE_DIR) / ".." / "shared" / "data" / "hdtf";
  if (!fs::exists(root / "wav")) {
    std::fprintf(stderr, "needs ../shared/data/hdtf: not present\n");
    return 0;
  }
  std::vector<LoadedClip> clips;
  std::vector<fs::path> wavs;
  for (const auto& e : fs::directory_iterator(root / "wav")) wavs.push_back(e.path());
  std::sort(wavs.begin(), wavs.end());
  for (const auto& w : wavs) {
    auto c = load_motion_clip(w.string(), (root / "headpose_3dmm" / (w.stem().string() + ".csv")).string());
    if (!c) return 1;
    clips.push_back(std::move(*c));
  }
  const MatchOptions o;
  std::string md = "| database | phrases | segments | test segments | per segment p50 µs | p99 µs |\n|---|---|---|---|---|---|\n";
  for (const bool paper_size : {true, false}) {
    std::vector<double> us;
    std::size_t phrases = 0, segments = 0;
    for (std::size_t x = 0; x < clips.size(); ++x) {
      std::vector<MotionClip> others;
      for (std::size_t i = 0; i < clips.size(); ++i)
        if (i != x) others.push_back(clips[i].clip);
      auto db = MotionDatabase::build(others);
      if (!db) return 1;
      if (paper_size && db->phrases().size() > 67) {
        // Cut to about the paper's size: the first clips until 67 phrases (mirrored copies included).
        std::vector<MotionClip> cut;
        for (const auto& c : others) {
          cut.push_back(c);
          auto t = MotionDatabase::build(cut);
          if (t && t->phrases().size() >= 67) break;
        }
        db = MotionDatabase::build(cut);
      }
      phrases = db->phrases().size();
      segments = db->segments().size();
      const Segmentation test = segment_pitch(clean_pitch(clips[x].clip.f0), 100.0);
      for (int rep = 0; rep < 3; ++rep) {
        for (std::size_t p = 0; p < test.phrases.size(); ++p) {
          StreamingDecoder d(*db, o, o.candidates, kDefaultDecoderLag);
          for (int k = test.phrases[p].first_segment; k < test.phrases[p].last_segment; ++k) {
            const auto t0 = std::chrono::steady_clock::now();
            d.push(match_segment(*db, test.segments[static_cast<std::size_t>(k)], test.phrases[p].features, o));
            us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
          }
          d.finish();
        }
      }
    }
    std::sort(us.begin(), us.end());
    md += fmt::format("| {} | {} | {} | {} | {:.1f} | {:.1f} |\n", paper_size ? "paper-size (≈67 phrases, mirrored)" : "all of HDTF but the test clip, mirrored",
                      phrases, segments, us.size(), us[us.size() / 2], us[us.size() * 99 / 100]);
  }
  std::ofstream(argv[1]) << md;
  std::fputs(md.c_str(), stdout);
  return 0;
}
