// face_channels: rig channels from the landmarks' geometry (retarget/model/face_geometry.hpp), so that a face
// moves an avatar before any training: jaw, lids and blinks, brows, lip corners, pucker, funnel, squint, cheeks and
// the eight eyeLook channels from the tracker's pupils, relative to the rest pose of the first steady second.
// With `trained` connected (expression_blend's channels from a performer bundle), the trained values go out and the
// channels named in `geometric` (default: the blinks and the gaze, which keyshapes miss) are replaced by the
// geometric ones. A frame without a face repeats the last values with valid = false.
#include <fmt/format.h>

#include <sstream>

#include "common/rig.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/rig.hpp"
#include "retarget/model/face_geometry.hpp"
#include "retarget/model/rig_gltf.hpp"

namespace moodflow {
namespace {

// "eyeBlink*" matches every channel whose canonical name starts with "eyeblink"; without '*', the name itself.
bool matches(const std::string& pattern, const std::string& name) {
  if (!pattern.empty() && pattern.back() == '*') {
    const std::string p = channel_key(pattern.substr(0, pattern.size() - 1));
    return channel_key(name).compare(0, p.size(), p) == 0;
  }
  return channel_key(pattern) == channel_key(name);
}

class FaceChannels final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Rig channels from the landmarks' geometry and the pupils (no training needed); with `trained`, the trained "
      "channels with the blinks and the gaze from the geometry.";
  static constexpr In<FaceObservation> kFace{"face", "face_tracker's observations (landmarks and pupils)"};
  static constexpr In<RigFrame> kTrained{"trained", "expression_blend's channels (a performer bundle's)",
                                         PortFlags::kOptional};
  static constexpr Out<RigFrame> kRig{"channels", "named rig channel values per frame"};
  static constexpr Param<std::string> kRigName{
      "rig", "arkit",
      "without `trained`: \"arkit\" (the 52 ARKit blendshapes) or a .gltf/.glb/.vrm file whose morph targets are the "
      "channels (matched by name)"};
  static constexpr Param<std::string> kCalibrate{
      "calibrate", "auto",
      "the rest pose: \"auto\" (the first steady calibrate_s of the face), a media time in seconds (the window "
      "starting there), or \"off\" (population defaults)"};
  static constexpr Param<double> kCalibrateS{"calibrate_s", 1.0, Range{0.1, 60},
                                             "length of the rest window (s)"};
  static constexpr Param<std::string> kGeometric{
      "geometric", "eyeBlink*, eyeLook*, jawOpen",
      "with `trained`: the channels taken from the geometry (comma-separated names, '*' ends a prefix; the default: "
      "what keyshapes miss or follow less closely, docs/retargeting.md#geometric-channels)"};
  MOODFLOW_NODE_SPEC(kFace, kTrained, kRig, kRigName, kCalibrate, kCalibrateS, kGeometric);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    retarget::GeometricOptions o;
    const std::string& c = ctx.param(kCalibrate);
    if (c == "auto") {
      o.calibrate = retarget::GeometricOptions::Calibrate::kAuto;
    } else if (c == "off") {
      o.calibrate = retarget::GeometricOptions::Calibrate::kOff;
    } else {
      std::size_t used = 0;
      double t = -1;
      try {
        t = std::stod(c, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != c.size() || !(t >= 0)) {
        return invalid_argument(
            fmt::format("calibrate = \"{}\": expected \"auto\", \"off\" or a media time in seconds", c));
      }
      o.calibrate = retarget::GeometricOptions::Calibrate::kAt;
      o.calibrate_at_s = t;
    }
    o.calibrate_s = ctx.param(kCalibrateS);
    geo_ = retarget::GeometricChannels(o);
    merge_ = ctx.connected(kTrained);
    std::stringstream ss(ctx.param(kGeometric));
    for (std::string item; std::getline(ss, item, ',');) {
      item.erase(0, item.find_first_not_of(" \t"));
      item.erase(item.find_last_not_of(" \t") + 1);
      if (!item.empty()) patterns_.push_back(item);
    }
    if (!merge_) {
      const std::string& rig = ctx.param(kRigName);
      auto r = retarget::load_rig(rig);
      if (!r) return r.status();
      std::vector<std::string> names;
      for (const auto& ch : r->channels()) names.push_back(ch.name);
      map_to(std::make_shared<const std::vector<std::string>>(std::move(names)), false);
      if (std::all_of(slot_.begin(), slot_.end(), [](int s) { return s < 0; })) {
        return invalid_argument(fmt::format("rig '{}': none of its channels is one face_channels computes ({}, ...)",
                                            rig, retarget::geometric_channel_names().front()));
      }
    }
    return Status::ok();
  }

  void restart() override {
    geo_.reset();
    std::fill(last_.begin(), last_.end(), 0.0f);  // sized by map_to, which a restart does not undo
  }

  Status process(ProcessContext& ctx) override {
    const FaceObservation* f = ctx.get(kFace);
    if (f == nullptr) return Status::ok();
    const RigFrame* t = merge_ ? ctx.get(kTrained) : nullptr;
    if (merge_ && t != nullptr && t->names && t->names != names_) map_to(t->names, true);
    if (names_ == nullptr) return Status::ok();  // merging, and no trained frame has named the channels yet
    auto o = pool_.acquire();
    o->names = names_;
    o->frame_index = f->frame_index;
    o->valid = f->success;
    if (f->success) {
      if (merge_ && t != nullptr && t->valid && t->values.size() == last_.size()) {
        std::copy(t->values.begin(), t->values.end(), last_.begin());
      }
      const retarget::FaceMeasures m = retarget::measure_face(f->landmarks.data(), f->pupils);
      const bool was = geo_.calibrated();
      geo_.update(ts::to_seconds(ctx.timestamp()), m, f->pose.valid ? f->pose.pitch_deg : 0.0,
                  f->pose.valid ? f->pose.yaw_deg : 0.0, f->pose.valid ? f->pose.roll_deg : 0.0, values_);
      if (!was && geo_.calibrated()) {
        log_.info(fmt::format("rest pose taken from the face at {:.2f}-{:.2f} s (frame {})", geo_.calibrated_at_s(),
                              ts::to_seconds(ctx.timestamp()), f->frame_index));
      }
      for (std::size_t i = 0; i < values_.size(); ++i) {
        if (slot_[i] >= 0) last_[static_cast<std::size_t>(slot_[i])] = values_[i];
      }
    } else {
      geo_.face_lost();
    }
    o->values.assign(last_.begin(), last_.end());
    ctx.emit(kRig, std::move(o));
    return Status::ok();
  }

 private:
  // Where each geometric channel goes in `names` (−1: not there, or merging and not one of `geometric`).
  void map_to(std::shared_ptr<const std::vector<std::string>> names, bool merging) {
    names_ = std::move(names);
    const auto& geo = retarget::geometric_channel_names();
    slot_.assign(geo.size(), -1);
    for (std::size_t g = 0; g < geo.size(); ++g) {
      if (merging && std::none_of(patterns_.begin(), patterns_.end(), [&](const std::string& p) { return matches(p, geo[g]); })) {
        continue;
      }
      for (std::size_t i = 0; i < names_->size(); ++i) {
        if (channel_key((*names_)[i]) == channel_key(geo[g])) {
          slot_[g] = static_cast<int>(i);
          break;
        }
      }
    }
    last_.assign(names_->size(), 0.0f);
  }

  NodeLog log_;
  retarget::GeometricChannels geo_;
  bool merge_ = false;
  std::vector<std::string> patterns_;
  std::shared_ptr<const std::vector<std::string>> names_;
  std::vector<int> slot_;
  std::vector<float> values_, last_;
  PacketPool<RigFrame> pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(face_channels, FaceChannels);

}  // namespace moodflow
