#pragma once
// Zero-filled images of the size of a full volume, allocated with transparent huge pages where
// the kernel offers them on request (Linux "madvise" mode): a fresh 256³ int32 label image is
// 64 MiB, and with 4 KiB pages its first touch costs 16 k page faults — more than the whole
// labelling. Elsewhere it is a plain zero-filled allocation.
#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace anatomesh::detail {

template <class T> Image<T> zero_image(const ImageGeometry& g) {
  const auto n = static_cast<std::size_t>(g.voxel_count());
  std::vector<T> v;
  v.reserve(n);
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t huge = std::uintptr_t{2} << 20;
  const auto a = reinterpret_cast<std::uintptr_t>(v.data());
  const std::uintptr_t b = a + n * sizeof(T);
  const std::uintptr_t a2 = (a + huge - 1) & ~(huge - 1), b2 = b & ~(huge - 1);
  if (b2 > a2) (void)madvise(reinterpret_cast<void*>(a2), b2 - a2, MADV_HUGEPAGE); // a hint only
#endif
  v.resize(n); // value-initialised: zero
  Image<T> img;
  img.buffer() = std::move(v);
  img.set_geometry(g); // validates the geometry against the voxel count
  return img;
}

} // namespace anatomesh::detail
