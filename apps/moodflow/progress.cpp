// Terminal progress bars (see progress.hpp).
#include "progress.hpp"

#include <fmt/format.h>
#include <sys/ioctl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace moodflow::app {
namespace {

int terminal_width(std::FILE* out) {
  winsize ws{};
  if (ioctl(fileno(out), TIOCGWINSZ, &ws) == 0 && ws.ws_col > 20) return ws.ws_col;
  return 80;
}

std::string hms(double s) {
  const long t = std::lround(std::max(0.0, s));
  return t >= 3600 ? fmt::format("{}:{:02}:{:02}", t / 3600, t / 60 % 60, t % 60) : fmt::format("{}:{:02}", t / 60, t % 60);
}

}  // namespace

Progress::Progress(std::string label, std::size_t total) : Progress(std::move(label), total, stderr, isatty(STDERR_FILENO) == 1) {}

Progress::Progress(std::string label, std::size_t total, std::FILE* out, bool enabled, int width)
    : label_(std::move(label)), total_(total), out_(out), enabled_(enabled && out != nullptr), width_(width) {
  start_ = last_ = std::chrono::steady_clock::now();
  if (enabled_ && width_ <= 0) width_ = terminal_width(out_);
}

void Progress::update(std::size_t done) {
  done_ = total_ > 0 ? std::min(done, total_) : done;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  // The first draw, then at most every kMinRedrawSeconds; the last item always (the bar ends full).
  if (drawn_ && (done_ < total_ || total_ == 0) && std::chrono::duration<double>(now - last_).count() < kMinRedrawSeconds) return;
  last_ = now;
  draw(std::chrono::duration<double>(now - start_).count());
}

void Progress::draw(double elapsed_s) {
  const std::string line = format(label_, done_, total_, elapsed_s, width_ - 1);
  fmt::print(out_, "\r{}\x1b[K", line);
  std::fflush(out_);
  drawn_ = true;
  ++redraws_;
}

void Progress::clear_line() {
  if (enabled_ && drawn_) {
    fmt::print(out_, "\r\x1b[K");
    std::fflush(out_);
    drawn_ = false;  // the next update draws, whatever the time since the last
  }
}

void Progress::finish() {
  if (enabled_ && drawn_) {
    fmt::print(out_, "\r\x1b[K");
    std::fflush(out_);
  }
  enabled_ = false;
}

std::string Progress::format(std::string_view label, std::size_t done, std::size_t total, double elapsed_s, int width) {
  const double rate = done > 0 && elapsed_s > 0 ? static_cast<double>(done) / elapsed_s : 0.0;
  const std::string rate_text = rate >= 100 ? fmt::format("{:.0f}/s", rate) : fmt::format("{:.1f}/s", rate);
  if (total == 0) {  // unknown total: count, rate, time so far
    std::string line = fmt::format("{}  {}  {}  {}", label, done, done > 0 && elapsed_s > 0 ? rate_text : "--/s", hms(elapsed_s));
    if (width > 0 && static_cast<int>(line.size()) > width) line.resize(static_cast<std::size_t>(width));
    return line;
  }
  const double frac = total > 0 ? static_cast<double>(std::min(done, total)) / static_cast<double>(total) : 1.0;
  std::string tail = fmt::format("  {}/{}  {:3.0f}%", done, total, 100 * frac);
  if (done > 0 && elapsed_s > 0) {
    tail += "  " + rate_text + "  ";
    tail += done < total ? "ETA " + hms(static_cast<double>(total - done) / rate) : "in " + hms(elapsed_s);
  } else {
    tail += "  --/s  ETA --:--";
  }
  std::string head(label);
  // The bar takes what is left, between 10 and 40 columns; without room, the label is shortened first.
  const int fixed = static_cast<int>(tail.size()) + 3;  // " [" and "]"
  int bar = std::clamp(width - fixed - static_cast<int>(head.size()), 10, 40);
  if (static_cast<int>(head.size()) + fixed + bar > width) {
    head.resize(static_cast<std::size_t>(std::max(0, width - fixed - bar)));
  }
  const int full = static_cast<int>(std::floor(frac * bar));
  std::string line = head + " [" + std::string(static_cast<std::size_t>(full), '#') + std::string(static_cast<std::size_t>(bar - full), '.') + "]" + tail;
  if (width > 0 && static_cast<int>(line.size()) > width) line.resize(static_cast<std::size_t>(width));
  return line;
}

}  // namespace moodflow::app
