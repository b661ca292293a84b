// Nods and shakes (headmotion/model/gesture.hpp) against a generator with known labels: nods (pitch oscillating
// 1-2 cycles at 1.5-3 Hz, 2-6°) and shakes (the same in yaw) over a drifting head, against distractors that are no
// gesture (a slow turn with a slow sway, a single tilt that stays, a still head), all with noise; then the counts
// in the real database (HDTF and BEAT2), printed.
#include <gtest/gtest.h>

#include <filesystem>
#include <limits>
#include <random>
#include <unistd.h>

#include "common/data.hpp"
#include "headmotion/model/gesture.hpp"
#include "headmotion/model/motion.hpp"
#include "headmotion/model/sources.hpp"
#include "headmotion/model/synthesizer.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/prosody.hpp"

namespace moodflow::headmotion {
namespace {

Eigen::MatrixXd generated(Gesture g, int kind, std::mt19937& r) {
  std::uniform_real_distribution<double> u(0, 1);
  const int n = 120;  // 1.2 s
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, 6);
  const double a = 2 + 4 * u(r), f = 1.5 + 1.5 * u(r), cycles = u(r) < 0.5 ? 1 : 2, drift = 4 * (u(r) - 0.5), sign = u(r) < 0.5 ? -1 : 1;
  const double start = 0.1 + 0.2 * u(r);
  for (int i = 0; i < n; ++i) {
    const double t = i / 100.0, s = t - start;
    const double osc = s > 0 && s * f < cycles ? sign * a * std::sin(2 * M_PI * f * s) : 0;
    m(i, 0) = drift * t + (g == Gesture::kNod ? osc : 0);
    m(i, 1) = -drift * t + (g == Gesture::kShake ? osc : 0);
    if (g == Gesture::kNone) {
      if (kind == 0) m(i, 1) += 15 * t + 5 * std::sin(2 * M_PI * 0.3 * t), m(i, 0) += 3 * std::sin(2 * M_PI * 0.4 * t);  // a slow look
      if (kind == 1) m(i, 0) += s > 0 ? sign * a * std::min(1.0, s * 4) : 0;  // a tilt that stays
    }
    m(i, 0) += 0.15 * (u(r) - 0.5), m(i, 1) += 0.15 * (u(r) - 0.5);
  }
  return m;
}

TEST(HeadMotionGesture, FindsGeneratedNodsAndShakesAmongDistractors) {
  std::mt19937 r(9);
  int confusion[3][3] = {};  // truth × found
  for (int k = 0; k < 600; ++k) {
    const Gesture truth = k % 3 == 0 ? Gesture::kNod : k % 3 == 1 ? Gesture::kShake : Gesture::kNone;
    const Gesture got = classify_gesture(generated(truth, (k / 3) % 3, r));
    ++confusion[static_cast<int>(truth)][static_cast<int>(got)];
  }
  std::printf("truth \\ found: none nod shake\n");
  for (int t = 0; t < 3; ++t) std::printf("%-5s %4d %4d %4d\n", gesture_name(static_cast<Gesture>(t)), confusion[t][0], confusion[t][1], confusion[t][2]);
  for (int g = 1; g <= 2; ++g) {
    const double found = confusion[0][g] + confusion[1][g] + confusion[2][g];
    const double precision = confusion[g][g] / std::max(1.0, found), recall = confusion[g][g] / 200.0;
    std::printf("%s: precision %.3f, recall %.3f\n", gesture_name(static_cast<Gesture>(g)), precision, recall);
    EXPECT_GE(precision, 0.95) << gesture_name(static_cast<Gesture>(g));
    EXPECT_GE(recall, 0.9) << gesture_name(static_cast<Gesture>(g));
  }
}

TEST(HeadMotionGesture, CountsInTheRealDatabase) {
  MOODFLOW_SHARED_DATA(dir, "hdtf/wav");
  std::vector<MotionClip> clips;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    auto l = load_motion_clip(e.path().string(), (dir.parent_path() / "headpose_3dmm" / (e.path().stem().string() + ".csv")).string());
    ASSERT_TRUE(l) << l.status().message();
    clips.push_back(l->clip);
  }
  const auto beat2 = test::shared_data_dir() / "beat2";
  if (std::filesystem::exists(beat2 / "2_scott_0_1_1_body.bvh")) {
    auto l = load_motion_clip((beat2 / "2_scott_0_1_1.flac").string(), (beat2 / "2_scott_0_1_1_body.bvh").string());
    ASSERT_TRUE(l) << l.status().message();
    clips.push_back(l->clip);
  }
  auto db = MotionDatabase::build(clips, {}, false);
  ASSERT_TRUE(db);
  int counts[3] = {};
  for (const auto& s : db->segments()) ++counts[static_cast<int>(classify_gesture(s.motion))];
  std::printf("%zu database segments (no mirrored copies): %d nods, %d shakes, %d neither\n", db->segments().size(), counts[1], counts[2], counts[0]);
  EXPECT_EQ(counts[0] + counts[1] + counts[2], static_cast<int>(db->segments().size()));
}


// A generated clip: syllables (120-300 ms voiced, rising-falling f0) with pauses; the head drifts slowly and, on a
// share of the syllables, nods (pitch) or shakes (yaw) two cycles at 2.5 Hz, 4°, from the syllable's onset.
MotionClip gesturing_clip(std::mt19937& g, double seconds, double share, std::vector<std::pair<int, int>>* onsets = nullptr) {
  std::uniform_real_distribution<double> syl(12, 30), pause(6, 40), u(0, 1);
  MotionClip c;
  const int n = static_cast<int>(seconds * 100);
  std::vector<std::pair<int, int>> gestures;  // onset, 1 nod / 2 shake
  while (static_cast<int>(c.f0.size()) < n) {
    const int v = static_cast<int>(syl(g)), p = static_cast<int>(pause(g));
    const double base = 120 * std::pow(2.0, (u(g) - 0.5) * 6 / 12);
    const double r = u(g);
    if (r < share) gestures.emplace_back(static_cast<int>(c.f0.size()), 1);
    else if (r < 2 * share) gestures.emplace_back(static_cast<int>(c.f0.size()), 2);
    for (int i = 0; i < v; ++i) c.f0.push_back(base * std::pow(2.0, 2 * std::sin(M_PI * i / v) / 12));
    for (int i = 0; i < p; ++i) c.f0.push_back(0);
  }
  c.f0.resize(static_cast<std::size_t>(n));
  c.pose = Eigen::MatrixXd::Zero(n, 6);
  for (int i = 0; i < n; ++i) c.pose(i, 0) = 3 * std::sin(0.3 * i / 100.0), c.pose(i, 1) = 5 * std::sin(0.2 * i / 100.0);
  for (const auto& [at, kind] : gestures)
    for (int i = 0; i < 80 && at + i < n; ++i) c.pose(at + i, kind == 1 ? 0 : 1) += 4 * std::sin(2 * M_PI * 2.5 * i / 100.0);
  if (onsets != nullptr) *onsets = gestures;
  return c;
}

// The labels on a database itself: generated clips whose syllables nod or shake from their onset on a known 12% each
// (the truth: 0.8 s of oscillation from there), segmented as the database is; a segment that holds at least 0.3 s of
// a gesture is that gesture.
TEST(HeadMotionGesture, LabelsTheDatabasesOwnSegments) {
  std::mt19937 g(33);
  std::vector<MotionClip> clips;
  std::vector<std::vector<std::pair<int, int>>> truth(6);
  for (int k = 0; k < 6; ++k) clips.push_back(gesturing_clip(g, 20, 0.12, &truth[static_cast<std::size_t>(k)]));
  auto db = MotionDatabase::build(clips, {}, false);
  ASSERT_TRUE(db);
  int confusion[3][3] = {};
  for (const auto& s : db->segments()) {
    int want = 0;
    for (const auto& [at, kind] : truth[static_cast<std::size_t>(s.clip)])
      if (std::min(at + 80, s.prosody.end) - std::max(at, s.prosody.begin) >= 30) want = kind;
    ++confusion[want][static_cast<int>(classify_gesture(s.motion))];
  }
  std::printf("database segments, truth \\ label: none nod shake\n");
  for (int t = 0; t < 3; ++t) std::printf("%-5s %4d %4d %4d\n", gesture_name(static_cast<Gesture>(t)), confusion[t][0], confusion[t][1], confusion[t][2]);
  for (int k = 1; k <= 2; ++k) {
    const double labelled = confusion[0][k] + confusion[1][k] + confusion[2][k];
    const double real = confusion[k][0] + confusion[k][1] + confusion[k][2];
    const double precision = confusion[k][k] / std::max(1.0, labelled), recall = confusion[k][k] / std::max(1.0, real);
    std::printf("%s: precision %.3f, recall %.3f (%d segments)\n", gesture_name(static_cast<Gesture>(k)), precision, recall, static_cast<int>(real));
    // Measured: nods 0.696 / 0.941, shakes 0.708 / 0.979. The labels that miss are segments holding the tail of a
    // gesture (under 0.3 s of it): a part of a cycle swings twice too.
    EXPECT_GE(precision, 0.6) << gesture_name(static_cast<Gesture>(k));
    EXPECT_GE(recall, 0.9) << gesture_name(static_cast<Gesture>(k));
  }
}

// Keywords bias the streaming decoder toward the database's nods and shakes: on a database of generated clips whose
// segments nod or shake on a known share, a test speech with 10 affirmations and 10 negations at known segments.
// With the default bias the segment at each keyword is a segment of its gesture (classify_gesture's label) nearly
// always; without it, about as often as such segments are in the database.
// What both keyword tests use: a database of six generated clips that nod or shake on 12% of their syllables each,
// a 30 s test speech without gestures, and 20 keywords over the voiced run of every 2nd segment from the 4th,
// alternating nod and shake, as pitch frames [first, last].
struct KeywordScene {
  MotionDatabase db;
  MotionClip test;
  std::vector<std::tuple<std::int64_t, std::int64_t, Gesture>> spoken;
  std::size_t segments = 0;  // the test speech's
};

KeywordScene keyword_scene() {
  std::mt19937 g(21);
  std::vector<MotionClip> clips;
  for (int k = 0; k < 6; ++k) clips.push_back(gesturing_clip(g, 20, 0.12));
  KeywordScene scene;
  auto db = MotionDatabase::build(clips);
  EXPECT_TRUE(db);
  if (db) scene.db = std::move(*db);
  scene.test = gesturing_clip(g, 30, 0);
  const Segmentation seg = segment_pitch(clean_pitch(scene.test.f0), 100.0);
  scene.segments = seg.segments.size();
  for (std::size_t k = 3; k < seg.segments.size() && scene.spoken.size() < 20; k += 2) {
    const auto& s = seg.segments[k];
    scene.spoken.emplace_back(s.begin, s.voiced_end - 1, scene.spoken.size() % 2 ? Gesture::kShake : Gesture::kNod);
  }
  return scene;
}

TEST(HeadMotionGesture, KeywordsBiasTheDecoderTowardNodsAndShakes) {
  const KeywordScene scene = keyword_scene();
  const MotionDatabase* db = &scene.db;
  const MotionClip& test = scene.test;
  const auto& spoken = scene.spoken;
  ASSERT_GT(scene.segments, 40u);
  ASSERT_EQ(spoken.size(), 20u);
  double share_in_db = 0;
  for (double bias : {0.0, 0.7}) {
    SynthesisOptions o;
    o.gesture_bias = bias;
    o.log_committed = true;
    StreamingSynthesizer synth(*db, o);
    std::vector<PoseRow> poses;
    // Each keyword is given when its word has been heard (its last frame), before the pitch that follows.
    std::size_t next = 0;
    for (std::size_t i = 0; i < test.f0.size(); ++i) {
      while (next < spoken.size() && std::get<1>(spoken[next]) <= static_cast<std::int64_t>(i)) {
        synth.keyword(std::get<0>(spoken[next]), std::get<1>(spoken[next]), std::get<2>(spoken[next]));
        ++next;
      }
      synth.push(test.f0[i], poses);
    }
    synth.finish(poses);
    EXPECT_EQ(static_cast<double>(poses.size()), std::floor(test.f0.size() * 0.3)) << bias;
    int nods = 0, shakes = 0;
    for (Gesture x : synth.gestures()) nods += x == Gesture::kNod, shakes += x == Gesture::kShake;
    share_in_db = static_cast<double>(nods + shakes) / static_cast<double>(synth.gestures().size());
    int matched = 0, total = 0;
    // The committed segment under each keyword's first frame (the streaming segmentation is per phrase, so its
    // boundaries need not be the whole utterance's).
    const auto& cs = synth.committed();
    for (const auto& [first, last, want] : spoken) {
      for (std::size_t i = 0; i < cs.size(); ++i) {
        const std::int64_t end = i + 1 < cs.size() ? cs[i + 1].first : std::numeric_limits<std::int64_t>::max();
        if (first < cs[i].first || first >= end) continue;
        ++total;
        matched += synth.gestures()[static_cast<std::size_t>(cs[i].db)] == want;
      }
    }
    ASSERT_EQ(total, 20) << bias;
    const double rate = static_cast<double>(matched) / total;
    std::printf("bias %.1f: %d of %d keyword segments got a segment of their gesture (%.2f; nods and shakes are %.2f of the database: %d nods, %d shakes of %zu)\n",
                bias, matched, total, rate, share_in_db, nods, shakes, synth.gestures().size());
    if (bias > 0) {
      EXPECT_GE(rate, 0.9);
    } else {
      EXPECT_LE(rate, 0.5);
    }
  }
}


// The same through the head_motion node with its keywords input: pitch packets and SpokenKeyword packets in time
// order; the poses it emits (30 fps) in the 0.8 s from each keyword's start are classified (classify_gesture at
// 30 fps) with the bias and without it.
TEST(HeadMotionNode, KeywordsInputGivesNodsAndShakes) {
  const KeywordScene scene = keyword_scene();
  const MotionClip& test = scene.test;
  const std::filesystem::path bundle = std::filesystem::temp_directory_path() / ("moodflow_kwnode_" + std::to_string(::getpid()));
  std::filesystem::remove_all(bundle);
  ASSERT_TRUE(scene.db.save(bundle.string()).is_ok());
  std::vector<SpokenKeyword> spoken;
  for (const auto& [first, last, gesture] : scene.spoken) {
    SpokenKeyword w;
    std::snprintf(w.word, sizeof w.word, "%s", gesture == Gesture::kShake ? "no" : "yes");
    w.gesture = gesture == Gesture::kShake ? 2 : 1;
    w.start = ts::from_seconds(static_cast<double>(first) / 100.0);
    w.end = ts::from_seconds(static_cast<double>(last) / 100.0);
    spoken.push_back(w);
  }
  ASSERT_EQ(spoken.size(), 20u);
  int matched[2] = {0, 0};
  for (int run = 0; run < 2; ++run) {
    auto hm = testing::NodeHarness::create("head_motion", "performer = \"" + bundle.string() + "\"\ngesture_bias = " + (run ? "0.7" : "0.0"));
    ASSERT_TRUE(hm) << hm.status().message();
    ASSERT_TRUE((*hm)->open().is_ok());
    std::size_t next = 0;
    for (std::size_t i = 0; i < test.f0.size(); ++i) {
      const Timestamp t = ts::from_seconds(static_cast<double>(i) / 100.0);
      while (next < spoken.size() && spoken[next].start <= t) (*hm)->push("keywords", Packet::make<SpokenKeyword>(spoken[next].start, spoken[next])), ++next;
      PitchSample p;
      p.f0 = static_cast<float>(test.f0[i]);
      p.frame = static_cast<std::int64_t>(i);
      (*hm)->push("pitch", Packet::make<PitchSample>(t, p));
      ASSERT_TRUE((*hm)->run().is_ok());
    }
    ASSERT_TRUE((*hm)->finish().is_ok());
    const auto poses = (*hm)->output("pose");
    ASSERT_GT(poses.size(), 800u);
    GestureOptions go;
    go.frame_rate = 30;
    for (const auto& w : spoken) {
      const auto first = static_cast<std::size_t>(std::lround(ts::to_seconds(w.start) * 30));
      Eigen::MatrixXd m(24, 6);
      for (int i = 0; i < 24; ++i) {
        const auto& h = poses[std::min(poses.size() - 1, first + static_cast<std::size_t>(i))].get<HeadPose>();
        m.row(i) << h.pitch_deg, h.yaw_deg, h.roll_deg, 0, 0, 0;
      }
      matched[run] += static_cast<int>(classify_gesture(m, go)) == w.gesture;
    }
  }
  std::printf("poses in the 0.8 s after a keyword classified as its gesture: %d of 20 without the bias, %d of 20 with it\n", matched[0], matched[1]);
  EXPECT_GE(matched[1], 14);  // measured 16 of 20 (4 without the bias)
  EXPECT_LE(matched[0], 6);
  std::filesystem::remove_all(bundle);
}

}  // namespace
}  // namespace moodflow::headmotion
