// Output nodes. vmc_sender against a real OSC receiver (a liblo server in the test): every message of a run arrives,
// with the exact names, values and order of the VMC protocol, and the head quaternion equals Eigen's composition of
// the same Euler angles. csv_writer: header and rows, empty fields for missing values, valid after close.
#include <gtest/gtest.h>
#include <lo/lo.h>

#include <Eigen/Geometry>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <numbers>
#include <optional>
#include <cstdlib>
#include <thread>

#include <fmt/format.h>

#include "moodflow/clock.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"

namespace moodflow {
namespace {

struct Received {
  std::string path;
  std::string name;
  std::vector<float> floats;
  std::int64_t at_ns = 0;  // CLOCK_MONOTONIC when it arrived
};

std::mutex mu;
std::vector<Received> received;

int handler(const char* path, const char* types, lo_arg** argv, int argc, lo_message, void*) {
  Received r;
  r.path = path;
  r.at_ns = monotonic_now_ns();
  // liblo's arguments sit at 4-byte offsets in the message, and lo_arg is a union with 8-byte members: read them
  // as bytes, not through the union (UBSan: misaligned member access).
  for (int i = 0; i < argc; ++i) {
    if (types[i] == 's') r.name = reinterpret_cast<const char*>(argv[i]);
    if (types[i] == 'f') {
      float f = 0;
      std::memcpy(&f, argv[i], sizeof f);
      r.floats.push_back(f);
    }
  }
  std::lock_guard<std::mutex> lock(mu);
  received.push_back(std::move(r));
  return 0;
}

// A liblo receiver on a free port (a server thread); collects into `received` (cleared here).
struct Receiver {
  Receiver() {
    {
      std::lock_guard<std::mutex> lock(mu);
      received.clear();
    }
    st = lo_server_thread_new_with_proto(nullptr, LO_UDP, nullptr);
    if (st == nullptr) return;
    lo_server_thread_add_method(st, nullptr, nullptr, handler, nullptr);
    lo_server_thread_start(st);
    port = lo_server_thread_get_port(st);
  }
  ~Receiver() {
    if (st != nullptr) lo_server_thread_free(st);
  }
  std::size_t wait_for(std::size_t n) {
    for (int wait = 0; wait < 200; ++wait) {
      {
        std::lock_guard<std::mutex> lock(mu);
        if (received.size() >= n) return received.size();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    std::lock_guard<std::mutex> lock(mu);
    return received.size();
  }
  lo_server_thread st = nullptr;
  int port = 0;
};

// Pushes head pose i (pitch i degrees) captured at `entry`.
void push_pose(testing::NodeHarness& h, int i, std::int64_t entry) {
  Packet p = Packet::make<HeadPose>(i * 33333, HeadPose{true, static_cast<double>(i), 0, 0, 0, 0, 0});
  p.stamp(entry, static_cast<std::uint64_t>(i));
  h.push("pose", std::move(p));
}

// vmc_sender in a live run with only its pose input, sending to `rx` after `delay` seconds: opened, with its stderr
// being captured (the caller takes it); null when it cannot be created or opened.
std::unique_ptr<testing::NodeHarness> open_delayed_sender(const Receiver& rx, double delay) {
  auto h = testing::NodeHarness::create("vmc_sender", fmt::format("port = {}\ndelay = {}", rx.port, delay), RunMode::kLive, {"channels"});
  if (!h) return nullptr;
  ::testing::internal::CaptureStderr();
  if (!(*h)->open().is_ok()) {
    ::testing::internal::GetCapturedStderr();
    return nullptr;
  }
  return std::move(*h);
}

TEST(VmcSender, EveryMessageArrivesAsTheProtocolSays) {
  Receiver rx;
  ASSERT_NE(rx.st, nullptr);
  auto h = testing::NodeHarness::create("vmc_sender", fmt::format("port = {}", rx.port));
  ASSERT_TRUE(h);
  ASSERT_TRUE((*h)->open().is_ok());
  auto names = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"jawOpen", "eyeBlinkLeft", "mouthSmileRight"});
  const int frames = 20;
  for (int i = 0; i < frames; ++i) {
    RigFrame r;
    r.valid = true;
    r.names = names;
    r.values = {0.01f * i, 0.5f, 1.0f - 0.01f * i};
    HeadPose p{true, 10.0 + i, -20.0, 5.0, 0, 0, 0};
    (*h)->push("channels", Packet::make<RigFrame>(i * 33333, std::move(r)));
    (*h)->push("pose", Packet::make<HeadPose>(i * 33333, p));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  const std::size_t expected = static_cast<std::size_t>(frames) * (3 + 1 + 1);
  ASSERT_EQ(rx.wait_for(expected), expected);
  std::lock_guard<std::mutex> lock(mu);
  for (int i = 0; i < frames; ++i) {
    const Received* m = &received[static_cast<std::size_t>(5 * i)];
    EXPECT_EQ(m[0].path, "/VMC/Ext/Blend/Val");
    EXPECT_EQ(m[0].name, "jawOpen");
    EXPECT_FLOAT_EQ(m[0].floats.at(0), 0.01f * i);
    EXPECT_EQ(m[1].name, "eyeBlinkLeft");
    EXPECT_EQ(m[2].name, "mouthSmileRight");
    EXPECT_FLOAT_EQ(m[2].floats.at(0), 1.0f - 0.01f * i);
    EXPECT_EQ(m[3].path, "/VMC/Ext/Blend/Apply");
    EXPECT_EQ(m[4].path, "/VMC/Ext/Bone/Pos");
    EXPECT_EQ(m[4].name, "Head");
    ASSERT_EQ(m[4].floats.size(), 7u);
    // Unity: Euler Z, X, Y applied in that order = q_y * q_x * q_z; yaw and roll flip sign (left-handed).
    const double d = std::numbers::pi / 180;
    const Eigen::Quaterniond q = Eigen::AngleAxisd(20.0 * d, Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd((10.0 + i) * d, Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(-5.0 * d, Eigen::Vector3d::UnitZ());
    EXPECT_NEAR(m[4].floats[3], q.x(), 1e-6);
    EXPECT_NEAR(m[4].floats[4], q.y(), 1e-6);
    EXPECT_NEAR(m[4].floats[5], q.z(), 1e-6);
    EXPECT_NEAR(m[4].floats[6], q.w(), 1e-6);
  }
}

// The gaze channels turn the LeftEye and RightEye bones (±30° sideways, ±25° up/down at full weight), in the head's
// convention: both eyes looking to the subject's left (the left eye out, the right eye in) is a yaw of +30° each.
TEST(VmcSender, GazeChannelsTurnTheEyeBones) {
  Receiver rx;
  ASSERT_NE(rx.st, nullptr);
  auto h = testing::NodeHarness::create("vmc_sender", fmt::format("port = {}", rx.port), RunMode::kReplay, {"pose"});
  ASSERT_TRUE(h);
  ASSERT_TRUE((*h)->open().is_ok());
  auto names = std::make_shared<const std::vector<std::string>>(
      std::vector<std::string>{"eyeLookOutLeft", "eyeLookInRight", "eyeLookDownLeft", "eyeLookUpRight"});
  RigFrame r;
  r.valid = true;
  r.names = names;
  r.values = {1.0f, 1.0f, 0.5f, 0.2f};
  (*h)->push("channels", Packet::make<RigFrame>(0, std::move(r)));
  ASSERT_TRUE((*h)->run().is_ok());
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_EQ(rx.wait_for(7), 7u);  // 4 values, Apply, 2 bones
  std::lock_guard<std::mutex> lock(mu);
  const double d = std::numbers::pi / 180;
  auto expect_bone = [&](const Received& m, const char* bone, double pitch, double yaw) {
    EXPECT_EQ(m.path, "/VMC/Ext/Bone/Pos");
    EXPECT_EQ(m.name, bone);
    ASSERT_EQ(m.floats.size(), 7u);
    const Eigen::Quaterniond q = Eigen::AngleAxisd(-yaw * d, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(pitch * d, Eigen::Vector3d::UnitX());
    EXPECT_NEAR(m.floats[3], q.x(), 1e-6) << bone;
    EXPECT_NEAR(m.floats[4], q.y(), 1e-6) << bone;
    EXPECT_NEAR(m.floats[5], q.z(), 1e-6) << bone;
    EXPECT_NEAR(m.floats[6], q.w(), 1e-6) << bone;
  };
  EXPECT_EQ(received[4].path, "/VMC/Ext/Blend/Apply");
  expect_bone(received[5], "LeftEye", 12.5, 30.0);   // down 0.5 x 25°
  expect_bone(received[6], "RightEye", -5.0, 30.0);  // up 0.2 x 25°
}

// delay: each frame goes out `delay` after its capture (the packet's entry time), in order, also the ones still held
// when the inputs end; a frame that comes later than that goes out as soon as the frames before it and is counted.
TEST(VmcSender, DelaySendsEachFrameAFixedTimeAfterItsCapture) {
  Receiver rx;
  ASSERT_NE(rx.st, nullptr);
  auto h = open_delayed_sender(rx, 0.3);
  ASSERT_TRUE(h);
  const int frames = 12;
  std::vector<std::int64_t> captured;
  for (int i = 0; i < frames; ++i) {
    // Frame 7 was captured 1 s ago (as when a graph waited too long for it): late.
    captured.push_back(monotonic_now_ns() - (i == 7 ? 1'000'000'000 : 0));
    push_pose(*h, i, captured.back());
    ASSERT_TRUE(h->run().is_ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(33));
  }
  ASSERT_TRUE(h->finish().is_ok());  // the inputs end: the last frames still wait for their time
  ASSERT_TRUE(h->close().is_ok());
  const std::string said = ::testing::internal::GetCapturedStderr();
  ASSERT_EQ(rx.wait_for(frames), static_cast<std::size_t>(frames));
  std::lock_guard<std::mutex> lock(mu);
  for (int i = 0; i < frames; ++i) {
    const Received& m = received[static_cast<std::size_t>(i)];
    EXPECT_EQ(m.path, "/VMC/Ext/Bone/Pos");
    ASSERT_EQ(m.floats.size(), 7u);
    // In order: the pitch of frame i is i degrees (its quaternion's x = sin(i/2 degrees)).
    EXPECT_NEAR(m.floats[3], std::sin(i * std::numbers::pi / 360), 1e-6) << "frame " << i;
    const double after = (m.at_ns - captured[static_cast<std::size_t>(i)]) * 1e-9;
    if (i == 7) {  // late: it goes out right after frame 6 (in order, never before an earlier frame)
      EXPECT_GE(m.at_ns, received[6].at_ns);
      EXPECT_LT((m.at_ns - received[6].at_ns) * 1e-9, 0.15);  // not held for a delay of its own; as generous as below
    } else {
      EXPECT_GE(after, 0.3) << "frame " << i << " went out before its time";
      EXPECT_LT(after, 0.3 + 0.15) << "frame " << i;  // generous for a loaded machine
    }
  }
  EXPECT_NE(said.find("the frame at t = 0.233 s arrived 0.7"), std::string::npos) << said;
  EXPECT_NE(said.find("12 frames sent 0.300 s after capture; 1 arrived later than that"), std::string::npos) << said;
}

// Closed without the inputs ending (a stop, Ctrl-C): the frames still held go out at once, none is lost.
TEST(VmcSender, DelayedFramesStillHeldAreSentAtClose) {
  Receiver rx;
  ASSERT_NE(rx.st, nullptr);
  auto h = open_delayed_sender(rx, 5);
  ASSERT_TRUE(h);
  for (int i = 0; i < 4; ++i) {
    push_pose(*h, i, monotonic_now_ns());
    ASSERT_TRUE(h->run().is_ok());
  }
  const std::int64_t closing = monotonic_now_ns();
  ASSERT_TRUE(h->close().is_ok());
  ::testing::internal::GetCapturedStderr();
  ASSERT_EQ(rx.wait_for(4), 4u);
  std::lock_guard<std::mutex> lock(mu);
  for (int i = 0; i < 4; ++i) {
    EXPECT_LT((received[static_cast<std::size_t>(i)].at_ns - closing) * 1e-9, 0.5) << "frame " << i;
    EXPECT_NEAR(received[static_cast<std::size_t>(i)].floats.at(3), std::sin(i * std::numbers::pi / 360), 1e-6);
  }
}

// In a replay (as fast as it can) there is no capture clock to delay against: said, and sent at once.
TEST(VmcSender, DelayIsIgnoredInAReplay) {
  auto h = testing::NodeHarness::create("vmc_sender", "port = 9\ndelay = 2", RunMode::kReplay, {"channels"});
  ASSERT_TRUE(h);
  ::testing::internal::CaptureStderr();
  ASSERT_TRUE((*h)->open().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  const std::string said = ::testing::internal::GetCapturedStderr();
  EXPECT_NE(said.find("delay = 2 s ignored in a replay"), std::string::npos) << said;
}

TEST(CsvWriter, HeaderRowsAndEmptyFieldsForMissingValues) {
  const auto path = std::filesystem::temp_directory_path() / ("moodflow_csv_" + std::to_string(::getpid()) + ".csv");
  auto h = testing::NodeHarness::create("csv_writer", "path = \"" + path.string() + "\"", RunMode::kReplay, {"expression", "channels", "head"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  for (int i = 0; i < 50; ++i) {
    FaceObservation o;
    o.success = i % 10 != 3;  // some frames without a face
    o.frame_index = i;
    o.confidence = 0.9f;
    for (int k = 0; k < 2 * kLandmarks; ++k) o.landmarks[static_cast<std::size_t>(k)] = static_cast<float>(k + i);
    o.pose = HeadPose{true, 1, 2, 3, 4, 5, 6};
    if (i == 1) o.pupils = {10.5f, 20.25f, kNoPupil, kNoPupil};  // the right eye closed
    (*h)->push("face", Packet::make<FaceObservation>(i * 40000, std::move(o)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  std::ifstream in(path);
  std::string header, line;
  std::getline(in, header);
  EXPECT_EQ(header.rfind("frame,timestamp,confidence,success,pose_Tx", 0), 0u) << header;
  const auto cols = std::count(header.begin(), header.end(), ',') + 1;
  EXPECT_EQ(cols, 4 + 6 + 136 + 4);  // ... the landmarks, then the pupils (left x, y, right x, y)
  EXPECT_NE(header.find(",y_67,pupil_left_x,pupil_left_y,pupil_right_x,pupil_right_y"), std::string::npos) << header;
  int rows = 0;
  while (std::getline(in, line)) {
    EXPECT_EQ(std::count(line.begin(), line.end(), ',') + 1, cols);
    if (rows % 10 == 3) { EXPECT_NE(line.find(",0,,"), std::string::npos) << line; }  // success 0, then empty fields
    if (rows == 1) { EXPECT_NE(line.find(",10.5000,20.2500,,"), std::string::npos) << line; }  // a closed eye: empty
    ++rows;
  }
  EXPECT_EQ(rows, 50);
  std::filesystem::remove(path);
}

TEST(FileSinks, MakeTheFoldersTheirFileGoesIn) {
  // `--arg out=DIR` with a DIR that does not exist yet: every file sink makes it at open, and says so when it cannot.
  const auto root = std::filesystem::temp_directory_path() / ("moodflow_sinkdirs_" + std::to_string(::getpid()));
  const struct {
    const char* type;
    const char* file;
    std::vector<std::string> unconnected;
  } sinks[] = {{"csv_writer", "a/b/take.csv", {"expression", "channels", "head"}},
               {"jsonl_writer", "c/take.jsonl", {"expression", "channels", "head"}},
               {"bvh_export", "d/e/head.bvh", {}},
               {"gltf_export", "f/anim.glb", {"pose"}},
               {"video_writer", "g/h/preview.mkv", {"audio"}}};
  for (const auto& k : sinks) {
    const auto path = root / k.file;
    auto h = testing::NodeHarness::create(k.type, "path = \"" + path.string() + "\"", RunMode::kReplay, k.unconnected);
    ASSERT_TRUE(h) << k.type << ": " << h.status().message();
    ASSERT_TRUE((*h)->open().is_ok()) << k.type;
    EXPECT_TRUE(std::filesystem::is_directory(path.parent_path())) << k.type;
    (void)(*h)->close();
  }
  // A folder that cannot be made (its parent is a file): the error names the file and the folder.
  std::ofstream(root / "plain") << "x";
  auto h = testing::NodeHarness::create("csv_writer", "path = \"" + (root / "plain/sub/take.csv").string() + "\"", RunMode::kReplay,
                                        {"expression", "channels", "head"});
  ASSERT_TRUE(h);
  const Status s = (*h)->open();
  ASSERT_FALSE(s.is_ok());
  EXPECT_NE(s.message().find("cannot create its folder " + (root / "plain/sub").string()), std::string::npos) << s.message();
  std::filesystem::remove_all(root);
}

// The preview's window without a display to show it on is a clear error at open, naming why, not the abort Qt makes of
// a failed connection (exit 134, every output lost): DISPLAY unset, and DISPLAY naming a local display with no X
// server behind it.
TEST(Preview, AWindowWithNoDisplayIsAClearErrorAtOpen) {
  auto env = [](const char* k) { const char* v = std::getenv(k); return v != nullptr ? std::optional<std::string>(v) : std::nullopt; };
  const auto display = env("DISPLAY"), wayland = env("WAYLAND_DISPLAY");
  unsetenv("WAYLAND_DISPLAY");
  int free_display = 977;
  while (std::filesystem::exists("/tmp/.X11-unix/X" + std::to_string(free_display))) ++free_display;
  const std::string dead = ":" + std::to_string(free_display);
  auto open_with = [](const char* d) {
    if (d != nullptr) {
      setenv("DISPLAY", d, 1);
    } else {
      unsetenv("DISPLAY");
    }
    auto h = testing::NodeHarness::create("preview", "window = true", RunMode::kLive, {"frames", "face", "expression", "pose"});
    EXPECT_TRUE(h) << h.status().message();
    return h ? (*h)->open() : Status::ok();
  };
  const Status unset = open_with(nullptr);
  const Status nobody = open_with(dead.c_str());
  if (display) setenv("DISPLAY", display->c_str(), 1); else unsetenv("DISPLAY");
  if (wayland) setenv("WAYLAND_DISPLAY", wayland->c_str(), 1);
  EXPECT_FALSE(unset.is_ok());
  EXPECT_NE(unset.message().find("DISPLAY is not set"), std::string::npos) << unset.message();
  EXPECT_FALSE(nobody.is_ok());
  EXPECT_NE(nobody.message().find("no X server answers on DISPLAY=" + dead), std::string::npos) << nobody.message();
}

}  // namespace
}  // namespace moodflow
