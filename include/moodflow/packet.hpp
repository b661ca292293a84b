// Packet: an immutable, shared, reference-counted payload with a media timestamp (int64 µs, monotonic
// per stream), the steady-clock time it entered the graph (for latency), a sequence number and a restart bit
// (the first packet of a new pass over the media: Node::restart()).
// Copying a Packet adds a reference (atomic, no allocation). PacketPool<T> recycles payloads so that a
// source or node allocates nothing per packet in steady state. Packets are safe to share across threads;
// a payload is never written after it has been emitted.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <limits>
#include <new>
#include <string_view>
#include <utility>
#include <vector>

namespace moodflow {

// Media time in microseconds.
using Timestamp = std::int64_t;

namespace ts {
inline constexpr Timestamp kUnset = std::numeric_limits<Timestamp>::min();
inline constexpr Timestamp kMin = kUnset + 1;  // the bound of a stream nothing has been sent on
inline constexpr Timestamp kMax = std::numeric_limits<Timestamp>::max() - 1;
inline constexpr Timestamp kDone = std::numeric_limits<Timestamp>::max();  // bound after end of stream
inline constexpr Timestamp from_seconds(double s) { return static_cast<Timestamp>(s * 1e6 + (s >= 0 ? 0.5 : -0.5)); }
inline constexpr double to_seconds(Timestamp t) { return static_cast<double>(t) * 1e-6; }
}  // namespace ts

// Every payload type that crosses a port names itself once, with MOODFLOW_PACKET_TYPE(T, "Name").
// The name is what graph validation compares; the tag's address identifies T at run time.
template <class T>
struct PacketTypeTraits;  // specialised by MOODFLOW_PACKET_TYPE

template <class T>
inline constexpr char kPacketTypeTag = 0;

#define MOODFLOW_PACKET_TYPE(T, NAME)                       \
  template <>                                               \
  struct moodflow::PacketTypeTraits<T> {                    \
    static constexpr std::string_view kName = NAME;         \
  }

namespace detail {

class PayloadBase {
 public:
  explicit PayloadBase(const void* tag) noexcept : tag_(tag) {}
  PayloadBase(const PayloadBase&) = delete;
  PayloadBase& operator=(const PayloadBase&) = delete;
  void add_ref() noexcept { refs_.fetch_add(1, std::memory_order_relaxed); }
  // The sole owner (most packets: a chain moves its packet on) recycles without the atomic decrement: no one else
  // holds a reference to copy, so the count cannot rise under it; the acquire load orders the other owners' earlier
  // releases before the recycle. (libstdc++'s shared_ptr release does the same.)
  void release() noexcept {
    if (refs_.load(std::memory_order_acquire) == 1 || refs_.fetch_sub(1, std::memory_order_acq_rel) == 1) recycle();
  }
  const void* tag() const noexcept { return tag_; }
  std::uint32_t refs() const noexcept { return refs_.load(std::memory_order_acquire); }
  void reset_refs() noexcept { refs_.store(1, std::memory_order_relaxed); }

 protected:
  virtual ~PayloadBase() = default;
  virtual void recycle() noexcept = 0;

 private:
  std::atomic<std::uint32_t> refs_{1};
  const void* tag_;
};

template <class T>
class PoolCore;

template <class T>
class Payload final : public detail::PayloadBase {
 public:
  template <class... A>
  explicit Payload(PoolCore<T>* pool, A&&... a)
      : PayloadBase(&kPacketTypeTag<T>), value(std::forward<A>(a)...), pool_(pool) {}
  T value;

 private:
  friend class PoolCore<T>;
  void recycle() noexcept override;
  PoolCore<T>* pool_;
  Payload* next_free_ = nullptr;  // on its pool's free list
};

// Free list shared by a PacketPool and every payload it handed out; it lives until the last of them. Lock-free and
// wait-free for the acquirer: released payloads are pushed on a stack (one compare-and-swap, any thread); the one
// thread that acquires takes the whole stack at once (one exchange) into a list of its own and serves from it, so a
// steady state of one acquire per release costs two atomic operations. Only the acquirer takes from the stack, so a
// push can never see the ABA problem of a stack with several poppers. close() swaps in a sentinel: a release that
// finds it frees its payload itself, so every payload is freed once, by the pool's end or by its last release.
template <class T>
class PoolCore {
 public:
  explicit PoolCore(std::size_t max_free) : max_free_(max_free) {}
  Payload<T>* acquire() {
    if (local_ == nullptr) take_released();
    if (Payload<T>* p = local_) {
      local_ = p->next_free_;
      p->reset_refs();
      return p;
    }
    refs_.fetch_add(1, std::memory_order_relaxed);
    return new Payload<T>(this);
  }
  void give_back(Payload<T>* p) noexcept {
    Payload<T>* h = head_.load(std::memory_order_relaxed);
    do {
      if (h == closed()) {  // the pool has ended: nobody will acquire this again
        delete_payload(p);
        return;
      }
      p->next_free_ = h;
    } while (!head_.compare_exchange_weak(h, p, std::memory_order_release, std::memory_order_relaxed));
    // Not touched after the push: once on the stack, close() may free p and, with it, this core.
  }
  void close() noexcept {
    free_list(head_.exchange(closed(), std::memory_order_acq_rel));
    free_list(std::exchange(local_, nullptr));
    unref();  // the owning PacketPool's reference (the last one when no payload is alive)
  }

 private:
  // The acquirer's list: what was released since it last looked, beyond max_free_ idle payloads freed.
  void take_released() noexcept {
    Payload<T>* p = head_.exchange(nullptr, std::memory_order_acquire);
    std::size_t n = 0;
    Payload<T>* last = nullptr;
    for (Payload<T>* q = p; q != nullptr && n < max_free_; q = q->next_free_) last = q, ++n;
    if (last != nullptr) {
      free_list(std::exchange(last->next_free_, nullptr));
    } else {
      free_list(p);  // max_free_ is 0: keep none
      p = nullptr;
    }
    local_ = p;
  }
  void free_list(Payload<T>* p) noexcept {
    while (p != nullptr) delete_payload(std::exchange(p, p->next_free_));
  }
  static Payload<T>* closed() noexcept { return reinterpret_cast<Payload<T>*>(&kClosedTag); }
  void delete_payload(Payload<T>* p) noexcept {
    delete p;
    unref();
  }
  void unref() noexcept {
    if (refs_.fetch_sub(1, std::memory_order_acq_rel) == 1) delete this;
  }
  static inline char kClosedTag = 0;
  std::atomic<Payload<T>*> head_{nullptr};  // released payloads, newest first; closed() once the pool has ended
  Payload<T>* local_ = nullptr;             // the acquirer's own: taken from head_, not yet handed out
  std::size_t max_free_;
  std::atomic<std::size_t> refs_{1};  // the owning PacketPool + every payload alive
};

template <class T>
void Payload<T>::recycle() noexcept {
  if (pool_ != nullptr) {
    pool_->give_back(this);
  } else {
    delete this;
  }
}

}  // namespace detail

template <class T>
class Writable;

class Packet {
 public:
  Packet() noexcept = default;
  Packet(const Packet& o) noexcept : p_(o.p_), ts_(o.ts_), entry_ns_(o.entry_ns_), seq_(o.seq_) {
    if (p_) p_->add_ref();
  }
  Packet(Packet&& o) noexcept : p_(std::exchange(o.p_, nullptr)), ts_(o.ts_), entry_ns_(o.entry_ns_), seq_(o.seq_) {}
  Packet& operator=(const Packet& o) noexcept {
    if (this != &o) {
      Packet tmp(o);
      swap(tmp);
    }
    return *this;
  }
  Packet& operator=(Packet&& o) noexcept {
    if (this != &o) {
      detail::PayloadBase* old = std::exchange(p_, std::exchange(o.p_, nullptr));
      ts_ = o.ts_;
      entry_ns_ = o.entry_ns_;
      seq_ = o.seq_;
      if (old) old->release();  // last: releasing may run code that reads this packet's old payload only
    }
    return *this;
  }
  ~Packet() {
    if (p_) p_->release();
  }
  void swap(Packet& o) noexcept {
    std::swap(p_, o.p_);
    std::swap(ts_, o.ts_);
    std::swap(entry_ns_, o.entry_ns_);
    std::swap(seq_, o.seq_);
  }

  bool empty() const noexcept { return p_ == nullptr; }
  // Drops the payload reference (the packet becomes empty), without the stores of assigning Packet{}.
  void reset() noexcept {
    if (p_) std::exchange(p_, nullptr)->release();
  }
  template <class T>
  bool holds() const noexcept {
    return p_ != nullptr && p_->tag() == &kPacketTypeTag<T>;
  }
  // Precondition: holds<T>(). Ports are type-checked when the graph is validated.
  template <class T>
  const T& get() const noexcept {
    return static_cast<const detail::Payload<T>*>(p_)->value;
  }
  // nullptr unless holds<T>().
  template <class T>
  const T* get_if() const noexcept {
    return holds<T>() ? &get<T>() : nullptr;
  }

  Timestamp timestamp() const noexcept { return ts_; }
  std::int64_t entry_ns() const noexcept { return entry_ns_; }
  std::uint64_t seq() const noexcept { return seq_ & ~kRestartBit; }
  // The first packet of a new pass over the media (a looped file): it does not follow the packet before it on its
  // stream. Set by the runtime on what a node emits from such an input set (or what a source marks,
  // ProcessContext::mark_restart), so nodes downstream start again there (Node::restart()).
  bool restart() const noexcept { return (seq_ & kRestartBit) != 0; }
  // The same payload at another timestamp.
  Packet at(Timestamp t) const noexcept {
    Packet p(*this);
    p.ts_ = t;
    return p;
  }
  // Engine use: stamp the time the packet entered the graph and its sequence number (the restart bit stays).
  void stamp(std::int64_t entry_ns, std::uint64_t seq) noexcept { stamp(entry_ns, seq, restart()); }
  // ... and set the restart bit to `restart`. The entry time is stored only when it changes: a node's emit keeps its
  // input's, and a store into the middle of a packet just moved in stalls the copy that follows (its wide load cannot
  // be forwarded from two stores).
  void stamp(std::int64_t entry_ns, std::uint64_t seq, bool restart) noexcept {
    if (entry_ns_ != entry_ns) entry_ns_ = entry_ns;
    seq_ = (seq & ~kRestartBit) | (restart ? kRestartBit : 0);
  }
  // Engine use, and tests: set the restart bit (a node's emits take their context's, ProcessContext::restart()).
  void set_restart(bool on) noexcept { seq_ = (seq_ & ~kRestartBit) | (on ? kRestartBit : 0); }
  void set_timestamp(Timestamp t) noexcept { ts_ = t; }
  // How many Packets share the payload (for tests).
  std::uint32_t use_count() const noexcept { return p_ ? p_->refs() : 0; }

  // Allocates one payload. In steady-state paths prefer PacketPool<T>.
  template <class T, class... A>
  static Packet make(Timestamp t, A&&... a) {
    return Packet(new detail::Payload<T>(nullptr, std::forward<A>(a)...), t);
  }

 private:
  template <class T>
  friend class Writable;
  Packet(detail::PayloadBase* p, Timestamp t) noexcept : p_(p), ts_(t) {}
  static constexpr std::uint64_t kRestartBit = 1ull << 63;  // in seq_: a packet stays 32 bytes
  detail::PayloadBase* p_ = nullptr;
  Timestamp ts_ = ts::kUnset;
  std::int64_t entry_ns_ = 0;
  std::uint64_t seq_ = 0;
};

// A payload owned by one writer until it is turned into a Packet (by emitting it). Not thread-safe.
template <class T>
class Writable {
 public:
  Writable() noexcept = default;
  explicit Writable(detail::Payload<T>* p) noexcept : p_(p) {}
  Writable(Writable&& o) noexcept : p_(std::exchange(o.p_, nullptr)) {}
  Writable& operator=(Writable&& o) noexcept {
    std::swap(p_, o.p_);
    return *this;
  }
  Writable(const Writable&) = delete;
  Writable& operator=(const Writable&) = delete;
  ~Writable() {
    if (p_) p_->release();
  }
  T* operator->() noexcept { return &p_->value; }
  T& operator*() noexcept { return p_->value; }
  explicit operator bool() const noexcept { return p_ != nullptr; }
  Packet to_packet(Timestamp t) && noexcept { return Packet(std::exchange(p_, nullptr), t); }

 private:
  detail::Payload<T>* p_ = nullptr;
};

// Recycles payloads of type T. acquire() allocates only when no recycled payload is free (so not in
// steady state, once as many payloads exist as are ever in flight at once); a recycled payload keeps its
// previous contents (and their capacity) for the writer to overwrite. At most `max_free` idle payloads
// are kept (the rest are freed when acquire() next takes back the released ones). acquire() is called by one thread
// at a time; payloads may be released on any thread.
template <class T>
class PacketPool {
 public:
  explicit PacketPool(std::size_t max_free = 4096) : core_(new detail::PoolCore<T>(max_free)) {}
  PacketPool(const PacketPool&) = delete;
  PacketPool& operator=(const PacketPool&) = delete;
  ~PacketPool() { core_->close(); }
  Writable<T> acquire() { return Writable<T>(core_->acquire()); }

 private:
  detail::PoolCore<T>* core_;
};

}  // namespace moodflow
