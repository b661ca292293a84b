// vmc_sender: the VMC protocol (OSC over UDP, liblo) as VSeeFace, VNyan and Warudo receive it: per frame one
// bundle with `/VMC/Ext/Blend/Val name value` for every channel, then `/VMC/Ext/Blend/Apply`, and
// `/VMC/Ext/Bone/Pos "Head" px py pz qx qy qz qw` (the head's rotation as a quaternion in Unity's convention,
// Euler order Z, X, Y; position 0), and — when the channels hold the eyeLook* ones — `LeftEye` and `RightEye` bones
// turned by them (±30° sideways, ±25° up and down at full weight). Sends only to the configured address (default 127.0.0.1:39539), never listens.
// Names: the rig's own (ARKit by default, case-exact), or VRM 0.x presets (`names = "vrm"`: Blink_L/R, A, I, U,
// E, O, Joy, Angry, Sorrow, Fun from ARKit channels; see vrm_values()).
// `delay` (live and paced runs): each frame's bundle is sent `delay` seconds after the frame entered the graph (the
// camera's capture time), by a sender thread, so the avatar runs at one fixed delay behind the performer instead of
// the varying one of a graph that waits for head_motion (pose_select with sync = nearest); a frame that reaches the
// sender after its send time goes out as soon as the frames before it (always in order) and is counted as late
// (said once, and in the summary at close).
// portaudio_output's `delay` plays the voice with the same delay. When the inputs end, the held frames still go out
// at their times; after a stop (Ctrl-C), close() sends them at once.
#include <fmt/format.h>
#include <lo/lo.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>

#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "output/model/gltf_animation.hpp"

namespace moodflow {
namespace {

class VmcSender final : public Node {
 public:
  static constexpr std::string_view kDoc = "Sends rig channels and head rotation to an avatar app over the VMC protocol (OSC/UDP).";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<RigFrame> kRig{"channels", "expression_blend's channels", PortFlags::kOptional};
  static constexpr In<HeadPose> kPose{"pose", "head pose (face_tracker or head_motion)", PortFlags::kOptional};
  static constexpr Param<std::string> kHost{"host", "127.0.0.1", "receiver address"};
  static constexpr Param<std::int64_t> kPort{"port", 39539, Range{1, 65535}, "receiver UDP port (VSeeFace's default 39539)"};
  enum class Names { kRig, kVrm };
  static constexpr ChoiceParam kNames{"names", Names::kRig, {{"rig", Names::kRig}, {"vrm", Names::kVrm}},
                                      "blendshape names: the rig's own (ARKit), or VRM 0.x presets"};
  static constexpr Param<double> kDelay{"delay", 0.0, Range{0, 30},
                                        "live/paced: send each frame this many seconds after its capture (a fixed delay, e.g. "
                                        "head_motion's decoder lag; 0 = at once)"};
  MOODFLOW_NODE_SPEC(kRig, kPose, kHost, kPort, kNames, kDelay);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    if (!ctx.connected(kRig) && !ctx.connected(kPose)) return invalid_argument("vmc_sender needs 'channels' or 'pose' connected");
    host_ = ctx.param(kHost);
    const std::string port = std::to_string(ctx.param(kPort));
    addr_ = lo_address_new(host_.c_str(), port.c_str());
    if (addr_ == nullptr) return invalid_argument(fmt::format("vmc_sender: cannot use address {}:{}", host_, port));
    vrm_ = ctx.param(kNames) == Names::kVrm;
    const double delay = ctx.param(kDelay);
    if (delay > 0 && ctx.mode() == RunMode::kReplay) {
      log_.warn(fmt::format("delay = {} s ignored in a replay (it runs as fast as it can)", delay));
    } else if (delay > 0) {
      delay_ns_ = static_cast<std::int64_t>(std::llround(delay * 1e9));
      sender_ = std::thread([this] { send_loop(); });
    }
    if (host_ != "127.0.0.1" && host_ != "localhost" && host_ != "::1") {
      log_.warn(fmt::format("sending to {}:{} (not this machine)", host_, port));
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
      add_eye_bones(b, *r);
    }
    if (p != nullptr && p->valid && std::isfinite(p->pitch_deg) && std::isfinite(p->yaw_deg) && std::isfinite(p->roll_deg)) {
      const auto q = quaternion(p->pitch_deg, p->yaw_deg, p->roll_deg);
      lo_message m = lo_message_new();
      lo_message_add_string(m, "Head");
      for (float v : {0.0f, 0.0f, 0.0f, q[0], q[1], q[2], q[3]}) lo_message_add_float(m, v);
      lo_bundle_add_message(b, "/VMC/Ext/Bone/Pos", m);
    }
    if (delay_ns_ == 0) {
      send(b);
      return Status::ok();
    }
    const Packet* primary = r != nullptr ? ctx.packet(kRig) : ctx.packet(kPose);
    const std::int64_t now = monotonic_now_ns();
    const std::int64_t due = (primary->entry_ns() > 0 ? primary->entry_ns() : now) + delay_ns_;
    if (now > due) {
      worst_late_ns_ = std::max(worst_late_ns_, now - due);
      if (late_++ == 0) {
        log_.warn(fmt::format("the frame at t = {:.3f} s arrived {:.3f} s after its send time (delay {:.3f} s); sent without waiting, further late frames are counted", ts::to_seconds(ctx.timestamp()), (now - due) * 1e-9, delay_ns_ * 1e-9));
      }
    }
    bool was_empty = false;
    {
      std::lock_guard lk(mu_);
      was_empty = held_.empty();
      held_.push_back({due, b});
    }
    if (was_empty) cv_.notify_one();  // otherwise the sender is waiting for an earlier frame's time
    ++queued_;
    return Status::ok();
  }

  // The inputs have ended (a file played live): the held frames still go out at their times; a stop (Ctrl-C) ends
  // the wait and close() sends them at once.
  Status finish(ProcessContext& ctx) override {
    while (sender_.joinable() && !ctx.stop_requested()) {
      {
        std::lock_guard lk(mu_);
        if (held_.empty()) break;
      }
      sleep_until_ns(monotonic_now_ns() + 20'000'000);
    }
    return Status::ok();
  }

  Status close() override {
    stop_sender();
    if (delay_ns_ > 0) {
      log_.info(fmt::format("{} frames sent {:.3f} s after capture; {} arrived later than that (worst {:.3f} s late)", queued_, delay_ns_ * 1e-9, late_, worst_late_ns_ * 1e-9));
    }
    if (addr_ != nullptr) lo_address_free(addr_);
    addr_ = nullptr;
    return Status::ok();
  }
  // Also when a node is destroyed without close() (a harness that stops early).
  ~VmcSender() override {
    stop_sender();
    if (addr_ != nullptr) lo_address_free(addr_);
  }

  // Unity's rotation for Euler angles applied Z, then X, then Y (degrees), as x, y, z, w. Pitch: nod (x), yaw:
  // turn (y), roll: tilt (z); VMC/Unity is left-handed, so yaw and roll change sign from the camera frame — the same
  // rotation gltf_export writes (output::head_rotation).
  static std::array<float, 4> quaternion(double pitch, double yaw, double roll) { return output::head_rotation(pitch, yaw, roll); }

 private:
  NodeLog log_;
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

  // The eye bones from the gaze channels, in the head's convention (output::head_rotation): yaw > 0 toward the
  // subject's own left, pitch > 0 down. Sent only when the frame has gaze channels (a rig without them, say).
  void add_eye_bones(lo_bundle b, const RigFrame& r) {
    if (r.names != eye_names_) {
      eye_names_ = r.names;
      eye_idx_.fill(-1);
      static constexpr const char* kNames[8] = {"eyeLookInLeft",  "eyeLookOutLeft",  "eyeLookUpLeft",  "eyeLookDownLeft",
                                                "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight", "eyeLookDownRight"};
      for (int k = 0; k < 8; ++k) {
        for (std::size_t i = 0; i < r.names->size(); ++i) {
          if ((*r.names)[i] == kNames[k]) eye_idx_[static_cast<std::size_t>(k)] = static_cast<int>(i);
        }
      }
    }
    if (std::all_of(eye_idx_.begin(), eye_idx_.end(), [](int i) { return i < 0; })) return;
    auto get = [&](int k) {
      const int i = eye_idx_[static_cast<std::size_t>(k)];
      return i >= 0 && static_cast<std::size_t>(i) < r.values.size() && std::isfinite(r.values[static_cast<std::size_t>(i)])
                 ? static_cast<double>(r.values[static_cast<std::size_t>(i)])
                 : 0.0;
    };
    constexpr double kYaw = 30, kPitch = 25;
    const std::pair<const char*, std::array<double, 2>> eyes[2] = {
        {"LeftEye", {kPitch * (get(3) - get(2)), kYaw * (get(1) - get(0))}},     // the left eye's out is the subject's left
        {"RightEye", {kPitch * (get(7) - get(6)), kYaw * (get(4) - get(5))}}};  // the right eye's in is the subject's left
    for (const auto& [bone, pitch_yaw] : eyes) {
      const auto q = quaternion(pitch_yaw[0], pitch_yaw[1], 0.0);
      lo_message m = lo_message_new();
      lo_message_add_string(m, bone);
      for (float v : {0.0f, 0.0f, 0.0f, q[0], q[1], q[2], q[3]}) lo_message_add_float(m, v);
      lo_bundle_add_message(b, "/VMC/Ext/Bone/Pos", m);
    }
  }

  // Sends one bundle and frees it (the node's thread, or the sender thread when delayed: never both).
  void send(lo_bundle b) {
    const int sent = lo_send_bundle(addr_, b);
    lo_bundle_free_recursive(b);
    if (sent < 0) {
      if (++send_errors_ == 1) log_.warn(fmt::format("send to {} failed: {} (counting further failures)", host_, lo_address_errstr(addr_)));
    }
  }

  // The sender thread: each held bundle at its time, in order; on stop, every one still held at once. (libstdc++'s
  // steady_clock is CLOCK_MONOTONIC, the clock of the packets' entry times.)
  void send_loop() {
    std::unique_lock lk(mu_);
    for (;;) {
      cv_.wait(lk, [this] { return stopping_ || !held_.empty(); });
      if (held_.empty()) return;  // stopping, nothing held
      const Held h = held_.front();
      const std::chrono::steady_clock::time_point due{std::chrono::nanoseconds(h.due_ns)};
      cv_.wait_until(lk, due, [this] { return stopping_; });  // its time, or a stop (then at once); only this thread pops
      held_.pop_front();
      const bool flushing = stopping_;
      lk.unlock();
      send(h.bundle);
      // Flushing on a stop: 1 ms between bundles, so the burst does not overrun the receiver's UDP buffer (liblo's
      // oscdump lost 8 of 56 bundles of 52 channels sent back to back).
      if (flushing) sleep_until_ns(monotonic_now_ns() + 1'000'000);
      lk.lock();
    }
  }

  void stop_sender() {
    if (!sender_.joinable()) return;
    {
      std::lock_guard lk(mu_);
      stopping_ = true;
    }
    cv_.notify_one();
    sender_.join();
  }

  struct Held {
    std::int64_t due_ns;
    lo_bundle bundle;
  };

  std::string host_;
  std::shared_ptr<const std::vector<std::string>> eye_names_;
  std::array<int, 8> eye_idx_{};
  lo_address addr_ = nullptr;
  bool vrm_ = false;
  int send_errors_ = 0;
  std::int64_t delay_ns_ = 0;
  std::uint64_t queued_ = 0, late_ = 0;
  std::int64_t worst_late_ns_ = 0;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Held> held_;
  bool stopping_ = false;
  std::thread sender_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(vmc_sender, VmcSender);

}  // namespace moodflow
