// Forming timestamp-synchronised input sets (engine-internal; shared by the runtime and the test
// harness so both follow one rule). Single-threaded: only the consumer node's thread touches a SyncInput.
// Grows its ring only when a queue is longer than ever before (no allocation in steady state).
#pragma once

#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

#include "moodflow/node.hpp"

namespace moodflow::detail {

struct QEntry {
  Packet pkt;
  std::int64_t enq_ns = 0;
};

template <class T>
class Ring {
 public:
  bool empty() const noexcept { return size_ == 0; }
  std::size_t size() const noexcept { return size_; }
  T& front() noexcept { return buf_[head_]; }
  T& back() noexcept { return buf_[(head_ + size_ - 1) & mask_]; }
  [[gnu::always_inline]] void push_back(T&& v) {
    if (size_ == cap_) [[unlikely]] grow();
    buf_[(head_ + size_) & mask_] = std::move(v);
    size_++;
  }
  [[gnu::always_inline]] void pop_front() noexcept {
    buf_[head_] = T{};
    head_ = (head_ + 1) & mask_;
    size_--;
  }
  void clear() noexcept {
    while (!empty()) pop_front();
  }

 private:
  void grow() {
    std::vector<T> n(std::max<std::size_t>(8, cap_ * 2));
    for (std::size_t i = 0; i < size_; ++i) n[i] = std::move(buf_[(head_ + i) & mask_]);
    buf_.swap(n);
    head_ = 0;
    cap_ = buf_.size();
    mask_ = cap_ - 1;
  }
  std::vector<T> buf_;
  std::size_t head_ = 0, size_ = 0;
  std::size_t cap_ = 0, mask_ = 0;  // buf_.size() (a power of two), kept: no division by sizeof(T) per push
};

struct SyncInput {
  bool connected = false;
  Ring<QEntry> queue;
  Timestamp bound = ts::kMin;  // no packet below this will arrive
  Packet last;                 // nearest/latest: the latest packet at or before the last primary timestamp

  bool done() const noexcept { return !connected || (bound == ts::kDone && queue.empty()); }
  void push(QEntry&& e) {
    const Timestamp t = e.pkt.timestamp();
    queue.push_back(std::move(e));
    if (t + 1 > bound) bound = t + 1;
  }
};

inline int primary_input(const std::vector<SyncInput>& in) noexcept {
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (in[i].connected) return static_cast<int>(i);
  }
  return -1;
}

// True when the node will never get another input set.
inline bool inputs_finished(const std::vector<SyncInput>& in, SyncPolicy policy) noexcept {
  if (policy != SyncPolicy::kExact) {
    const int p = primary_input(in);
    return p < 0 || in[static_cast<std::size_t>(p)].done();
  }
  return std::all_of(in.begin(), in.end(), [](const SyncInput& s) { return s.done(); });
}

// Forms the next ready input set into `set` (one Packet per input; empty = absent at this timestamp).
// on_pop(input, entry) is called for every entry taken off a queue. Returns false when no set is ready.
template <class OnPop>
[[gnu::always_inline]] inline bool next_input_set(std::vector<SyncInput>& in, SyncPolicy policy, bool live, Packet* set, Timestamp& t_out,
                    std::int64_t& entry_out, OnPop&& on_pop) {
  const int primary = primary_input(in);
  if (primary < 0) return false;
  const std::size_t n = in.size();
  auto min_entry = [](std::int64_t a, std::int64_t b) { return a == 0 ? b : (b == 0 ? a : std::min(a, b)); };

  if (policy == SyncPolicy::kExact || n == 1) {
    Timestamp t = ts::kDone;
    for (auto& s : in) {
      if (!s.connected) continue;
      t = std::min(t, s.queue.empty() ? s.bound : s.queue.front().pkt.timestamp());
    }
    if (t == ts::kDone) return false;
    bool have = false;
    for (auto& s : in) {
      if (!s.connected) continue;
      if (!s.queue.empty()) {
        have = have || s.queue.front().pkt.timestamp() == t;
      } else if (s.bound <= t) {
        return false;  // a packet stamped t may still arrive here
      }
    }
    if (!have) return false;
    std::int64_t entry = 0;
    for (std::size_t i = 0; i < n; ++i) {
      set[i] = Packet{};
      auto& s = in[i];
      if (!s.connected || s.queue.empty() || s.queue.front().pkt.timestamp() != t) continue;
      on_pop(static_cast<int>(i), s.queue.front());
      set[i] = std::move(s.queue.front().pkt);
      s.queue.pop_front();
      entry = min_entry(entry, set[i].entry_ns());
    }
    t_out = t;
    entry_out = entry;
    return true;
  }

  auto& P = in[static_cast<std::size_t>(primary)];
  if (P.queue.empty()) return false;
  const Timestamp t = P.queue.front().pkt.timestamp();
  for (std::size_t i = 0; i < n; ++i) {
    auto& s = in[i];
    if (static_cast<int>(i) == primary || !s.connected) continue;
    while (!s.queue.empty() && s.queue.front().pkt.timestamp() <= t) {
      on_pop(static_cast<int>(i), s.queue.front());
      s.last = std::move(s.queue.front().pkt);
      s.queue.pop_front();
    }
    if (!s.queue.empty() || s.bound == ts::kDone) continue;  // settled
    if (policy == SyncPolicy::kLatest) {
      if (!live && s.bound <= t) return false;
    } else {
      if (s.last.empty()) return false;
      if (s.bound - t < t - s.last.timestamp()) return false;  // a later packet could still be nearer
    }
  }
  on_pop(primary, P.queue.front());
  set[primary] = std::move(P.queue.front().pkt);
  P.queue.pop_front();
  for (std::size_t i = 0; i < n; ++i) {
    auto& s = in[i];
    if (static_cast<int>(i) == primary) continue;
    set[i] = Packet{};
    if (!s.connected) continue;
    if (policy == SyncPolicy::kNearest && !s.queue.empty()) {
      const Packet& next = s.queue.front().pkt;
      if (s.last.empty() || next.timestamp() - t < t - s.last.timestamp()) {
        set[i] = next;
        continue;
      }
    }
    set[i] = s.last;
  }
  t_out = t;
  entry_out = set[primary].entry_ns();
  return true;
}

}  // namespace moodflow::detail
