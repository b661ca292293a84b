// The node registry. Filled during static initialisation (one Registrar per node file), read-only after.
#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "moodflow/registry.hpp"

namespace moodflow {

Registry& Registry::instance() {
  static Registry r;
  return r;
}

namespace {
// A node file from its "nodes/" folder on ("nodes/io/video_file.cpp"), however the compiler spelt __FILE__ (absolute,
// or relative where a compiler launcher rewrote the path); other files (tests) as they are.
std::string node_file(std::string f) {
  const auto p = f.rfind("/nodes/");
  if (p != std::string::npos) return f.substr(p + 1);
  return f;
}
}  // namespace

void Registry::add(NodeSpec spec) {
  spec.file = node_file(std::move(spec.file));
  if (find(spec.type) != nullptr) {
    std::fprintf(stderr, "moodflow: node type '%s' registered twice (%s)\n", spec.type.c_str(), spec.file.c_str());
    std::abort();
  }
  specs_.push_back(std::make_unique<NodeSpec>(std::move(spec)));
}

const NodeSpec* Registry::find(std::string_view type) const noexcept {
  for (const auto& s : specs_) {
    if (s->type == type) return s.get();
  }
  return nullptr;
}

std::vector<const NodeSpec*> Registry::all() const {
  std::vector<const NodeSpec*> v;
  v.reserve(specs_.size());
  for (const auto& s : specs_) v.push_back(s.get());
  std::sort(v.begin(), v.end(), [](const NodeSpec* a, const NodeSpec* b) { return a->type < b->type; });
  return v;
}

}  // namespace moodflow
