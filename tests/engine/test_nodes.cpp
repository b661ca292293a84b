// Test-only nodes (see test_nodes.hpp).
#include "test_nodes.hpp"

#include <stdexcept>

#include "moodflow/clock.hpp"
#include "moodflow/registry.hpp"
#include "moodflow/stats.hpp"
#include "moodflow/types/blob.hpp"

namespace moodflow::test {

TestStore& TestStore::get() {
  static TestStore s;
  return s;
}
void TestStore::clear() {
  std::lock_guard lk(mu_);
  records_.clear();
  closes_.clear();
  opens_.clear();
}
void TestStore::add(const std::string& key, Record r) {
  std::lock_guard lk(mu_);
  records_[key].push_back(r);
}
std::vector<Record> TestStore::records(const std::string& key) {
  std::lock_guard lk(mu_);
  return records_[key];
}
void TestStore::closed(const std::string& key) {
  std::lock_guard lk(mu_);
  closes_[key]++;
}
int TestStore::close_count(const std::string& key) {
  std::lock_guard lk(mu_);
  return closes_[key];
}
void TestStore::opened(const std::string& key) {
  std::lock_guard lk(mu_);
  opens_[key]++;
}
int TestStore::open_count(const std::string& key) {
  std::lock_guard lk(mu_);
  return opens_[key];
}

namespace {
std::uint64_t mix(std::uint64_t h, std::uint64_t v) {
  h ^= v + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
  return h * 0xFF51AFD7ED558CCDull;
}
}  // namespace

// Combines a (required) and b (optional) into one Blob: value = mix(a, b, timestamp). Costs a little
// (spin) so that scheduling varies between runs and thread counts.
class TestMix final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: combines two Blob inputs";
  static constexpr In<Blob> kA{"a", "first input"};
  static constexpr In<Blob> kB{"b", "second input", PortFlags::kOptional};
  static constexpr Out<Blob> kOut{"out", "combined"};
  static constexpr Param<double> kCost{"cost_us", 0.0, Range{0, 1e6}, "spin per call"};
  MOODFLOW_NODE_SPEC(kA, kB, kOut, kCost);
  Status open(OpenContext& ctx) override {
    cost_ = static_cast<std::int64_t>(ctx.param(kCost) * 1000);
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    const std::int64_t until = monotonic_now_ns() + cost_;
    while (monotonic_now_ns() < until) {
    }
    const Blob* a = ctx.get(kA);
    const Blob* b = ctx.get(kB);
    Blob o;
    o.value = mix(mix(a ? a->value : 1, b ? b->value : 2), static_cast<std::uint64_t>(ctx.timestamp()));
    if (b) o.value = mix(o.value, static_cast<std::uint64_t>(ctx.packet(kB)->timestamp()));
    // index: the timestamp of the b packet joined here (UINT64_MAX: none), for tests to check.
    o.index = b ? static_cast<std::uint64_t>(ctx.packet(kB)->timestamp()) : UINT64_MAX;
    if (a == nullptr) o.index ^= 0x8000000000000000ull;  // mark sets without a
    ctx.emit(kOut, std::move(o));
    return Status::ok();
  }

 private:
  std::int64_t cost_ = 0;
};
MOODFLOW_REGISTER_NODE(test_mix, TestMix);

// Emits only packets whose index is not a multiple of `every` (the others produce nothing, but the
// timestamp bound still advances).
class TestSparse final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: drops every n-th packet without emitting";
  static constexpr In<Blob> kIn{"in", "Blob"};
  static constexpr Out<Blob> kOut{"out", "Blob"};
  static constexpr Param<std::int64_t> kEvery{"every", 3, Range{1, 1e9}, "drop index % every == 0"};
  MOODFLOW_NODE_SPEC(kIn, kOut, kEvery);
  Status open(OpenContext& ctx) override {
    every_ = static_cast<std::uint64_t>(ctx.param(kEvery));
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    const Blob* b = ctx.get(kIn);
    if (b && b->index % every_ != 0) ctx.forward(kOut, *ctx.packet(kIn));
    return Status::ok();
  }

 private:
  std::uint64_t every_ = 3;
};
MOODFLOW_REGISTER_NODE(test_sparse, TestSparse);

// Forwards Blobs, marking those whose index is a positive multiple of `every` as the first of a new pass (as a looped
// file's source does).
class TestLoopMark final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: marks every n-th packet as a restart";
  static constexpr In<Blob> kIn{"in", "Blob"};
  static constexpr Out<Blob> kOut{"out", "Blob"};
  static constexpr Param<std::int64_t> kEvery{"every", 25, Range{1, 1e9}, "restart at index % every == 0 (index > 0)"};
  MOODFLOW_NODE_SPEC(kIn, kOut, kEvery);
  Status open(OpenContext& ctx) override {
    every_ = static_cast<std::uint64_t>(ctx.param(kEvery));
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    const Blob* b = ctx.get(kIn);
    if (b == nullptr) return Status::ok();
    ctx.mark_restart(b->index > 0 && b->index % every_ == 0);
    ctx.forward(kOut, *ctx.packet(kIn));
    return Status::ok();
  }

 private:
  std::uint64_t every_ = 25;
};
MOODFLOW_REGISTER_NODE(test_loop_mark, TestLoopMark);

// Records under `key`, per input set: value = 1 if restart() was called just before this call, + 2 if the context
// says the set restarts, + 4 if the packet itself has the bit; index = the Blob's index.
class TestRestartRecord final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: records restarts";
  static constexpr In<AnyPacket> kIn{"in", "any"};
  static constexpr Param<std::string> kKey{"key", Required{}, "TestStore key"};
  MOODFLOW_NODE_SPEC(kIn, kKey);
  Status open(OpenContext& ctx) override {
    key_ = ctx.param(kKey);
    return Status::ok();
  }
  void restart() override { hooked_ = true; }
  Status process(ProcessContext& ctx) override {
    const Packet* p = ctx.packet(kIn);
    if (p == nullptr) return Status::ok();
    const Blob* b = p->get_if<Blob>();
    const std::uint64_t v = (hooked_ ? 1 : 0) | (ctx.restart() ? 2 : 0) | (p->restart() ? 4 : 0);
    hooked_ = false;
    TestStore::get().add(key_, {p->timestamp(), v, b ? b->index : 0});
    return Status::ok();
  }

 private:
  std::string key_;
  bool hooked_ = false;
};
MOODFLOW_REGISTER_NODE(test_restart_record, TestRestartRecord);

// Records (timestamp, value) of every packet under `key` in TestStore.
class TestRecord final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: records what arrives";
  static constexpr In<AnyPacket> kIn{"in", "any"};
  static constexpr Param<std::string> kKey{"key", Required{}, "TestStore key"};
  static constexpr Param<double> kCost{"cost_us", 0.0, Range{0, 1e6}, "sleep per call"};
  static constexpr Param<std::vector<double>> kWeights{"weights", std::monostate{}, Range{0, 10}, "a number list (validation tests)"};
  MOODFLOW_NODE_SPEC(kIn, kKey, kCost, kWeights);
  Status open(OpenContext& ctx) override {
    key_ = ctx.param(kKey);
    cost_ = static_cast<std::int64_t>(ctx.param(kCost) * 1000);
    TestStore::get().opened(key_);
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    if (cost_) sleep_until_ns(monotonic_now_ns() + cost_);
    const Packet* p = ctx.packet(kIn);
    if (p == nullptr) return Status::ok();
    const Blob* b = p->get_if<Blob>();
    TestStore::get().add(key_, {p->timestamp(), b ? b->value : 0, b ? b->index : 0});
    return Status::ok();
  }
  Status close() override {
    TestStore::get().closed(key_);
    return Status::ok();
  }

 private:
  std::string key_;
  std::int64_t cost_ = 0;
};
MOODFLOW_REGISTER_NODE(test_record, TestRecord);

// Asks for the live statistics at open; records, per packet, the calls the live figures show for node `watch`
// (value) and the refreshes taken so far (index), under `key`.
class TestLiveStats final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: reads the live statistics while the graph runs";
  static constexpr In<AnyPacket> kIn{"in", "any"};
  static constexpr Param<std::string> kKey{"key", Required{}, "TestStore key"};
  static constexpr Param<std::string> kWatch{"watch", Required{}, "the node whose figures are recorded"};
  MOODFLOW_NODE_SPEC(kIn, kKey, kWatch);
  Status open(OpenContext& ctx) override {
    key_ = ctx.param(kKey);
    watch_ = ctx.param(kWatch);
    live_ = ctx.live_stats();
    return live_ ? Status::ok() : internal_error("no live statistics");
  }
  Status process(ProcessContext& ctx) override {
    for (const auto& r : live_->rows()) {
      if (r.id == watch_) TestStore::get().add(key_, {ctx.timestamp(), r.figures.calls, live_->version()});
    }
    return Status::ok();
  }

 private:
  std::string key_, watch_;
  std::shared_ptr<const LiveStats> live_;
};
MOODFLOW_REGISTER_NODE(test_live_stats, TestLiveStats);

// Forwards packets; at timestamps >= fail_at it returns an error, throws, or (open) fails to open.
class TestFail final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: fails on purpose";
  static constexpr In<AnyPacket> kIn{"in", "any"};
  static constexpr Out<AnyPacket> kOut{"out", "the same", "in"};
  static constexpr Param<double> kAt{"fail_at", 0.0, Range{0, 1e9}, "fail from this timestamp on (s)"};
  enum class How { kStatus, kThrow, kOpen, kEos, kStop };
  static constexpr ChoiceParam kHow{"how",
                                    How::kStatus,
                                    {{"status", How::kStatus},
                                     {"throw", How::kThrow},
                                     {"open", How::kOpen},
                                     {"eos", How::kEos},
                                     {"stop", How::kStop}},
                                    "how to fail (stop: ask the run to stop, and go on forwarding)"};
  static constexpr Param<std::string> kKey{"key", "fail", "TestStore key for open/close counts"};
  MOODFLOW_NODE_SPEC(kIn, kOut, kAt, kHow, kKey);
  Status open(OpenContext& ctx) override {
    at_ = ts::from_seconds(ctx.param(kAt));
    how_ = ctx.param(kHow);
    key_ = ctx.param(kKey);
    TestStore::get().opened(key_);
    if (how_ == How::kOpen) return not_found("the device /dev/nothing is not there");
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    if (how_ == How::kStop) {
      if (ctx.timestamp() >= at_) ctx.request_stop();
    } else if (ctx.timestamp() >= at_) {
      if (how_ == How::kThrow) throw std::runtime_error("library exploded");
      if (how_ == How::kEos) return Status::end_of_stream();
      return data_loss("frame is corrupt");
    }
    if (const Packet* p = ctx.packet(kIn)) ctx.forward(kOut, *p);
    return Status::ok();
  }
  Status close() override {
    TestStore::get().closed(key_);
    return Status::ok();
  }

 private:
  Timestamp at_ = 0;
  How how_ = How::kStatus;
  std::string key_;
};
MOODFLOW_REGISTER_NODE(test_fail, TestFail);

// Takes a TestFrame (for port type checks).
class TestFrameSink final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: consumes TestFrame";
  static constexpr In<TestFrame> kIn{"frames", "TestFrame"};
  MOODFLOW_NODE_SPEC(kIn);
  Status process(ProcessContext&) override { return Status::ok(); }
};
MOODFLOW_REGISTER_NODE(test_frame_sink, TestFrameSink);

// Holds the last `hold` packets back, emitting each when `hold` newer ones have arrived, and the rest
// on finish() (a decoder's lag).
class TestTail final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: holds packets back until finish()";
  static constexpr NodeTraits kTraits{.holds_back = true};
  static constexpr In<Blob> kIn{"in", "Blob"};
  static constexpr Out<Blob> kOut{"out", "Blob, `hold` behind"};
  static constexpr Param<std::int64_t> kHold{"hold", 1, Range{1, 1000}, "packets held back"};
  MOODFLOW_NODE_SPEC(kIn, kOut, kHold);
  Status open(OpenContext& ctx) override {
    hold_ = static_cast<std::size_t>(ctx.param(kHold));
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    held_.push_back(*ctx.packet(kIn));
    if (held_.size() > hold_) {
      ctx.forward(kOut, std::move(held_.front()));
      held_.erase(held_.begin());
    }
    ctx.advance(kOut, held_.front().timestamp());
    return Status::ok();
  }
  Status finish(ProcessContext& ctx) override {
    for (auto& p : held_) ctx.forward(kOut, std::move(p));
    held_.clear();
    return Status::ok();
  }

 private:
  std::size_t hold_ = 1;
  std::vector<Packet> held_;
};
MOODFLOW_REGISTER_NODE(test_tail, TestTail);

// Uses a parameter or a port that its spec does not list (the trap Registry.AnUndeclared... checks).
class TestUndeclared final : public Node {
 public:
  static constexpr std::string_view kDoc = "test: uses a parameter or port missing from its spec";
  static constexpr In<Blob> kIn{"in", "Blob"};
  static constexpr Param<std::string> kUse{"use", "param", "param | input | output: what to use undeclared"};
  MOODFLOW_NODE_SPEC(kIn, kUse);
  Status open(OpenContext& ctx) override {
    use_ = ctx.param(kUse);
    if (use_ == "param") (void)ctx.param(kMissing);
    return Status::ok();
  }
  Status process(ProcessContext& ctx) override {
    if (use_ == "input") (void)ctx.get(kMissingIn);
    if (use_ == "output") ctx.emit(kMissingOut, Blob{});
    return Status::ok();
  }

 private:
  static constexpr Param<double> kMissing{"missing", 1.0, "not in the spec"};
  static constexpr In<Blob> kMissingIn{"missing_input", "not in the spec"};
  static constexpr Out<Blob> kMissingOut{"missing_output", "not in the spec"};
  std::string use_;
};
MOODFLOW_REGISTER_NODE(test_undeclared, TestUndeclared);

}  // namespace moodflow::test
