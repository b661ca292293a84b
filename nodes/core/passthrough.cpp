// passthrough: forwards every packet unchanged (shares the payload). Cheap: runs inline on its
// producer's thread unless the graph says `inline = false`.
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class Passthrough final : public Node {
 public:
  static constexpr std::string_view kDoc = "Forwards every packet unchanged (the payload is shared, not copied).";
  static constexpr NodeTraits kTraits{.cheap = true};
  static constexpr In<AnyPacket> kIn{"in", "any packet"};
  static constexpr Out<AnyPacket> kOut{"out", "the same packet", "in"};
  MOODFLOW_NODE_SPEC(kIn, kOut);

  Status process(ProcessContext& ctx) override {
    if (Packet p = ctx.take(kIn); !p.empty()) ctx.forward(kOut, std::move(p));
    return Status::ok();
  }
};

}  // namespace

MOODFLOW_REGISTER_NODE(passthrough, Passthrough);

}  // namespace moodflow
