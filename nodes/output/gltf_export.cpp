// gltf_export: the animation as a glTF 2.0 file — the rig channels as the morph-target `weights` of every mesh
// whose targets they name, the head pose as the head node's rotation — on the user's character (`rig`: a .glb,
// .gltf or .vrm) or on the reference head the project generates (rig = ""). One keyframe per channels packet, at its
// time from the first one. Written at close (atomically: PATH.tmp, then renamed), so it is complete up to the last
// processed frame also after an error or Ctrl-C. Channels no morph target takes are listed on stderr.
#include <fmt/format.h>

#include <cmath>

#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "output/model/gltf_animation.hpp"
#include "common/binary_file.hpp"

namespace moodflow {
namespace {

class GltfExport final : public Node {
 public:
  static constexpr std::string_view kDoc = "Writes the rig channels (morph-target weights) and head rotation as a glTF 2.0 animation.";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<RigFrame> kRig{"channels", "expression_blend's channels (one keyframe each)"};
  static constexpr In<HeadPose> kPose{"pose", "head pose (face_tracker or head_motion) for the head node", PortFlags::kOptional};
  static constexpr Param<Path> kPath{"path", Required{}, "output .glb (binary) or .gltf (embedded buffer)"};
  static constexpr Param<std::string> kCharacter{"rig", "", "the character to animate (.glb/.gltf/.vrm); \"\" or \"arkit\": the generated reference head (ARKit targets)"};
  MOODFLOW_NODE_SPEC(kRig, kPose, kPath, kCharacter);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    path_ = ctx.param(kPath);
    if (Status s = create_parent_folders(path_); !s.is_ok()) return s;  // written at close: its folder now
    rig_ = ctx.param(kCharacter);
    if (rig_ == "arkit") rig_.clear();  // as expression_blend names the ARKit rig
    with_pose_ = ctx.connected(kPose);
    id_ = ctx.node_id();
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const RigFrame* r = ctx.get(kRig);
    if (r == nullptr || !r->names) return Status::ok();
    if (track_.channels.empty()) {
      track_.channels = *r->names;
      t0_ = ctx.timestamp();
    }
    if (r->values.size() != track_.channels.size())
      return invalid_argument(fmt::format("{}: frame {} has {} channels, the first had {}", id_, r->frame_index, r->values.size(), track_.channels.size()));
    // glTF keyframe times are floats: a frame that is not later than the last one at float precision (timestamps
    // 1 µs apart, a file's repeated time stamp, after ~16 s) cannot be a keyframe of its own and is left out.
    const auto t = static_cast<float>(ts::to_seconds(ctx.timestamp() - t0_));
    if (!track_.times.empty() && !(t > track_.times.back())) {
      if (merged_++ == 0)
        log_.warn(fmt::format("frame {} at {:.6f} s is not after the last keyframe in float time; left out (counting)", static_cast<long long>(r->frame_index), ts::to_seconds(ctx.timestamp())));
      return Status::ok();
    }
    track_.times.push_back(t);
    for (float v : r->values) track_.weights.push_back(std::isfinite(v) ? v : 0.0f);
    if (with_pose_) {
      const HeadPose* p = ctx.get(kPose);
      if (p != nullptr && p->valid && std::isfinite(p->pitch_deg) && std::isfinite(p->yaw_deg) && std::isfinite(p->roll_deg))
        last_ = output::head_rotation(p->pitch_deg, p->yaw_deg, p->roll_deg);
      track_.rotations.push_back(last_);
    }
    return Status::ok();
  }

  Status close() override {
    if (track_.times.empty()) {
      log_.warn(fmt::format("no channel frames arrived; {} not written", path_));
      return Status::ok();
    }
    auto s = output::write_gltf_animation(track_, rig_, path_);
    if (!s) return s.status();
    if (!s->unmatched_channels.empty()) {
      std::string list;
      for (const auto& c : s->unmatched_channels) list += (list.empty() ? "" : ", ") + c;
      log_.warn(fmt::format("no morph target of {} takes {} channels: {}", rig_.empty() ? "the reference head" : rig_, s->unmatched_channels.size(), list));
    }
    if (merged_ > 1) log_.warn(fmt::format("{} frames left out (not after the last keyframe in float time)", merged_));
    if (with_pose_ && s->head_node.empty()) log_.warn(fmt::format("{} has no head node: head rotation not written", rig_));
    return Status::ok();
  }

 private:
  NodeLog log_;
  std::string path_, rig_, id_;
  bool with_pose_ = false;
  Timestamp t0_ = 0;
  int merged_ = 0;  // frames left out: not later than the last keyframe at float precision
  output::AnimationTrack track_;
  std::array<float, 4> last_{0, 0, 0, 1};
};

}  // namespace

MOODFLOW_REGISTER_NODE(gltf_export, GltfExport);

}  // namespace moodflow
