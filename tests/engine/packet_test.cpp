// Packets: shared payloads, reference counts, type checks, pool recycling.
#include <gtest/gtest.h>

#include <cstdint>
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

}  // namespace
}  // namespace moodflow
