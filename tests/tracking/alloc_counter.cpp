// Heap-allocation counter for the allocation-contract tests: replaces malloc/calloc/realloc/memalign (glibc
// supports replacing them; we forward to its __libc_* entry points) and counts calls on this thread.
// Not built into anything but face_math_tests. Disabled under ASan/TSan, which interpose malloc themselves.
#include "alloc_counter.hpp"

#include <cstddef>
#include <cstdlib>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define MOODFLOW_ALLOC_COUNTER 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define MOODFLOW_ALLOC_COUNTER 0
#endif
#endif
#if !defined(MOODFLOW_ALLOC_COUNTER) && defined(__GLIBC__)
#define MOODFLOW_ALLOC_COUNTER 1
#endif
#if !defined(MOODFLOW_ALLOC_COUNTER)
#define MOODFLOW_ALLOC_COUNTER 0
#endif

namespace {
thread_local long t_allocs = 0;
}

#if MOODFLOW_ALLOC_COUNTER
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);

void* malloc(std::size_t n) {
  ++t_allocs;
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) {
  ++t_allocs;
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) {
  ++t_allocs;
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
void* memalign(std::size_t alignment, std::size_t n) {
  ++t_allocs;
  return __libc_memalign(alignment, n);
}
void* aligned_alloc(std::size_t alignment, std::size_t n) {
  ++t_allocs;
  return __libc_memalign(alignment, n);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t n) {
  ++t_allocs;
  void* p = __libc_memalign(alignment, n);
  if (p == nullptr) return 12;  // ENOMEM
  *out = p;
  return 0;
}
}
#endif

namespace moodflow::test {

bool alloc_counting_available() {
  const long before = t_allocs;
  void* volatile p = std::malloc(24);
  std::free(p);
  return t_allocs != before;
}

AllocScope::AllocScope() : start_(t_allocs) {}
AllocScope::~AllocScope() = default;
long AllocScope::count() const { return t_allocs - start_; }

}  // namespace moodflow::test
