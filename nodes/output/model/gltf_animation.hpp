// glTF 2.0 animation export (issue #9's gltf_export): rig channel values per frame as a morph-target `weights`
// animation, and the head pose as the rotation of the head node, written onto either
//  - the user's own character (.glb / .gltf / .vrm): its meshes' morph targets are matched to the channels by name
//    (`extras.targetNames`, with the same alias rules as Rig::index_of: `eyeBlink_L` = `eyeBlinkLeft`), its head
//    node found by name (`Head`, VRM's `J_Bip_C_Head`, or the VRM humanoid's head bone), everything else kept; or
//  - the reference character the project generates: a stylised head (an ellipsoid with painted eyes, brows and
//    lips) with one morph target per channel it knows (ARKit's 52), sparse, so the file stays small.
// Linear interpolation; times in seconds from the first frame. The file is a .glb when the output ends in .glb or
// .vrm, else a .gltf with its buffer embedded (base64). Engine-free (tinygltf from Debian).
#pragma once

#include <array>
#include <string>
#include <vector>

#include "moodflow/status.hpp"

namespace moodflow::output {

struct AnimationTrack {
  std::vector<std::string> channels;            // channel names (the rig's)
  std::vector<float> times;                     // s, strictly increasing
  std::vector<float> weights;                   // times.size() × channels.size(), row-major, finite
  std::vector<std::array<float, 4>> rotations;  // per frame x, y, z, w (glTF); empty: no head animation
};

// The glTF rotation (x, y, z, w) of a head pose in degrees, as seen by the camera: pitch about x (nod), yaw about y
// (turn), roll about z (tilt), composed R = Ry(yaw) · Rx(pitch) · Rz(roll). The camera frame (x right, y down,
// z forward) maps to glTF's (x right, y up, z toward the viewer) by a half turn about x, so yaw and roll change sign.
std::array<float, 4> head_rotation(double pitch_deg, double yaw_deg, double roll_deg);

struct ExportSummary {
  int morph_targets = 0;      // targets animated
  int matched = 0;            // of those, driven by a channel (others stay at 0)
  std::string head_node;      // the node that got the rotation ("" when none)
  std::vector<std::string> unmatched_channels;  // channels no target took
};

// Writes `track` as an animation named `name` onto `rig_path`'s character (empty: the reference head) to
// `out_path`. Errors name the file.
Result<ExportSummary> write_gltf_animation(const AnimationTrack& track, const std::string& rig_path, const std::string& out_path,
                                           const std::string& name = "moodflow");

// The same, encoded in memory (a .glb when `binary`, else a .gltf with its buffer embedded); `out_path` only names
// the output in errors. (The live monitor serves its character this way.)
struct EncodedAnimation {
  std::string bytes;
  ExportSummary summary;
};
Result<EncodedAnimation> encode_gltf_animation(const AnimationTrack& track, const std::string& rig_path, bool binary,
                                               const std::string& name = "moodflow", const std::string& out_path = "glTF");

// The names of the morph targets the reference head has (ARKit's 52, in ARKit's order).
std::vector<std::string> reference_head_targets();

}  // namespace moodflow::output
