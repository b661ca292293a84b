// Progress bars for the long loops of `moodflow train` (tracking every frame, configuring every frame, ...): one
// line on stderr — step label, bar, count/total, percent, rate and ETA — redrawn in place with '\r' at most 10
// times a second, and erased when the loop ends so the step's one-line summary on stdout follows cleanly. Only when
// stderr is a terminal: in a log or a pipe nothing is printed per item. (Debian packages no C++ progress-bar
// library, hence this small module.)
//
//   Progress bar(fmt::format("tracking {}", clip), frames.size());
//   for (...) { ...; bar.tick(); }
//   bar.finish();  // or let it go out of scope; call it before printing an error, so the error gets its own line
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdio>
#include <string>
#include <string_view>

namespace moodflow::app {

class Progress {
 public:
  // Draws on stderr when it is a terminal (isatty), else not at all. total 0: unknown (a count and rate, no bar).
  Progress(std::string label, std::size_t total);
  // Draws on `out` when `enabled`, `width` columns wide (tests; 0: the terminal's width, else 80).
  Progress(std::string label, std::size_t total, std::FILE* out, bool enabled, int width = 0);
  ~Progress() { finish(); }
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void tick(std::size_t n = 1) { update(done_ + n); }
  void update(std::size_t done);
  // Erases the bar (idempotent). After it, ticks draw nothing.
  void finish();
  // Erases the bar for a line of text to be printed in its place; the next update draws it again at once.
  void clear_line();
  // A new label, drawn at the next update.
  void set_label(std::string label) { label_ = std::move(label); }

  bool enabled() const { return enabled_; }
  int redraws() const { return redraws_; }

  // The line for `done` of `total` items after `elapsed_s` seconds, at most `width` columns:
  // "LABEL [#######.......]  31/61  51%  18.3/s  ETA 0:02" (total 0: "LABEL  31  18.3/s  0:01").
  static std::string format(std::string_view label, std::size_t done, std::size_t total, double elapsed_s, int width);

  static constexpr double kMinRedrawSeconds = 0.1;

 private:
  void draw(double elapsed_s);

  std::string label_;
  std::size_t total_, done_ = 0;
  std::FILE* out_;
  bool enabled_, drawn_ = false;
  int width_;
  int redraws_ = 0;
  std::chrono::steady_clock::time_point start_, last_;
};

}  // namespace moodflow::app
