// BVH motion files read for a head-motion database (headmotion/model/bvh.hpp): the head relative to the torso, in
// the body frame, against a generator with known head angles (a full body whose hips and spine turn and lean, random
// channel orders per joint, the skeleton facing along each horizontal axis), against the real BEAT2 take (its BVH
// against the head-relative-to-chest CSV computed from the SMPL-X fit), and broken files (errors naming file:line and
// the joints).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <random>
#include <unistd.h>

#include "common/data.hpp"
#include "headmotion/model/bvh.hpp"
#include "headmotion/model/sources.hpp"

namespace moodflow::headmotion {
namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("moodflow_bvh_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
};

Eigen::Matrix3d axis(char a, double rad) {
  return Eigen::AngleAxisd(rad, a == 'X' ? Eigen::Vector3d::UnitX() : a == 'Y' ? Eigen::Vector3d::UnitY() : Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// Euler angles (degrees) of r in the channel order `order` (r = R_order[0]·R_order[1]·R_order[2]): Eigen's
// eulerAngles, an independent decomposition.
Eigen::Vector3d euler(const Eigen::Matrix3d& r, const std::string& order) {
  auto idx = [](char c) { return c - 'X'; };
  return r.eulerAngles(idx(order[0]), idx(order[1]), idx(order[2])) * 180.0 / M_PI;
}

Eigen::Matrix3d random_rotation(std::mt19937& g, double max_deg) {
  std::uniform_real_distribution<double> u(-1, 1);
  const Eigen::Vector3d a(u(g), u(g), u(g));
  return Eigen::AngleAxisd(max_deg * M_PI / 180.0 * u(g), a.normalized()).toRotationMatrix();
}

// Generated: a skeleton Hips → Spine → Chest → Neck → Head (+ LeftShoulder/RightShoulder on the chest) facing
// `forward` (+z, −z, +x or −x) with y up, in centimetres; the hips turn and lean by up to 60° per frame, the spine
// and the chest by up to 40° each; the head's angles relative to the chest are known (pitch ±25°, yaw ±40°, roll ±15°, the neck carrying a
// random share of the rotation); every joint's rotation channels in a random order.
TEST(HeadMotionBvh, HeadRelativeToTheTorsoFromAGenerator) {
  TempDir tmp;
  const std::string orders[6] = {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"};
  std::mt19937 g(7);
  for (const std::string forward : {"+z", "-z", "+x", "-x"}) {
    // Body frame (left, up, forward) in skeleton coordinates.
    Eigen::Vector3d f = Eigen::Vector3d::Zero();
    f[forward[1] - 'x'] = forward[0] == '+' ? 1 : -1;
    const Eigen::Vector3d up = Eigen::Vector3d::UnitY(), left = up.cross(f);
    Eigen::Matrix3d body;
    body << left, up, f;
    std::string ord[6];
    for (auto& o : ord) o = orders[g() % 6];
    auto chan = [](const std::string& o) { return std::string(1, o[0]) + "rotation " + o[1] + "rotation " + o[2] + "rotation"; };
    const Eigen::Vector3d l = 18 * left;
    std::ostringstream h;
    h << "HIERARCHY\nROOT Hips\n{\n OFFSET 0 95 0\n CHANNELS 6 Xposition Yposition Zposition " << chan(ord[0]) << "\n"
      << " JOINT Spine\n {\n  OFFSET 0 12 0\n  CHANNELS 3 " << chan(ord[1]) << "\n"
      << "  JOINT Chest\n  {\n   OFFSET 0 20 0\n   CHANNELS 3 " << chan(ord[2]) << "\n"
      << "   JOINT Neck\n   {\n    OFFSET 0 18 " << 2 * f.z() << "\n    CHANNELS 3 " << chan(ord[3]) << "\n"
      << "    JOINT Head\n    {\n     OFFSET 0 9 0\n     CHANNELS 3 " << chan(ord[4]) << "\n     End Site\n     {\n      OFFSET 0 12 0\n     }\n    }\n   }\n"
      << "   JOINT LeftShoulder\n   {\n    OFFSET " << l.x() << " 15 " << l.z() << "\n    CHANNELS 3 " << chan(ord[5]) << "\n    End Site\n    {\n     OFFSET 0 5 0\n    }\n   }\n"
      << "   JOINT RightShoulder\n   {\n    OFFSET " << -l.x() << " 15 " << -l.z() << "\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    End Site\n    {\n     OFFSET 0 5 0\n    }\n   }\n"
      << "  }\n }\n}\n";
    const int n = 120;
    std::uniform_real_distribution<double> u(-1, 1), share(0.2, 0.8);
    std::vector<Eigen::Vector3d> want;
    h << "MOTION\nFrames: " << n << "\nFrame Time: 0.00833333\n" << std::setprecision(17);
    for (int i = 0; i < n; ++i) {
      const double t = i / 120.0;
      const Eigen::Vector3d ang(25 * std::sin(3.1 * t + u(g) * 0.1), 40 * std::sin(1.7 * t + 0.5), 15 * std::cos(2.3 * t));
      want.push_back(ang);
      const Eigen::Matrix3d rel_body = axis('Y', ang[1] * M_PI / 180) * axis('X', ang[0] * M_PI / 180) * axis('Z', ang[2] * M_PI / 180);
      const Eigen::Matrix3d rel = body * rel_body * body.transpose();
      // The neck takes a random rotation sharing the way; the head the rest.
      const Eigen::Matrix3d neck = Eigen::AngleAxisd(Eigen::AngleAxisd(rel).angle() * share(g), Eigen::AngleAxisd(rel).axis()).toRotationMatrix() * random_rotation(g, 10);
      const Eigen::Matrix3d head = neck.transpose() * rel;
      const Eigen::Matrix3d hips = random_rotation(g, 60), spine = random_rotation(g, 40), chest = random_rotation(g, 40);
      h << 10 * u(g) << " " << 90 + u(g) << " " << 10 * u(g);
      for (const auto& [r, o] : {std::pair{hips, ord[0]}, {spine, ord[1]}, {chest, ord[2]}, {neck, ord[3]}, {head, ord[4]}, {random_rotation(g, 30), ord[5]}}) {
        const Eigen::Vector3d e = euler(r, o);
        h << " " << e[0] << " " << e[1] << " " << e[2];
      }
      h << " 0 0 0\n";
    }
    const fs::path p = tmp.path / ("gen" + forward + ".bvh");
    std::ofstream(p) << h.str();
    auto bvh = read_bvh(p.string());
    ASSERT_TRUE(bvh) << bvh.status().message();
    auto got = head_pose_from_bvh(*bvh);
    ASSERT_TRUE(got) << got.status().message();
    EXPECT_EQ(got->head, "Head");
    EXPECT_EQ(got->torso, "Chest");  // the nearest spine/chest ancestor, not Spine or the root
    EXPECT_EQ(got->forward.substr(0, 2), forward) << got->forward;
    EXPECT_EQ(got->units.substr(0, 2), "cm") << got->units;
    ASSERT_EQ(got->poses.size(), static_cast<std::size_t>(n));
    double worst = 0;
    for (int i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k) worst = std::max(worst, std::abs(got->poses[static_cast<std::size_t>(i)][k] - want[static_cast<std::size_t>(i)][k]));
    EXPECT_LT(worst, 1e-6) << "forward " << forward << ", orders " << ord[0] << " " << ord[3] << " " << ord[4];
    EXPECT_NEAR(got->times[119], 119 / 120.0, 1e-12);  // 0.00833333 read as 120 fps exactly
    // The head's global rotation is not the answer: the torso moves.
    auto global = head_pose_from_bvh(*bvh, {.head = "Head", .torso = "Hips"});
    ASSERT_TRUE(global) << global.status().message();
    double off = 0;
    for (int i = 0; i < n; ++i) off = std::max(off, std::abs(global->poses[static_cast<std::size_t>(i)][1] - want[static_cast<std::size_t>(i)][1]));
    EXPECT_GT(off, 5.0);
  }
}

// The rest pose puts the head at the root's position plus the offsets, in metres in the body frame: a skeleton in
// centimetres facing −x (its left arm on +z: the body's left is the file's +z, its forward the file's −x).
TEST(HeadMotionBvh, HeadPositionInMetresInTheBodyFrame) {
  TempDir tmp;
  const fs::path p = tmp.path / "rest.bvh";
  std::ofstream(p) << "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
                      " JOINT Spine3\n {\n  OFFSET 0 30 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
                      "  JOINT Head\n  {\n   OFFSET -4 25 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n   End Site\n   {\n    OFFSET 0 5 0\n   }\n  }\n"
                      "  JOINT LeftArm\n  {\n   OFFSET 0 20 15\n   CHANNELS 3 Zrotation Xrotation Yrotation\n   End Site\n   {\n    OFFSET 0 5 0\n   }\n  }\n"
                      "  JOINT RightArm\n  {\n   OFFSET 0 20 -15\n   CHANNELS 3 Zrotation Xrotation Yrotation\n   End Site\n   {\n    OFFSET 0 5 0\n   }\n  }\n"
                      " }\n}\nMOTION\nFrames: 2\nFrame Time: 0.04\n"
                      "10 100 20 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n10 100 20 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";
  auto bvh = read_bvh(p.string());
  ASSERT_TRUE(bvh) << bvh.status().message();
  auto got = head_pose_from_bvh(*bvh);
  ASSERT_TRUE(got) << got.status().message();
  EXPECT_EQ(got->forward.substr(0, 2), "-x") << got->forward;
  // Head at (10 − 4, 100 + 55, 20) cm in the file; body x (left) = +z, y = y, z (forward) = −x.
  const auto& q = got->poses[0];
  EXPECT_NEAR(q[3], 0.20, 1e-12);
  EXPECT_NEAR(q[4], 1.55, 1e-12);
  EXPECT_NEAR(q[5], -0.06, 1e-12);
  EXPECT_NEAR(q[0], 0, 1e-12);
  // Given units win.
  auto mm = head_pose_from_bvh(*bvh, {.units = "mm"});
  ASSERT_TRUE(mm);
  EXPECT_NEAR(mm->poses[0][4], 0.155, 1e-12);
}

// BEAT2's take as a full-body BVH (a moving torso) against its CSV of the head relative to the upper chest (from the
// SMPL-X fit itself, ../shared/data/beat2/README.md): within 0.01° on every frame, found without naming a joint.
TEST(HeadMotionBvh, Beat2BodyBvhGivesTheHeadRelativeToTheChest) {
  MOODFLOW_SHARED_DATA(dir, "beat2/2_scott_0_1_1_body.bvh");
  std::vector<double> ct, bt;
  std::vector<Eigen::Matrix<double, 1, 6>> cp, bp;
  const fs::path root = dir.parent_path();
  ASSERT_TRUE(read_pose_csv((root / "2_scott_0_1_1.csv").string(), ct, cp).is_ok());
  std::string used;
  const Status st = read_pose_bvh(dir.string(), bt, bp, {}, &used);
  ASSERT_TRUE(st.is_ok()) << st.message();
  std::printf("beat2: %s\n", used.c_str());
  EXPECT_NE(used.find("'Head' relative to 'Spine3'"), std::string::npos) << used;
  ASSERT_EQ(bp.size(), cp.size());
  double worst = 0, global_off = 0;
  for (std::size_t i = 0; i < bp.size(); ++i) {
    EXPECT_NEAR(bt[i], ct[i], 1e-4);
    worst = std::max(worst, (bp[i].head(3) - cp[i].head(3)).cwiseAbs().maxCoeff());
  }
  std::printf("beat2: %zu frames, largest angle difference BVH vs CSV %.2e deg\n", bp.size(), worst);
  EXPECT_LT(worst, 0.01);
  // Read as the head's rotation relative to the root instead, it is off by the torso's motion.
  std::vector<double> gt;
  std::vector<Eigen::Matrix<double, 1, 6>> gp;
  ASSERT_TRUE(read_pose_bvh(dir.string(), gt, gp, {.head = "Head", .torso = "Hips"}).is_ok());
  for (std::size_t i = 0; i < gp.size(); ++i) global_off = std::max(global_off, (gp[i].head(3) - cp[i].head(3)).cwiseAbs().maxCoeff());
  std::printf("beat2: relative to the hips instead, up to %.1f deg off\n", global_off);
  EXPECT_GT(global_off, 5.0);
}

std::string error_of(const fs::path& p, const BvhHeadOptions& o = {}) {
  std::vector<double> t;
  std::vector<Eigen::Matrix<double, 1, 6>> q;
  const Status st = read_pose_bvh(p.string(), t, q, o);
  return st.is_ok() ? "" : st.message();
}

TEST(HeadMotionBvh, BrokenFilesNameTheLineAndTheJoints) {
  TempDir tmp;
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(tmp.path / name) << text;
    return tmp.path / name;
  };
  const std::string joint = "  JOINT Neck\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n    JOINT Head\n    {\n"
                            "      OFFSET 0 5 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n      End Site\n      {\n        OFFSET 0 3 0\n      }\n    }\n  }\n";
  const std::string root = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n";
  const std::string motion = "MOTION\nFrames: 2\nFrame Time: 0.0333\n0 0 0 0 0 0 0 0 0 1 2 3\n0 0 0 0 0 0 0 0 0 1 2 3\n";
  // No torso above the head: says so, with the chain and the joints.
  std::string e = error_of(write("notorso.bvh", root + joint + "}\n" + motion));
  EXPECT_NE(e.find("notorso.bvh"), std::string::npos) << e;
  EXPECT_NE(e.find("no torso joint"), std::string::npos) << e;
  EXPECT_NE(e.find("joints: Hips, Neck, Head"), std::string::npos) << e;
  // Named, it reads.
  EXPECT_EQ(error_of(tmp.path / "notorso.bvh", {.torso = "Neck"}), "");
  EXPECT_NE(error_of(tmp.path / "notorso.bvh", {.torso = "Chest"}).find("no joint named 'Chest'"), std::string::npos);
  // Two heads.
  const std::string two = root + "  JOINT Spine\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
                          "    JOINT HeadA\n    {\n      OFFSET 0 5 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n      End Site\n      {\n        OFFSET 0 3 0\n      }\n    }\n"
                          "    JOINT HeadB\n    {\n      OFFSET 0 5 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n      End Site\n      {\n        OFFSET 0 3 0\n      }\n    }\n  }\n}\n";
  e = error_of(write("two.bvh", two + "MOTION\nFrames: 2\nFrame Time: 0.0333\n" + std::string(2, ' ') + "0 0 0 0 0 0 0 0 0 1 2 3 4 5 6\n0 0 0 0 0 0 0 0 0 1 2 3 4 5 6\n"));
  EXPECT_NE(e.find("ambiguous"), std::string::npos) << e;
  EXPECT_NE(e.find("'HeadA' (line 10)"), std::string::npos) << e;
  EXPECT_NE(e.find("'HeadB' (line 19)"), std::string::npos) << e;
  // A channel that does not parse, in the hierarchy: file:line.
  std::string bad = root + joint + "}\n" + motion;
  bad.replace(bad.find("Xrotation Yrotation\n    JOINT Head"), 9, "Wrotation");
  e = error_of(write("chan.bvh", bad));
  EXPECT_NE(e.find("chan.bvh:9: unknown channel 'Wrotation'"), std::string::npos) << e;
  // A value that does not parse, in the motion: file:line and the frame.
  std::string nan = root + joint + "}\n" + motion;
  nan.replace(nan.rfind("1 2 3"), 1, "x");
  e = error_of(write("nan.bvh", nan));
  EXPECT_NE(e.find("nan.bvh:25: frame 1: 'x'"), std::string::npos) << e;
  // Too few values, truncated, no MOTION, a missing brace.
  std::string few = root + joint + "}\n" + motion;
  few.replace(few.rfind(" 3\n"), 2, "");
  EXPECT_NE(error_of(write("few.bvh", few)).find("few.bvh:25: frame 1: 11 values, the hierarchy has 12"), std::string::npos) << error_of(tmp.path / "few.bvh");
  EXPECT_NE(error_of(write("short.bvh", root + joint + "}\nMOTION\nFrames: 5\nFrame Time: 0.0333\n0 0 0 0 0 0 0 0 0 1 2 3\n")).find("5 frames announced, 1 present"), std::string::npos);
  EXPECT_NE(error_of(write("nomotion.bvh", root + joint + "}\n")).find("no MOTION section"), std::string::npos);
  // A frame count far beyond the file: the same error, without allocating for the count.
  EXPECT_NE(error_of(write("count.bvh", root + joint + "}\nMOTION\nFrames: 30000000\nFrame Time: 0.0333\n0 0 0 0 0 0 0 0 0 1 2 3\n"))
                .find("30000000 frames announced, 1 present"), std::string::npos);
  EXPECT_NE(error_of(write("brace.bvh", root + joint + motion)).find("brace.bvh:"), std::string::npos);
  EXPECT_NE(error_of(write("brace.bvh", root + joint + motion)).find("a '}' is missing"), std::string::npos) << error_of(tmp.path / "brace.bvh");
}

}  // namespace
}  // namespace moodflow::headmotion
