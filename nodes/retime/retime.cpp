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

#include "moodflow/registry.hpp"
#include "moodflow/types/expression.hpp"
#include "moodflow/types/face.hpp"
#include "moodflow/types/media.hpp"
#include "moodflow/types/rig.hpp"
#include "retime/model/recordings.hpp"
#include "tracking/model/head_pose.hpp"

namespace moodflow {
namespace {

float lerp(float a, float b, double f) { return static_cast<float>(a + f * (b - a)); }

void lerp_into(std::vector<float>& out, const std::vector<float>& a, const std::vector<float>& b, double f) {
  if (a.size() != b.size()) return;  // a model change mid-stream: keep the nearer one (already in out)
  out.resize(a.size());
  for (std::size_t i = 0; i < a.size(); ++i) out[i] = lerp(a[i], b[i], f);
}

// The rotation by slerp, in the tracker's convention (tracking/model/head_pose.hpp: R = Rx(pitch) Ry(yaw) Rz(roll)).
HeadPose interpolate(const HeadPose& a, const HeadPose& b, double f) {
  if (!a.valid || !b.valid) return f < 0.5 ? a : b;
  auto q = [](const HeadPose& p) { return Eigen::Quaterniond(face::rotation_from_euler_deg(p.pitch_deg, p.yaw_deg, p.roll_deg)); };
  const Eigen::Vector3d e = face::euler_deg_from_rotation(q(a).slerp(f, q(b)).toRotationMatrix());
  HeadPose out = a;
  out.pitch_deg = e[0], out.yaw_deg = e[1], out.roll_deg = e[2];
  out.tx = a.tx + f * (b.tx - a.tx), out.ty = a.ty + f * (b.ty - a.ty), out.tz = a.tz + f * (b.tz - a.tz);
  return out;
}

// Each fills `out` (a pooled payload: the copy of the nearer packet reuses its buffers) with the value at fraction f
// from a to b; where either has no face, the nearer one as it is.
void interpolate(FaceObservation& out, const FaceObservation& a, const FaceObservation& b, double f) {
  out = f < 0.5 ? a : b;
  if (!a.success || !b.success) return;
  for (std::size_t i = 0; i < a.landmarks.size(); ++i) out.landmarks[i] = lerp(a.landmarks[i], b.landmarks[i], f);
  for (std::size_t i = 0; i < a.box.size(); ++i) out.box[i] = lerp(a.box[i], b.box[i], f);
  out.confidence = lerp(a.confidence, b.confidence, f);
  out.texture_residual = lerp(a.texture_residual, b.texture_residual, f);
  out.pose = interpolate(a.pose, b.pose, f);
  lerp_into(out.b_s, a.b_s, b.b_s, f);
  lerp_into(out.b_g, a.b_g, b.b_g, f);
  lerp_into(out.y, a.y, b.y, f);
  out.detected = false;
}

void interpolate(ExpressionEstimate& out, const ExpressionEstimate& a, const ExpressionEstimate& b, double f) {
  out = f < 0.5 ? a : b;
  if (!a.valid || !b.valid) return;
  lerp_into(out.e, a.e, b.e, f);
  lerp_into(out.c, a.c, b.c, f);
  lerp_into(out.alpha, a.alpha, b.alpha, f);
  out.residual = lerp(a.residual, b.residual, f);
  if (!out.alpha.empty()) {
    const auto best = std::max_element(out.alpha.begin(), out.alpha.end());
    out.label = static_cast<int>(best - out.alpha.begin());
    out.confidence = *best;
  }
}

void interpolate(KeyshapeWeights& out, const KeyshapeWeights& a, const KeyshapeWeights& b, double f) {
  out = f < 0.5 ? a : b;
  if (!a.valid || !b.valid || a.weights.size() != b.weights.size()) return;
  for (std::size_t e = 0; e < a.weights.size(); ++e) lerp_into(out.weights[e], a.weights[e], b.weights[e], f);
  lerp_into(out.alpha, a.alpha, b.alpha, f);
}

void interpolate(RigFrame& out, const RigFrame& a, const RigFrame& b, double f) {
  out = f < 0.5 ? a : b;
  if (!a.valid || !b.valid) return;
  lerp_into(out.values, a.values, b.values, f);
}

void interpolate(HeadPose& out, const HeadPose& a, const HeadPose& b, double f) { out = interpolate(a, b, f); }

template <class T>
void set_index(T& v, std::int64_t k) {
  if constexpr (requires { v.frame_index; }) v.frame_index = k;
}

// One input's recent packets (source time order), enough to bracket any source time still due.
struct Track {
  std::deque<Packet> packets;  // empty for an input that is not connected
  // The packets around source time t (µs): the last at or before it and the first after it (equal when there is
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
      auto r = retime::align_recordings(src, tgt, {.band = ctx.param(kBand)});
      if (!r) return Status(r.status().code(), fmt::format("{}: {}", id_, r.status().message()));
      map_ = std::move(r->map);
      log_.info(fmt::format("aligned {:.2f} s of take to {:.2f} s of new speech: cost {:.3f}, {:.0f} ms from a linear stretch, local rate {:.2f}..{:.2f}",
                            map_.source_end_s - map_.source_start_s, map_.new_duration_s(), r->cost, r->linear_deviation_ms, r->rate_p5,
                            r->rate_p95));
      const double warn = ctx.param(kWarnCost);
      if (std::string w = retime::different_text_warning(r->cost, warn); warn > 0 && !w.empty()) log_.warn(w);
    }
    frames_ = map_.frames_at(fps_);
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    ctx.mark_restart(false);  // the output is one timeline of its own: a pass of the take does not restart it
    take(ctx, kFaceIn, 0), take(ctx, kExprIn, 1), take(ctx, kWeightsIn, 2), take(ctx, kRigIn, 3), take(ctx, kPoseIn, 4), take(ctx, kFramesIn, 5);
    // Every connected input has delivered all its packets up to now: new frames whose source time is before now
    // are settled.
    for (Timestamp s; next_ < frames_ && (s = source_time(next_)) < ctx.timestamp();) emit_frame(ctx, next_++, s);
    advance(ctx);
    return Status::ok();
  }

  Status finish(ProcessContext& ctx) override {
    while (next_ < frames_) emit_frame(ctx, next_, source_time(next_)), ++next_;
    advance(ctx);
    return Status::ok();
  }

 private:
  // Both in the recordings' own time bases (the map's), as their frames and audio blocks are stamped.
  double new_seconds(std::int64_t k) const { return map_.new_start_s + static_cast<double>(k) / fps_; }
  Timestamp source_time(std::int64_t k) const { return ts::from_seconds(map_.at(new_seconds(k))); }
  Timestamp new_time(std::int64_t k) const { return ts::from_seconds(new_seconds(k)); }

  template <class T>
  void take(ProcessContext& ctx, const In<T>& port, int i) {
    if (const Packet* p = ctx.packet(port); p != nullptr) tracks_[i].packets.push_back(*p);
  }

  template <class T>
  void emit_one(ProcessContext& ctx, const Out<T>& port, Track& track, PacketPool<T>& pool, Timestamp ts, std::int64_t k) {
    const Packet *a = nullptr, *b = nullptr;
    double f = 0;
    if (!track.bracket(ts, a, b, f)) return;
    auto w = pool.acquire();
    interpolate(*w, a->template get<T>(), b->template get<T>(), f);
    set_index(*w, k);
    ctx.emit_at(port, std::move(w), new_time(k));
  }

  void emit_frame(ProcessContext& ctx, std::int64_t k, Timestamp ts) {
    emit_one(ctx, kFaceOut, tracks_[0], face_pool_, ts, k);
    emit_one(ctx, kExprOut, tracks_[1], expr_pool_, ts, k);
    emit_one(ctx, kWeightsOut, tracks_[2], weights_pool_, ts, k);
    emit_one(ctx, kRigOut, tracks_[3], rig_pool_, ts, k);
    emit_one(ctx, kPoseOut, tracks_[4], pose_pool_, ts, k);
    const Packet *a = nullptr, *b = nullptr;
    double f = 0;
    if (tracks_[5].bracket(ts, a, b, f)) ctx.forward(kFramesOut, (f < 0.5 ? a : b)->at(new_time(k)));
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
  std::int64_t frames_ = 0, next_ = 0;
  Track tracks_[6];
  PacketPool<FaceObservation> face_pool_;
  PacketPool<ExpressionEstimate> expr_pool_;
  PacketPool<KeyshapeWeights> weights_pool_;
  PacketPool<RigFrame> rig_pool_;
  PacketPool<HeadPose> pose_pool_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(retime, Retime);

}  // namespace moodflow
