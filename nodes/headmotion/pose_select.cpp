// pose_select: which head pose drives the avatar — the tracked one (`source = "tracker"`) or the one synthesised from
// speech by head_motion (`source = "speech"`, paper §5) — emitted at the tracked stream's rate, so a live graph picks
// its head source with one parameter. Sync `latest`: in live mode the synthesised pose is the newest that has arrived
// (head_motion decides a segment only when it ends, so that pose trails the audio by the decoder's lag: see
// head_motion's doc); in replay it is the newest at or before each frame, deterministically. Before any synthesised
// pose arrives the output is marked not valid.
#include "moodflow/registry.hpp"
#include "moodflow/types/face.hpp"

namespace moodflow {
namespace {

class PoseSelect final : public Node {
 public:
  static constexpr std::string_view kDoc = "Chooses the tracked or the speech-synthesised head pose (one parameter), at the tracked rate.";
  static constexpr NodeTraits kTraits{.cheap = true, .sync = SyncPolicy::kLatest};
  static constexpr In<HeadPose> kTracked{"tracked", "face_tracker's pose (sets the rate)"};
  static constexpr In<HeadPose> kSpeech{"speech", "head_motion's pose", PortFlags::kOptional};
  static constexpr Out<HeadPose> kPose{"pose", "the chosen pose"};
  enum class Source { kTracker, kSpeech };
  static constexpr ChoiceParam kSource{"source", Source::kTracker, {{"tracker", Source::kTracker}, {"speech", Source::kSpeech}},
                                       "tracker: the tracked pose; speech: synthesised from the voice"};
  MOODFLOW_NODE_SPEC(kTracked, kSpeech, kPose, kSource);

  Status open(OpenContext& ctx) override {
    speech_ = ctx.param(kSource) == Source::kSpeech;
    if (speech_ && !ctx.connected(kSpeech)) return invalid_argument(ctx.node_id() + ": source = \"speech\" needs the 'speech' input connected");
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const HeadPose* t = ctx.get(kTracked);
    if (t == nullptr) return Status::ok();
    if (!speech_) {
      ctx.emit(kPose, *t);
      return Status::ok();
    }
    const HeadPose* s = ctx.get(kSpeech);
    ctx.emit(kPose, s != nullptr ? *s : HeadPose{});
    return Status::ok();
  }

 private:
  bool speech_ = false;
};

}  // namespace

MOODFLOW_REGISTER_NODE(pose_select, PoseSelect);

}  // namespace moodflow
