// File exports, each read back by an independent reader: gltf_export through tinygltf's loader (keyframe times,
// the weights of named targets, the head rotation against Eigen's composition of the same angles, a user's
// character with aliased target names and a rest rotation), bvh_export through the head-motion BVH reader that
// `moodflow headmotion build` uses (and which is tested against the same motion as CSV), jsonl_writer through
// nlohmann::json, video_writer through ffprobe and ffmpeg (codec, frame count, gap filling; the sound muxed in, in sync
// with the frames to a frame, found by decoding both), preview by the pixels it draws.
#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numbers>
#include <sstream>

#include <fmt/format.h>

#include "headmotion/model/sources.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/rig.hpp"
#include "output/model/gltf_animation.hpp"

namespace moodflow {
namespace {

namespace fs = std::filesystem;

// MOODFLOW_EXPORT_DIR keeps the files (tests/output/gltf_validate.sh runs the Khronos validator on them).
const char* keep_dir() { return std::getenv("MOODFLOW_EXPORT_DIR"); }
fs::path temp(const std::string& name) {
  return keep_dir() != nullptr ? fs::path(keep_dir()) / name : fs::temp_directory_path() / fmt::format("moodflow_export_{}_{}", ::getpid(), name);
}
void remove_unless_kept(const fs::path& p) {
  if (keep_dir() == nullptr) fs::remove(p);
}

std::string run(const std::string& cmd) {
  std::string out;
  if (FILE* p = ::popen(cmd.c_str(), "r")) {
    char buf[512];
    while (std::fgets(buf, sizeof buf, p) != nullptr) out += buf;
    ::pclose(p);
  }
  return out;
}

// The test's own expectation of a pose's rotation: Eigen's AngleAxis, R = Ry(−yaw)·Rx(pitch)·Rz(−roll).
Eigen::Quaterniond expected_rotation(double pitch, double yaw, double roll) {
  const double d = std::numbers::pi / 180;
  return Eigen::AngleAxisd(-yaw * d, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(pitch * d, Eigen::Vector3d::UnitX()) *
         Eigen::AngleAxisd(-roll * d, Eigen::Vector3d::UnitZ());
}

std::vector<float> read_floats(const tinygltf::Model& m, int accessor) {
  const auto& a = m.accessors[static_cast<std::size_t>(accessor)];
  const auto& v = m.bufferViews[static_cast<std::size_t>(a.bufferView)];
  const auto& b = m.buffers[static_cast<std::size_t>(v.buffer)];
  const int comps = a.type == TINYGLTF_TYPE_VEC4 ? 4 : a.type == TINYGLTF_TYPE_VEC3 ? 3 : 1;
  std::vector<float> out(a.count * static_cast<std::size_t>(comps));
  std::memcpy(out.data(), b.data.data() + v.byteOffset + a.byteOffset, out.size() * sizeof(float));
  return out;
}

tinygltf::Model load(const fs::path& p) {
  tinygltf::TinyGLTF g;
  tinygltf::Model m;
  std::string err, warn;
  const bool ok = p.extension() == ".glb" ? g.LoadBinaryFromFile(&m, &err, &warn, p.string()) : g.LoadASCIIFromFile(&m, &err, &warn, p.string());
  EXPECT_TRUE(ok) << err;
  return m;
}

// A track of `frames` with channel values that are a known function of (frame, channel), and a pose per frame.
output::AnimationTrack make_track(const std::vector<std::string>& names, int frames) {
  output::AnimationTrack t;
  t.channels = names;
  for (int f = 0; f < frames; ++f) {
    t.times.push_back(static_cast<float>(f) / 30.0f);
    for (std::size_t c = 0; c < names.size(); ++c) t.weights.push_back(0.5f + 0.5f * std::sin(0.1f * static_cast<float>(f) + static_cast<float>(c)));
  }
  return t;
}

TEST(GltfExport, ReferenceHeadWeightsTimesAndRotationReadBack) {
  const auto path = temp("ref.glb");
  auto h = testing::NodeHarness::create("gltf_export", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const auto names = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"jawOpen", "mouthSmile_L", "eyeBlinkRight", "notAChannel"});
  const int n = 40;
  for (int f = 0; f < n; ++f) {
    RigFrame r;
    r.valid = true;
    r.names = names;
    r.values = {0.02f * f, 1.0f - 0.02f * f, f % 2 == 0 ? 1.0f : 0.0f, 0.3f};
    if (f == 7) r.values[0] = std::nanf("");  // never reaches the file
    (*h)->push("channels", Packet::make<RigFrame>(f * 40000 + 1000000, std::move(r)));
    HeadPose p{true, 10.0 * std::sin(0.2 * f), 20.0 * std::cos(0.1 * f), 5.0, 0, 0, 0};
    (*h)->push("pose", Packet::make<HeadPose>(f * 40000 + 1000000, p));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  const auto m = load(path);
  ASSERT_EQ(m.animations.size(), 1u);
  const auto& anim = m.animations[0];
  ASSERT_EQ(m.meshes.size(), 1u);
  std::vector<std::string> targets;
  const auto& tn = m.meshes[0].extras.Get("targetNames");
  for (std::size_t i = 0; i < tn.ArrayLen(); ++i) targets.push_back(tn.Get(static_cast<int>(i)).Get<std::string>());
  EXPECT_EQ(targets, output::reference_head_targets());
  EXPECT_EQ(targets.size(), 52u);
  EXPECT_EQ(m.meshes[0].primitives[0].targets.size(), 52u);
  auto at = [&](const std::string& name) { return static_cast<std::size_t>(std::find(targets.begin(), targets.end(), name) - targets.begin()); };
  bool saw_weights = false, saw_rotation = false;
  for (const auto& ch : anim.channels) {
    const auto& s = anim.samplers[static_cast<std::size_t>(ch.sampler)];
    const auto times = read_floats(m, s.input);
    ASSERT_EQ(times.size(), static_cast<std::size_t>(n));
    for (int f = 0; f < n; ++f) EXPECT_NEAR(times[static_cast<std::size_t>(f)], f * 0.04, 1e-6);
    const auto out = read_floats(m, s.output);
    if (ch.target_path == "weights") {
      saw_weights = true;
      ASSERT_EQ(out.size(), static_cast<std::size_t>(n) * 52);
      for (int f = 0; f < n; ++f) {
        const float* w = out.data() + static_cast<std::size_t>(f) * 52;
        EXPECT_FLOAT_EQ(w[at("jawOpen")], f == 7 ? 0.0f : 0.02f * f);
        EXPECT_FLOAT_EQ(w[at("mouthSmileLeft")], 1.0f - 0.02f * f);  // "mouthSmile_L" resolved
        EXPECT_FLOAT_EQ(w[at("eyeBlinkRight")], f % 2 == 0 ? 1.0f : 0.0f);
        EXPECT_FLOAT_EQ(w[at("browInnerUp")], 0.0f);
      }
    } else if (ch.target_path == "rotation") {
      saw_rotation = true;
      EXPECT_EQ(m.nodes[static_cast<std::size_t>(ch.target_node)].name, "Head");
      for (int f = 0; f < n; ++f) {
        const auto q = expected_rotation(10.0 * std::sin(0.2 * f), 20.0 * std::cos(0.1 * f), 5.0);
        const float* g = out.data() + 4 * static_cast<std::size_t>(f);
        const Eigen::Quaterniond got(g[3], g[0], g[1], g[2]);
        EXPECT_LT(got.angularDistance(q), 1e-5) << f;
      }
    }
  }
  EXPECT_TRUE(saw_weights);
  EXPECT_TRUE(saw_rotation);
  remove_unless_kept(path);
}

// A user's character: a glTF with two meshes, target names in another spelling, a head node with a rest rotation.
TEST(GltfExport, UserCharacterTargetsByAliasAndRestRotation) {
  tinygltf::Model m;
  m.asset.version = "2.0";
  m.buffers.resize(1);
  std::vector<float> tri = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  auto view = [&](const std::vector<float>& v) {
    tinygltf::BufferView bv;
    bv.buffer = 0;
    bv.byteOffset = m.buffers[0].data.size();
    bv.byteLength = v.size() * 4;
    const auto* p = reinterpret_cast<const unsigned char*>(v.data());
    m.buffers[0].data.insert(m.buffers[0].data.end(), p, p + v.size() * 4);
    m.bufferViews.push_back(bv);
    tinygltf::Accessor a;
    a.bufferView = static_cast<int>(m.bufferViews.size()) - 1;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.type = TINYGLTF_TYPE_VEC3;
    a.count = 3;
    a.minValues = {0, 0, 0};
    a.maxValues = {1, 1, 0};
    m.accessors.push_back(a);
    return static_cast<int>(m.accessors.size()) - 1;
  };
  for (const std::vector<std::string>& names : {std::vector<std::string>{"EyeBlink_L", "jaw_open", "Custom"}, std::vector<std::string>{"tongueOut"}}) {
    tinygltf::Primitive pr;
    pr.mode = TINYGLTF_MODE_TRIANGLES;
    pr.attributes["POSITION"] = view(tri);
    for (std::size_t i = 0; i < names.size(); ++i) pr.targets.push_back({{"POSITION", view(tri)}});
    tinygltf::Mesh mesh;
    mesh.primitives.push_back(pr);
    std::vector<tinygltf::Value> v;
    for (const auto& s : names) v.emplace_back(s);
    tinygltf::Value::Object ex;
    ex["targetNames"] = tinygltf::Value(v);
    mesh.extras = tinygltf::Value(ex);
    m.meshes.push_back(mesh);
  }
  tinygltf::Node root, head, face, tongue;
  root.name = "Hips";
  root.children = {1};
  head.name = "J_Bip_C_Head";
  const double r = std::sqrt(0.5);
  head.rotation = {0, r, 0, r};  // a quarter turn about y at rest
  head.children = {2, 3};
  face.name = "Face";
  face.mesh = 0;
  tongue.name = "Tongue";
  tongue.mesh = 1;
  m.nodes = {root, head, face, tongue};
  m.scenes.resize(1);
  m.scenes[0].nodes = {0};
  m.defaultScene = 0;
  const auto rig = temp("rig.gltf");
  tinygltf::TinyGLTF g;
  ASSERT_TRUE(g.WriteGltfSceneToFile(&m, rig.string(), true, true, true, false));
  auto track = make_track({"eyeBlinkLeft", "jawOpen", "tongueOut", "mouthClose"}, 12);
  for (int f = 0; f < 12; ++f) track.rotations.push_back(output::head_rotation(0, 30, 0));
  const auto out = temp("user.glb");
  auto s = output::write_gltf_animation(track, rig.string(), out.string());
  ASSERT_TRUE(s) << s.status().message();
  EXPECT_EQ(s->morph_targets, 4);
  EXPECT_EQ(s->matched, 3);
  EXPECT_EQ(s->head_node, "J_Bip_C_Head");
  EXPECT_EQ(s->unmatched_channels, std::vector<std::string>{"mouthClose"});
  const auto back = load(out);
  ASSERT_EQ(back.nodes.size(), 4u);  // the character is kept as it was
  EXPECT_EQ(back.nodes[2].name, "Face");
  const auto& anim = back.animations.at(0);
  int weights = 0;
  for (const auto& ch : anim.channels) {
    const auto o = read_floats(back, anim.samplers[static_cast<std::size_t>(ch.sampler)].output);
    if (ch.target_path == "weights" && ch.target_node == 2) {
      ++weights;
      ASSERT_EQ(o.size(), 36u);
      for (int f = 0; f < 12; ++f) {
        EXPECT_FLOAT_EQ(o[static_cast<std::size_t>(3 * f)], track.weights[static_cast<std::size_t>(4 * f)]);
        EXPECT_FLOAT_EQ(o[static_cast<std::size_t>(3 * f + 1)], track.weights[static_cast<std::size_t>(4 * f + 1)]);
        EXPECT_FLOAT_EQ(o[static_cast<std::size_t>(3 * f + 2)], 0.0f);  // "Custom": no channel
      }
    } else if (ch.target_path == "weights" && ch.target_node == 3) {
      ++weights;
      for (int f = 0; f < 12; ++f) EXPECT_FLOAT_EQ(o[static_cast<std::size_t>(f)], track.weights[static_cast<std::size_t>(4 * f + 2)]);
    } else if (ch.target_path == "rotation") {
      EXPECT_EQ(ch.target_node, 1);
      const Eigen::Quaterniond want = Eigen::Quaterniond(r, 0, r, 0) * expected_rotation(0, 30, 0);
      EXPECT_LT(Eigen::Quaterniond(o[3], o[0], o[1], o[2]).angularDistance(want), 1e-5);
    }
  }
  EXPECT_EQ(weights, 2);
  EXPECT_FALSE(output::write_gltf_animation(track, temp("missing.glb").string(), out.string()));
  fs::remove(rig);
  remove_unless_kept(out);
}

TEST(BvhExport, ReadsBackThroughTheDatabaseReaderWithGapsFilled) {
  const auto path = temp("head.bvh");
  auto h = testing::NodeHarness::create("bvh_export", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const int n = 75;
  std::vector<HeadPose> want;
  for (int f = 0; f < n; ++f) {
    HeadPose p{true, 8 * std::sin(0.1 * f), 15 * std::cos(0.05 * f), 3 * std::sin(0.3 * f), 1.0 * f, -2.0, 600.0};
    if (f == 0 || f == 40 || f == 41) p.valid = false;  // a leading gap repeats the first pose, a later one the last
    if (f == 50) p.yaw_deg = std::nan("");              // not finite: treated as missing
    (*h)->push("pose", Packet::make<HeadPose>(f * 33333, p));
    ASSERT_TRUE((*h)->run().is_ok());
    const bool ok = p.valid && std::isfinite(p.yaw_deg);
    want.push_back(ok ? p : want.empty() ? HeadPose{} : want.back());
  }
  want[0] = want[1];
  // Mid-run the file is already a valid BVH whose header counts the flushed frames: 2 when the header went out (the
  // second pose gives the interval), then every 30: 62 of 75 (rows the stdio buffer wrote beyond them are whole too).
  std::vector<double> times;
  std::vector<Eigen::Matrix<double, 1, 6>> poses;
  ASSERT_TRUE(headmotion::read_pose_bvh(path.string(), times, poses).is_ok());
  EXPECT_GE(poses.size(), 62u);
  {
    std::ifstream in(path);
    std::string l;
    while (std::getline(in, l) && l.rfind("Frames:", 0) != 0) {
    }
    EXPECT_EQ(std::stoi(l.substr(7)), 62) << l;
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  times.clear(), poses.clear();
  const Status st = headmotion::read_pose_bvh(path.string(), times, poses);
  ASSERT_TRUE(st.is_ok()) << st.message();
  ASSERT_EQ(poses.size(), static_cast<std::size_t>(n));
  for (int f = 0; f < n; ++f) {
    const auto& w = want[static_cast<std::size_t>(f)];
    const auto& g = poses[static_cast<std::size_t>(f)];
    EXPECT_NEAR(times[static_cast<std::size_t>(f)], f * 0.033333, 1e-4);
    EXPECT_NEAR(g(0), w.pitch_deg, 1e-3) << f;
    EXPECT_NEAR(g(1), w.yaw_deg, 1e-3) << f;
    EXPECT_NEAR(g(2), w.roll_deg, 1e-3) << f;
    EXPECT_NEAR(g(3), w.tx, 1e-3) << f;
    EXPECT_NEAR(g(5), w.tz, 1e-3) << f;
  }
  fs::remove(path);
}

// Two first poses 1 µs apart (a repeated time stamp) are no frame rate: 30 fps, said on stderr, not 10^6.
TEST(BvhExport, ARepeatedFirstTimestampIsNoFrameRate) {
  const auto path = temp("rep.bvh");
  auto h = testing::NodeHarness::create("bvh_export", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const Timestamp ts[] = {0, 1, 33'334, 66'667};
  for (int i = 0; i < 4; ++i) {
    (*h)->push("pose", Packet::make<HeadPose>(ts[i], HeadPose{true, 1.0 * i, 0, 0, 0, 0, 0}));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->close().is_ok());
  std::ifstream in(path);
  std::string text((std::istreambuf_iterator<char>(in)), {});
  EXPECT_NE(text.find("Frame Time: 0.033333"), std::string::npos) << text;
  EXPECT_NE(text.find("Frames: 4"), std::string::npos) << text;
  remove_unless_kept(path);
}

TEST(JsonlWriter, OneObjectPerFrameNullsForMissing) {
  const auto path = temp("rows.jsonl");
  auto h = testing::NodeHarness::create("jsonl_writer", fmt::format("path = \"{}\"", path.string()), RunMode::kReplay, {"head"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const auto names = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"neutral", "happy"});
  const auto ch = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"jawOpen"});
  for (int i = 0; i < 20; ++i) {
    FaceObservation o;
    o.success = i != 5;
    o.frame_index = i;
    o.confidence = 0.8f;
    for (int k = 0; k < 2 * kLandmarks; ++k) o.landmarks[static_cast<std::size_t>(k)] = static_cast<float>(k);
    o.landmarks[3] = i == 9 ? std::nanf("") : 3.0f;
    o.pose = HeadPose{true, 1, 2, 3, 4, 5, 6};
    (*h)->push("face", Packet::make<FaceObservation>(i * 40000, std::move(o)));
    ExpressionEstimate e;
    e.valid = true;
    e.names = names;
    e.alpha = {0.25f, 0.75f};
    e.label = 1;
    e.e = {0.1f, 0.2f};
    (*h)->push("expression", Packet::make<ExpressionEstimate>(i * 40000, std::move(e)));
    RigFrame r;
    r.valid = true;
    r.names = ch;
    r.values = {0.01f * i};
    (*h)->push("channels", Packet::make<RigFrame>(i * 40000, std::move(r)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  std::ifstream in(path);
  std::string line;
  int rows = 0;
  while (std::getline(in, line)) {
    const auto j = nlohmann::json::parse(line);  // throws (fails the test) on a malformed line
    EXPECT_EQ(j["frame"], rows);
    EXPECT_NEAR(j["timestamp"].get<double>(), rows * 0.04, 1e-9);
    EXPECT_EQ(j["landmarks"].size(), 68u);
    if (rows == 5) { EXPECT_TRUE(j["landmarks"][0][0].is_null()); }
    if (rows == 9) { EXPECT_TRUE(j["landmarks"][1][1].is_null()); }
    if (rows != 5 && rows != 9) { EXPECT_EQ(j["landmarks"][1][1], 3.0); }
    EXPECT_EQ(j["expression"]["label"], "happy");
    EXPECT_NEAR(j["expression"]["alpha"]["happy"].get<double>(), 0.75, 1e-6);
    EXPECT_NEAR(j["channels"]["jawOpen"].get<double>(), 0.01 * rows, 1e-6);
    EXPECT_FALSE(j.contains("head"));
    ++rows;
  }
  EXPECT_EQ(rows, 20);
  fs::remove(path);
}

VideoFrame solid(int w, int h, std::uint8_t v, std::int64_t index) {
  VideoFrame f;
  f.width = w, f.height = h, f.stride = 3 * w, f.index = index;
  f.pixels.assign(static_cast<std::size_t>(f.stride * h), v);
  return f;
}

TEST(VideoWriter, H264Mp4WithEveryFrameAndGapsFilled) {
  if (run("command -v ffprobe").empty()) GTEST_SKIP() << "ffprobe not installed";
  const auto path = temp("v.mp4");
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()), RunMode::kReplay, {"audio"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  // 30 frames 40 ms apart, with frames 10..14 missing (a 200 ms gap): 35 frames in the file, at 25 fps.
  for (int i = 0; i < 35; ++i) {
    if (i >= 10 && i < 15) continue;
    (*h)->push("frames", Packet::make<VideoFrame>(i * 40000, solid(160, 120, static_cast<std::uint8_t>(5 * i), i)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  // A frame of another size: an error naming the node and the time.
  (*h)->push("frames", Packet::make<VideoFrame>(35 * 40000, solid(320, 240, 0, 35)));
  const Status bad = (*h)->run();
  EXPECT_FALSE(bad.is_ok());
  EXPECT_NE(bad.message().find("1.400 s"), std::string::npos) << bad.message();
  EXPECT_NE(bad.message().find("320x240"), std::string::npos) << bad.message();
  ASSERT_TRUE((*h)->close().is_ok());
  const auto probe = run(fmt::format("ffprobe -v error -count_frames -select_streams v -show_entries stream=codec_name,width,height,r_frame_rate,nb_read_frames -of csv=p=0 '{}'", path.string()));
  EXPECT_EQ(probe, "h264,160,120,25/1,35\n");  // the rate from the stream: 40 ms frames
  fs::remove(path);
}


// Pixels of (b, g, r) within ±12 in the rectangle.
int count(const VideoFrame& f, int x0, int x1, int b, int g, int r) {
  int n = 0;
  for (int y = 0; y < f.height; ++y)
    for (int x = x0; x < x1; ++x) {
      const std::uint8_t* p = f.pixels.data() + static_cast<std::size_t>(y) * f.stride + 3 * x;
      if (std::abs(p[0] - b) < 12 && std::abs(p[1] - g) < 12 && std::abs(p[2] - r) < 12) ++n;
    }
  return n;
}

TEST(Preview, TheFaceFollowsTheChannels) {
  auto frame_for = [](std::vector<std::pair<std::string, float>> set) {
    auto h = testing::NodeHarness::create("preview", "height = 240", RunMode::kReplay, {"frames", "face", "expression", "pose"});
    EXPECT_TRUE(h) << h.status().message();
    EXPECT_TRUE((*h)->open().is_ok());
    RigFrame r;
    r.valid = true;
    std::vector<std::string> names;
    for (const auto& [n, v] : set) names.push_back(n), r.values.push_back(v);
    r.names = std::make_shared<const std::vector<std::string>>(names);
    (*h)->push("channels", Packet::make<RigFrame>(0, std::move(r)));
    EXPECT_TRUE((*h)->run().is_ok());
    auto& out = (*h)->output("preview");
    EXPECT_EQ(out.size(), 1u);
    return out.at(0).get<VideoFrame>();
  };
  const VideoFrame rest = frame_for({{"jawOpen", 0}});
  const VideoFrame open = frame_for({{"jawOpen", 1}});
  EXPECT_EQ(rest.height, 240);
  EXPECT_EQ(rest.width % 2, 0);
  // The face canvas is the first 240 columns (no input frame): the open mouth shows more of its dark inside.
  const int inside_rest = count(rest, 0, 240, 40, 30, 90), inside_open = count(open, 0, 240, 40, 30, 90);
  EXPECT_GT(inside_open, 4 * std::max(inside_rest, 10)) << inside_rest << " " << inside_open;
  // A left blink closes the eye drawn on the image's right (the character faces the viewer), not the other one.
  const VideoFrame blink = frame_for({{"eyeBlink_L", 1}});
  const int white_l_rest = count(rest, 120, 240, 245, 245, 245), white_r_rest = count(rest, 0, 120, 245, 245, 245);
  const int white_l = count(blink, 120, 240, 245, 245, 245), white_r = count(blink, 0, 120, 245, 245, 245);
  EXPECT_GT(white_l_rest, 50);
  EXPECT_LT(white_l, white_l_rest / 5);
  EXPECT_NEAR(white_r, white_r_rest, white_r_rest / 10 + 2);
}

// Bad input that reached an output: a VRM whose head bone names no node (was a crash), and frames closer together
// than a float keyframe time can tell apart (a file's repeated time stamp after ~16 s; was: no glTF at all).
TEST(GltfExport, AVrmHeadBoneNamingNoNodeAndFramesCloserThanFloatTime) {
  const auto ref = temp("vrm_src.gltf");
  ASSERT_TRUE(output::write_gltf_animation(make_track({"jawOpen"}, 5), "", ref.string()));
  tinygltf::Model m = load(ref);
  tinygltf::Value::Object bone{{"bone", tinygltf::Value(std::string("head"))}, {"node", tinygltf::Value(100000000)}};
  tinygltf::Value::Object humanoid{{"humanBones", tinygltf::Value(tinygltf::Value::Array{tinygltf::Value(bone)})}};
  m.extensions["VRM"] = tinygltf::Value(tinygltf::Value::Object{{"humanoid", tinygltf::Value(humanoid)}});
  m.extensionsUsed.push_back("VRM");
  m.animations.clear();
  const auto rig = temp("bad_head.gltf");
  tinygltf::TinyGLTF g;
  ASSERT_TRUE(g.WriteGltfSceneToFile(&m, rig.string(), true, true, true, false));
  // Not kept for the validator (a VRM 0.x extension name is outside glTF's naming rule: a warning there).
  const auto path = fs::temp_directory_path() / fmt::format("moodflow_vrm_out_{}.glb", ::getpid());
  auto h = testing::NodeHarness::create("gltf_export", fmt::format("path = \"{}\"\nrig = \"{}\"", path.string(), rig.string()), RunMode::kReplay);
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const auto names = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"jawOpen"});
  // A first frame at 0, then, 1000 s in (a float's step is 61 µs there), pairs 1 µs apart: a pair is one float
  // time, so a frame is left out (the file is written, its times increase).
  int sent = 0;
  {
    RigFrame r;
    r.valid = true;
    r.names = names;
    r.values = {0.0f};
    (*h)->push("channels", Packet::make<RigFrame>(0, std::move(r)));
    ASSERT_TRUE((*h)->run().is_ok());
    ++sent;
  }
  for (int f = 0; f < 10; ++f) {
    for (int k = 0; k < 2; ++k) {
      RigFrame r;
      r.valid = true;
      r.names = names;
      r.frame_index = sent++;
      r.values = {0.1f * static_cast<float>(f)};
      (*h)->push("channels", Packet::make<RigFrame>(1'000'000'000 + f * 33'333 + k, std::move(r)));
      ASSERT_TRUE((*h)->run().is_ok());
    }
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  const Status st = (*h)->close();
  ASSERT_TRUE(st.is_ok()) << st.message();
  const tinygltf::Model out = load(path);
  ASSERT_EQ(out.animations.size(), 1u);
  const auto times = read_floats(out, out.animations[0].samplers[0].input);
  EXPECT_GE(times.size(), 11u);
  EXPECT_LT(times.size(), 21u);
  for (std::size_t i = 1; i < times.size(); ++i) EXPECT_GT(times[i], times[i - 1]);
  fs::remove(path);
  remove_unless_kept(rig);
  remove_unless_kept(ref);
}

// The CSV's e columns come from the first valid estimate: a clip that starts without a face has them too.
TEST(CsvWriter, ExpressionColumnsFromTheFirstValidEstimate) {
  const auto path = temp("e.csv");
  auto h = testing::NodeHarness::create("csv_writer", fmt::format("path = \"{}\"", path.string()), RunMode::kReplay, {"channels", "head"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const auto names = std::make_shared<const std::vector<std::string>>(std::vector<std::string>{"neutral", "happy", "angry"});
  for (int i = 0; i < 10; ++i) {
    FaceObservation o;
    o.success = i >= 4;
    o.frame_index = i;
    (*h)->push("face", Packet::make<FaceObservation>(i * 40000, std::move(o)));
    ExpressionEstimate e;
    e.names = names;  // names from the start; e only once there is a face
    e.valid = i >= 4;
    if (e.valid) e.e = {0.1f, 0.2f, 0.3f}, e.alpha = {0.2f, 0.5f, 0.3f}, e.label = 1;
    (*h)->push("expression", Packet::make<ExpressionEstimate>(i * 40000, std::move(e)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  std::ifstream in(path);
  std::string header, row;
  std::getline(in, header);
  EXPECT_NE(header.find(",e_0,e_1,e_2"), std::string::npos) << header;
  int rows = 0;
  while (std::getline(in, row)) {
    EXPECT_EQ(std::count(row.begin(), row.end(), ','), std::count(header.begin(), header.end(), ',')) << "row " << rows;
    ++rows;
  }
  EXPECT_EQ(rows, 10);
  fs::remove(path);
}

// Write failures the encoder does not report: a path that cannot take a byte fails at open, naming it. And a first
// interval that is no frame rate (two frames 1 µs apart: a repeated time stamp) gives the file 30 fps, not 10^6.
TEST(VideoWriter, UnwritablePathAndARepeatedFirstTimestamp) {
  if (run("command -v ffprobe").empty()) GTEST_SKIP() << "ffprobe not installed";
  if (fs::exists("/dev/full")) {
    auto h = testing::NodeHarness::create("video_writer", "path = \"/dev/full\"\ncodec = \"mjpeg\"", RunMode::kReplay, {"audio"});
    ASSERT_TRUE(h) << h.status().message();
    const Status st = (*h)->open();
    EXPECT_FALSE(st.is_ok());
    EXPECT_NE(st.message().find("/dev/full"), std::string::npos) << st.message();
  }
  const auto path = temp("rep.avi");
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()), RunMode::kReplay, {"audio"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const Timestamp ts[] = {0, 1, 33'334, 66'667, 100'000};
  for (int i = 0; i < 5; ++i) {
    (*h)->push("frames", Packet::make<VideoFrame>(ts[i], solid(64, 48, static_cast<std::uint8_t>(40 * i), i)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  const Status st = (*h)->close();
  ASSERT_TRUE(st.is_ok()) << st.message();
  const auto probe = run(fmt::format("ffprobe -v error -count_frames -select_streams v -show_entries stream=r_frame_rate,nb_read_frames -of csv=p=0 '{}'", path.string()));
  EXPECT_EQ(probe.substr(0, probe.find(',')), "30/1") << probe;
  const int frames = std::atoi(probe.substr(probe.find(',') + 1).c_str());
  EXPECT_GE(frames, 3);
  EXPECT_LE(frames, 5);
  fs::remove(path);
}

// RGB frames are written as what they show (OpenCV's writer takes BGR: red and blue were swapped).
TEST(VideoWriter, RgbFramesKeepTheirColours) {
  if (run("command -v ffmpeg").empty()) GTEST_SKIP() << "ffmpeg not installed";
  const auto path = temp("red.avi");
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"\ntiming = \"frames\"", path.string()), RunMode::kReplay, {"audio"});
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  for (int i = 0; i < 3; ++i) {
    VideoFrame f = solid(64, 48, 0, i);
    f.format = PixelFormat::kRgb8;
    for (std::size_t p = 0; p < f.pixels.size(); p += 3) f.pixels[p] = 220;  // R
    (*h)->push("frames", Packet::make<VideoFrame>(i * 40000, std::move(f)));
    ASSERT_TRUE((*h)->run().is_ok());
  }
  ASSERT_TRUE((*h)->close().is_ok());
  const auto rgb = run(fmt::format("ffmpeg -v error -i '{}' -vframes 1 -f rawvideo -pix_fmt rgb24 - | head -c 3 | od -An -tu1", path.string()));
  std::istringstream is(rgb);
  int r = 0, g = 0, b = 0;
  is >> r >> g >> b;
  EXPECT_GT(r, 180) << rgb;
  EXPECT_LT(b, 40) << rgb;
  fs::remove(path);
}

// ---- video_writer with sound: the file read back by ffprobe and ffmpeg ----

// A take's sound: silence with bursts (20 ms of 1 kHz at 0.8, in channel 0 only) starting at the given times, in
// blocks of `block` frames stamped by sample count from `from` to `to` (µs), those starting in [gap_from, gap_to)
// left out.
struct Sound {
  int rate = 48000, channels = 1, block = 960;
  Timestamp from = 0, to = 0, gap_from = 0, gap_to = 0;
  std::vector<Timestamp> bursts;
};
constexpr Timestamp kBurstUs = 20000;

std::vector<Packet> sound_blocks(const Sound& s) {
  std::vector<Packet> out;
  for (std::int64_t first = 0;; first += s.block) {
    const Timestamp t = s.from + static_cast<Timestamp>(std::llround(static_cast<double>(first) * 1e6 / s.rate));
    if (t >= s.to) break;
    if (t >= s.gap_from && t < s.gap_to) continue;
    AudioBlock b;
    b.sample_rate = s.rate, b.channels = s.channels, b.first_sample = first;
    b.samples.assign(static_cast<std::size_t>(s.block * s.channels), 0.0f);
    for (int i = 0; i < s.block; ++i) {
      const double at = static_cast<double>(t) + i * 1e6 / s.rate;
      for (const Timestamp burst : s.bursts)
        if (at >= static_cast<double>(burst) && at < static_cast<double>(burst + kBurstUs))
          b.samples[static_cast<std::size_t>(i * s.channels)] = static_cast<float>(0.8 * std::sin(2 * std::numbers::pi * 1000 * (at - static_cast<double>(burst)) * 1e-6));
    }
    out.push_back(Packet::make<AudioBlock>(t, std::move(b)));
  }
  return out;
}

std::vector<char> read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// What an independent reader finds in a file with sound: ffprobe's streams, the video decoded to one mean grey
// level per frame, the audio decoded to float samples.
struct AvFile {
  std::string video_codec, audio_codec;
  int sample_rate = 0, channels = 0;
  double video_start = 0, audio_start = 0;
  double video_duration = 0, audio_duration = 0;  // ffprobe's, where the container has them (MP4); else 0
  std::vector<double> frame_means;
  std::vector<float> samples;  // interleaved
  double audio_seconds() const { return static_cast<double>(samples.size()) / channels / sample_rate; }
  // The time of the first sample of `channel` above 0.3 in magnitude (a burst's onset), or -1.
  double onset(int channel, double after = -1) const {
    for (std::size_t i = static_cast<std::size_t>(channel); i < samples.size(); i += static_cast<std::size_t>(channels)) {
      const double t = audio_start + static_cast<double>(i / static_cast<std::size_t>(channels)) / sample_rate;
      if (t > after && std::abs(samples[i]) > 0.3f) return t;
    }
    return -1;
  }
  // The largest magnitude of `channel` from `t0` to `t1` (seconds of the file).
  float peak(int channel, double t0, double t1) const {
    float m = 0;
    for (std::size_t i = static_cast<std::size_t>(channel); i < samples.size(); i += static_cast<std::size_t>(channels)) {
      const double t = audio_start + static_cast<double>(i / static_cast<std::size_t>(channels)) / sample_rate;
      if (t >= t0 && t < t1) m = std::max(m, std::abs(samples[i]));
    }
    return m;
  }
  int first_bright_frame() const {
    for (std::size_t i = 0; i < frame_means.size(); ++i)
      if (frame_means[i] > 128) return static_cast<int>(i);
    return -1;
  }
};

AvFile read_av(const fs::path& path) {
  AvFile f;
  const auto probe = nlohmann::json::parse(run(fmt::format("ffprobe -v error -show_streams -of json '{}'", path.string())), nullptr, false);
  if (probe.is_discarded() || !probe.contains("streams")) return f;
  auto seconds = [](const nlohmann::json& s, const char* key) { return s.contains(key) ? std::atof(s[key].get<std::string>().c_str()) : 0.0; };
  for (const auto& s : probe["streams"]) {
    if (s["codec_type"] == "video") {
      f.video_codec = s["codec_name"].get<std::string>();
      f.video_start = seconds(s, "start_time");
      f.video_duration = seconds(s, "duration");
    }
    if (s["codec_type"] == "audio") {
      f.audio_codec = s["codec_name"].get<std::string>();
      f.audio_start = seconds(s, "start_time");
      f.audio_duration = seconds(s, "duration");
      f.sample_rate = std::atoi(s["sample_rate"].get<std::string>().c_str());
      f.channels = s["channels"].get<int>();
    }
  }
  const fs::path raw = path.string() + ".raw";
  run(fmt::format("ffmpeg -v error -y -i '{}' -map 0:v:0 -fps_mode passthrough -vf scale=8:8 -pix_fmt gray -f rawvideo '{}'", path.string(), raw.string()));
  const std::vector<char> grey = read_bytes(raw);
  for (std::size_t i = 0; i + 64 <= grey.size(); i += 64) {
    double sum = 0;
    for (std::size_t k = 0; k < 64; ++k) sum += static_cast<unsigned char>(grey[i + k]);
    f.frame_means.push_back(sum / 64);
  }
  if (!f.audio_codec.empty()) {
    run(fmt::format("ffmpeg -v error -y -i '{}' -map 0:a:0 -f f32le '{}'", path.string(), raw.string()));
    const std::vector<char> pcm = read_bytes(raw);
    f.samples.resize(pcm.size() / sizeof(float));
    std::memcpy(f.samples.data(), pcm.data(), f.samples.size() * sizeof(float));
  }
  fs::remove(raw);
  return f;
}

// Frames of `w`x`h`, dark but for the `bright` one, at `t0 + i * period` for i in [from, to).
void push_frames(testing::NodeHarness& h, Timestamp t0, Timestamp period, int from, int to, int bright) {
  for (int i = from; i < to; ++i) h.push("frames", Packet::make<VideoFrame>(t0 + i * period, solid(64, 48, i == bright ? 250 : 16, i)));
}
void push_sound(testing::NodeHarness& h, const Sound& s) {
  for (Packet& p : sound_blocks(s)) h.push("audio", std::move(p));
}

// AAC in MP4. The sound starts 200 ms before the first frame (cut: its burst there must not play), has 200 ms
// missing (filled: without the silence everything after would play early) and a burst at the bright frame's time,
// and goes on 500 ms past the last frame (cut at the video's end). The burst must start within one frame of the
// bright frame; the two streams start together and end within a frame of each other.
TEST(VideoWriter, AacInMp4PlaysInSyncWithTheFrames) {
  if (run("command -v ffprobe").empty() || run("command -v ffmpeg").empty()) GTEST_SKIP() << "ffprobe/ffmpeg not installed";
  const auto path = temp("sound.mp4");
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const Timestamp t0 = 500'000, period = 33'333;  // 30 fps from 0.5 s: 60 frames, 2 s
  const Timestamp flash = t0 + 40 * period;
  push_frames(**h, t0, period, 0, 60, 40);
  push_sound(**h, {.rate = 48000, .channels = 1, .block = 960, .from = 300'000, .to = 3'000'000, .gap_from = 900'000, .gap_to = 1'100'000,
                   .bursts = {350'000, flash}});
  ASSERT_TRUE((*h)->finish().is_ok());
  const Status st = (*h)->close();
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_FALSE(fs::exists(path.string() + ".video.mp4"));

  const AvFile f = read_av(path);
  EXPECT_EQ(f.video_codec, "h264");
  EXPECT_EQ(f.audio_codec, "aac");
  EXPECT_EQ(f.sample_rate, 48000);
  EXPECT_EQ(f.channels, 1);
  ASSERT_EQ(f.frame_means.size(), 60u);
  ASSERT_EQ(f.first_bright_frame(), 40);
  const double frame = 1.0 / 30;
  EXPECT_NEAR(f.audio_start, f.video_start, frame);
  EXPECT_NEAR(f.video_duration, 60 * frame, frame);
  EXPECT_NEAR(f.audio_duration, f.video_duration, frame);
  EXPECT_NEAR(f.audio_seconds(), 60 * frame, frame);
  const double flash_s = f.video_start + 40 * frame;
  const double onset = f.onset(0);
  EXPECT_NEAR(onset, flash_s, frame) << "the burst plays at " << onset << " s, the bright frame shows at " << flash_s << " s";
  EXPECT_LT(f.peak(0, 0, flash_s - 0.05), 0.05f) << "sound before the burst: the part before the first frame was not cut";
  std::printf("[ skew     ] AAC/MP4: burst onset %.2f ms from the bright frame; start times video %.4f s, audio %.4f s; durations video %.4f s, "
              "audio %.4f s (%.4f s decoded)\n", 1e3 * (onset - flash_s), f.video_start, f.audio_start, f.video_duration, f.audio_duration, f.audio_seconds());
  remove_unless_kept(path);
}

// FLAC in Matroska, stereo at 16 kHz: the sound starts 400 ms after the first frame (padded) and stops 400 ms before
// the last (padded to the end). FLAC is lossless, so the burst is where it was put to the sample, in the left
// channel only, at its level.
TEST(VideoWriter, FlacInMkvStartingLateIsPaddedToTheSample) {
  if (run("command -v ffprobe").empty() || run("command -v ffmpeg").empty()) GTEST_SKIP() << "ffprobe/ffmpeg not installed";
  const auto path = temp("sound.mkv");
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const Timestamp period = 40'000;  // 25 fps: 50 frames, 2 s
  push_frames(**h, 0, period, 0, 50, 30);
  push_sound(**h, {.rate = 16000, .channels = 2, .block = 320, .from = 400'000, .to = 1'600'000, .bursts = {30 * period}});
  ASSERT_TRUE((*h)->finish().is_ok());
  const Status st = (*h)->close();
  ASSERT_TRUE(st.is_ok()) << st.message();

  const AvFile f = read_av(path);
  EXPECT_EQ(f.video_codec, "ffv1");
  EXPECT_EQ(f.audio_codec, "flac");
  EXPECT_EQ(f.sample_rate, 16000);
  ASSERT_EQ(f.channels, 2);
  ASSERT_EQ(f.frame_means.size(), 50u);
  ASSERT_EQ(f.first_bright_frame(), 30);
  EXPECT_NEAR(f.audio_start, f.video_start, 1e-3);
  EXPECT_EQ(f.samples.size(), 2u * 32000u);  // 2 s at 16 kHz, to the sample
  const double flash_s = f.video_start + 30 * 0.04;
  const double onset = f.onset(0);
  EXPECT_NEAR(onset, flash_s, 1.0 / 16000 + 1e-9) << onset;
  EXPECT_NEAR(f.peak(0, 0, 2), 0.8f, 1e-3f);
  EXPECT_LT(f.peak(1, 0, 2), 1e-4f);
  std::printf("[ skew     ] FLAC/MKV: burst onset %.3f ms from the bright frame (%zu samples for 32000)\n", 1e3 * (onset - flash_s),
              f.samples.size() / 2);
  remove_unless_kept(path);
}

// A jump in the frames' time longer than is filled (11 s): the video goes on from the next frame, and so must the
// sound. Its burst in the skipped time must not play; the one at the bright frame after the jump plays with it.
TEST(VideoWriter, AJumpInTheFramesTimeCutsTheSoundWithIt) {
  if (run("command -v ffprobe").empty() || run("command -v ffmpeg").empty()) GTEST_SKIP() << "ffprobe/ffmpeg not installed";
  const auto path = temp("jump.mkv");
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  const Timestamp period = 33'333;
  for (int i = 0; i < 30; ++i) (*h)->push("frames", Packet::make<VideoFrame>(i * period, solid(64, 48, 16, i)));
  const Timestamp after = 12'000'000, flash = after + 15 * period;
  push_frames(**h, after, period, 0, 30, 15);
  push_sound(**h, {.rate = 16000, .channels = 1, .block = 320, .from = 0, .to = 13'000'000, .bursts = {5'000'000, flash}});
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());

  const AvFile f = read_av(path);
  ASSERT_EQ(f.frame_means.size(), 60u);
  ASSERT_EQ(f.first_bright_frame(), 45);  // 1 s before the jump, 0.5 s after it
  const double frame = 1.0 / 30, flash_s = f.video_start + 45 * frame;
  EXPECT_NEAR(f.audio_seconds(), 2.0, frame);
  const double onset = f.onset(0);
  EXPECT_NEAR(onset, flash_s, frame) << onset;
  EXPECT_LT(f.peak(0, 0, flash_s - 0.05), 0.05f) << "the burst of the skipped time plays";
  std::printf("[ skew     ] after a jump: burst onset %.3f ms from the bright frame\n", 1e3 * (onset - flash_s));
  remove_unless_kept(path);
}

// A change of rate mid-stream is an error naming the node and the time; the file closed after it still holds
// every frame and the sound before the error (16-bit PCM in AVI), the sound as long as the video.
TEST(VideoWriter, ARateChangeIsAnErrorAndTheFileKeepsWhatCameBefore) {
  if (run("command -v ffprobe").empty() || run("command -v ffmpeg").empty()) GTEST_SKIP() << "ffprobe/ffmpeg not installed";
  const auto path = temp("rate.avi");
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  push_frames(**h, 0, 40'000, 0, 15, 3);  // 25 fps
  std::vector<Packet> blocks = sound_blocks({.rate = 48000, .channels = 1, .block = 960, .from = 0, .to = 600'000, .bursts = {120'000}});
  for (Packet& p : blocks) {
    if (p.timestamp() == 200'000) {
      AudioBlock b = p.get<AudioBlock>();
      b.sample_rate = 44100;
      p = Packet::make<AudioBlock>(p.timestamp(), std::move(b));
    }
    (*h)->push("audio", std::move(p));
  }
  const Status bad = (*h)->finish();
  EXPECT_FALSE(bad.is_ok());
  EXPECT_NE(bad.message().find("0.200 s"), std::string::npos) << bad.message();
  EXPECT_NE(bad.message().find("44100 Hz x1, the sound track is 48000 Hz x1"), std::string::npos) << bad.message();
  const Status st = (*h)->close();
  ASSERT_TRUE(st.is_ok()) << st.message();

  const AvFile f = read_av(path);
  EXPECT_EQ(f.video_codec, "mjpeg");
  EXPECT_EQ(f.audio_codec, "pcm_s16le");
  EXPECT_EQ(f.sample_rate, 48000);
  ASSERT_EQ(f.frame_means.size(), 5u);  // the frames before 0.2 s
  EXPECT_EQ(f.first_bright_frame(), 3);
  EXPECT_NEAR(f.audio_seconds(), 5 * 0.04, 0.04);
  EXPECT_NEAR(f.onset(0), f.video_start + 3 * 0.04, 0.04);
  remove_unless_kept(path);
}

// Other bad sound: a change of channels, and a NaN sample. Both are errors naming the node and the time.
TEST(VideoWriter, AChannelChangeOrANanInTheSoundIsAnErrorNamingTheTime) {
  const auto path = temp("bad.mkv");
  auto check = [&](int block, auto spoil, const std::string& want) {
    auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()));
    ASSERT_TRUE(h) << h.status().message();
    ASSERT_TRUE((*h)->open().is_ok());
    push_frames(**h, 0, 40'000, 0, 10, -1);
    std::vector<Packet> blocks = sound_blocks({.rate = 16000, .channels = 1, .block = 320, .from = 0, .to = 400'000});
    AudioBlock b = blocks[static_cast<std::size_t>(block)].get<AudioBlock>();
    spoil(b);
    blocks[static_cast<std::size_t>(block)] = Packet::make<AudioBlock>(blocks[static_cast<std::size_t>(block)].timestamp(), std::move(b));
    for (Packet& p : blocks) (*h)->push("audio", std::move(p));
    const Status bad = (*h)->finish();
    EXPECT_FALSE(bad.is_ok());
    EXPECT_NE(bad.message().find(want), std::string::npos) << bad.message();
    EXPECT_TRUE((*h)->close().is_ok());
  };
  check(5, [](AudioBlock& b) { b.channels = 2; }, "audio at 0.100 s is 16000 Hz x2, the sound track is 16000 Hz x1");
  check(3, [](AudioBlock& b) { b.samples[7] = std::nanf(""); }, "audio at 0.060 s: sample 7 of channel 0 is nan");
  fs::remove(path);
}

// Sound without a single frame: no file (and no video file left beside it).
TEST(VideoWriter, SoundWithoutFramesWritesNoFile) {
  const auto path = temp("silent.mp4");
  fs::remove(path);
  auto h = testing::NodeHarness::create("video_writer", fmt::format("path = \"{}\"", path.string()));
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open().is_ok());
  push_sound(**h, {.rate = 48000, .channels = 1, .block = 960, .from = 0, .to = 500'000});
  ASSERT_TRUE((*h)->finish().is_ok());
  ASSERT_TRUE((*h)->close().is_ok());
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path.string() + ".video.mp4"));
}

}  // namespace
}  // namespace moodflow
