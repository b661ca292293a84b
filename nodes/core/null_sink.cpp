// null_sink: accepts and discards packets (GStreamer's fakesink). Cheap.
#include "moodflow/registry.hpp"

namespace moodflow {
namespace {

class NullSink final : public Node {
 public:
  static constexpr std::string_view kDoc = "Discards every packet (its end-to-end latency is still measured).";
  static constexpr NodeTraits kTraits{.cheap = true};
  static constexpr In<AnyPacket> kIn{"in", "any packet"};
  MOODFLOW_NODE_SPEC(kIn);
  Status process(ProcessContext&) override { return Status::ok(); }
};

}  // namespace

MOODFLOW_REGISTER_NODE(null_sink, NullSink);

}  // namespace moodflow
