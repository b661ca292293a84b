// synthetic_source: Blob packets at a fixed rate (timestamps start + i/rate), for tests and benchmarks.
// Payloads come from a PacketPool: no allocation per packet in steady state.
#include <cmath>
#include <cstring>

#include "moodflow/registry.hpp"
#include "moodflow/types/blob.hpp"

namespace moodflow {
namespace {

class SyntheticSource final : public Node {
 public:
  static constexpr std::string_view kDoc =
      "Generates Blob packets at `rate` per second of media time, `count` of them (0: until stopped).";
  static constexpr Out<Blob> kOut{"out", "Blob packets, index 0, 1, 2, ..."};
  static constexpr Param<double> kRate{"rate", 1000.0, Range{1e-3, 1e7}, "packets per second of media time"};
  static constexpr Param<std::int64_t> kCount{"count", 100, Range{0, 1e15}, "packets to emit (0: until stopped)"};
  static constexpr Param<std::int64_t> kPayload{"payload_size", 64, Range{0, 1 << 28}, "bytes per packet"};
  static constexpr Param<double> kStart{"start", 0.0, Range{0, 1e9}, "timestamp of the first packet (s)"};
  static constexpr Param<std::int64_t> kSeed{"seed", 1, "seed of the payload contents and values"};
  MOODFLOW_NODE_SPEC(kOut, kRate, kCount, kPayload, kStart, kSeed);

  Status open(OpenContext& ctx) override {
    rate_ = ctx.param(kRate);
    count_ = ctx.param(kCount);
    size_ = static_cast<std::size_t>(ctx.param(kPayload));
    start_ = ts::from_seconds(ctx.param(kStart));
    seed_ = static_cast<std::uint64_t>(ctx.param(kSeed));
    return Status::ok();
  }

  Status process(ProcessContext& ctx) override {
    if (count_ > 0 && i_ >= static_cast<std::uint64_t>(count_)) return Status::end_of_stream();
    auto w = pool_.acquire();
    w->index = i_;
    // splitmix64: a cheap, well-mixed value per packet
    std::uint64_t z = (seed_ + i_ * 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    w->value = z ^ (z >> 31);
    w->bytes.resize(size_);
    if (size_ >= sizeof(w->value)) std::memcpy(w->bytes.data(), &w->value, sizeof(w->value));
    const Timestamp t = start_ + static_cast<Timestamp>(std::llround(static_cast<double>(i_) * 1e6 / rate_));
    ctx.emit_at(kOut, std::move(w), t);
    ++i_;
    return Status::ok();
  }

 private:
  PacketPool<Blob> pool_;
  double rate_ = 1000;
  std::int64_t count_ = 0;
  std::size_t size_ = 0;
  Timestamp start_ = 0;
  std::uint64_t seed_ = 1;
  std::uint64_t i_ = 0;
};

}  // namespace

MOODFLOW_REGISTER_NODE(synthetic_source, SyntheticSource);

}  // namespace moodflow
