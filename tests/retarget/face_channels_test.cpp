// The face_channels node: geometric channels from face observations (a real neutral face from the fixtures, then the
// jaw opened by a known amount), the rest pose from the first steady second, and the merge with trained channels
// (the trained values pass, only the `geometric` ones are replaced). The channel definitions themselves are checked
// in face_geometry_test.cpp.
#include <gtest/gtest.h>

#include <cmath>

#include "common/rig.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "tracking/face_fixtures.hpp"

namespace moodflow {
namespace {

FaceObservation neutral_face(std::int64_t index) {
  const auto& shapes = face::test_fixtures::fixture_shapes();
  FaceObservation f;
  f.success = !shapes.empty();
  f.frame_index = index;
  f.pose = HeadPose{true, 0, 0, 0, 0, 0, 600};
  for (int i = 0; i < kLandmarks && f.success; ++i) {
    f.landmarks[static_cast<std::size_t>(2 * i)] = static_cast<float>(shapes[0](i, 0));
    f.landmarks[static_cast<std::size_t>(2 * i + 1)] = static_cast<float>(shapes[0](i, 1));
  }
  return f;
}

// The inner lower lip moved down by `k` inter-ocular distances (the face is upright in the fixture: down is +y).
FaceObservation jaw_open(std::int64_t index, double k) {
  FaceObservation f = neutral_face(index);
  const auto& l = f.landmarks;
  const double d = std::hypot((l[2 * 42] + l[2 * 45]) / 2 - (l[2 * 36] + l[2 * 39]) / 2,
                              (l[2 * 42 + 1] + l[2 * 45 + 1]) / 2 - (l[2 * 36 + 1] + l[2 * 39 + 1]) / 2);
  for (int i : {65, 66, 67}) f.landmarks[static_cast<std::size_t>(2 * i + 1)] += static_cast<float>(k * d);
  return f;
}

float channel(const RigFrame& r, const std::string& name) {
  for (std::size_t i = 0; i < r.names->size(); ++i) {
    if ((*r.names)[i] == name) return r.values.at(i);
  }
  ADD_FAILURE() << "no channel " << name;
  return NAN;
}

constexpr Timestamp kFrame = 33'333;  // µs at 30 fps

// A face_channels node on its own (no trained input), open.
std::unique_ptr<testing::NodeHarness> geometric_only() {
  auto h = testing::NodeHarness::create("face_channels", "", RunMode::kReplay, {"trained"});
  EXPECT_TRUE(h) << h.status().message();
  if (!h || !(*h)->open().is_ok()) return nullptr;
  return std::move(*h);
}

// From frame `n`: 1.2 s of the neutral face (the rest pose), then the jaw open by `k` D. Returns the next frame.
int rest_then_open(testing::NodeHarness& h, int n, double k) {
  for (const int end = n + 36; n < end; ++n) h.push("face", n * kFrame, neutral_face(n));
  h.push("face", n * kFrame, jaw_open(n, k));
  return n + 1;
}

TEST(FaceChannels, MoveTheArkitRigFromTheFaceAloneAfterItsRestPose) {
  if (face::test_fixtures::fixture_shapes().empty()) GTEST_SKIP() << "fixture landmarks missing";
  auto h = geometric_only();
  ASSERT_TRUE(h);
  // The jaw open by 0.175 D after the rest pose: jawOpen 0.5 by its definition.
  const int n = rest_then_open(*h, 0, 0.175);
  FaceObservation lost;
  lost.frame_index = n;
  h->push("face", n * kFrame, lost);
  ASSERT_TRUE(h->finish().is_ok());
  auto& out = h->output("channels");
  ASSERT_EQ(out.size(), 38u);
  const RigFrame& open = out[36].get<RigFrame>();
  ASSERT_EQ(open.names->size(), 52u);  // the ARKit rig
  EXPECT_TRUE(open.valid);
  EXPECT_NEAR(channel(open, "jawOpen"), 0.5, 0.02);
  EXPECT_NEAR(channel(open, "eyeBlinkLeft"), 0.0, 0.01);
  EXPECT_EQ(channel(open, "tongueOut"), 0.0f);  // not one it computes
  EXPECT_NEAR(channel(out[35].get<RigFrame>(), "jawOpen"), 0.0, 1e-6);
  // The face lost: the last values again, not valid.
  const RigFrame& gone = out[37].get<RigFrame>();
  EXPECT_FALSE(gone.valid);
  EXPECT_EQ(gone.values, open.values);
}

// A looped replay restarts the node: the rest pose is taken again, and every frame still carries the rig's channels
// (a restart once left them empty, and gltf_export refused the next frame).
TEST(FaceChannels, ARestartTakesTheRestPoseAgainAndKeepsTheRigsChannels) {
  if (face::test_fixtures::fixture_shapes().empty()) GTEST_SKIP() << "fixture landmarks missing";
  auto h = geometric_only();
  ASSERT_TRUE(h);
  int n = rest_then_open(*h, 0, 0.175);
  ASSERT_TRUE(h->run().is_ok());
  h->node().restart();
  // The second pass opens the jaw before its rest pose (the population default moves it), then holds still.
  h->push("face", n * kFrame, jaw_open(n, 0.175));
  rest_then_open(*h, n + 1, 0.35);
  ASSERT_TRUE(h->finish().is_ok());
  auto& out = h->output("channels");
  ASSERT_EQ(out.size(), 75u);
  for (std::size_t i = 0; i < out.size(); ++i) {
    ASSERT_EQ(out[i].get<RigFrame>().values.size(), 52u) << "frame " << i;
  }
  EXPECT_NEAR(channel(out[36].get<RigFrame>(), "jawOpen"), 0.5, 0.02);
  EXPECT_NEAR(channel(out[73].get<RigFrame>(), "jawOpen"), 0.0, 1e-6);  // the second rest pose
  EXPECT_NEAR(channel(out[74].get<RigFrame>(), "jawOpen"), 1.0, 0.02);
}

TEST(FaceChannels, WithTrainedChannelsReplaceOnlyTheGeometricOnes) {
  if (face::test_fixtures::fixture_shapes().empty()) GTEST_SKIP() << "fixture landmarks missing";
  auto h = testing::NodeHarness::create("face_channels", "calibrate = \"0\"\ngeometric = \"eyeBlink*, jawOpen\"");
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  auto names = std::make_shared<const std::vector<std::string>>(
      std::vector<std::string>{"jawOpen", "eyeBlinkLeft", "eyeBlink_R", "mouthSmileLeft", "eyeLookInLeft"});
  for (int n = 0; n < 40; ++n) {
    RigFrame t;
    t.valid = true;
    t.names = names;
    t.values = {0.9f, 0.9f, 0.9f, 0.7f, 0.6f};
    t.frame_index = n;
    (*h)->push("trained", n * kFrame, t);
    (*h)->push("face", n * kFrame, n == 39 ? jaw_open(n, 0.35) : neutral_face(n));
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  auto& out = (*h)->output("channels");
  ASSERT_EQ(out.size(), 40u);
  const RigFrame& last = out.back().get<RigFrame>();
  EXPECT_EQ(last.names, names);  // the trained frame's channels, in its order and spelling
  EXPECT_NEAR(last.values[0], 1.0, 0.02);  // jawOpen from the geometry (0.35 D: full)
  EXPECT_NEAR(last.values[1], 0.0, 0.01);  // eyeBlinkLeft: geometric, the eyes are open
  EXPECT_NEAR(last.values[2], 0.0, 0.01);  // eyeBlink_R matches eyeBlinkRight
  EXPECT_EQ(last.values[3], 0.7f);         // trained
  EXPECT_EQ(last.values[4], 0.6f);         // trained: eyeLook* is not in `geometric` here
}

TEST(FaceChannels, SaysWhatIsWrongWithItsParameters) {
  auto h = testing::NodeHarness::create("face_channels", "calibrate = \"soon\"", RunMode::kReplay, {"trained"});
  ASSERT_TRUE(h);
  const Status st = (*h)->open();
  EXPECT_FALSE(st.is_ok());
  EXPECT_NE(st.message().find("calibrate = \"soon\""), std::string::npos) << st.message();
}

}  // namespace
}  // namespace moodflow
