// vmc_sender: the VMC protocol (OSC over UDP, liblo) as VSeeFace, VNyan and Warudo receive it: per frame one
// bundle with `/VMC/Ext/Blend/Val name value` for every channel, then `/VMC/Ext/Blend/Apply`, and
// `/VMC/Ext/Bone/Pos "Head" px py pz qx qy qz qw` (the head's rotation as a quaternion in Unity's convention,
// Euler order Z, X, Y; position 0). Sends only to the configured address (default 127.0.0.1:39539), never listens.
// Names: the rig's own (ARKit by default, case-exact), or VRM 0.x presets (`names = "vrm"`: Blink_L/R, A, I, U,
// E, O, Joy, Angry, Sorrow, Fun from ARKit channels; see vrm_values()).
#include <fmt/format.h>
#include <lo/lo.h>

#include <array>
#include <cmath>

#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "output/model/gltf_animation.hpp"

namespace moodflow {

class VmcSender final : public Node {
 public:
  static constexpr std::string_view kDoc = "Sends rig channels and head rotation to an avatar app over the VMC protocol (OSC/UDP).";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<RigFrame> kRig{"channels", "expression_blend's channels", PortFlags::kOptional};
  static constexpr In<HeadPose> kPose{"pose", "head pose (face_tracker or head_motion)", PortFlags::kOptional};
  static constexpr Param<std::string> kHost{"host", "127.0.0.1", "receiver address"};
  static constexpr Param<std::int64_t> kPort{"port", 39539, Range{1, 65535}, "receiver UDP port (VSeeFace's default 39539)"};
  static constexpr Param<Choice> kNames{"names", "rig", "rig|vrm", "blendshape names: the rig's own (ARKit), or VRM 0.x presets"};
  MOODFLOW_NODE_SPEC(kRig, kPose, kHost, kPort, kNames);

  Status open(OpenContext& ctx) override {
    if (!ctx.connected(kRig) && !ctx.connected(kPose)) return invalid_argument("vmc_sender needs 'channels' or 'pose' connected");
    host_ = ctx.param(kHost);
    const std::string port = std::to_string(ctx.param(kPort));
    addr_ = lo_address_new(host_.c_str(), port.c_str());
    if (addr_ == nullptr) return invalid_argument(fmt::format("vmc_sender: cannot use address {}:{}", host_, port));
    vrm_ = ctx.param(kNames) == "vrm";
    if (host_ != "127.0.0.1" && host_ != "localhost" && host_ != "::1") {
      std::fprintf(stderr, "vmc_sender: sending to %s:%s (not this machine)\n", host_.c_str(), port.c_str());
    }
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const RigFrame* r = ctx.get(kRig);
    const HeadPose* p = ctx.get(kPose);
    if (r == nullptr && p == nullptr) return Status::ok();
    lo_bundle b = lo_bundle_new(LO_TT_IMMEDIATE);
    if (r != nullptr && r->valid && r->names) {
      if (vrm_) {
        for (const auto& [name, v] : vrm_values(*r)) add_blend(b, name, v);
      } else {
        for (std::size_t i = 0; i < r->values.size() && i < r->names->size(); ++i) add_blend(b, (*r->names)[i], r->values[i]);
      }
      lo_bundle_add_message(b, "/VMC/Ext/Blend/Apply", lo_message_new());
    }
    if (p != nullptr && p->valid && std::isfinite(p->pitch_deg) && std::isfinite(p->yaw_deg) && std::isfinite(p->roll_deg)) {
      const auto q = quaternion(p->pitch_deg, p->yaw_deg, p->roll_deg);
      lo_message m = lo_message_new();
      lo_message_add_string(m, "Head");
      for (float v : {0.0f, 0.0f, 0.0f, q[0], q[1], q[2], q[3]}) lo_message_add_float(m, v);
      lo_bundle_add_message(b, "/VMC/Ext/Bone/Pos", m);
    }
    const int sent = lo_send_bundle(addr_, b);
    lo_bundle_free_recursive(b);
    if (sent < 0) {
      if (++send_errors_ == 1) std::fprintf(stderr, "vmc_sender: send to %s failed: %s (counting further failures)\n", host_.c_str(), lo_address_errstr(addr_));
    }
    return Status::ok();
  }

  Status close() override {
    if (addr_ != nullptr) lo_address_free(addr_);
    addr_ = nullptr;
    return Status::ok();
  }
  // Also when a node is destroyed without close() (a harness that stops early).
  ~VmcSender() override {
    if (addr_ != nullptr) lo_address_free(addr_);
  }

  // Unity's rotation for Euler angles applied Z, then X, then Y (degrees), as x, y, z, w. Pitch: nod (x), yaw:
  // turn (y), roll: tilt (z); VMC/Unity is left-handed, so yaw and roll change sign from the camera frame — the same
  // rotation gltf_export writes (output::head_rotation).
  static std::array<float, 4> quaternion(double pitch, double yaw, double roll) { return output::head_rotation(pitch, yaw, roll); }

 private:
  static void add_blend(lo_bundle b, const std::string& name, float v) {
    lo_message m = lo_message_new();
    lo_message_add_string(m, name.c_str());
    lo_message_add_float(m, std::isfinite(v) ? v : 0.0f);
    lo_bundle_add_message(b, "/VMC/Ext/Blend/Val", m);
  }

  // VRM 0.x presets from ARKit channels: blinks, the jaw as "A" (and the vowel shapes from mouth width and
  // funnel), Joy from the smile, Angry from the brows down, Sorrow from the inner brows up with the mouth frowning.
  std::vector<std::pair<std::string, float>> vrm_values(const RigFrame& r) const {
    auto get = [&](const char* n) {
      for (std::size_t i = 0; i < r.names->size(); ++i)
        if ((*r.names)[i] == n) return i < r.values.size() ? r.values[i] : 0.0f;
      return 0.0f;
    };
    const float smile = 0.5f * (get("mouthSmileLeft") + get("mouthSmileRight"));
    const float frown = 0.5f * (get("mouthFrownLeft") + get("mouthFrownRight"));
    const float jaw = get("jawOpen"), funnel = get("mouthFunnel"), pucker = get("mouthPucker");
    const float stretch = 0.5f * (get("mouthStretchLeft") + get("mouthStretchRight"));
    return {{"Blink_L", get("eyeBlinkLeft")}, {"Blink_R", get("eyeBlinkRight")},
            {"A", jaw * (1 - funnel)},       {"I", stretch * (1 - jaw)},
            {"U", pucker},                    {"E", 0.5f * stretch * jaw},
            {"O", funnel},                    {"Joy", smile},
            {"Angry", 0.5f * (get("browDownLeft") + get("browDownRight"))},
            {"Sorrow", std::min(get("browInnerUp"), frown)}, {"Fun", 0.0f}};
  }

  std::string host_;
  lo_address addr_ = nullptr;
  bool vrm_ = false;
  int send_errors_ = 0;
};

MOODFLOW_REGISTER_NODE(vmc_sender, VmcSender);

}  // namespace moodflow
