// retime: plays per-frame streams of a take on another recording's timing (paper §6). The time map t_source(t_new)
// comes from a map file (`moodflow retime`) or is computed at open from the take's audio and the new speech
// (retime/model/retime.hpp); the node then emits every stream it is given (inputs take_X, outputs X) at t_new = k / fps for the whole length of
// the new speech, each value interpolated between the two source packets around t_source(t_new): landmarks, y,
// α, keyshape weights, rig channels and translation linearly, head rotation by quaternion slerp, video frames by
// the nearer one (shared, not copied). Output frame indices count the new frames. Replay only in spirit: it
// emits ahead of or behind its inputs (holds_back), by the map.
#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <numbers>

#include "io/model/av_reader.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/rig.hpp"
#include "retime/model/retime.hpp"

namespace moodflow {
namespace {

float lerp(float a, float b, double f) { return static_cast<float>(a + f * (b - a)); }

void lerp_into(std::vector<float>& out, const std::vector<float>& a, const std::vector<float>& b, double f) {
  if (a.size() != b.size()) return;  // a model change mid-stream: keep the nearer one (already in out)
  out.resize(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) out[i] = lerp(a[i], b[i], f);
}

HeadPose interpolate(const HeadPose& a, const HeadPose& b, double f) {
  if (!a.valid || !b.valid) return f < 0.5 ? a : b;
  constexpr double d = std::numbers::pi / 180.0;
  auto q = [&](const HeadPose& p) {  // R = Ry(yaw) Rx(pitch) Rz(roll)
    return Eigen::Quaterniond(Eigen::AngleAxisd(p.yaw_deg * d, Eigen::Vector3d::UnitY()) *
                              Eigen::AngleAxisd(p.pitch_deg * d, Eigen::Vector3d::UnitX()) *
                              Eigen::AngleAxisd(p.roll_deg * d, Eigen::Vector3d::UnitZ()));
  };
  const Eigen::Matrix3d r = q(a).slerp(f, q(b)).toRotationMatrix();
  HeadPose out = a;
  out.pitch_deg = std::asin(std::clamp(-r(1, 2), -1.0, 1.0)) / d;
  out.yaw_deg = std::atan2(r(0, 2), r(2, 2)) / d;
  out.roll_deg = std::atan2(r(1, 0), r(1, 1)) / d;
  out.tx = a.tx + f * (b.tx - a.tx), out.ty = a.ty + f * (b.ty - a.ty), out.tz = a.tz + f * (b.tz - a.tz);
  return out;
}

FaceObservation interpolate(const FaceObservation& a, const FaceObservation& b, double f) {
  if (!a.success || !b.success) return f < 0.5 ? a : b;
  FaceObservation out = f < 0.5 ? a : b;
  for (std::size_t i = 0; i < a.landmarks.size(); ++i) out.landmarks[i] = lerp(a.landmarks[i], b.landmarks[i], f);
  for (std::size_t i = 0; i < a.box.size(); ++i) out.box[i] = lerp(a.box[i], b.box[i], f);
  out.confidence = lerp(a.confidence, b.confidence, f);
  out.texture_residual = lerp(a.texture_residual, b.texture_residual, f);
  out.pose = interpolate(a.pose, b.pose, f);
  lerp_into(out.b_s, a.b_s, b.b_s, f);
  lerp_into(out.b_g, a.b_g, b.b_g, f);
  lerp_into(out.y, a.y, b.y, f);
  out.detected = false;
  return out;
}

ExpressionEstimate interpolate(const ExpressionEstimate& a, const ExpressionEstimate& b, double f) {
  if (!a.valid || !b.valid) return f < 0.5 ? a : b;
  ExpressionEstimate out = f < 0.5 ? a : b;
  lerp_into(out.e, a.e, b.e, f);
  lerp_into(out.c, a.c, b.c, f);
  lerp_into(out.alpha, a.alpha, b.alpha, f);
  out.residual = lerp(a.residual, b.residual, f);
  if (!out.alpha.empty()) {
    const auto best = std::max_element(out.alpha.begin(), out.alpha.end());
    out.label = static_cast<int>(best - out.alpha.begin());
    out.confidence = *best;
  }
  return out;
}

KeyshapeWeights interpolate(const KeyshapeWeights& a, const KeyshapeWeights& b, double f) {
  if (!a.valid || !b.valid || a.weights.size() != b.weights.size()) return f < 0.5 ? a : b;
  KeyshapeWeights out = f < 0.5 ? a : b;
  for (std::size_t e = 0; e < a.weights.size(); ++e) lerp_into(out.weights[e], a.weights[e], b.weights[e], f);
  lerp_into(out.alpha, a.alpha, b.alpha, f);
  return out;
}

RigFrame interpolate(const RigFrame& a, const RigFrame& b, double f) {
  if (!a.valid || !b.valid) return f < 0.5 ? a : b;
  RigFrame out = f < 0.5 ? a : b;
  lerp_into(out.values, a.values, b.values, f);
  return out;
}

void set_index(FaceObservation& v, std::int64_t k) { v.frame_index = k, v.restart = false; }
void set_index(ExpressionEstimate& v, std::int64_t k) { v.frame_index = k, v.restart = false; }
void set_index(KeyshapeWeights& v, std::int64_t k) { v.frame_index = k, v.restart = false; }
void set_index(RigFrame& v, std::int64_t k) { v.frame_index = k, v.restart = false; }
void set_index(HeadPose&, std::int64_t) {}

// One input's recent packets (source time order), enough to bracket any source time still due.
struct Track {
  std::deque<Packet> packets;
  bool connected = false;
  // The packets around source time t (ns): the last at or before it and the first after it (equal when there is
  // none after, or t is before the first); false when there is no packet yet.
  bool bracket(Timestamp t, const Packet*& a, const Packet*& b, double& f) const {
    if (packets.empty()) return false;
    std::size_t i = 0;
    while (i + 1 < packets.size() && packets[i + 1].timestamp() <= t) ++i;
    a = &packets[i];
    b = i + 1 < packets.size() ? &packets[i + 1] : a;
    const double span = static_cast<double>(b->timestamp() - a->timestamp());
    f = span > 0 ? std::clamp(static_cast<double>(t - a->timestamp()) / span, 0.0, 1.0) : 0.0;
    return true;
  }
  void drop_before(Timestamp t) {  // keeps the last packet at or before t
    while (packets.size() >= 2 && packets[1].timestamp() <= t) packets.pop_front();
  }
};

class Retime final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Re-emits per-frame streams of a take on new speech's timing (paper §6): t_source(t_new) from the two recordings (DTW) or a map file.";
  static constexpr In<FaceObservation> kFaceIn{"take_face", "face observations of the take", PortFlags::kOptional};
  static constexpr In<ExpressionEstimate> kExprIn{"take_expression", "expression estimates of the take", PortFlags::kOptional};
  static constexpr In<KeyshapeWeights> kWeightsIn{"take_weights", "keyshape weights of the take", PortFlags::kOptional};
  static constexpr In<RigFrame> kRigIn{"take_channels", "rig channels of the take", PortFlags::kOptional};
  static constexpr In<HeadPose> kPoseIn{"take_pose", "head pose of the take", PortFlags::kOptional};
  static constexpr In<VideoFrame> kFramesIn{"take_frames", "video frames of the take (the nearer one is re-emitted)", PortFlags::kOptional};
  static constexpr Out<FaceObservation> kFaceOut{"face", "the face on the new timing"};
  static constexpr Out<ExpressionEstimate> kExprOut{"expression", "the expression on the new timing"};
  static constexpr Out<KeyshapeWeights> kWeightsOut{"weights", "the keyshape weights on the new timing"};
  static constexpr Out<RigFrame> kRigOut{"channels", "the rig channels on the new timing"};
  static constexpr Out<HeadPose> kPoseOut{"pose", "the head pose on the new timing"};
  static constexpr Out<VideoFrame> kFramesOut{"frames", "the take's frames on the new timing"};
  static constexpr Param<std::string> kMap{"map", "", "a time map CSV (moodflow retime); else computed from take_audio and new_audio"};
  static constexpr Param<std::string> kSourceAudio{"take_audio", "", "the take's speech (any audio or video file; its audio track)"};
  static constexpr Param<std::string> kNewAudio{"new_audio", "", "the new speech the take is retimed to"};
  static constexpr Param<double> kFps{"fps", 30.0, Range{1, 1000}, "output frame rate on the new time base"};
  static constexpr Param<double> kBand{"band", 0.25, Range{0.01, 1}, "DTW band on normalised time"};
  static constexpr Param<double> kWarnCost{"warn_cost", retime::kDifferentTextCost, Range{0, 1e6},
                                           "alignment cost above which the recordings are said to be of different texts"};
  static constexpr NodeTraits kTraits{.holds_back = true};
  MOODFLOW_NODE_SPEC(kFaceIn, kExprIn, kWeightsIn, kRigIn, kPoseIn, kFramesIn, kFaceOut, kExprOut, kWeightsOut, kRigOut,
                     kPoseOut, kFramesOut, kMap, kSourceAudio, kNewAudio, kFps, kBand, kWarnCost);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    id_ = ctx.node_id();
    fps_ = ctx.param(kFps);
    const std::string map = ctx.param(kMap), src = ctx.param(kSourceAudio), tgt = ctx.param(kNewAudio);
    if (!map.empty()) {
      auto m = retime::read_map_csv(map);
      if (!m) return Status(m.status().code(), fmt::format("{}: {}", id_, m.status().message()));
      map_ = std::move(*m);
    } else {
      if (src.empty() || tgt.empty()) return invalid_argument(fmt::format("{}: set 'map', or both 'take_audio' and 'new_audio'", id_));
      auto a = media::decode_audio_track(src, 16000);
      if (!a) return Status(a.status().code(), fmt::format("{}: the take's audio: {}", id_, a.status().message()));
      auto b = media::decode_audio_track(tgt, 16000);
      if (!b) return Status(b.status().code(), fmt::format("{}: the new speech: {}", id_, b.status().message()));
      auto r = retime::align_audio(a->samples, a->rate, b->samples, b->rate, {.band = ctx.param(kBand)});
      if (!r) return Status(r.status().code(), fmt::format("{}: {}", id_, r.status().message()));
      source_offset_ = ts::from_seconds(a->start_s);
      new_offset_ = ts::from_seconds(b->start_s);
      map_ = std::move(r->map);
      log_.info(fmt::format("aligned {:.2f} s of take to {:.2f} s of new speech: cost {:.3f}, {:.0f} ms from a linear stretch, local rate {:.2f}..{:.2f}",
                            map_.source_duration_s, map_.new_duration_s(), r->cost, r->linear_deviation_ms, r->rate_p5, r->rate_p95));
      const double warn = ctx.param(kWarnCost);
      if (warn > 0 && r->cost > warn) {
        log_.warn(fmt::format("alignment cost {:.3f} is above {:.3f}: the new speech is most likely not the take's text", r->cost, warn));
      }
    }
    frames_ = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::floor(map_.new_duration_s() * fps_ + 1e-6)));
    tracks_[0].connected = ctx.connected(kFaceIn);
    tracks_[1].connected = ctx.connected(kExprIn);
    tracks_[2].connected = ctx.connected(kWeightsIn);
    tracks_[3].connected = ctx.connected(kRigIn);
    tracks_[4].connected = ctx.connected(kPoseIn);
    tracks_[5].connected = ctx.connected(kFramesIn);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    take(ctx, kFaceIn, 0), take(ctx, kExprIn, 1), take(ctx, kWeightsIn, 2), take(ctx, kRigIn, 3), take(ctx, kPoseIn, 4), take(ctx, kFramesIn, 5);
    // Every connected input has delivered all its packets up to now: new frames whose source time is before now
    // are settled.
    while (next_ < frames_ && source_time(next_) < ctx.timestamp()) emit_frame(ctx, next_++);
    advance(ctx);
    return Status::ok();
  }

  Status finish(ProcessContext& ctx) override {
    while (next_ < frames_) emit_frame(ctx, next_++);
    advance(ctx);
    return Status::ok();
  }

 private:
  Timestamp source_time(std::int64_t k) const {
    return source_offset_ + ts::from_seconds(map_.at(static_cast<double>(k) / fps_));
  }
  // On the new speech's own time base (its container's, as media_file stamps its audio).
  Timestamp new_time(std::int64_t k) const { return new_offset_ + ts::from_seconds(static_cast<double>(k) / fps_); }

  template <class T>
  void take(ProcessContext& ctx, const In<T>& port, int i) {
    if (const Packet* p = ctx.packet(port); p != nullptr && p->template holds<T>()) tracks_[i].packets.push_back(*p);
  }

  template <class T>
  void emit_one(ProcessContext& ctx, const Out<T>& port, Track& track, Timestamp ts, std::int64_t k) {
    const Packet *a = nullptr, *b = nullptr;
    double f = 0;
    if (!track.connected || !track.bracket(ts, a, b, f)) return;
    T v = interpolate(a->template get<T>(), b->template get<T>(), f);
    set_index(v, k);
    ctx.emit_at(port, std::move(v), new_time(k));
  }

  void emit_frame(ProcessContext& ctx, std::int64_t k) {
    const Timestamp ts = source_time(k);
    emit_one(ctx, kFaceOut, tracks_[0], ts, k);
    emit_one(ctx, kExprOut, tracks_[1], ts, k);
    emit_one(ctx, kWeightsOut, tracks_[2], ts, k);
    emit_one(ctx, kRigOut, tracks_[3], ts, k);
    emit_one(ctx, kPoseOut, tracks_[4], ts, k);
    const Packet *a = nullptr, *b = nullptr;
    double f = 0;
    if (tracks_[5].connected && tracks_[5].bracket(ts, a, b, f)) ctx.forward(kFramesOut, (f < 0.5 ? a : b)->at(new_time(k)));
    for (Track& t : tracks_) t.drop_before(ts);
  }

  void advance(ProcessContext& ctx) {
    const Timestamp bound = next_ < frames_ ? new_time(next_) : std::numeric_limits<Timestamp>::max();
    ctx.advance(kFaceOut, bound), ctx.advance(kExprOut, bound), ctx.advance(kWeightsOut, bound);
    ctx.advance(kRigOut, bound), ctx.advance(kPoseOut, bound), ctx.advance(kFramesOut, bound);
  }

  NodeLog log_;
  std::string id_;
  retime::TimeMap map_;
  double fps_ = 30;
  Timestamp source_offset_ = 0, new_offset_ = 0;  // the first audio sample's time in each file's time base
  std::int64_t frames_ = 0, next_ = 0;
  Track tracks_[6];
};

}  // namespace

MOODFLOW_REGISTER_NODE(retime, Retime);

}  // namespace moodflow
