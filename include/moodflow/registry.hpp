// The node registry: every node file registers its type with one line, MOODFLOW_REGISTER_NODE(type, Class).
// Node files are compiled into an OBJECT library, so the linker keeps every registration. Registration
// happens during static initialisation; lookups afterwards are thread-safe (read-only).
#pragma once

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "moodflow/node.hpp"

namespace moodflow {

class Registry {
 public:
  static Registry& instance();
  void add(NodeSpec spec);
  const NodeSpec* find(std::string_view type) const noexcept;
  // Sorted by type name.
  std::vector<const NodeSpec*> all() const;

 private:
  std::vector<std::unique_ptr<NodeSpec>> specs_;
};

template <class N>
struct Registrar {
  Registrar(std::string_view type, const char* file) {
    NodeSpec s;
    s.type = std::string(type);
    s.file = file;
    s.doc = N::kDoc;
    SpecBuilder b(s);
    N::describe(b);
    if constexpr (requires { N::kTraits; }) s.traits = N::kTraits;
    s.make = [] { return std::unique_ptr<Node>(new N()); };
    Registry::instance().add(std::move(s));
  }
};

#define MOODFLOW_REGISTER_NODE(TYPE, CLASS) \
  static const ::moodflow::Registrar<CLASS> moodflow_registrar_##TYPE{#TYPE, __FILE__}

}  // namespace moodflow
