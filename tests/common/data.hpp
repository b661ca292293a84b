// Test access to the real clips in ../shared/data (beside the project; absent on a user's clone) and
// to the small fixtures committed in tests/fixtures/.
#pragma once

#include <filesystem>
#include <gtest/gtest.h>
#include <string>

namespace moodflow::test {

inline std::filesystem::path shared_data_dir() {
  return std::filesystem::path(MOODFLOW_SOURCE_DIR) / ".." / "shared" / "data";
}
inline std::filesystem::path fixture(const std::string& rel) {
  return std::filesystem::path(MOODFLOW_SOURCE_DIR) / "tests" / "fixtures" / rel;
}

}  // namespace moodflow::test

// Skips the test, with a message saying why, when ../shared/data/REL is absent; else sets VAR to its path.
#define MOODFLOW_SHARED_DATA(VAR, REL)                                                              \
  const std::filesystem::path VAR = ::moodflow::test::shared_data_dir() / (REL);                   \
  if (!std::filesystem::exists(VAR)) {                                                             \
    GTEST_SKIP() << "needs ../shared/data/" << (REL) << " (real clips beside the project; absent "  \
                 << "on a user's clone)";                                                          \
  }
