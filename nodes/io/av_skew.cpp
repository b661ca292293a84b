// av_skew: measures audio/video skew at a join: each video frame is paired with the audio block nearest
// to it in time (sync = "nearest") and the skew is the difference of their timestamps. Sources on one
// clock pair within half a block; a stream that lags, leads or drifts shows up as a larger skew. Prints
// p50/max |skew| at close; optional CSV of every pair. Allocates only in open().
#include <cmath>
#include <cstdio>
#include <fmt/format.h>

#include "moodflow/registry.hpp"
#include "moodflow/stats.hpp"
#include "moodflow/types/media.hpp"
#include "common/binary_file.hpp"

namespace moodflow {
namespace {

class AvSkew final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Measures audio/video skew per frame and drift over the stream (joins video with the nearest audio block).";
  static constexpr NodeTraits kTraits{.sync = SyncPolicy::kNearest};
  static constexpr In<VideoFrame> kVideo{"video", "video frames (primary)"};
  static constexpr In<AudioBlock> kAudio{"audio", "audio blocks"};
  static constexpr Param<Path> kCsv{"csv", "", "write `video_us,audio_us,skew_us` per frame (\"\": no file)"};
  static constexpr Param<bool> kQuiet{"quiet", false, "do not print the summary"};
  MOODFLOW_NODE_SPEC(kVideo, kAudio, kCsv, kQuiet);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    quiet_ = ctx.param(kQuiet);
    const auto& csv = ctx.param(kCsv);
    if (!csv.empty()) {
      if (Status s = create_parent_folders(csv); !s.is_ok()) return s;
      csv_ = std::fopen(csv.c_str(), "w");
      if (csv_ == nullptr) return io_error(fmt::format("cannot write '{}'", csv));
      std::fputs("video_us,audio_us,skew_us\n", csv_);
    }
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    const Packet* v = ctx.packet(kVideo);
    const Packet* a = ctx.packet(kAudio);
    if (v == nullptr || a == nullptr) return Status::ok();
    const auto& b = a->get<AudioBlock>();
    last_block_us_ = b.sample_rate > 0 ? 1e6 * static_cast<double>(b.frames()) / b.sample_rate : 0.0;
    const double skew = static_cast<double>(a->timestamp() - v->timestamp());
    hist_.record(static_cast<std::int64_t>(std::fabs(skew) * 1000.0));  // ns
    if (csv_ != nullptr) {
      std::fprintf(csv_, "%lld,%lld,%.1f\n", static_cast<long long>(v->timestamp()), static_cast<long long>(a->timestamp()), skew);
    }
    return Status::ok();
  }

  Status close() override {
    if (!quiet_ && hist_.count() > 0) {
      log_.info(fmt::format("{} frames, |skew| p50 {:.0f} us, max {:.0f} us (audio block {:.0f} us)", hist_.count(), hist_.quantile(0.5) / 1e3, static_cast<double>(hist_.max()) / 1e3, last_block_us_));
    }
    if (csv_ != nullptr && std::fclose(csv_) != 0) return io_error("writing the skew CSV failed");
    csv_ = nullptr;
    return Status::ok();
  }

 private:
  NodeLog log_;
  bool quiet_ = false;
  std::FILE* csv_ = nullptr;
  Histogram hist_;
  double last_block_us_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(av_skew, AvSkew);

}  // namespace moodflow
