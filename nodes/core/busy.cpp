// busy: forwards every packet after a simulated cost (spinning or sleeping `cost_us`), to model a slow
// node in tests and benchmarks (e.g. the live-overload figure).
#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class Busy final : public Node {
 public:
  static constexpr std::string_view kDoc = "Forwards each packet after spending `cost_us` (spin or sleep).";
  static constexpr In<AnyPacket> kIn{"in", "any packet"};
  static constexpr Out<AnyPacket> kOut{"out", "the same packet", "in"};
  static constexpr Param<double> kCost{"cost_us", 1000.0, Range{0, 1e8}, "time spent per packet (µs)"};
  enum class Mode { kSpin, kSleep };
  static constexpr ChoiceParam kMode{"mode", Mode::kSpin, {{"spin", Mode::kSpin}, {"sleep", Mode::kSleep}},
                                     "spin: burn CPU; sleep: yield the core"};
  MOODFLOW_NODE_SPEC(kIn, kOut, kCost, kMode);

  Status open(OpenContext& ctx) override {
    cost_ns_ = static_cast<std::int64_t>(ctx.param(kCost) * 1000.0);
    spin_ = ctx.param(kMode) == Mode::kSpin;
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    const std::int64_t until = monotonic_now_ns() + cost_ns_;
    if (spin_) {
      while (monotonic_now_ns() < until) {
      }
    } else {
      sleep_until_ns(until);
    }
    if (const Packet* p = ctx.packet(kIn)) ctx.forward(kOut, *p);
    return Status::ok();
  }

 private:
  std::int64_t cost_ns_ = 0;
  bool spin_ = true;
};

}  // namespace

MOODFLOW_REGISTER_NODE(busy, Busy);

}  // namespace moodflow
