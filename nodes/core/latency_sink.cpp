// latency_sink: measures end-to-end latency (now − the time the packet entered the graph) per packet,
// prints p50/p99/max at close and optionally writes every sample as CSV. Records into a buffer sized in
// open(): process() allocates nothing.
#include <cstdio>
#include <fmt/format.h>

#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/stats.hpp"
#include "common/binary_file.hpp"

namespace moodflow {
namespace {

class LatencySink final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Measures end-to-end latency of every packet; prints p50/p99/max at the end, optionally writes a CSV.";
  static constexpr In<AnyPacket> kIn{"in", "any packet"};
  static constexpr Param<Path> kCsv{"csv", "", "write `timestamp_us,seq,latency_us` per packet here (\"\": no file)"};
  static constexpr Param<std::int64_t> kMax{"max_samples", 1'000'000, Range{1, 1e9}, "samples kept for the CSV"};
  static constexpr Param<bool> kQuiet{"quiet", false, "do not print the summary"};
  static constexpr Param<std::int64_t> kWarmup{"warmup", 0, Range{0, 1e12}, "packets left out of the summary at the start"};
  MOODFLOW_NODE_SPEC(kIn, kCsv, kMax, kQuiet, kWarmup);

  Status open(OpenContext& ctx) override {
    log_ = ctx.log();
    csv_ = ctx.param(kCsv);
    quiet_ = ctx.param(kQuiet);
    warmup_ = static_cast<std::uint64_t>(ctx.param(kWarmup));
    if (!csv_.empty()) {
      if (Status s = create_parent_folders(csv_); !s.is_ok()) return s;
      file_ = std::fopen(csv_.c_str(), "w");
      if (file_ == nullptr) return io_error(fmt::format("cannot write '{}'", csv_));
      samples_.reserve(static_cast<std::size_t>(ctx.param(kMax)));
    }
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    const Packet* p = ctx.packet(kIn);
    if (p == nullptr) return Status::ok();
    const std::int64_t lat = monotonic_now_ns() - p->entry_ns();
    if (seen_++ >= warmup_) hist_.record(lat);
    if (file_ != nullptr && samples_.size() < samples_.capacity()) samples_.push_back({p->timestamp(), p->seq(), lat});
    return Status::ok();
  }
  const Histogram& histogram() const noexcept { return hist_; }
  Status close() override {
    if (!quiet_ && hist_.count() > 0) {
      log_.info(fmt::format("{} packets, latency p50 {:.1f} us, p99 {:.1f} us, max {:.1f} us", hist_.count(), hist_.quantile(0.5) / 1e3, hist_.quantile(0.99) / 1e3, static_cast<double>(hist_.max()) / 1e3));
    }
    if (file_ == nullptr) return Status::ok();
    std::fputs("timestamp_us,seq,latency_us\n", file_);
    for (const auto& s : samples_) {
      std::fprintf(file_, "%lld,%llu,%.3f\n", static_cast<long long>(s.ts), static_cast<unsigned long long>(s.seq),
                   static_cast<double>(s.lat) / 1e3);
    }
    const bool bad = std::fclose(file_) != 0;
    file_ = nullptr;
    return bad ? io_error(fmt::format("writing '{}' failed", csv_)) : Status::ok();
  }

 private:
  NodeLog log_;
  struct Sample {
    Timestamp ts;
    std::uint64_t seq;
    std::int64_t lat;
  };
  std::string csv_;
  bool quiet_ = false;
  std::uint64_t warmup_ = 0, seen_ = 0;
  std::FILE* file_ = nullptr;
  std::vector<Sample> samples_;
  Histogram hist_;
};

}  // namespace

MOODFLOW_REGISTER_NODE(latency_sink, LatencySink);

}  // namespace moodflow
