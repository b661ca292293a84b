// The geometric channels (retarget/model/face_geometry.hpp) on a real neutral face (CREMA-D actor 1001's first
// landmark row, tests/fixtures/landmarks) deformed by known amounts in the face's own axes: each channel must read
// what its definition says for that deformation (docs/retargeting.md#geometric-channels), nothing else may move,
// a similarity of the whole face (tilt, scale, shift) must change nothing, and the rest pose must come from the
// first steady second.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "retarget/model/face_geometry.hpp"
#include "tracking/face_fixtures.hpp"

namespace moodflow::retarget {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

struct Face {
  std::array<float, 136> l{};
  std::array<float, 4> pupils{kNaN, kNaN, kNaN, kNaN};
};

Face neutral() {
  const auto& shapes = face::test_fixtures::fixture_shapes();
  Face f;
  if (shapes.empty()) return f;
  for (int i = 0; i < 68; ++i) {
    f.l[static_cast<std::size_t>(2 * i)] = static_cast<float>(shapes[0](i, 0));
    f.l[static_cast<std::size_t>(2 * i + 1)] = static_cast<float>(shapes[0](i, 1));
  }
  // The pupils at the corners' midpoints (looking ahead).
  for (int e = 0; e < 2; ++e) {
    const int a = e == 0 ? 42 : 36, b = a + 3;
    f.pupils[static_cast<std::size_t>(2 * e)] = (f.l[2 * a] + f.l[2 * b]) / 2;
    f.pupils[static_cast<std::size_t>(2 * e + 1)] = (f.l[2 * a + 1] + f.l[2 * b + 1]) / 2;
  }
  return f;
}

// The face's axes as measure_face defines them: x from the right eye's centre to the left's (corner midpoints), up perpendicular, the
// unit the distance between the eye centres.
struct Axes {
  double ex, ey, ux, uy, d;
};
Axes axes(const Face& f) {
  const auto mid = [&](int a, int b, int c) { return (f.l[static_cast<std::size_t>(2 * a + c)] + f.l[static_cast<std::size_t>(2 * b + c)]) / 2.0; };
  const double lx = mid(42, 45, 0), ly = mid(42, 45, 1), rx = mid(36, 39, 0), ry = mid(36, 39, 1);
  const double d = std::hypot(lx - rx, ly - ry);
  const double ex = (lx - rx) / d, ey = (ly - ry) / d;
  return {ex, ey, ey, -ex, d};
}
// Moves point i by (sideways, up) in units of D (sideways toward the subject's left).
void move(Face& f, const Axes& a, int i, double side, double up) {
  f.l[static_cast<std::size_t>(2 * i)] += static_cast<float>((side * a.ex + up * a.ux) * a.d);
  f.l[static_cast<std::size_t>(2 * i + 1)] += static_cast<float>((side * a.ey + up * a.uy) * a.d);
}

std::map<std::string, float> channels(GeometricChannels& g, const Face& f, double t = 10) {
  std::vector<float> out;
  g.update(t, measure_face(f.l.data(), f.pupils), 0, 0, 0, out);
  std::map<std::string, float> m;
  for (std::size_t i = 0; i < out.size(); ++i) m[geometric_channel_names()[i]] = out[i];
  return m;
}

// A model whose rest pose is the neutral face.
GeometricChannels rested(const Face& f) {
  GeometricOptions o;
  o.calibrate = GeometricOptions::Calibrate::kOff;
  GeometricChannels g(o);
  g.set_rest({measure_face(f.l.data(), f.pupils)});
  return g;
}

void expect_only(const std::map<std::string, float>& m, const std::map<std::string, float>& want, double tol = 0.02) {
  for (const auto& [name, v] : m) {
    const auto it = want.find(name);
    const double expected = it == want.end() ? 0.0 : it->second;
    EXPECT_NEAR(v, expected, tol) << name;
  }
}

class FaceGeometry : public ::testing::Test {
 protected:
  void SetUp() override {
    face_ = neutral();
    if (face::test_fixtures::fixture_shapes().empty()) GTEST_SKIP() << "fixture landmarks missing";
    a_ = axes(face_);
  }
  Face face_;
  Axes a_{};
};

TEST_F(FaceGeometry, TheRestPoseGivesZeroEverywhere) {
  GeometricChannels g = rested(face_);
  expect_only(channels(g, face_), {}, 1e-6);
}

TEST_F(FaceGeometry, EachDeformationMovesItsOwnChannelsByTheirDefinition) {
  const auto lid = [&](Face& f, int upper, int lower, double k) {  // the upper lid point moves k of the way down
    const double dx = f.l[static_cast<std::size_t>(2 * lower)] - f.l[static_cast<std::size_t>(2 * upper)];
    const double dy = f.l[static_cast<std::size_t>(2 * lower + 1)] - f.l[static_cast<std::size_t>(2 * upper + 1)];
    f.l[static_cast<std::size_t>(2 * upper)] += static_cast<float>(k * dx);
    f.l[static_cast<std::size_t>(2 * upper + 1)] += static_cast<float>(k * dy);
  };
  {  // the left eye shut: its upper lid on the lower one (the pupil is gone)
    Face f = face_;
    lid(f, 43, 47, 1.0);
    lid(f, 44, 46, 1.0);
    f.pupils[0] = f.pupils[1] = kNaN;
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"eyeBlinkLeft", 1.0f}});
  }
  {  // the right eye half shut: opening 0.5 of rest → blink 0.5 / 0.7
    Face f = face_;
    lid(f, 37, 41, 0.5);
    lid(f, 38, 40, 0.5);
    GeometricChannels g = rested(face_);
    const auto m = channels(g, f);
    EXPECT_NEAR(m.at("eyeBlinkRight"), 0.5 / 0.7, 0.03);
    EXPECT_NEAR(m.at("eyeBlinkLeft"), 0.0, 1e-6);
  }
  {  // the jaw: the lower lip 0.175 D down → jawOpen 0.5; the corners stay on the lips' mid line
    Face f = face_;
    for (int i : {65, 66, 67}) move(f, a_, i, 0, -0.175);
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"jawOpen", 0.5f}});
  }
  {  // the brows 0.04 D up → the inner ones 0.5, the outer ones 0.5 each side
    Face f = face_;
    for (int i = 17; i <= 26; ++i) move(f, a_, i, 0, 0.04);
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"browInnerUp", 0.5f}, {"browOuterUpLeft", 0.5f}, {"browOuterUpRight", 0.5f}});
  }
  {  // the left inner brow 0.025 D down → browDownLeft 0.5 (and the inner raise, a mean of both, none)
    Face f = face_;
    move(f, a_, 22, 0, -0.025);
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"browDownLeft", 0.5f}});
  }
  {  // the left lip corner 0.03 D up → smile 0.5 on the left, cheek 0.6 × 0.5
    Face f = face_;
    move(f, a_, 54, 0, 0.03);
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"mouthSmileLeft", 0.5f}, {"cheekSquintLeft", 0.3f}});
  }
  {  // the right lip corner 0.04 D outward → stretch 0.5 on the right; the mouth wider: no pucker
    Face f = face_;
    move(f, a_, 48, -0.04, 0);
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"mouthStretchRight", 0.5f}});
  }
  {  // both corners in by 1/8 of the mouth's width each: narrow 1, closed → pucker 1 (the frowns and stretch 0)
    Face f = face_;
    const double w = measure_face(face_.l.data(), face_.pupils).v[FaceMeasures::kMouthWidth];
    move(f, a_, 54, -w / 8, 0);
    move(f, a_, 48, w / 8, 0);
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"mouthPucker", 1.0f}});
  }
  {  // the lower lid 0.02 D up on the left → squint 0.5, cheek 0.3
    Face f = face_;
    move(f, a_, 46, 0, 0.02);
    move(f, a_, 47, 0, 0.02);
    GeometricChannels g = rested(face_);
    const auto m = channels(g, f);
    EXPECT_NEAR(m.at("eyeSquintLeft"), 0.5, 0.02);
    EXPECT_NEAR(m.at("cheekSquintLeft"), 0.3, 0.02);
    EXPECT_NEAR(m.at("eyeSquintRight"), 0.0, 1e-6);
  }
  {  // both pupils 0.075 eye widths toward the subject's left and 0.05 up: the left eye looks out, the right in
    Face f = face_;
    for (int e = 0; e < 2; ++e) {
      const int c0 = e == 0 ? 42 : 36;
      const double w = std::hypot(f.l[2 * (c0 + 3)] - f.l[2 * c0], f.l[2 * (c0 + 3) + 1] - f.l[2 * c0 + 1]);
      f.pupils[static_cast<std::size_t>(2 * e)] += static_cast<float>((0.075 * a_.ex + 0.05 * a_.ux) * w);
      f.pupils[static_cast<std::size_t>(2 * e + 1)] += static_cast<float>((0.075 * a_.ey + 0.05 * a_.uy) * w);
    }
    GeometricChannels g = rested(face_);
    expect_only(channels(g, f), {{"eyeLookOutLeft", 0.5f}, {"eyeLookInRight", 0.5f}, {"eyeLookUpLeft", 0.5f},
                                 {"eyeLookUpRight", 0.5f}});
    // Then the left eye closes: its gaze holds the last open one's.
    Face shut = f;
    shut.pupils[0] = shut.pupils[1] = kNaN;
    const auto m = channels(g, shut);
    EXPECT_NEAR(m.at("eyeLookOutLeft"), 0.5, 0.02);
  }
}

TEST_F(FaceGeometry, ATiltedScaledShiftedFaceGivesTheSameChannels) {
  Face f = face_;
  for (int i : {65, 66, 67}) move(f, a_, i, 0, -0.1);
  move(f, a_, 54, 0, 0.02);
  f.pupils[0] += 2.0f;
  const auto s = face::test_fixtures::make_similarity(1.7, 23.0, -40.0, 31.0);
  auto map = [&](const Face& in) {
    Face o = in;
    for (int i = 0; i < 70; ++i) {
      const bool pupil = i >= 68;
      const double x = pupil ? in.pupils[static_cast<std::size_t>(2 * (i - 68))] : in.l[static_cast<std::size_t>(2 * i)];
      const double y = pupil ? in.pupils[static_cast<std::size_t>(2 * (i - 68) + 1)] : in.l[static_cast<std::size_t>(2 * i + 1)];
      const Eigen::Vector2d p = s.scale * s.rotation * Eigen::Vector2d(x, y) + s.translation;
      (pupil ? o.pupils[static_cast<std::size_t>(2 * (i - 68))] : o.l[static_cast<std::size_t>(2 * i)]) = static_cast<float>(p.x());
      (pupil ? o.pupils[static_cast<std::size_t>(2 * (i - 68) + 1)] : o.l[static_cast<std::size_t>(2 * i + 1)]) = static_cast<float>(p.y());
    }
    return o;
  };
  GeometricChannels g1 = rested(face_), g2 = rested(map(face_));
  const auto a = channels(g1, f), b = channels(g2, map(f));
  int moving = 0;
  for (const auto& [name, v] : a) {
    EXPECT_NEAR(b.at(name), v, 1e-4) << name;
    moving += v > 0.05;
  }
  EXPECT_GE(moving, 3);  // the deformation moved several channels, so the comparison means something
}

TEST_F(FaceGeometry, TheRestPoseComesFromTheFirstSteadySecond) {
  GeometricOptions o;  // auto, 1 s, steady within 6°
  GeometricChannels g(o);
  std::mt19937 rng(5);
  std::normal_distribution<float> jitter(0, 0.3f);
  std::vector<float> out;
  // 0-0.5 s the head turns (yaw 0 → 30°): no window holds; then 1.2 s steady at 30°, talking: the mouth opens
  // 0.1 D on every third frame.
  for (int k = 0; k <= 51; ++k) {
    const double t = k / 30.0;
    Face f = face_;
    for (auto& v : f.l) v += jitter(rng);
    if (k % 3 == 0) {
      for (int i : {65, 66, 67}) move(f, a_, i, 0, -0.1);
    }
    const double yaw = std::min(30.0, 60.0 * t);
    g.update(t, measure_face(f.l.data(), f.pupils), 0, yaw, 0, out);
    if (t < 1.39) {
      EXPECT_FALSE(g.calibrated()) << "t " << t;
    }
  }
  ASSERT_TRUE(g.calibrated());
  EXPECT_NEAR(g.calibrated_at_s(), 0.4, 1e-9);  // the window that held began at yaw 24°, within 6° of the end
  // The mouth's rest is its closed position (a low percentile), not the talking mean: the neutral face reads ~0.
  const auto m = channels(g, face_, 2.0);
  EXPECT_LT(m.at("jawOpen"), 0.03);
  EXPECT_LT(m.at("eyeBlinkLeft"), 0.05);
  EXPECT_LT(m.at("browInnerUp"), 0.05);
}

TEST_F(FaceGeometry, BeforeTheRestPoseOnlyChannelsWithAPopulationDefaultMove) {
  GeometricOptions o;
  o.calibrate = GeometricOptions::Calibrate::kOff;
  GeometricChannels g(o);
  Face f = face_;
  for (int i = 17; i <= 26; ++i) move(f, a_, i, 0, 0.06);  // brows up: person-specific rest, unknown → 0
  for (int i : {65, 66, 67}) move(f, a_, i, 0, -0.2);       // the mouth open: a closed mouth is near 0 for anyone
  const auto m = channels(g, f);
  EXPECT_EQ(m.at("browInnerUp"), 0.0f);
  EXPECT_GT(m.at("jawOpen"), 0.4f);
  EXPECT_FALSE(g.calibrated());
}

// Each lid point moved toward its eye's corner line, to `s` of its distance: the eye's ratio scales by about s.
Face narrowed(const Face& f, double s) {
  Face n = f;
  for (int first : {36, 42}) {
    const double ax = f.l[2 * first], ay = f.l[2 * first + 1], bx = f.l[2 * (first + 3)], by = f.l[2 * (first + 3) + 1];
    const double w = std::hypot(bx - ax, by - ay), ux = (bx - ax) / w, uy = (by - ay) / w;
    for (int i : {first + 1, first + 2, first + 4, first + 5}) {
      const double px = f.l[static_cast<std::size_t>(2 * i)] - ax, py = f.l[static_cast<std::size_t>(2 * i + 1)] - ay;
      const double along = px * ux + py * uy;
      n.l[static_cast<std::size_t>(2 * i)] = static_cast<float>(ax + along * ux + s * (px - along * ux));
      n.l[static_cast<std::size_t>(2 * i + 1)] = static_cast<float>(ay + along * uy + s * (py - along * uy));
    }
  }
  return n;
}

// Before the rest pose is taken (here never: the head keeps turning), the eyes' rest opening is the median of the
// openings seen so far, with the population's 0.28 counted as 8 frames: an eye narrower than the population's reads
// open within a few frames, where the population's value alone reads it as closing; and a face that starts in a
// blink still blinks.
TEST_F(FaceGeometry, BeforeTheRestPoseTheEyesRestIsTheOpeningSeenSoFar) {
  const double own = measure_face(face_.l.data(), face_.pupils).v[FaceMeasures::kEyeOpenL];
  const Face narrow = narrowed(face_, 0.2 / own);  // an eye ratio of 0.20
  ASSERT_NEAR(measure_face(narrow.l.data(), narrow.pupils).v[FaceMeasures::kEyeOpenL], 0.20, 0.01);
  std::vector<float> out;
  auto blink = [&](GeometricChannels& g, const Face& f, int k) {
    g.update(k / 25.0, measure_face(f.l.data(), f.pupils), 0, k % 2 ? 20 : 0, 0, out);  // never steady
    return out[0];  // eyeBlinkLeft
  };
  GeometricChannels g;  // auto
  float last = 1;
  for (int k = 0; k < 20; ++k) last = blink(g, narrow, k);
  EXPECT_FALSE(g.calibrated());
  EXPECT_LT(last, 0.02f);
  GeometricOptions off;
  off.calibrate = GeometricOptions::Calibrate::kOff;
  GeometricChannels population(off);
  for (int k = 0; k < 20; ++k) last = blink(population, narrow, k);
  EXPECT_GT(last, 0.3f);  // (0.28 - 0.20) / (0.7 x 0.28) = 0.41
  // Starting in a blink: open, then two frames at 0.3 of the opening.
  GeometricChannels starts;
  blink(starts, face_, 0);
  const Face shut = narrowed(face_, 0.3);
  blink(starts, shut, 1);
  EXPECT_GT(blink(starts, shut, 2), 0.8f);
}

TEST(FaceGeometryInput, NonFiniteOrDegenerateLandmarksGiveNoFace) {
  std::array<float, 136> l{};
  EXPECT_FALSE(measure_face(l.data(), {kNaN, kNaN, kNaN, kNaN}).valid);  // every point at one place
  l.fill(1.0f);
  l[10] = kNaN;
  EXPECT_FALSE(measure_face(l.data(), {kNaN, kNaN, kNaN, kNaN}).valid);
  GeometricChannels g;
  std::vector<float> out;
  g.update(0, measure_face(l.data(), {kNaN, kNaN, kNaN, kNaN}), 0, 0, 0, out);
  ASSERT_EQ(out.size(), geometric_channel_names().size());
  for (float v : out) EXPECT_EQ(v, 0.0f);
}

}  // namespace
}  // namespace moodflow::retarget
