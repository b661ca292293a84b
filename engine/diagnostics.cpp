// Diagnostics in the compiler style `path:line:col: error: message`, and "did you mean" suggestions by
// edit distance.
#include <algorithm>
#include <fmt/format.h>

#include "moodflow/graph.hpp"

namespace moodflow {

std::string Diagnostic::format() const {
  const char* kind = is_error ? "error" : "warning";
  if (pos.line > 0) return fmt::format("{}:{}:{}: {}: {}", pos.file, pos.line, pos.col, kind, message);
  if (!pos.file.empty()) return fmt::format("{}: {}: {}", pos.file, kind, message);
  return fmt::format("{}: {}", kind, message);
}

void Diagnostics::error(const SourcePos& pos, std::string message) { items_.push_back({pos, std::move(message), true}); }
void Diagnostics::warning(const SourcePos& pos, std::string message) {
  items_.push_back({pos, std::move(message), false});
}
bool Diagnostics::has_errors() const noexcept {
  return std::any_of(items_.begin(), items_.end(), [](const Diagnostic& d) { return d.is_error; });
}

std::string Diagnostics::format() const {
  // Files (and --set overrides) in the order they were first reported; within a file, by position.
  std::vector<std::string> files;
  for (const auto& d : items_) {
    if (std::find(files.begin(), files.end(), d.pos.file) == files.end()) files.push_back(d.pos.file);
  }
  auto rank = [&](const std::string& f) { return std::find(files.begin(), files.end(), f) - files.begin(); };
  std::vector<const Diagnostic*> v;
  for (const auto& d : items_) v.push_back(&d);
  std::stable_sort(v.begin(), v.end(), [&](const Diagnostic* a, const Diagnostic* b) {
    if (a->pos.file != b->pos.file) return rank(a->pos.file) < rank(b->pos.file);
    if (a->pos.line != b->pos.line) return a->pos.line < b->pos.line;
    return a->pos.col < b->pos.col;
  });
  std::string s;
  for (const auto* d : v) {
    s += d->format();
    s += '\n';
  }
  return s;
}

namespace {
std::size_t edit_distance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t sub = prev[j - 1] + (a[i - 1] == b[j - 1] ? 0 : 1);
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, sub});
    }
    std::swap(prev, cur);
  }
  return prev[b.size()];
}
}  // namespace

std::string did_you_mean(std::string_view word, const std::vector<std::string_view>& candidates) {
  std::string_view best;
  std::size_t best_d = SIZE_MAX;
  for (auto c : candidates) {
    const std::size_t d = edit_distance(word, c);
    if (d < best_d) {
      best_d = d;
      best = c;
    }
  }
  // Close enough: at most a third of the word's letters wrong (and at least one allowed).
  const std::size_t limit = std::max<std::size_t>(1, (word.size() + 2) / 3);
  if (best_d <= limit) return std::string(best);
  return {};
}

}  // namespace moodflow
