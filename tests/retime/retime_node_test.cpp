// The retime node through NodeHarness, against values it must reproduce exactly: a hand-written map on which the
// take runs twice as fast as the new time (t_source = 2 t_new + 0.03 s, between source frames), and take streams that are linear in source time, so
// linear interpolation (channels), slerp about one axis (head yaw) and the nearer frame (video) have known answers.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>

#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/rig.hpp"

namespace moodflow {
namespace {

TEST(RetimeNode, ReEmitsTheTakeOnTheMapsTimingInterpolated) {
  const auto dir = std::filesystem::temp_directory_path() / "moodflow_retime_node";
  std::filesystem::create_directories(dir);
  const auto map = dir / "map.csv";
  {
    std::ofstream f(map);
    f << "t_new_s,t_source_s\n";
    for (int k = 0; k < 100; ++k) f << fmt::format("{:.2f},{:.5f}\n", 0.01 * k, 0.02 * k + 0.03);  // 1 s of new time
  }
  auto h = testing::NodeHarness::create("retime", fmt::format("map = \"{}\"\nfps = 10.0", map.string()), RunMode::kReplay,
                                        {"take_face", "take_expression", "take_weights"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  auto names = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"jawOpen"});
  for (int i = 0; i <= 21; ++i) {  // source frames every 0.1 s, 0 .. 2.1 s
    const double t = 0.1 * i;
    const Timestamp ts = ts::from_seconds(t);
    RigFrame r;
    r.valid = true, r.values = {static_cast<float>(t)}, r.names = names, r.frame_index = i;
    (*h)->push("take_channels", ts, r);
    HeadPose p;
    p.valid = true, p.yaw_deg = 10 * t, p.tx = t;
    (*h)->push("take_pose", ts, p);
    VideoFrame v;
    v.index = i;
    (*h)->push("take_frames", ts, v);
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  const auto& channels = (*h)->output("channels");
  const auto& poses = (*h)->output("pose");
  const auto& frames = (*h)->output("frames");
  ASSERT_EQ(channels.size(), 10u);  // 1 s of new time at 10 fps
  ASSERT_EQ(poses.size(), 10u);
  ASSERT_EQ(frames.size(), 10u);
  for (int k = 0; k < 10; ++k) {
    const double t_new = 0.1 * k, t_src = 2 * t_new + 0.03;  // 30% of the way from source frame 2k to 2k + 1
    EXPECT_EQ(channels[k].timestamp(), ts::from_seconds(t_new)) << k;
    const auto& r = channels[k].get<RigFrame>();
    EXPECT_NEAR(r.values[0], t_src, 1e-5) << k;
    EXPECT_EQ(r.frame_index, k);
    const auto& p = poses[k].get<HeadPose>();
    EXPECT_NEAR(p.yaw_deg, 10 * t_src, 1e-6) << k;
    EXPECT_NEAR(p.pitch_deg, 0, 1e-9) << k;
    EXPECT_NEAR(p.tx, t_src, 1e-9) << k;
    EXPECT_EQ(frames[k].get<VideoFrame>().index, std::lround(t_src / 0.1)) << k;
    EXPECT_EQ(frames[k].timestamp(), ts::from_seconds(t_new)) << k;
  }
  std::filesystem::remove_all(dir);
}

TEST(RetimeNode, SlerpsTheHeadBetweenTwoPoses) {
  // Halfway between yaw 0 and yaw 40 (pitch 10 both): slerp gives yaw 20 and pitch 10 in the tracker's convention.
  const auto dir = std::filesystem::temp_directory_path() / "moodflow_retime_slerp";
  std::filesystem::create_directories(dir);
  const auto map = dir / "map.csv";
  {
    std::ofstream f(map);
    f << "t_new_s,t_source_s\n0.00,0.05000\n0.01,0.05000\n";
  }
  auto h = testing::NodeHarness::create("retime", fmt::format("map = \"{}\"\nfps = 100.0", map.string()), RunMode::kReplay,
                                        {"take_face", "take_expression", "take_weights", "take_channels", "take_frames"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  HeadPose a, b;
  a.valid = b.valid = true;
  a.pitch_deg = b.pitch_deg = 10, b.yaw_deg = 40;
  (*h)->push("take_pose", 0, a);
  (*h)->push("take_pose", ts::from_seconds(0.1), b);
  ASSERT_TRUE((*h)->finish().is_ok());
  const auto& poses = (*h)->output("pose");
  ASSERT_GE(poses.size(), 1u);
  const auto& p = poses[0].get<HeadPose>();
  EXPECT_NEAR(p.yaw_deg, 20, 0.5);
  EXPECT_NEAR(p.pitch_deg, 10, 0.5);
  EXPECT_NEAR(p.roll_deg, 0, 0.5);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace moodflow
