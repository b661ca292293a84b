// NodeSpec lookups (by the address of a port/param object, or by name) and the text forms of
// parameter constraints used by `moodflow nodes TYPE` and the validator's messages.
#include <cmath>
#include <fmt/format.h>

#include "moodflow/node.hpp"

namespace moodflow {
namespace {
template <class V, class K>
int index_of(const V& v, K key) noexcept {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if constexpr (std::is_same_v<K, const void*>) {
      if (v[i].key == key) return static_cast<int>(i);
    } else {
      if (v[i].name == key) return static_cast<int>(i);
    }
  }
  return -1;
}

std::string number_text(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (v == std::floor(v) && std::fabs(v) < 1e15) return fmt::format("{}", static_cast<long long>(v));
  return fmt::format("{}", v);
}
}  // namespace

int NodeSpec::param_index(const void* key) const noexcept { return index_of(params, key); }
int NodeSpec::find_input(std::string_view name) const noexcept { return index_of(inputs, name); }
int NodeSpec::find_output(std::string_view name) const noexcept { return index_of(outputs, name); }
int NodeSpec::find_param(std::string_view name) const noexcept { return index_of(params, name); }

std::string ParamSpec::constraint() const {
  if (type == ParamType::kChoice) return std::string(choices);
  if (!has_range) return {};
  return fmt::format("{} .. {}", number_text(range.min), number_text(range.max));
}

std::string ParamSpec::default_text() const {
  if (required) return "required";
  return std::visit(
      [](const auto& v) -> std::string {
        using V = std::decay_t<decltype(v)>;
        if constexpr (std::is_same_v<V, std::monostate>) {
          return "none";
        } else if constexpr (std::is_same_v<V, bool>) {
          return v ? "true" : "false";
        } else if constexpr (std::is_same_v<V, std::int64_t>) {
          return fmt::format("{}", v);
        } else if constexpr (std::is_same_v<V, double>) {
          return number_text(v);
        } else if constexpr (std::is_same_v<V, std::string>) {
          return fmt::format("\"{}\"", v);
        } else if constexpr (std::is_same_v<V, std::vector<double>>) {
          std::string s = "[";
          for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + number_text(v[i]);
          return s + "]";
        } else {
          std::string s = "[";
          for (std::size_t i = 0; i < v.size(); ++i) s += fmt::format("{}\"{}\"", i ? ", " : "", v[i]);
          return s + "]";
        }
      },
      def);
}

}  // namespace moodflow
