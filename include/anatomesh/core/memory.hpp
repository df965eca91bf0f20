#pragma once
/// \file
/// Large working arrays backed by transparent huge pages where the kernel grants them on request
/// (Linux "madvise" mode; a hint, a no-op elsewhere). A fresh array of several MB is otherwise
/// faulted in 4 KiB at a time on first touch (on the machines measured here about 12 µs of CPU a
/// fault), which for volume-sized outputs (a 256³ int32 label image is 64 MiB) costs more than
/// the pass that fills them. Only the whole 2 MiB blocks inside the storage are advised.

#include <cstddef>
#include <cstdint>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace anatomesh {

/// Asks for huge pages on the whole 2 MiB blocks inside [p, p + bytes).
inline void madvise_huge_blocks([[maybe_unused]] const void* p, [[maybe_unused]] std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t huge = std::uintptr_t{2} << 20;
  const auto a = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t begin = (a + huge - 1) & ~(huge - 1), end = (a + bytes) & ~(huge - 1);
  if (end > begin) (void)madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#endif
}

/// Reserves room for n elements; new storage is advised for huge pages before its first touch.
template <class T> void huge_reserve(std::vector<T>& v, std::size_t n) {
  if (n <= v.capacity()) return;
  v.reserve(n);
  madvise_huge_blocks(v.data(), n * sizeof(T));
}

/// huge_reserve, then resize to n (value-initialised) elements.
template <class T> void huge_resize(std::vector<T>& v, std::size_t n) {
  huge_reserve(v, n);
  v.resize(n);
}

/// A vector of n value-initialised (zero) elements on huge-page-advised storage.
template <class T> std::vector<T> huge_vector(std::size_t n) {
  std::vector<T> v;
  huge_resize(v, n);
  return v;
}

} // namespace anatomesh
