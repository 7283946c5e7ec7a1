// Internal to the ortho module: anonymous memory for large pixel buffers,
// aligned to 2 MB and rounded up to whole 2 MB pages so that transparent
// huge pages (requested with madvise) can back all of it: a 6 MB frame
// buffer is then 3 page faults instead of ~1500 (those of its unaligned ends
// with 4 KB pages), which is what first touch costs on a virtual machine.
// The memory is zero (fresh pages).
#pragma once

#include <sys/mman.h>

#include <cstddef>
#include <cstdint>
#include <new>

namespace orthofuse {
namespace ortho {
namespace internal {

constexpr size_t kHugePageBytes = size_t{2} << 20;

// Bytes actually mapped for a request of `bytes`.
inline size_t HugePageRoundUp(size_t bytes) {
  return (bytes + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
}

// At least `bytes` of zero memory, 2 MB aligned; throws std::bad_alloc.
// Free with UnmapHugePages(p, bytes) (the same `bytes`).
inline void* MapHugePages(size_t bytes) {
  if (bytes == 0) return nullptr;
  const size_t size = HugePageRoundUp(bytes);
  void* raw =
      mmap(nullptr, size + kHugePageBytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) throw std::bad_alloc();
  const uintptr_t begin = reinterpret_cast<uintptr_t>(raw);
  const uintptr_t aligned = (begin + kHugePageBytes - 1) / kHugePageBytes * kHugePageBytes;
  // Trim the unaligned head and the tail beyond `size`.
  if (aligned > begin) munmap(raw, aligned - begin);
  const uintptr_t end = begin + size + kHugePageBytes;
  if (end > aligned + size) munmap(reinterpret_cast<void*>(aligned + size), end - (aligned + size));
  void* p = reinterpret_cast<void*>(aligned);
#ifdef MADV_HUGEPAGE
  madvise(p, size, MADV_HUGEPAGE);  // a hint; failure is harmless
#endif
  return p;
}

inline void UnmapHugePages(void* p, size_t bytes) {
  if (p) munmap(p, HugePageRoundUp(bytes));
}

// std::vector allocator on MapHugePages, for large scratch vectors built
// once per run (fresh memory either way; whole huge pages fault ~500x less).
template <typename T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <typename U>
  HugePageAllocator(const HugePageAllocator<U>&) {}
  T* allocate(size_t n) { return static_cast<T*>(MapHugePages(n * sizeof(T))); }
  void deallocate(T* p, size_t n) { UnmapHugePages(p, n * sizeof(T)); }
  template <typename U>
  bool operator==(const HugePageAllocator<U>&) const {
    return true;
  }
  template <typename U>
  bool operator!=(const HugePageAllocator<U>&) const {
    return false;
  }
};

}  // namespace internal
}  // namespace ortho
}  // namespace orthofuse
