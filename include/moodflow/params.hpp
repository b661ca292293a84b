// Parameters declared as data: name, type, default, range, doc. The graph validator checks every value
// in a graph file (and every --set override) against these before any node opens; a node reads its
// validated values in open() through OpenContext::param().
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace moodflow {

enum class ParamType { kBool, kInt, kDouble, kString, kPath, kChoice, kDoubleList, kStringList };
std::string_view to_string(ParamType t) noexcept;

struct Range {
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
};
struct Required {};

// A filesystem path (a string, documented as a path; relative paths resolve against the working dir).
struct Path {
  std::string value;
};

using ParamValue = std::variant<std::monostate, bool, std::int64_t, double, std::string, std::vector<double>,
                                std::vector<std::string>>;

namespace detail {
template <class T>
struct ParamTraits;
template <>
struct ParamTraits<bool> {
  static constexpr ParamType kType = ParamType::kBool;
  using Default = bool;
  using Value = bool;
};
template <>
struct ParamTraits<std::int64_t> {
  static constexpr ParamType kType = ParamType::kInt;
  using Default = std::int64_t;
  using Value = std::int64_t;
};
template <>
struct ParamTraits<double> {
  static constexpr ParamType kType = ParamType::kDouble;
  using Default = double;
  using Value = double;
};
template <>
struct ParamTraits<std::string> {
  static constexpr ParamType kType = ParamType::kString;
  using Default = std::string_view;
  using Value = std::string;
};
template <>
struct ParamTraits<Path> {
  static constexpr ParamType kType = ParamType::kPath;
  using Default = std::string_view;
  using Value = std::string;
};
template <>
struct ParamTraits<std::vector<double>> {
  static constexpr ParamType kType = ParamType::kDoubleList;
  using Default = std::monostate;  // lists default to empty
  using Value = std::vector<double>;
};
template <>
struct ParamTraits<std::vector<std::string>> {
  static constexpr ParamType kType = ParamType::kStringList;
  using Default = std::monostate;
  using Value = std::vector<std::string>;
};
}  // namespace detail

// Param<T> for T in bool, int64_t, double, std::string, Path, std::vector<double>, std::vector<std::string>.
// Ranges apply to numbers (and to every element of a number list). A choice of words is a ChoiceParam (below).
template <class T>
struct Param {
  using Traits = detail::ParamTraits<T>;
  using Default = typename Traits::Default;
  using Value = typename Traits::Value;

  constexpr Param(std::string_view n, Default d, std::string_view doc_) : name(n), def(d), doc(doc_) {}
  constexpr Param(std::string_view n, Default d, Range r, std::string_view doc_)
      : name(n), def(d), range(r), has_range(true), doc(doc_) {}
  constexpr Param(std::string_view n, Required, std::string_view doc_) : name(n), required(true), doc(doc_) {}
  constexpr Param(std::string_view n, Required, Range r, std::string_view doc_)
      : name(n), required(true), range(r), has_range(true), doc(doc_) {}

  std::string_view name;
  Default def{};
  bool required = false;
  Range range{};
  bool has_range = false;
  std::string_view doc;
};

// One word of a choice and the value of the node's own enum it stands for.
template <class E>
struct ChoiceOption {
  std::string_view name;
  E value;
};

// A parameter that takes one of a fixed set of words, read in open() as the node's enum (parsed once, by the
// validator's table; no string comparisons in the node):
//   enum class Mode { kSpin, kSleep };
//   static constexpr ChoiceParam kMode{"mode", Mode::kSpin, {{"spin", Mode::kSpin}, {"sleep", Mode::kSleep}}, "doc"};
//   ... spin_ = ctx.param(kMode) == Mode::kSpin;
// A default that is not among the options, or a word given twice, does not compile.
template <class E, std::size_t N>
struct ChoiceParam {
  constexpr ChoiceParam(std::string_view n, E d, const ChoiceOption<E> (&opts)[N], std::string_view doc_)
      : name(n), def(d), doc(doc_) {
    bool has_default = false;
    for (std::size_t i = 0; i < N; ++i) {
      options[i] = opts[i];
      has_default = has_default || opts[i].value == d;
      for (std::size_t j = 0; j < i; ++j) {
        if (opts[j].name == opts[i].name) throw std::logic_error("a choice lists the same word twice");
      }
    }
    if (!has_default) throw std::logic_error("a choice's default is not one of its options");
  }
  // The word for a value (the first that maps to it).
  constexpr std::string_view word(E v) const {
    for (const auto& o : options) {
      if (o.value == v) return o.name;
    }
    return {};
  }
  // The value for a word; `fallback` where it is not an option (the validator has already refused those).
  constexpr E value(std::string_view w, E fallback) const {
    for (const auto& o : options) {
      if (o.name == w) return o.value;
    }
    return fallback;
  }

  std::string_view name;
  E def;
  std::array<ChoiceOption<E>, N> options{};
  std::string_view doc;
};

}  // namespace moodflow
