// Counts heap allocations (malloc and friends, which operator new, Eigen and OpenCV all end in) on the calling
// thread while a Scope is alive, to check the "no allocation once sized" contracts. Interposes glibc's malloc
// (alloc_counter.cpp); under sanitizers, which own malloc, counting is unavailable and the tests skip.
#pragma once

namespace moodflow::test {

// True when allocations are actually being seen (checked with a deliberate malloc).
bool alloc_counting_available();

class AllocScope {
 public:
  AllocScope();
  ~AllocScope();
  AllocScope(const AllocScope&) = delete;
  AllocScope& operator=(const AllocScope&) = delete;
  long count() const;

 private:
  long start_;
};

}  // namespace moodflow::test
