// Packets: shared payloads, reference counts, type checks, pool recycling.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <set>
#include <thread>
#include <vector>

#include "moodflow/packet.hpp"
#include "moodflow/types/blob.hpp"
#include "test_nodes.hpp"

namespace moodflow {
namespace {

TEST(Packet, SharesPayloadAndCountsReferences) {
  Packet a = Packet::make<Blob>(42, Blob{7, 9, {1, 2, 3}});
  EXPECT_EQ(a.use_count(), 1u);
  Packet b = a;
  EXPECT_EQ(a.use_count(), 2u);
  EXPECT_EQ(&a.get<Blob>(), &b.get<Blob>());
  Packet c = b.at(100);
  EXPECT_EQ(c.timestamp(), 100);
  EXPECT_EQ(b.timestamp(), 42);
  EXPECT_EQ(a.use_count(), 3u);
  b = Packet{};
  c = std::move(a);
  EXPECT_TRUE(a.empty());
  EXPECT_EQ(c.use_count(), 1u);
  EXPECT_EQ(c.get<Blob>().value, 9u);
}

TEST(Packet, TypeCheckedAccess) {
  Packet a = Packet::make<Blob>(0);
  EXPECT_TRUE(a.holds<Blob>());
  EXPECT_FALSE(a.holds<test::TestFrame>());
  EXPECT_EQ(a.get_if<test::TestFrame>(), nullptr);
  EXPECT_NE(a.get_if<Blob>(), nullptr);
  EXPECT_FALSE(Packet{}.holds<Blob>());
}

TEST(PacketPool, RecyclesPayloadsWithTheirCapacity) {
  PacketPool<Blob> pool(4);
  const void* first = nullptr;
  {
    auto w = pool.acquire();
    w->bytes.resize(1000);
    first = &*w;
    Packet p = std::move(w).to_packet(1);
    EXPECT_EQ(p.get<Blob>().bytes.size(), 1000u);
  }  // released: back to the pool
  auto w2 = pool.acquire();
  EXPECT_EQ(&*w2, first);
  EXPECT_GE(w2->bytes.capacity(), 1000u);
}

TEST(PacketPool, PayloadsOutliveThePoolAndCrossThreads) {
  std::vector<Packet> kept;
  {
    PacketPool<Blob> pool(2);
    for (int i = 0; i < 10; ++i) {
      auto w = pool.acquire();
      w->index = static_cast<std::uint64_t>(i);
      kept.push_back(std::move(w).to_packet(i));
    }
  }  // pool gone; payloads still alive, each with what was written into it
  for (std::size_t i = 0; i < kept.size(); ++i) {
    ASSERT_EQ(kept[i].use_count(), 1u) << i;
    EXPECT_EQ(kept[i].get<Blob>().index, i) << i;
  }
  // Read back and released on another thread (ASan/TSan check the memory and the release order).
  std::vector<std::uint64_t> read(kept.size(), ~std::uint64_t{0});
  std::thread t([&] {
    for (std::size_t i = 0; i < kept.size(); ++i) {
      read[i] = kept[i].get<Blob>().index;
      kept[i] = Packet{};
    }
  });
  t.join();
  for (std::size_t i = 0; i < kept.size(); ++i) {
    EXPECT_EQ(read[i], i) << i;
    EXPECT_TRUE(kept[i].empty()) << i;
  }
}

// A payload that counts its own constructions and destructions.
struct Counted {
  static std::atomic<int> alive;
  std::uint64_t v = 0;
  Counted() { alive.fetch_add(1); }
  Counted(const Counted& o) : v(o.v) { alive.fetch_add(1); }
  Counted& operator=(const Counted&) = default;
  ~Counted() { alive.fetch_sub(1); }
};
std::atomic<int> Counted::alive{0};

}  // namespace
}  // namespace moodflow

MOODFLOW_PACKET_TYPE(moodflow::Counted, "Counted");

namespace moodflow {
namespace {

// At most max_free idle payloads are kept: ten released to a pool of max_free 2, and the next acquire frees eight of
// them (counted by the payloads' own destructors) and hands out one of the two it keeps.
TEST(PacketPool, KeepsAtMostMaxFreeIdlePayloads) {
  {
    PacketPool<Counted> pool(2);
    std::vector<Packet> held;
    for (int i = 0; i < 10; ++i) held.push_back(pool.acquire().to_packet(i));
    ASSERT_EQ(Counted::alive.load(), 10);
    held.clear();
    auto w = pool.acquire();
    EXPECT_EQ(Counted::alive.load(), 2);
    auto w2 = pool.acquire();
    auto w3 = pool.acquire();  // the third is new
    EXPECT_EQ(Counted::alive.load(), 3);
  }
  EXPECT_EQ(Counted::alive.load(), 0);
}

// The lock-free free list under a race: packets released on two threads while the pool that made them is destroyed
// on a third. Every payload is freed exactly once, whichever side sees the other (none leaks: the count returns to
// zero; ASan and TSan runs also check the memory and the ordering), and a live pool hands out recycled payloads.
TEST(PacketPool, ReleasesRacingThePoolsEndFreeEveryPayloadOnce) {
  for (int round = 0; round < 200; ++round) {
    std::vector<Packet> a, b;
    auto pool = std::make_unique<PacketPool<Counted>>(64);
    for (int i = 0; i < 64; ++i) (i % 2 ? a : b).push_back(pool->acquire().to_packet(i));
    std::atomic<bool> go{false};
    auto release = [&go](std::vector<Packet>& v) {
      while (!go.load()) {
      }
      for (auto& p : v) p = Packet{};
    };
    std::thread t1(release, std::ref(a)), t2(release, std::ref(b));
    go = true;
    pool.reset();
    t1.join();
    t2.join();
    ASSERT_EQ(Counted::alive.load(), 0) << "round " << round;
  }
  PacketPool<Counted> pool(64);
  std::vector<Packet> held;
  std::set<const void*> made;
  for (int i = 0; i < 32; ++i) {
    auto w = pool.acquire();
    made.insert(&*w);
    held.push_back(std::move(w).to_packet(i));
  }
  std::thread t([&] { held.clear(); });
  t.join();
  std::vector<Writable<Counted>> again;
  for (int i = 0; i < 32; ++i) {
    again.push_back(pool.acquire());
    EXPECT_TRUE(made.count(&*again.back())) << "recycled, not new: " << i;
  }
}

}  // namespace
}  // namespace moodflow
