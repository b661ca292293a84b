// Graph validation: the bad-graph corpus (tests/engine/bad_graphs/NAME.toml, optional NAME.set with one
// --set override per line, or "--arg name=value") must produce exactly NAME.expected; and good graphs resolve as
// documented.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "moodflow/graph.hpp"

namespace moodflow {
namespace {

namespace fs = std::filesystem;
const fs::path kCorpus = fs::path(MOODFLOW_SOURCE_DIR) / "tests/engine/bad_graphs";

std::string read(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::vector<std::string> corpus() {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(kCorpus)) {
    if (e.path().extension() == ".toml") names.push_back(e.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  return names;
}

class BadGraph : public ::testing::TestWithParam<std::string> {};

TEST_P(BadGraph, ReportsExactlyTheExpectedDiagnostics) {
  const std::string name = GetParam();
  std::vector<Override> overrides;
  if (fs::exists(kCorpus / (name + ".set"))) {
    std::istringstream sets(read(kCorpus / (name + ".set")));
    for (std::string line; std::getline(sets, line);) {
      if (line.empty()) continue;
      auto o = line.rfind("--arg ", 0) == 0 ? parse_arg(line.substr(6)) : parse_override(line);
      ASSERT_TRUE(o) << line;
      overrides.push_back(*o);
    }
  }
  Diagnostics d;
  auto g = load_graph_string(read(kCorpus / (name + ".toml")), name + ".toml", overrides, d);
  EXPECT_FALSE(g.has_value());
  ASSERT_TRUE(fs::exists(kCorpus / (name + ".expected"))) << "missing " << name << ".expected; got:\n" << d.format();
  EXPECT_EQ(d.format(), read(kCorpus / (name + ".expected")));
}

INSTANTIATE_TEST_SUITE_P(Corpus, BadGraph, ::testing::ValuesIn(corpus()),
                         [](const auto& info) { return info.param; });

TEST(GoodGraph, ResolvesDefaultsConnectionsOrderAndTypes) {
  const char* text = R"(
description = "two sources joined"
mode = "live"
threads = 3
capacity = 4
[[node]]
id = "sink"
type = "test_record"
key = "k"
in = { in = { from = "mix.out", policy = "latest", capacity = 2 } }
[[node]]
id = "mix"
type = "test_mix"
sync = "nearest"
on_error = "drop"
in = { a = "p.out", b = "b.out" }
[[node]]
id = "p"
type = "passthrough"
in = { in = "a.out" }
[[node]]
id = "a"
type = "synthetic_source"
rate = 30
[[node]]
id = "b"
type = "synthetic_source"
)";
  Diagnostics d;
  auto g = load_graph_string(text, "g.toml", {{"a.count", "7"}, {"threads", "2"}}, d);
  ASSERT_TRUE(g) << d.format();
  EXPECT_EQ(g->mode, RunMode::kLive);
  EXPECT_EQ(g->threads, 2);
  EXPECT_EQ(g->description, "two sources joined");
  const auto& a = g->nodes[static_cast<std::size_t>(g->find_node("a"))];
  EXPECT_EQ(std::get<double>(a.params[static_cast<std::size_t>(a.spec->find_param("rate"))]), 30.0);
  EXPECT_EQ(std::get<std::int64_t>(a.params[static_cast<std::size_t>(a.spec->find_param("count"))]), 7);
  EXPECT_EQ(std::get<std::int64_t>(a.params[static_cast<std::size_t>(a.spec->find_param("payload_size"))]), 64);
  const auto& p = g->nodes[static_cast<std::size_t>(g->find_node("p"))];
  EXPECT_EQ(p.output_types[0], "Blob");  // passthrough forwards its input's type
  EXPECT_TRUE(p.run_inline);
  const auto& mix = g->nodes[static_cast<std::size_t>(g->find_node("mix"))];
  EXPECT_EQ(mix.sync, SyncPolicy::kNearest);
  EXPECT_EQ(mix.on_error, ErrorPolicy::kDrop);
  const auto& sink = g->nodes[static_cast<std::size_t>(g->find_node("sink"))];
  const Edge& e = g->edges[static_cast<std::size_t>(sink.input_edges[0])];
  EXPECT_EQ(e.policy, EdgePolicy::kLatest);
  EXPECT_EQ(e.capacity, 2);
  EXPECT_EQ(g->edges[static_cast<std::size_t>(mix.input_edges[1])].capacity, 4);  // graph default
  // Sources first, each node after its producers.
  std::vector<int> pos(g->nodes.size());
  for (std::size_t i = 0; i < g->topo_order.size(); ++i) pos[static_cast<std::size_t>(g->topo_order[i])] = static_cast<int>(i);
  for (const auto& edge : g->edges) EXPECT_LT(pos[static_cast<std::size_t>(edge.from_node)], pos[static_cast<std::size_t>(edge.to_node)]);
  EXPECT_NE(to_dot(*g).find("\"mix\":o_out -> \"sink\":i_in"), std::string::npos);
}

TEST(Overrides, ParseKeyValue) {
  auto o = parse_override("track.max_iter=64");
  ASSERT_TRUE(o);
  EXPECT_EQ(o->key, "track.max_iter");
  EXPECT_EQ(o->value, "64");
  EXPECT_FALSE(parse_override("novalue"));
  auto s = parse_override("video.path=/tmp/a=b.mkv");  // only the first '=' splits
  ASSERT_TRUE(s);
  EXPECT_EQ(s->value, "/tmp/a=b.mkv");
}

TEST(DidYouMean, SuggestsOnlyCloseWords) {
  EXPECT_EQ(did_you_mean("pasthrough", {"passthrough", "busy"}), "passthrough");
  EXPECT_EQ(did_you_mean("xyz", {"passthrough", "busy"}), "");
}

// Graph arguments: [args] defaults, --arg values, "${name}" in string, path, list and number parameters, "$${" for a
// literal "${".
TEST(GoodGraph, ArgumentsFillParameters) {
  const char* text = R"(
[args]
count = 7
key = { default = "k", doc = "the record key" }
rate = { doc = "frames per second" }
[[node]]
id = "a"
type = "synthetic_source"
count = "${count}"
rate = "${rate}"
[[node]]
id = "sink"
type = "test_record"
key = "${key}-$${literal}"
in = { in = "a.out" }
)";
  Diagnostics d;
  std::vector<Override> ov{*parse_arg("rate=25"), *parse_arg("key=take1")};
  auto g = load_graph_string(text, "g.toml", ov, d);
  ASSERT_TRUE(g) << d.format();
  const auto& a = g->nodes[static_cast<std::size_t>(g->find_node("a"))];
  EXPECT_EQ(std::get<std::int64_t>(a.params[static_cast<std::size_t>(a.spec->find_param("count"))]), 7);
  EXPECT_EQ(std::get<double>(a.params[static_cast<std::size_t>(a.spec->find_param("rate"))]), 25.0);
  const auto& sink = g->nodes[static_cast<std::size_t>(g->find_node("sink"))];
  EXPECT_EQ(std::get<std::string>(sink.params[static_cast<std::size_t>(sink.spec->find_param("key"))]), "take1-${literal}");
  ASSERT_EQ(g->args.size(), 3u);
  EXPECT_EQ(g->args[0].name, "count");
  EXPECT_EQ(g->args[0].value, "7");
  EXPECT_FALSE(g->args[0].given);
  EXPECT_EQ(g->args[1].doc, "the record key");
  EXPECT_TRUE(g->args[2].given);
  EXPECT_EQ(g->args[2].value, "25");
  // Without --arg rate, the argument that has no default is an error at its declaration and at its use.
  Diagnostics d2;
  EXPECT_FALSE(load_graph_string(text, "g.toml", {}, d2));
  EXPECT_EQ(d2.format(), "g.toml:10:8: error: graph argument 'rate' (declared at line 5) has no default and is not given: "
                         "add --arg rate=VALUE\n");
}

// `when`: a node is in the graph only when its text (after ${...}) is not empty, "false", "off", "no" or "0"; an
// optional input fed by a node that is off stays unconnected, and `--set id.when=` turns one on or off.
TEST(GoodGraph, WhenLeavesANodeOutAndItsOptionalInputUnconnected) {
  const char* text = R"(
[args]
extra = ""
[[node]]
id = "a"
type = "synthetic_source"
[[node]]
id = "b"
type = "synthetic_source"
when = "${extra}"
[[node]]
id = "mix"
type = "test_mix"
in = { a = "a.out", b = "b.out" }
[[node]]
id = "sink"
type = "test_record"
key = "k"
in = { in = "mix.out" }
)";
  for (const auto& [ov, has_b] : std::vector<std::pair<std::vector<Override>, bool>>{
           {{}, false},
           {{*parse_arg("extra=out/bundle")}, true},
           {{*parse_arg("extra=off")}, false},
           {{*parse_arg("extra=0")}, false},
           {{*parse_override("b.when=true")}, true},
           {{*parse_arg("extra=yes"), *parse_override("b.when=false")}, false}}) {
    Diagnostics d;
    auto g = load_graph_string(text, "g.toml", ov, d);
    ASSERT_TRUE(g) << d.format();
    EXPECT_EQ(g->find_node("b") >= 0, has_b);
    EXPECT_EQ(g->nodes.size(), has_b ? 4u : 3u);
    const auto& mix = g->nodes[static_cast<std::size_t>(g->find_node("mix"))];
    EXPECT_EQ(mix.input_edges[1] >= 0, has_b);
    EXPECT_GE(mix.input_edges[0], 0);
  }
}

}  // namespace
}  // namespace moodflow
