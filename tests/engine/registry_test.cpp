// Every node file listed in the build registered exactly one node type (the OBJECT library keeps every
// registration; a file whose MOODFLOW_REGISTER_NODE is missing fails here).
#include <gtest/gtest.h>

#include <set>

#include "moodflow/registry.hpp"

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

}  // namespace
}  // namespace moodflow
