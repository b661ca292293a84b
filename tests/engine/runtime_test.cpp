// The runtime, run for real (threads, queues): determinism across thread counts, timestamp bounds,
// end of stream, errors and their policies, interrupts, live drop accounting, back-pressure, tracing.
#include <gtest/gtest.h>
#include <chrono>
#include <atomic>
#include <bit>

#include <filesystem>
#include <fstream>
#include <fmt/format.h>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "moodflow/graph.hpp"
#include "scheduler.hpp"
#include "moodflow/runtime.hpp"
#include "test_nodes.hpp"

namespace moodflow {
namespace {

using test::Record;
using test::TestStore;

Graph load(const std::string& text, std::vector<Override> ov = {}) {
  Diagnostics d;
  auto g = load_graph_string(text, "test.toml", ov, d);
  EXPECT_TRUE(g.has_value()) << d.format();
  return g ? *g : Graph{};
}

std::uint64_t digest(const std::vector<Record>& rs) {
  std::uint64_t h = 1469598103934665603ull;
  for (const auto& r : rs) {
    for (std::uint64_t v : {static_cast<std::uint64_t>(r.ts), r.value, r.index}) h = (h ^ v) * 1099511628211ull;
  }
  return h;
}

std::vector<Timestamp> source_ts(double rate, int count) {
  std::vector<Timestamp> v;
  for (int i = 0; i < count; ++i) v.push_back(static_cast<Timestamp>(std::llround(i * 1e6 / rate)));
  return v;
}

// Two sources at unrelated rates, joined three ways, with a sparse branch, held-back packets and fan-out.
const char* kJoinGraph = R"(
mode = "replay"
capacity = 8
[[node]]
id = "a"
type = "synthetic_source"
rate = 1000
count = 600
[[node]]
id = "b"
type = "synthetic_source"
rate = 300
count = 180
seed = 7
[[node]]
id = "sparse"
type = "test_sparse"
every = 3
in = { in = "b.out" }
[[node]]
id = "exact"
type = "test_mix"
cost_us = 3
in = { a = "a.out", b = "sparse.out" }
[[node]]
id = "nearest"
type = "test_mix"
sync = "nearest"
cost_us = 2
in = { a = "a.out", b = "b.out" }
[[node]]
id = "latest"
type = "test_mix"
sync = "latest"
in = { a = "a.out", b = "b.out" }
[[node]]
id = "tail"
type = "test_tail"
hold = 5
in = { in = "latest.out" }
[[node]]
id = "p"
type = "passthrough"
in = { in = "exact.out" }
[[node]]
id = "r_exact"
type = "test_record"
key = "exact"
in = { in = "p.out" }
[[node]]
id = "r_nearest"
type = "test_record"
key = "nearest"
in = { in = "nearest.out" }
[[node]]
id = "r_latest"
type = "test_record"
key = "latest"
in = { in = "tail.out" }
)";

TEST(Runtime, JoinsAreCorrectAgainstABruteForceReference) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(kJoinGraph), {});
  ASSERT_TRUE(rep.errors.empty()) << rep.errors[0].format();
  const auto a = source_ts(1000, 600), b = source_ts(300, 180);
  std::set<Timestamp> b_sparse;
  for (std::size_t i = 0; i < b.size(); ++i) {
    if (i % 3 != 0) b_sparse.insert(b[i]);
  }
  // exact: one set per timestamp in either stream; b present only where the sparse stream has it.
  std::set<Timestamp> all(a.begin(), a.end());
  all.insert(b_sparse.begin(), b_sparse.end());
  auto ex = TestStore::get().records("exact");
  ASSERT_EQ(ex.size(), all.size());
  std::size_t k = 0;
  for (Timestamp t : all) {
    EXPECT_EQ(ex[k].ts, t);
    const bool has_a = std::binary_search(a.begin(), a.end(), t), has_b = b_sparse.count(t) > 0;
    std::uint64_t want = has_b ? static_cast<std::uint64_t>(t) : UINT64_MAX;
    if (!has_a) want ^= 0x8000000000000000ull;
    EXPECT_EQ(ex[k].index, want) << "t=" << t;
    ++k;
  }
  // nearest: every a, with the b nearest in time (ties to the earlier).
  auto ne = TestStore::get().records("nearest");
  ASSERT_EQ(ne.size(), a.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    Timestamp best = b[0];
    for (Timestamp tb : b) {
      if (std::llabs(tb - a[i]) < std::llabs(best - a[i])) best = tb;
    }
    EXPECT_EQ(ne[i].ts, a[i]);
    EXPECT_EQ(ne[i].index, static_cast<std::uint64_t>(best)) << "a=" << a[i];
  }
  // latest (settled in replay): the last b at or before each a; all of it through the held-back tail.
  auto la = TestStore::get().records("latest");
  ASSERT_EQ(la.size(), a.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    auto it = std::upper_bound(b.begin(), b.end(), a[i]);
    ASSERT_NE(it, b.begin());
    EXPECT_EQ(la[i].index, static_cast<std::uint64_t>(*(it - 1))) << "a=" << a[i];
  }
}

TEST(Runtime, ReplayOutputIsIdenticalForAnyThreadCountAndRun) {
  std::vector<std::uint64_t> digests;
  for (int run = 0; run < 12; ++run) {
    TestStore::get().clear();
    RunOptions o;
    o.threads = 1 << (run % 3);                // 1, 2, 4
    o.run_to_completion = (run / 3) % 2 == 0;  // on and off
    RunReport rep = run_graph(load(kJoinGraph), o);
    ASSERT_TRUE(rep.errors.empty());
    std::uint64_t d = 0;
    for (const char* key : {"exact", "nearest", "latest"}) d = d * 31 + digest(TestStore::get().records(key));
    digests.push_back(d);
  }
  for (auto d : digests) EXPECT_EQ(d, digests[0]);
}

const char* kFailGraph = R"(
[[node]]
id = "src"
type = "synthetic_source"
rate = 1000
count = 200
[[node]]
id = "f"
type = "test_fail"
fail_at = 0.05
key = "f"
in = { in = "src.out" }
[[node]]
id = "rec"
type = "test_record"
key = "rec"
in = { in = "f.out" }
)";

TEST(Runtime, ANodeErrorStopsTheGraphKeepingEverythingBeforeIt) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(kFailGraph), {});
  ASSERT_EQ(rep.errors.size(), 1u);
  const NodeError& e = rep.errors[0];
  EXPECT_EQ(e.node_id, "f");
  EXPECT_EQ(e.timestamp, 50'000);
  EXPECT_EQ(e.pos.line, 7);
  EXPECT_EQ(e.format(), "test.toml:7:1: error: node 'f' (test_fail) at t=0.050000 s: data loss: frame is corrupt");
  EXPECT_EQ(rep.exit_code(), 1);
  auto r = TestStore::get().records("rec");
  ASSERT_EQ(r.size(), 50u);  // every packet before the failure, in order
  for (std::size_t i = 0; i < r.size(); ++i) EXPECT_EQ(r[i].ts, static_cast<Timestamp>(i) * 1000);
  EXPECT_EQ(TestStore::get().close_count("rec"), 1);
  EXPECT_EQ(TestStore::get().close_count("f"), 1);
}

TEST(Runtime, OnErrorDropSkipsFailedSetsAndGoesOn) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(kFailGraph, {{"f.on_error", "\"drop\""}}), {});
  EXPECT_TRUE(rep.errors.empty());
  EXPECT_EQ(TestStore::get().records("rec").size(), 50u);
  for (const auto& n : rep.stats.nodes) {
    if (n.id == "f") {
      EXPECT_EQ(n.errors_dropped, 150u);
    }
  }
}

TEST(Runtime, ExceptionsBecomeNodeErrors) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(kFailGraph, {{"f.how", "throw"}}), {});
  ASSERT_EQ(rep.errors.size(), 1u);
  EXPECT_NE(rep.errors[0].format().find("internal error: exception: library exploded"), std::string::npos);
  EXPECT_EQ(TestStore::get().records("rec").size(), 50u);
}

TEST(Runtime, EndOfStreamFromAFilterEndsItsBranch) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(kFailGraph, {{"f.how", "eos"}}), {});
  EXPECT_TRUE(rep.errors.empty());
  EXPECT_EQ(TestStore::get().records("rec").size(), 50u);
}

TEST(Runtime, OpenFailureClosesWhatWasOpenedAndRunsNothing) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(kFailGraph, {{"f.how", "open"}}), {});
  ASSERT_EQ(rep.errors.size(), 1u);
  EXPECT_EQ(rep.errors[0].format(),
            "test.toml:7:1: error: node 'f' (test_fail): open failed: not found: the device /dev/nothing is not there");
  EXPECT_EQ(TestStore::get().open_count("f"), 1);
  EXPECT_EQ(TestStore::get().close_count("f"), 1);
  EXPECT_EQ(TestStore::get().open_count("rec"), 0);  // after f in topological order: never opened
  EXPECT_TRUE(TestStore::get().records("rec").empty());
}

// The packets node `id` emitted in a run (its statistics).
std::uint64_t emitted_by(const RunReport& rep, std::string_view id) {
  for (const auto& n : rep.stats.nodes) {
    if (n.id == id) return n.emitted;
  }
  return 0;
}

TEST(Runtime, InterruptDrainsAndClosesWithNoGaps) {
  TestStore::get().clear();
  std::atomic<bool> stop{false};
  RunOptions o;
  o.interrupt = &stop;
  Graph g = load(kFailGraph, {{"src.count", "0"}, {"f.fail_at", "1e9"}, {"rec.cost_us", "20"}});
  std::thread killer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
    stop = true;
  });
  RunReport rep = run_graph(g, o);
  killer.join();
  EXPECT_TRUE(rep.interrupted);
  EXPECT_TRUE(rep.errors.empty());
  auto r = TestStore::get().records("rec");
  ASSERT_GT(r.size(), 10u);
  for (std::size_t i = 0; i < r.size(); ++i) ASSERT_EQ(r[i].ts, static_cast<Timestamp>(i) * 1000);
  EXPECT_EQ(r.size(), emitted_by(rep, "src"));  // everything emitted before the stop reached the sink
  EXPECT_EQ(TestStore::get().close_count("rec"), 1);
}

// A node's request_stop() (a window's q) ends the run as an interrupt does, without an error: everything emitted
// reaches the sink, every node closes, and the run is not reported interrupted.
TEST(Runtime, ANodesStopRequestDrainsAndClosesWithoutAnError) {
  TestStore::get().clear();
  Graph g = load(kFailGraph, {{"src.count", "0"}, {"f.how", "stop"}, {"f.fail_at", "0.05"}, {"rec.cost_us", "20"}});
  // The source has no end: only the stop request ends this run, or the interrupt 10 s later (a failure).
  std::atomic<bool> backstop{false};
  RunOptions o;
  o.interrupt = &backstop;
  std::thread timer([&] {
    for (int i = 0; i < 1000 && !backstop.load(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    backstop = true;
  });
  RunReport rep = run_graph(g, o);
  backstop = true;
  timer.join();
  EXPECT_FALSE(rep.interrupted) << "the stop request did not end the run";
  EXPECT_TRUE(rep.errors.empty());
  auto r = TestStore::get().records("rec");
  ASSERT_GT(r.size(), 50u);
  for (std::size_t i = 0; i < r.size(); ++i) ASSERT_EQ(r[i].ts, static_cast<Timestamp>(i) * 1000);
  EXPECT_EQ(r.size(), emitted_by(rep, "src"));
  EXPECT_EQ(TestStore::get().close_count("f"), 1);
  EXPECT_EQ(TestStore::get().close_count("rec"), 1);
}

const char* kOverloadGraph = R"(
mode = "paced"
[[node]]
id = "src"
type = "synthetic_source"
rate = 1000
count = 300
[[node]]
id = "slow"
type = "busy"
cost_us = 4000
mode = "sleep"
in = { in = { from = "src.out", policy = "latest" } }
[[node]]
id = "sink"
type = "test_record"
key = "sink"
in = { in = "slow.out" }
)";

// The slow node fed by the source's thread (through its queue), then by a worker (which, under run-to-completion,
// hands packets straight into the slow node's input set when it holds it): the policy keeps to its bound both ways.
TEST(Runtime, LiveDropPoliciesCountEveryDrop) {
  for (const bool via_worker : {false, true})
  for (const char* policy : {"latest", "drop_oldest"}) {
    TestStore::get().clear();
    std::string text = kOverloadGraph;
    if (std::string(policy) == "drop_oldest") {
      text.replace(text.find("policy = \"latest\""), 17, "policy = \"drop_oldest\", capacity = 3");
    }
    if (via_worker) {
      text.replace(text.find("from = \"src.out\""), 16, "from = \"fwd.out\"");
      text += "[[node]]\nid = \"fwd\"\ntype = \"passthrough\"\nin = { in = \"src.out\" }\n";
    }
    SCOPED_TRACE(via_worker ? "fed by a worker" : "fed by the source");
    RunReport rep = run_graph(load(text), {});
    ASSERT_TRUE(rep.errors.empty());
    const NodeStats* slow = nullptr;
    for (const auto& n : rep.stats.nodes) {
      if (n.id == "slow") slow = &n;
    }
    ASSERT_NE(slow, nullptr);
    EXPECT_GT(slow->dropped, 100u) << policy;
    EXPECT_EQ(slow->calls + slow->dropped, 300u) << policy;  // each packet processed or counted as dropped
    EXPECT_EQ(TestStore::get().records("sink").size(), slow->calls) << policy;
  }
}

// Live statistics (LiveStats, what web_monitor shows): a node that asks for them at open sees them refreshed while
// the graph runs (about twice a second): the source's calls grow from refresh to refresh, never past its final count,
// and the last figures seen trail the run's final count by at most one refresh period (100 calls a second).
TEST(Runtime, LiveStatisticsAreRefreshedWhileTheGraphRuns) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(R"(
mode = "paced"
[[node]]
id = "src"
type = "synthetic_source"
rate = 100
count = 200
[[node]]
id = "watch"
type = "test_live_stats"
key = "live"
watch = "src"
in = { in = "src.out" }
)"), {});
  ASSERT_TRUE(rep.errors.empty());
  const auto seen = TestStore::get().records("live");
  ASSERT_EQ(seen.size(), 200u);
  std::uint64_t src_calls = 0;
  for (const auto& n : rep.stats.nodes) {
    if (n.id == "src") src_calls = n.calls;
  }
  std::set<std::uint64_t> distinct;
  for (std::size_t i = 0; i < seen.size(); ++i) {
    distinct.insert(seen[i].value);
    if (i > 0) {
      EXPECT_GE(seen[i].value, seen[i - 1].value) << "packet " << i;
    }
  }
  EXPECT_LE(seen.back().value, src_calls);
  EXPECT_GE(distinct.size(), 3u) << "refreshed during the 2 s run";
  EXPECT_GE(seen.back().value + 60, src_calls);
  EXPECT_GE(seen.back().index, 3u);
}

TEST(Runtime, ReplayBackPressureBoundsQueuesAndIsLossless) {
  TestStore::get().clear();
  Graph g = load(R"(
capacity = 4
[[node]]
id = "src"
type = "synthetic_source"
count = 300
[[node]]
id = "slow"
type = "busy"
cost_us = 100
in = { in = "src.out" }
[[node]]
id = "sink"
type = "test_record"
key = "sink"
in = { in = "slow.out" }
)");
  RunReport rep = run_graph(g, {});
  ASSERT_TRUE(rep.errors.empty());
  EXPECT_EQ(TestStore::get().records("sink").size(), 300u);
  // Only the source is throttled (nothing ever blocks a worker): it stops while any queue downstream of
  // it is full, and the node between can still empty its own full queue into the sink's, so a queue
  // holds at most capacity x (its distance from the source) = 8 here.
  for (const auto& n : rep.stats.nodes) {
    EXPECT_EQ(n.dropped, 0u);
    EXPECT_LE(n.max_queue_depth, n.id == "sink" ? 8 : 5) << n.id;
  }
  EXPECT_EQ(rep.stats.capacity_grows, 0u);
}

// The join waits for the held-back branch while the direct branch fills its queue and throttles the one source both
// branches come from.
constexpr const char* kHeldBackJoin = R"(
capacity = 4
[[node]]
id = "src"
type = "synthetic_source"
count = 100
[[node]]
id = "tail"
type = "test_tail"
hold = 20
in = { in = "src.out" }
[[node]]
id = "join"
type = "test_mix"
in = { a = "src.out", b = "tail.out" }
[[node]]
id = "sink"
type = "test_record"
key = "sink"
in = { in = "join.out" }
)";

TEST(Runtime, BackPressureDeadlockIsResolvedByGrowingQueues) {
  TestStore::get().clear();
  Graph g = load(kHeldBackJoin);
  RunReport rep = run_graph(g, {});
  ASSERT_TRUE(rep.errors.empty());
  EXPECT_EQ(TestStore::get().records("sink").size(), 100u);
  EXPECT_GT(rep.stats.capacity_grows, 0u);
}

TEST(Runtime, BackPressureDeadlockIsResolvedWhileAnUnrelatedSourceRuns) {
  // The same join, and beside it a source that never ends into its own sink: the deadlock is decided for the
  // stuck source's part of the graph, so the join gets every packet while the other source keeps running (it
  // used to wait for every source in the graph to be waiting). The run is stopped from outside once it has.
  TestStore::get().clear();
  Graph g = load(std::string(kHeldBackJoin) + R"(
[[node]]
id = "other"
type = "synthetic_source"
count = 0
[[node]]
id = "drain"
type = "null_sink"
in = { in = "other.out" }
)");
  std::atomic<bool> stop{false};
  RunOptions o;
  o.interrupt = &stop;
  RunReport rep;
  std::thread t([&] { rep = run_graph(g, o); });
  // Until the join's sink has all 100 (or a generous minute: the old behaviour never got there).
  for (int i = 0; i < 6000 && TestStore::get().records("sink").size() < 100; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  const std::size_t got = TestStore::get().records("sink").size();
  stop = true;
  t.join();
  EXPECT_EQ(got, 100u);
  EXPECT_GT(rep.stats.capacity_grows, 0u);
}

// Run-to-completion: a chain of worker nodes (none inline) fed as fast as back-pressure allows. With it, a packet goes
// down the chain on the worker that took it: its five calls on one thread, for all but a few packets. Without it, a consumer whose
// producer has more to do is handed to the other worker, so packets cross threads.
TEST(Runtime, AWorkerRunsTheConsumerItMakesReadyNext) {
  std::string g = "mode = \"replay\"\nthreads = 2\ncapacity = 8\n[[node]]\nid = \"src\"\ntype = \"synthetic_source\"\n"
                  "rate = 1000\ncount = 3000\n";
  std::string prev = "src";
  for (int i = 1; i <= 4; ++i) {
    g += fmt::format("[[node]]\nid = \"p{}\"\ntype = \"passthrough\"\ninline = false\nin = {{ in = \"{}.out\" }}\n", i, prev);
    prev = fmt::format("p{}", i);
  }
  g += "[[node]]\nid = \"sink\"\ntype = \"null_sink\"\ninline = false\nin = { in = \"p4.out\" }\n";
  auto crossing = [&](bool rtc) {
    const std::string path = (std::filesystem::temp_directory_path() / "moodflow_rtc_test.json").string();
    RunOptions o;
    o.trace_path = path;
    o.run_to_completion = rtc;
    RunReport rep = run_graph(load(g), o);
    EXPECT_TRUE(rep.errors.empty());
    std::ifstream f(path);
    const nlohmann::json j = nlohmann::json::parse(f);
    std::map<std::int64_t, std::set<int>> threads;  // per packet (media time): the threads its stages ran on
    for (const auto& ev : j["traceEvents"]) {
      if (ev["ph"] != "X" || ev["name"] == "src" || !ev.contains("args")) continue;
      threads[ev["args"]["media_ts_us"].get<std::int64_t>()].insert(ev["tid"].get<int>());
    }
    std::filesystem::remove(path);
    EXPECT_EQ(threads.size(), 3000u);
    int crossed = 0;
    for (const auto& [t, tids] : threads) crossed += tids.size() > 1;
    return crossed;
  };
  const int on = crossing(true), off = crossing(false);
  // Unloaded, none cross. A packet can when its consumer is still busy with the one before on the other worker (it
  // then waits in the queue for that run): on a machine busy with other tests, 12 of 3000 were seen.
  EXPECT_LE(on, 30) << "packets whose chain ran on more than one thread (at most 1%)";
  // Unloaded, several hundred cross; on a machine busy with other tests the second worker rarely gets a core, so
  // only some do (26 seen): any is enough to show the runs do take both workers.
  EXPECT_GT(off, 0) << "without run-to-completion, packets cross threads (so the check above can fail)";
}

// The restart bit: a node marks a packet as the first of a new pass; the runtime carries it to what every node
// downstream emits from that input set (a passthrough on the pool, a join that makes a new packet) and calls their
// restart() hook just before it. Every marked packet, and no other, arrives marked, hooked, in replay and live.
const char* kRestartGraph = R"(
[[node]]
id = "src"
type = "synthetic_source"
rate = 1000
count = 200
[[node]]
id = "other"
type = "synthetic_source"
rate = 1000
count = 200
seed = 3
[[node]]
id = "mark"
type = "test_loop_mark"
every = 40
in = { in = "src.out" }
[[node]]
id = "p"
type = "passthrough"
inline = false
in = { in = "mark.out" }
[[node]]
id = "join"
type = "test_mix"
in = { a = "p.out", b = "other.out" }
[[node]]
id = "after_p"
type = "test_restart_record"
key = "after_p"
in = { in = "p.out" }
[[node]]
id = "after_join"
type = "test_restart_record"
key = "after_join"
in = { in = "join.out" }
)";

TEST(Runtime, ARestartBitReachesEveryNodeDownstreamWithItsHook) {
  for (const char* mode : {"replay", "paced"}) {
    TestStore::get().clear();
    RunReport rep = run_graph(load(kRestartGraph, {{"mode", mode}}));
    ASSERT_TRUE(rep.errors.empty()) << mode;
    for (const char* key : {"after_p", "after_join"}) {
      const auto rs = TestStore::get().records(key);
      ASSERT_EQ(rs.size(), 200u) << mode << " " << key;
      for (std::size_t i = 0; i < rs.size(); ++i) {
        const bool restart = i > 0 && i % 40 == 0;
        EXPECT_EQ(rs[i].value, restart ? 7u : 0u) << mode << " " << key << " packet " << i;
      }
    }
  }
}

// Run-to-completion keeps a fan-out's branches apart: a worker runs one consumer next itself and hands the others to
// the pool first. Here the first consumer in the graph sleeps 5 ms a call; the second branch's latency must not
// contain it (it would, about 5 ms, were the consumers run one after the other on the worker).
TEST(Runtime, AFanOutsOtherBranchesDoNotWaitForTheOneRunNext) {
  const char* graph = R"(
mode = "paced"
threads = 2
[[node]]
id = "src"
type = "synthetic_source"
rate = 100
count = 100
[[node]]
id = "p"
type = "passthrough"
inline = false
in = { in = "src.out" }
[[node]]
id = "heavy"
type = "test_record"
key = "heavy"
cost_us = 5000
inline = false
in = { in = "p.out" }
[[node]]
id = "light"
type = "test_record"
key = "light"
inline = false
in = { in = "p.out" }
)";
  TestStore::get().clear();
  RunReport rep = run_graph(load(graph));
  ASSERT_TRUE(rep.errors.empty());
  std::map<std::string, std::int64_t> p50;
  for (const auto& n : rep.stats.nodes) p50[n.id] = n.latency_ns.quantile(0.5);
  EXPECT_GE(p50["heavy"], 5'000'000) << "the heavy branch's own latency includes its 5 ms";
  EXPECT_LT(p50["light"], 2'000'000) << "the light branch waited for the heavy one";
}

// The statistics' sampling follows a node's cost: a 10 µs node is timed on every call and every packet queued for it
// is stamped for its wait; a passthrough (tens of ns) is timed on far fewer (one in up to 256 in replay). Every call
// is counted either way.
TEST(Runtime, StatisticsTimeCostlyCallsAlwaysAndSampleCheapOnes) {
  TestStore::get().clear();
  RunReport rep = run_graph(load(R"(
mode = "replay"
[[node]]
id = "src"
type = "synthetic_source"
count = 5000
[[node]]
id = "p"
type = "passthrough"
in = { in = "src.out" }
[[node]]
id = "slow"
type = "busy"
cost_us = 10
in = { in = "p.out" }
[[node]]
id = "sink"
type = "null_sink"
in = { in = "slow.out" }
)"));
  ASSERT_TRUE(rep.errors.empty());
  std::map<std::string, const NodeStats*> by;
  for (const auto& n : rep.stats.nodes) by[n.id] = &n;
  ASSERT_TRUE(by.count("p") && by.count("slow"));
  EXPECT_EQ(by["p"]->calls, 5000u);
  EXPECT_EQ(by["slow"]->calls, 5000u);
  EXPECT_EQ(by["slow"]->compute_ns.count(), 5000u) << "a 10 µs call is timed every time";
  EXPECT_EQ(by["slow"]->wait_ns.count(), 5000u) << "every packet queued for a 10 µs node is stamped";
  EXPECT_GE(by["slow"]->compute_ns.quantile(0.5), 10'000);
  EXPECT_GE(by["p"]->compute_ns.count(), 1u);
  // Its period follows its measured cost: at most kSampleCostTicks × 100 over its ticks (a TSC of at most 5 GHz),
  // so the slower calls under a sanitizer are sampled more often.
  const auto p50_ns = static_cast<std::uint64_t>(std::max<std::int64_t>(1, by["p"]->compute_ns.quantile(0.5)));
  const std::uint64_t every = std::bit_floor(std::clamp<std::uint64_t>(
      static_cast<std::uint64_t>(detail::kSampleCostTicks) * 100 / (5 * p50_ns), 1, detail::kMaxSampleEvery));
  EXPECT_LE(by["p"]->compute_ns.count(), 3 * 5000 / (2 * every) + 10) << "a passthrough's calls are sampled";
  std::printf("passthrough: %llu of 5000 calls timed, p50 %lld ns\n",
              static_cast<unsigned long long>(by["p"]->compute_ns.count()),
              static_cast<long long>(by["p"]->compute_ns.quantile(0.5)));
}

TEST(Runtime, WritesAChromeTrace) {
  TestStore::get().clear();
  const std::string path = (std::filesystem::temp_directory_path() / "moodflow_trace_test.json").string();
  RunOptions o;
  o.trace_path = path;
  RunReport rep = run_graph(load(kFailGraph, {{"f.fail_at", "1e9"}}), o);
  ASSERT_TRUE(rep.errors.empty());
  std::ifstream f(path);
  nlohmann::json j = nlohmann::json::parse(f);
  std::map<std::string, int> per_node;
  int threads = 0;
  for (const auto& ev : j["traceEvents"]) {
    if (ev["ph"] == "X") per_node[ev["name"].get<std::string>()]++;
    if (ev["ph"] == "M") threads++;
  }
  EXPECT_EQ(per_node["rec"], 200);
  EXPECT_EQ(per_node["f"], 200);
  EXPECT_GE(per_node["src"], 200);
  EXPECT_GE(threads, 2);
  for (const auto& n : rep.stats.nodes) {
    if (n.id == "rec") {
      EXPECT_EQ(n.latency_ns.count(), 200u);
      EXPECT_EQ(n.compute_ns.count(), 200u);
    }
  }
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace moodflow
