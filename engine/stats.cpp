// Histograms and the --stats table.
#include <algorithm>
#include <bit>
#include <cmath>
#include <fmt/format.h>

#include "moodflow/stats.hpp"

namespace moodflow {

int Histogram::bucket_of(std::uint64_t v) noexcept {
  if (v < static_cast<std::uint64_t>(kSub)) return static_cast<int>(v);
  const int msb = 63 - std::countl_zero(v);
  const int shift = msb - kSubBits;
  return (shift + 1) * kSub + static_cast<int>((v >> shift) - static_cast<std::uint64_t>(kSub));
}

std::int64_t Histogram::bucket_mid(int b) noexcept {
  if (b < kSub) return b;
  const int shift = b / kSub - 1;
  const std::int64_t low = static_cast<std::int64_t>(kSub + b % kSub) << shift;
  return low + ((std::int64_t{1} << shift) >> 1);
}

void Histogram::record(std::int64_t v) noexcept {
  if (v < 0) v = 0;
  counts_[static_cast<std::size_t>(bucket_of(static_cast<std::uint64_t>(v)))]++;
  count_++;
  sum_ += v;
  max_ = std::max(max_, v);
  min_ = std::min(min_, v);
}

void Histogram::merge(const Histogram& o) noexcept {
  for (std::size_t i = 0; i < counts_.size(); ++i) counts_[i] += o.counts_[i];
  count_ += o.count_;
  sum_ += o.sum_;
  max_ = std::max(max_, o.max_);
  min_ = std::min(min_, o.min_);
}

std::int64_t Histogram::quantile(double q) const noexcept {
  if (count_ == 0) return 0;
  if (q >= 1.0) return max();
  const auto rank = std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(count_))));
  std::uint64_t seen = 0;
  for (int b = 0; b < kBuckets; ++b) {
    seen += counts_[static_cast<std::size_t>(b)];
    if (seen >= rank) return scaled(std::clamp(bucket_mid(b), min_, max_));
  }
  return max();
}

namespace {
std::string us(std::int64_t ns) {
  const double u = static_cast<double>(ns) / 1000.0;
  if (u < 10) return fmt::format("{:.2f}", u);
  if (u < 1000) return fmt::format("{:.1f}", u);
  return fmt::format("{:.0f}", u);
}
std::string triple(const Histogram& h) {
  if (h.count() == 0) return "-";
  return fmt::format("{}/{}/{}", us(h.quantile(0.5)), us(h.quantile(0.99)), us(h.max()));
}
}  // namespace

std::string RunStats::table() const {
  std::string s = fmt::format("{:<18} {:<18} {:>8} {:>8} {:>22} {:>22} {:>6} {:>7} {:>22}\n", "node", "type", "calls",
                              "emitted", "compute p50/p99/max us", "wait p50/p99/max us", "depth", "drops",
                              "latency p50/p99/max us");
  for (const auto& n : nodes) {
    const std::uint64_t drops = n.dropped + n.source_drops;
    s += fmt::format("{:<18} {:<18} {:>8} {:>8} {:>22} {:>22} {:>6} {:>7} {:>22}\n", n.id, n.type, n.calls, n.emitted,
                     triple(n.compute_ns), triple(n.wait_ns), n.max_queue_depth, drops,
                     n.is_sink ? triple(n.latency_ns) : std::string("-"));
  }
  s += fmt::format("wall time {:.3f} s", static_cast<double>(wall_ns) * 1e-9);
  if (capacity_grows) s += fmt::format(", {} queue capacity grows (back-pressure deadlock resolved)", capacity_grows);
  if (trace_events_lost) s += fmt::format(", {} trace events lost (buffer full)", trace_events_lost);
  s += '\n';
  return s;
}

}  // namespace moodflow
