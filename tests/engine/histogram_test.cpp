// Histogram quantiles against exact order statistics of the same samples.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "moodflow/stats.hpp"

namespace moodflow {
namespace {

TEST(Histogram, QuantilesWithinThreePercentOfExact) {
  std::mt19937_64 rng(5);
  std::lognormal_distribution<double> d(9.0, 1.5);  // ~8 µs median, long tail
  std::vector<std::int64_t> v;
  Histogram h;
  for (int i = 0; i < 100000; ++i) {
    const auto x = static_cast<std::int64_t>(d(rng));
    v.push_back(x);
    h.record(x);
  }
  std::sort(v.begin(), v.end());
  for (double q : {0.1, 0.5, 0.9, 0.99, 0.999}) {
    const auto exact = static_cast<double>(v[static_cast<std::size_t>(std::ceil(q * v.size())) - 1]);
    EXPECT_NEAR(static_cast<double>(h.quantile(q)), exact, 0.035 * exact + 1) << "q=" << q;
  }
  EXPECT_EQ(h.max(), v.back());
  EXPECT_EQ(h.min(), v.front());
  EXPECT_EQ(h.count(), v.size());
}

TEST(Histogram, SmallValuesAreExactAndEmptyIsZero) {
  Histogram h;
  EXPECT_EQ(h.quantile(0.5), 0);
  for (int i = 0; i < 10; ++i) h.record(i);
  EXPECT_EQ(h.quantile(0.5), 4);
  EXPECT_EQ(h.quantile(1.0), 9);
  Histogram g;
  g.record(1'000'000'000'000);
  g.merge(h);
  EXPECT_EQ(g.count(), 11u);
  EXPECT_EQ(g.max(), 1'000'000'000'000);
}

}  // namespace
}  // namespace moodflow
