#pragma once
// Zero-filled images of the size of a full volume, allocated with transparent huge pages where
// the kernel offers them on request (Linux "madvise" mode): a fresh 256³ int32 label image is
// 64 MiB, and with 4 KiB pages its first touch costs 16 k page faults — more than the whole
// labelling. Elsewhere it is a plain zero-filled allocation.
#include "anatomesh/core/memory.hpp"
#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh::detail {

template <class T> Image<T> zero_image(const ImageGeometry& g) {
  const auto n = static_cast<std::size_t>(g.voxel_count());
  std::vector<T> v = huge_vector<T>(n); // zero
  Image<T> img;
  img.buffer() = std::move(v);
  img.set_geometry(g); // validates the geometry against the voxel count
  return img;
}

} // namespace anatomesh::detail
