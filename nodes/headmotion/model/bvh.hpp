// Biovision hierarchy (BVH) motion files, and the head's pose read from them the way a head-motion database needs
// it: the head relative to the chest, not as a global rotation of a body that walks, turns and leans.
//
// read_bvh() parses the hierarchy (ROOT/JOINT/End Site, OFFSET, CHANNELS in any order and count 0-6) and the motion
// (Frames, Frame Time, one row of numbers per frame); an error names file:line and what was expected.
//
// head_pose_from_bvh() gives, per frame, the head's rotation relative to a torso joint and its position:
// - Joints: `head` by name (case-insensitive), else the one joint named "head" (a name containing "head" that is not
//   an end/top/nub/site marker, if exactly one is), else the one containing "neck"; `torso` by name, else the nearest
//   ancestor of the head whose name contains "spine", "chest" or "torso". A head that is the root (a head-only file,
//   such as bvh_export's) is its own pose. Missing or ambiguous joints are errors that list the joints the file has.
// - Rotation: BVH's convention, the local rotation of a joint is the product of its rotation channels in the order
//   they are listed (ZXY → Rz·Rx·Ry), global = parent's global · local. The head relative to the torso is the
//   product of the local rotations from the torso's child down to the head; offsets play no part in it.
// - Body frame: the skeleton's axes are mapped to the body's (x = the subject's left, y = up, z = forward). Up is the
//   direction from the root to the head in the rest pose; left, the direction from a joint named right… to its
//   left… counterpart (shoulders, arms, hips, legs, eyes); forward = left × up. Without left/right joints forward is
//   taken as +Z, BVH's usual facing (say `forward` to choose another: "+x", "-x", "+z", "-z").
// - Angles: R_body = Ry(yaw)·Rx(pitch)·Rz(roll) (the convention of moodflow's pose CSVs and of bvh_export): pitch > 0
//   nods down, yaw > 0 turns to the subject's left, roll > 0 tilts the crown to the subject's right.
// - Position: the head joint's global position in the body frame, in metres. The unit is `units` ("m", "cm", "mm",
//   "in"), else inferred from the skeleton's rest height from the root to the head (< 3: metres, < 300: centimetres,
//   else millimetres). A head-only file has no skeleton to measure: its positions are kept as written unless `units`
//   is given.
// - Frames: frame i at i × Frame Time, a Frame Time within 0.01 fps of a whole rate taken as exactly that rate
//   (files write 0.033333 for 30 fps); the database build resamples to its own rate (load_motion_clip).
#pragma once

#include <Eigen/Core>
#include <moodflow/status.hpp>
#include <string>
#include <vector>

namespace moodflow::headmotion {

struct BvhJoint {
  std::string name;
  int parent = -1;
  int line = 0;                    // where the joint is declared
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  std::string channels;            // one letter per channel: X/Y/Z rotation, x/y/z position, in file order
  int first_channel = 0;           // column of its first channel in a motion row
};

struct BvhFile {
  std::string path;
  std::vector<BvhJoint> joints;    // in file order (parents before children)
  int channels = 0;
  double frame_time = 0;
  Eigen::MatrixXd values;          // frames × channels
  int first_frame_line = 0;        // file line of frame 0
};

Result<BvhFile> read_bvh(const std::string& path);

struct BvhHeadOptions {
  std::string head;     // joint names; empty: found (see above)
  std::string torso;
  std::string forward;  // "+x", "-x", "+z", "-z"; empty: found (see above)
  std::string units;    // "m", "cm", "mm", "in"; empty: inferred (see above)
};

struct BvhHeadPoses {
  std::vector<double> times;                        // s
  std::vector<Eigen::Matrix<double, 1, 6>> poses;   // pitch, yaw, roll (degrees), x, y, z (metres, body frame)
  std::string head, torso;                          // the joints used (torso empty: the head is the root)
  std::string forward, units;                       // what was used, and "(found)" or "(given)"
};

Result<BvhHeadPoses> head_pose_from_bvh(const BvhFile& bvh, const BvhHeadOptions& o = {});

// R = Ry(yaw)·Rx(pitch)·Rz(roll) for angles in degrees, and back (pitch in [−90°, 90°]).
Eigen::Matrix3d rotation_from_ypr(double pitch_deg, double yaw_deg, double roll_deg);
Eigen::Vector3d ypr_from_rotation(const Eigen::Matrix3d& r);  // (pitch, yaw, roll) degrees

}  // namespace moodflow::headmotion
