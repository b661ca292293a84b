// Parameters declared as data: name, type, default, range, doc. The graph validator checks every value
// in a graph file (and every --set override) against these before any node opens; a node reads its
// validated values in open() through OpenContext::param().
#pragma once

#include <cstdint>
#include <limits>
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
// One of a fixed set of words, declared as "a|b|c".
struct Choice {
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
struct ParamTraits<Choice> {
  static constexpr ParamType kType = ParamType::kChoice;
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

// Param<T> for T in bool, int64_t, double, std::string, Path, Choice, std::vector<double>,
// std::vector<std::string>. Ranges apply to numbers (and to every element of a number list).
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
  // Choice: Param<Choice>{"mode", "sleep", "sleep|spin", "doc"}
  constexpr Param(std::string_view n, Default d, std::string_view choices_, std::string_view doc_)
    requires std::is_same_v<T, Choice>
      : name(n), def(d), choices(choices_), doc(doc_) {}

  std::string_view name;
  Default def{};
  bool required = false;
  Range range{};
  bool has_range = false;
  std::string_view choices{};
  std::string_view doc;
};

}  // namespace moodflow
