#pragma once
// The block-form (cuberille) surface engine shared by cuberille, dual and the per-label surfaces of
// multilabel: membership bits per voxel row, per-corner fan tables and a two-pass (count, write)
// extraction over lattice planes, parallel over slabs of planes.
//
// Layout of the bits: the box of nx × ny × nz voxels is padded by one empty voxel on every side;
// voxel (i, j, k) of the box is bit i + 1 of padded row (j + 1, k + 1); every padded row has
// `words` 64-bit words (bits beyond nx + 1 are zero).
//
// Vertices live on the lattice of voxel corners; corner (ic, jc, kc), 0 ≤ ic ≤ nx etc., is
// surrounded by the 2×2×2 block of voxels (ic − 1 … ic, jc − 1 … jc, kc − 1 … kc). The faces
// incident to a corner are the (up to 12) faces between face-adjacent voxels of its block that
// differ; faces that pair across the six half-edges at the corner (two faces around an edge pair;
// four are paired by the connectivity rule: same foreground voxel for 6, same background voxel
// for 18/26) form fans, and each fan is one vertex. That is a function of the 8-bit block
// configuration only, so it is tabled once (see cuberille.hpp for why this gives a 2-manifold).

#include "anatomesh/core/memory.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace anatomesh::detail {

/// Set bits of a word, inline (without -mpopcnt, std::popcount is a libgcc call).
inline int popcount64(std::uint64_t x) {
#if defined(__POPCNT__)
  return __builtin_popcountll(x);
#else
  x = x - ((x >> 1) & 0x5555555555555555ull);
  x = (x & 0x3333333333333333ull) + ((x >> 2) & 0x3333333333333333ull);
  x = (x + (x >> 4)) & 0x0f0f0f0f0f0f0f0full;
  return static_cast<int>((x * 0x0101010101010101ull) >> 56);
#endif
}

/// Membership bits of a box of voxels (see the file comment for the layout).
struct VoxelBits {
  std::int64_t nx = 0, ny = 0, nz = 0; ///< box size in voxels
  std::int64_t words = 0;              ///< 64-bit words per padded row: ⌈(nx + 2) / 64⌉
  std::vector<std::uint64_t> bits;     ///< (ny + 2) · (nz + 2) padded rows
  const std::uint64_t* row(std::int64_t jp, std::int64_t kp) const {
    return bits.data() + (jp + (ny + 2) * kp) * words;
  }
  std::uint64_t* row(std::int64_t jp, std::int64_t kp) {
    return bits.data() + (jp + (ny + 2) * kp) * words;
  }
  /// Zeroed bits for a box of the given size.
  void reset(std::int64_t sx, std::int64_t sy, std::int64_t sz);
};

/// Packs `n` membership flags (`src[i] == value`, or `src[i] != 0` when `nonzero`) into padded row
/// bits `dst` (flag i at bit i + 1; `dst` zeroed by the caller).
template <class T>
inline void pack_row(const T* src, std::int64_t n, T value, bool nonzero, std::uint64_t* dst,
                     std::int64_t words) {
  std::int64_t i = 0;
  for (std::int64_t w = 0; i < n; ++w) {
    std::uint64_t u = 0;
    const std::int64_t m = n - i < 64 ? n - i : 64;
    bool done = false;
#if defined(__SSE2__)
    if constexpr (sizeof(T) == 1) {
      if (m == 64) {
        const __m128i ref = _mm_set1_epi8(static_cast<char>(nonzero ? T{} : value));
        for (int q = 0; q < 4; ++q) {
          const __m128i x = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i + 16 * q));
          const auto bq = static_cast<std::uint64_t>(
              static_cast<unsigned>(_mm_movemask_epi8(_mm_cmpeq_epi8(x, ref))));
          u |= bq << (16 * q);
        }
        if (nonzero) u = ~u;
        done = true;
      }
    }
#endif
    if (!done)
      for (std::int64_t b = 0; b < m; ++b) {
        const T v = src[i + b];
        u |= static_cast<std::uint64_t>(nonzero ? v != T{} : v == value) << b;
      }
    dst[w] |= u << 1;
    if (w + 1 < words) dst[w + 1] |= u >> 63;
    i += m;
  }
}

/// Bits of `image(lo + (i, j, k)) == value` (or `!= 0` when `nonzero`) over the box of `size`
/// voxels starting at `lo` (inside the image), built in parallel over slices.
template <class T>
VoxelBits make_voxel_bits(ImageView<const T> image, const std::int64_t lo[3],
                          const std::int64_t size[3], T value, bool nonzero);

/// What the engine returns besides the mesh.
struct BlockSurfaceExtras {
  /// When asked for: one key per voxel face (index = the "quad" attribute):
  /// (fg voxel linear index in the box, x fastest) · 6 + axis · 2 + (normal along +axis).
  std::vector<std::int64_t> face_keys;
  std::int64_t faces = 0; ///< number of voxel faces
};

/// Block surface of the set bits: points `origin + m · (ic, jc, kc)` for lattice corner
/// (ic, jc, kc); triangles reversed when `flip`; face attribute "quad". `background_pairs`:
/// the 18/26 rule (else 6). Returns an empty mesh when no bit is set.
TriMesh block_surface(const VoxelBits& bits, bool background_pairs, const Mat3d& m,
                      const Vec3d& origin, bool flip, BlockSurfaceExtras* extras = nullptr);

} // namespace anatomesh::detail
