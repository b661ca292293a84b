// The pooled, held-out head-motion evaluation (headmotion/model/evaluate.hpp): on generated speakers whose motion is
// a known function of their prosody (it must be decided above chance) and whose motion is independent of it (it must
// not), and on the real data: HDTF's seven clips (three speakers) and BEAT2's motion-captured take, cut into pieces of
// 10-20 s, leave one piece out within a speaker and leave one speaker out, with bootstrap intervals.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "common/data.hpp"
#include "headmotion/model/evaluate.hpp"

namespace moodflow::headmotion {
namespace {

namespace fs = std::filesystem;

// A generated speaker: syllables of 120-300 ms voiced with a rising-falling f0 around the speaker's own mean, pauses
// of 60-500 ms between them; intensity follows voicing. Driven: the head nods with the pitch (pitch angle = 0.8° per
// semitone above the speaker's mean, lagged 100 ms and smoothed) and turns with loudness; independent: the same kind
// of motion from another utterance's prosody.
LoadedClip generated_clip(std::mt19937& g, double mean_hz, double seconds, bool driven) {
  std::uniform_real_distribution<double> syl(12, 30), pause(6, 50), rise(-3, 5), u(-1, 1);
  auto prosody = [&](std::vector<double>& f0, std::vector<double>& inten) {
    const int n = static_cast<int>(seconds * 100);
    while (static_cast<int>(f0.size()) < n) {
      const int v = static_cast<int>(syl(g)), p = static_cast<int>(pause(g));
      const double r = rise(g), base = mean_hz * std::pow(2.0, u(g) * 4 / 12);
      for (int i = 0; i < v; ++i) {
        const double s = static_cast<double>(i) / v;
        f0.push_back(base * std::pow(2.0, r * std::sin(M_PI * s) / 12));
        inten.push_back(60 + 10 * std::sin(M_PI * s));
      }
      for (int i = 0; i < p; ++i) f0.push_back(0), inten.push_back(30);
    }
    f0.resize(static_cast<std::size_t>(n)), inten.resize(static_cast<std::size_t>(n));
  };
  LoadedClip c;
  prosody(c.clip.f0, c.intensity);
  std::vector<double> mf0 = c.clip.f0, mint = c.intensity;
  if (!driven) mf0.clear(), mint.clear(), prosody(mf0, mint);
  const int n = static_cast<int>(c.clip.f0.size());
  c.clip.pose = Eigen::MatrixXd::Zero(n, 6);
  double hold = 0, p = 0, y = 0;
  for (int i = 0; i < n; ++i) {
    const int j = std::max(0, i - 10);
    if (mf0[static_cast<std::size_t>(j)] > 0) hold = 12 * std::log2(mf0[static_cast<std::size_t>(j)] / mean_hz);
    p += 0.08 * (0.8 * hold - p);
    y += 0.05 * (0.2 * (mint[static_cast<std::size_t>(j)] - 45) - y);
    c.clip.pose(i, 0) = p + 0.2 * u(g), c.clip.pose(i, 1) = y + 0.2 * u(g), c.clip.pose(i, 2) = 0.3 * p;
  }
  return c;
}

std::vector<SpeakerClip> generated_speakers(bool driven) {
  std::mt19937 g(driven ? 11 : 12);
  std::vector<SpeakerClip> out;
  const double means[3] = {110, 180, 240};
  for (int s = 0; s < 3; ++s)
    for (int k = 0; k < 3; ++k) {
      SpeakerClip c{"spk" + std::to_string(s + 1), generated_clip(g, means[s], 15, driven)};
      c.clip.clip.name = c.speaker + "_" + std::to_string(k + 1);
      out.push_back(std::move(c));
    }
  return out;
}

TEST(HeadMotionEvaluation, DecidesAKnownRelationAndNotAnAbsentOne) {
  EvaluationOptions o;
  o.resamples = 400;
  for (const bool driven : {true, false}) {
    for (const std::string scheme : {"within", "across"}) {
      auto e = evaluate_head_motion(generated_speakers(driven), scheme, o);
      ASSERT_TRUE(e) << e.status().message();
      std::printf("generated, motion %s the prosody, %s\n%s\n", driven ? "driven by" : "independent of", scheme.c_str(), evaluation_markdown(*e).c_str());
      const auto& all = e->rows.front();
      ASSERT_EQ(all.label, "all");
      EXPECT_EQ(all.pieces, 9);
      ASSERT_EQ(e->rows.size(), 4u);  // all + three speakers
      if (driven) {
        // The real motion follows the speech and the synthesised one, matched on pitch, does too: both decided.
        EXPECT_TRUE(all.real_minus_chance.above_zero()) << scheme;
        EXPECT_TRUE(all.ours_minus_chance.above_zero()) << scheme;
        EXPECT_TRUE(all.ours_minus_random.above_zero()) << scheme;
      } else {
        // Nothing to find: neither the real motion nor ours is decided above chance.
        EXPECT_FALSE(all.real_minus_chance.above_zero()) << scheme;
        EXPECT_FALSE(all.ours_minus_chance.above_zero()) << scheme;
      }
      // The intervals hold their estimates.
      for (const auto& r : e->rows)
        for (const Interval* i : {&r.real, &r.ours, &r.chance, &r.ours_minus_chance})
          EXPECT_TRUE(i->low <= i->value + 1e-9 && i->value <= i->high + 1e-9) << r.label;
    }
  }
}

TEST(HeadMotionEvaluation, CutsLongClipsInPauses) {
  std::mt19937 g(3);
  SpeakerClip c{"s", generated_clip(g, 150, 63.5, true)};
  c.clip.clip.name = "take";
  const auto pieces = cut_into_pieces(c, {});
  ASSERT_EQ(pieces.size(), 4u);
  std::size_t total = 0;
  for (const auto& p : pieces) {
    const double s = static_cast<double>(p.clip.clip.f0.size()) / 100;
    EXPECT_GE(s, 10.0) << p.clip.clip.name;
    EXPECT_LE(s, 20.0) << p.clip.clip.name;
    if (&p != &pieces.front()) {
      EXPECT_EQ(p.clip.clip.f0.front(), 0.0) << p.clip.clip.name << " starts in a pause";
    }
    EXPECT_EQ(p.clip.clip.pose.rows(), static_cast<Eigen::Index>(p.clip.clip.f0.size()));
    total += p.clip.clip.f0.size();
  }
  EXPECT_EQ(total, c.clip.clip.f0.size());
  EXPECT_EQ(pieces[1].clip.clip.name, "take#2");
  // Voiced throughout (no pause to cut in) with short pieces: cuts stay in order, every piece has frames.
  SpeakerClip v = c;
  std::fill(v.clip.clip.f0.begin(), v.clip.clip.f0.end(), 150.0);
  EvaluationOptions o;
  o.min_piece_s = 3, o.max_piece_s = 5;
  std::size_t sum = 0;
  for (const auto& p : cut_into_pieces(v, o)) {
    ASSERT_GT(p.clip.clip.f0.size(), 0u);
    sum += p.clip.clip.f0.size();
  }
  EXPECT_EQ(sum, v.clip.clip.f0.size());
}

// The k-d tree's phrase search against the brute-force scan: the same phrases in the same order (ties by index —
// every mirrored copy ties with its original) for 300 queries, M = 1, 10 and 40, on a database of 40 generated
// clips (mirrored: 80).
TEST(HeadMotionDatabase, KdTreeSearchEqualsTheScan) {
  std::mt19937 g(5);
  std::vector<MotionClip> clips;
  for (int k = 0; k < 40; ++k) clips.push_back(generated_clip(g, 100 + 4 * k, 12, true).clip);
  auto db = MotionDatabase::build(clips);
  ASSERT_TRUE(db) << db.status().message();
  ASSERT_GT(db->phrases().size(), 300u);
  std::normal_distribution<double> n(0, 1);
  for (int q = 0; q < 300; ++q) {
    // Queries: a database phrase's own features (exact ties), or one perturbed.
    Eigen::VectorXd f = db->phrases()[static_cast<std::size_t>(q) % db->phrases().size()].features;
    if (q % 2) for (Eigen::Index k = 0; k < f.size(); ++k) f[k] += 0.3 * n(g) * std::max(0.1, std::abs(f[k]));
    for (int m : {1, 10, 40}) ASSERT_EQ(db->top_phrases(f, m), db->top_phrases_by_scan(f, m)) << "query " << q << ", M = " << m;
  }
}

// The real data: every shared clip with speech and head motion.
std::vector<SpeakerClip> shared_pieces(const EvaluationOptions& o) {
  std::vector<SpeakerClip> clips;
  const fs::path hdtf = test::shared_data_dir() / "hdtf";
  std::vector<fs::path> wavs;
  for (const auto& e : fs::directory_iterator(hdtf / "wav")) wavs.push_back(e.path());
  std::sort(wavs.begin(), wavs.end());
  for (const auto& w : wavs) {
    auto l = load_motion_clip(w.string(), (hdtf / "headpose_3dmm" / (w.stem().string() + ".csv")).string());
    EXPECT_TRUE(l) << l.status().message();
    if (!l) continue;
    const std::string stem = w.stem().string();
    clips.push_back({stem.substr(0, stem.find("_clip")), std::move(*l)});
  }
  const fs::path beat2 = test::shared_data_dir() / "beat2";
  if (fs::exists(beat2 / "2_scott_0_1_1_body.bvh")) {
    auto l = load_motion_clip((beat2 / "2_scott_0_1_1.flac").string(), (beat2 / "2_scott_0_1_1_body.bvh").string());
    EXPECT_TRUE(l) << l.status().message();
    if (l) clips.push_back({"scott (BEAT2)", std::move(*l)});
  }
  std::vector<SpeakerClip> pieces;
  for (const auto& c : clips)
    for (auto& p : cut_into_pieces(c, o)) pieces.push_back(std::move(p));
  return pieces;
}

TEST(HeadMotionEvaluation, PooledOverHdtfAndBeat2) {
  MOODFLOW_SHARED_DATA(dir, "hdtf/wav");
  EvaluationOptions o;
  const auto pieces = shared_pieces(o);
  std::printf("%zu pieces\n", pieces.size());
  // HDTF: Obama 20 + 30 (two pieces) + 20 s, andrew 25 s (two), feifeili 10 + 15 + 7 s; BEAT2's 63.5 s in four.
  ASSERT_EQ(pieces.size(), 13u);
  for (const std::string scheme : {"within", "across"}) {
    auto e = evaluate_head_motion(pieces, scheme, o);
    ASSERT_TRUE(e) << e.status().message();
    std::printf("%s\n", evaluation_markdown(*e).c_str());
    ASSERT_EQ(e->rows.size(), 5u);  // pooled + four speakers
    EXPECT_EQ(e->rows[0].pieces, 13);
    // What the data decides (docs/headmotion.md): the real motion of two speakers follows their speech beyond chance;
    // pooled, neither the real motion nor any synthesis is decided above chance (the intervals hold 0).
    for (const auto& r : e->rows) {
      if (r.label == "Obama" || r.label == "andrew") {
        EXPECT_TRUE(r.real_minus_chance.above_zero()) << r.label;
      }
    }
    EXPECT_FALSE(e->rows[0].real_minus_chance.above_zero());
    EXPECT_FALSE(e->rows[0].ours_minus_chance.above_zero());
  }
}

}  // namespace
}  // namespace moodflow::headmotion
