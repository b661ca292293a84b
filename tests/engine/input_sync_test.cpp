// Input-set formation (engine/input_sync.hpp), checked against sets worked out by hand, and the node
// harness built on it.
#include <gtest/gtest.h>

#include "input_sync.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/blob.hpp"
#include "test_nodes.hpp"

namespace moodflow {
namespace {

using detail::SyncInput;
using test::TestStore;

struct Sync {
  explicit Sync(std::size_t n, SyncPolicy p, bool live = false) : in(n), set(n), policy(p), live(live) {
    for (auto& s : in) s.connected = true;
  }
  void push(std::size_t i, Timestamp t) { in[i].push({Packet::make<Blob>(t, Blob{static_cast<std::uint64_t>(t)}), 0}); }
  void bound(std::size_t i, Timestamp b) { in[i].bound = std::max(in[i].bound, b); }
  // The next set as {t, ts of input 0, ts of input 1, ...} (-1 where absent), or {} when none is ready.
  std::vector<Timestamp> next() {
    Timestamp t;
    std::int64_t entry;
    if (!detail::next_input_set(in, policy, live, set.data(), t, entry, [](int, const detail::QEntry&) {})) return {};
    std::vector<Timestamp> r{t};
    for (auto& p : set) r.push_back(p.empty() ? -1 : p.timestamp());
    return r;
  }
  std::vector<SyncInput> in;
  std::vector<Packet> set;
  SyncPolicy policy;
  bool live;
};

using V = std::vector<Timestamp>;

TEST(ExactSync, WaitsForEveryBoundThenDeliversPartialSets) {
  Sync s(2, SyncPolicy::kExact);
  s.push(0, 10);
  EXPECT_EQ(s.next(), V{});  // input 1 might still send t=10
  s.bound(1, 10);
  EXPECT_EQ(s.next(), V{});  // bound 10 means "nothing below 10": 10 itself may come
  s.push(1, 10);
  EXPECT_EQ(s.next(), (V{10, 10, 10}));
  s.push(0, 20);
  s.push(1, 30);
  EXPECT_EQ(s.next(), (V{20, 20, -1}));  // input 1's next is 30: nothing at 20
  s.push(0, 30);
  EXPECT_EQ(s.next(), (V{30, 30, 30}));
  EXPECT_EQ(s.next(), V{});
}

TEST(ExactSync, AnAdvancedBoundWithoutPacketsUnblocks) {
  Sync s(2, SyncPolicy::kExact);
  s.push(0, 5);
  s.push(0, 6);
  s.bound(1, 6);  // e.g. a tracker that lost the face at 5 and said so by advancing its bound
  EXPECT_EQ(s.next(), (V{5, 5, -1}));
  EXPECT_EQ(s.next(), V{});
  s.bound(1, ts::kDone);
  EXPECT_EQ(s.next(), (V{6, 6, -1}));
  EXPECT_FALSE(detail::inputs_finished(s.in, SyncPolicy::kExact));
  s.bound(0, ts::kDone);
  EXPECT_TRUE(detail::inputs_finished(s.in, SyncPolicy::kExact));
}

TEST(NearestSync, PicksTheNearestOnceSettled) {
  Sync s(2, SyncPolicy::kNearest);
  s.push(1, 0);
  s.push(1, 30);
  s.push(0, 12);            // nearer 0 (12) than 30 (18)
  s.push(0, 16);            // nearer 30 (14) than 0 (16)
  EXPECT_EQ(s.next(), (V{12, 12, 0}));
  EXPECT_EQ(s.next(), (V{16, 16, 30}));
  s.push(0, 40);            // 30 is 10 away; a packet at >= bound could be nearer until bound >= 50
  EXPECT_EQ(s.next(), V{});
  s.bound(1, 49);
  EXPECT_EQ(s.next(), V{});
  s.bound(1, 50);           // now anything new is >= 10 away: a tie goes to the earlier packet
  EXPECT_EQ(s.next(), (V{40, 40, 30}));
}

TEST(NearestSync, WaitsWhileTheOtherStreamHasNothingYet) {
  Sync s(2, SyncPolicy::kNearest);
  s.push(0, 10);
  s.bound(1, 1000);
  EXPECT_EQ(s.next(), V{});  // the first packet on input 1, whenever it comes, is the nearest
  s.bound(1, ts::kDone);
  EXPECT_EQ(s.next(), (V{10, 10, -1}));
}

TEST(LatestSync, ReplayIsSettledLiveDoesNotWait) {
  Sync r(2, SyncPolicy::kLatest, /*live=*/false);
  r.push(1, 5);
  r.push(0, 10);
  EXPECT_EQ(r.next(), V{});  // replay: a packet at 6..10 may still arrive on input 1
  r.push(1, 11);
  EXPECT_EQ(r.next(), (V{10, 10, 5}));
  r.push(0, 20);
  r.bound(1, 21);
  EXPECT_EQ(r.next(), (V{20, 20, 11}));

  Sync l(2, SyncPolicy::kLatest, /*live=*/true);
  l.push(0, 10);
  EXPECT_EQ(l.next(), (V{10, 10, -1}));
  l.push(1, 3);
  l.push(1, 4);
  l.push(0, 11);
  EXPECT_EQ(l.next(), (V{11, 11, 4}));
}

TEST(Harness, PassthroughForwardsAndSharesPayloads) {
  auto h = testing::NodeHarness::create("passthrough");
  ASSERT_TRUE(h) << h.status().message();
  auto& n = **h;
  ASSERT_TRUE(n.open());
  Packet p = Packet::make<Blob>(7, Blob{1, 2, {}});
  n.push("in", p);
  ASSERT_TRUE(n.run());
  ASSERT_EQ(n.output("out").size(), 1u);
  EXPECT_EQ(n.output("out")[0].timestamp(), 7);
  EXPECT_EQ(&n.output("out")[0].get<Blob>(), &p.get<Blob>());
  EXPECT_EQ(n.output_bound("out"), 8);
  ASSERT_TRUE(n.finish());
  EXPECT_EQ(n.output_bound("out"), ts::kDone);
}

TEST(Harness, ARestartPacketCallsTheHookAndMarksWhatIsEmitted) {
  auto h = testing::NodeHarness::create("passthrough");
  ASSERT_TRUE(h) << h.status().message();
  ASSERT_TRUE((*h)->open());
  Packet marked = Packet::make<Blob>(8, Blob{2, 3, {}});
  marked.set_restart(true);
  (*h)->push("in", Packet::make<Blob>(7, Blob{1, 2, {}}));
  (*h)->push("in", marked);
  (*h)->push("in", Packet::make<Blob>(9, Blob{3, 4, {}}));
  for (int i = 0; i < 3; ++i) ASSERT_TRUE((*h)->run());
  const auto& out = (*h)->output("out");
  ASSERT_EQ(out.size(), 3u);
  EXPECT_FALSE(out[0].restart());
  EXPECT_TRUE(out[1].restart()) << "carried from the input set to what it emits";
  EXPECT_FALSE(out[2].restart());
  EXPECT_EQ(out[1].seq(), 1u) << "the bit leaves the sequence number alone";
  TestStore::get().clear();
  auto r = testing::NodeHarness::create("test_restart_record", "key = \"h\"");
  ASSERT_TRUE(r) << r.status().message();
  ASSERT_TRUE((*r)->open());
  for (const Packet& p : out) {
    (*r)->push("in", p);
    ASSERT_TRUE((*r)->run());
  }
  const auto rs = TestStore::get().records("h");
  ASSERT_EQ(rs.size(), 3u);
  EXPECT_EQ(rs[0].value, 0u);
  EXPECT_EQ(rs[1].value, 7u) << "hook called, the context and the packet say restart";
  EXPECT_EQ(rs[2].value, 0u);
}

TEST(Harness, RejectsParametersLikeAGraphFile) {
  auto h = testing::NodeHarness::create("synthetic_source", "rate = -1\nrat = 2");
  ASSERT_FALSE(h);
  EXPECT_NE(h.status().message().find("'rate' of node 'node' = -1 is out of range 0.001 .. 10000000"),
            std::string::npos)
      << h.status().message();
  EXPECT_NE(h.status().message().find("no parameter 'rat' (did you mean 'rate'?)"), std::string::npos);
}

TEST(Harness, SyntheticSourceTimestampsFollowTheRate) {
  auto h = testing::NodeHarness::create("synthetic_source", "rate = 30\ncount = 4\nstart = 1.0");
  ASSERT_TRUE(h) << h.status().message();
  auto& n = **h;
  ASSERT_TRUE(n.open());
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(n.run());
  EXPECT_TRUE(n.run().is_end_of_stream());
  const auto& out = n.output("out");
  ASSERT_EQ(out.size(), 4u);
  const Timestamp expected[] = {1'000'000, 1'033'333, 1'066'667, 1'100'000};
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(out[static_cast<std::size_t>(i)].timestamp(), expected[i]);
    EXPECT_EQ(out[static_cast<std::size_t>(i)].get<Blob>().index, static_cast<std::uint64_t>(i));
  }
}

TEST(Harness, HeldBackPacketsComeOutOnFinish) {
  auto h = testing::NodeHarness::create("test_tail");
  ASSERT_TRUE(h);
  auto& n = **h;
  ASSERT_TRUE(n.open());
  for (Timestamp t : {10, 20, 30}) n.push<Blob>("in", t, Blob{});
  ASSERT_TRUE(n.run());
  EXPECT_EQ(n.output("out").size(), 2u);
  EXPECT_EQ(n.output_bound("out"), 30);  // advanced by the node itself, not to 31
  ASSERT_TRUE(n.finish());
  ASSERT_EQ(n.output("out").size(), 3u);
  EXPECT_EQ(n.output("out")[2].timestamp(), 30);
}

TEST(Harness, NonMonotonicEmitIsAnError) {
  auto h = testing::NodeHarness::create("passthrough");
  ASSERT_TRUE(h);
  auto& n = **h;
  ASSERT_TRUE(n.open());
  n.push<Blob>("in", 10, Blob{});
  ASSERT_TRUE(n.run());
  n.push<Blob>("in", 5, Blob{});  // a broken upstream: time went backwards
  Status st = n.run();
  EXPECT_EQ(st.code(), StatusCode::kInternal);
  EXPECT_NE(st.message().find("timestamps must increase"), std::string::npos) << st.message();
  EXPECT_EQ(n.output("out").size(), 1u);
}

}  // namespace
}  // namespace moodflow
