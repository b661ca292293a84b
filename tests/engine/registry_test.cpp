// Every node file listed in the build registered exactly one node type (the OBJECT library keeps every
// registration; a file whose MOODFLOW_REGISTER_NODE is missing fails here).
#include <gtest/gtest.h>

#include <fmt/format.h>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include "moodflow/registry.hpp"
#include "moodflow/testing/harness.hpp"
#include "moodflow/types/blob.hpp"

namespace moodflow {
namespace {

const char* const kNodeFiles[] = {
#include "node_files.inc"
};

TEST(Registry, EveryNodeFileRegistersAType) {
  std::multiset<std::string> files;
  for (const auto* s : Registry::instance().all()) files.insert(s->file);
  ASSERT_GT(std::size(kNodeFiles), 0u);
  for (const char* f : kNodeFiles) EXPECT_EQ(files.count(f), 1u) << f << " registers no node type (or several)";
}

TEST(Registry, TypeNamesAreFileNames) {
  for (const char* f : kNodeFiles) {
    std::string stem = f;
    stem = stem.substr(stem.rfind('/') + 1);
    stem = stem.substr(0, stem.rfind('.'));
    const NodeSpec* s = Registry::instance().find(stem);
    ASSERT_NE(s, nullptr) << f << " should register the type '" << stem << "'";
    EXPECT_EQ(s->file, f);
  }
}

TEST(Registry, SpecsAreWellFormed) {
  for (const auto* s : Registry::instance().all()) {
    EXPECT_FALSE(s->doc.empty()) << s->type;
    std::set<std::string_view> names;
    for (const auto& p : s->inputs) EXPECT_TRUE(names.insert(p.name).second) << s->type << "." << p.name;
    for (const auto& p : s->outputs) {
      EXPECT_TRUE(names.insert(p.name).second) << s->type << "." << p.name;
      if (!p.same_as.empty()) {
        EXPECT_GE(s->find_input(p.same_as), 0) << s->type << "." << p.name;
      }
    }
    for (const auto& p : s->params) {
      EXPECT_TRUE(names.insert(p.name).second) << s->type << "." << p.name;
      EXPECT_FALSE(p.doc.empty()) << s->type << "." << p.name;
    }
  }
}

// A port or parameter a node declares but leaves out of MOODFLOW_NODE_SPEC would not be validated, listed or
// found at run time: every `static constexpr` In/Out/Param/ChoiceParam of a node file is in its spec list.
TEST(Registry, EveryDeclaredPortAndParameterIsInTheSpec) {
  const std::regex decl(R"(static\s+constexpr\s+(?:const\s+auto&\s+|(?:In|Out|Param|ChoiceParam)\b[^{=]*?\s)(k\w+)\s*[{=])");
  const std::regex spec(R"(MOODFLOW_NODE_SPEC\(([^)]*)\))");
  for (const char* f : kNodeFiles) {
    std::ifstream in(std::string(MOODFLOW_SOURCE_DIR) + "/" + f);
    ASSERT_TRUE(in) << f;
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    std::smatch m;
    ASSERT_TRUE(std::regex_search(text, m, spec)) << f << ": no MOODFLOW_NODE_SPEC";
    std::set<std::string> listed;
    const std::string list = m[1];
    const std::regex name(R"(k\w+)");
    for (std::sregex_iterator it(list.begin(), list.end(), name), end; it != end; ++it) listed.insert(it->str());
    int declared = 0;
    for (std::sregex_iterator it(text.begin(), text.end(), decl), end; it != end; ++it) {
      const std::string name = (*it)[1];
      if (name == "kDoc" || name == "kTraits") continue;
      ++declared;
      EXPECT_TRUE(listed.count(name)) << f << ": " << name << " is declared but not listed in MOODFLOW_NODE_SPEC";
    }
    EXPECT_EQ(declared, static_cast<int>(listed.size())) << f << ": the spec lists names the file does not declare";
  }
}

// At run time, a parameter or port missing from the spec is the node's error, naming it (never an index of -1).
TEST(Registry, AnUndeclaredParameterOrPortIsTheNodesError) {
  auto h = testing::NodeHarness::create("test_undeclared", "use = \"param\"");
  ASSERT_TRUE(h) << h.status().to_string();
  Status st = (*h)->open();
  EXPECT_NE(st.to_string().find("parameter 'missing' is used by node type 'test_undeclared' but not listed in its "
                                "MOODFLOW_NODE_SPEC"), std::string::npos) << st.to_string();
  for (const char* port : {"input", "output"}) {
    auto g = testing::NodeHarness::create("test_undeclared", fmt::format("use = \"{}\"", port));
    ASSERT_TRUE(g);
    ASSERT_TRUE((*g)->open().is_ok());
    (*g)->push<Blob>("in", 10, Blob{});
    st = (*g)->run();
    EXPECT_NE(st.to_string().find(fmt::format("{} 'missing_{}' is used by node type 'test_undeclared'", port, port)),
              std::string::npos) << st.to_string();
  }
}

// The harness calls a node by the runtime's own rule: an exception escaping it is its error, not the test's crash.
TEST(Registry, TheHarnessTurnsAnExceptionIntoTheNodesError) {
  auto h = testing::NodeHarness::create("test_fail", "how = \"throw\"\nkey = \"harness_throw\"");
  ASSERT_TRUE(h) << h.status().to_string();
  ASSERT_TRUE((*h)->open().is_ok());
  (*h)->push<Blob>("in", 10, Blob{});
  const Status st = (*h)->run();
  EXPECT_NE(st.to_string().find("exception: library exploded"), std::string::npos) << st.to_string();
  EXPECT_TRUE((*h)->close().is_ok());
}

// Choice parameters: the words of the node's table, its default, and a word outside it refused by the validator.
TEST(Registry, ChoiceParametersListTheirWords) {
  const NodeSpec* s = Registry::instance().find("busy");
  ASSERT_NE(s, nullptr);
  const ParamSpec& p = s->params[static_cast<std::size_t>(s->find_param("mode"))];
  EXPECT_EQ(p.type, ParamType::kChoice);
  EXPECT_EQ(p.constraint(), "spin|sleep");
  EXPECT_EQ(p.default_text(), "\"spin\"");
  auto bad = testing::NodeHarness::create("busy", "mode = \"spun\"");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.status().to_string().find("must be one of spin|sleep, not \"spun\" (did you mean 'spin'?)"), std::string::npos)
      << bad.status().to_string();
}

}  // namespace
}  // namespace moodflow
