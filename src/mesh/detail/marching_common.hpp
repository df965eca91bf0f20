#pragma once
// Pieces shared by marching cubes and marching tetrahedra: input checks, slices of the (optionally
// virtually padded) field, index → world map, per-slab partial meshes and their ordered merge.

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace anatomesh::detail {

/// Throws ParameterError for an invalid geometry, non-finite iso, a 4D image, or (without cap) an
/// axis with fewer than 2 samples.
void check_iso_input(const ImageGeometry& g, double iso, bool cap, const char* what);

/// The size of a transparent huge page (x86-64, and the alignment this file's mappings use).
inline constexpr std::size_t kHugePage = std::size_t{2} << 20;

/// Fresh memory for large work arrays. In this kind of pass a first touch of a 4 KiB page costs
/// more than the work done on it (measured on the machines of docs/performance.md: 15–30 µs a fault, i.e. a 1 MiB
/// edge cache costs about 5 ms before the first vertex is written), so blocks of 256 KiB or more
/// are mapped directly, aligned to 2 MiB and advised for transparent huge pages (Linux "madvise"
/// mode; one fault and one 2 MiB clear per huge page). Smaller blocks come from the heap. The
/// contents are unspecified; not copyable. `take` / `give_back` reuse a per-thread cache of two
/// blocks, so that repeated calls do not fault their work arrays in again.
class WorkBuffer {
public:
  WorkBuffer() = default;
  explicit WorkBuffer(std::size_t bytes);
  /// A cached block of this thread of at least `bytes` (and not much more), else a new one.
  static WorkBuffer take(std::size_t bytes);
  /// Keeps `b` in this thread's cache (replacing a smaller block) or frees it.
  static void give_back(WorkBuffer&& b);
  WorkBuffer(WorkBuffer&& o) noexcept;
  WorkBuffer& operator=(WorkBuffer&& o) noexcept;
  WorkBuffer(const WorkBuffer&) = delete;
  WorkBuffer& operator=(const WorkBuffer&) = delete;
  ~WorkBuffer();
  std::byte* data() const { return data_; }
  std::size_t size() const { return size_; }

private:
  void release();
  std::byte* data_ = nullptr;
  std::size_t size_ = 0;
  std::size_t mapped_ = 0; ///< length of the mapping (0: heap block)
};

/// Hints the kernel to back the whole 2 MiB blocks of [p, p + bytes) with huge pages (Linux; a
/// no-op elsewhere). When the range is a fresh glibc chunk mapped on its own at a 2 MiB boundary
/// (what reserve_huge asks for), its first block, where malloc's header already sits on a 4 KiB
/// page, is swapped for a huge page with the same contents (mremap), so that it too is faulted
/// once instead of 512 times.
void advise_huge_pages(void* p, std::size_t bytes);

/// `v.reserve(n)` for a vector that is still empty. A reservation of 1 MiB or more is rounded up
/// so that glibc maps it on its own as a whole number of 2 MiB blocks (which the kernel aligns)
/// and at least 34 MiB (above glibc's largest dynamic mmap threshold, so that it is never carved
/// from a heap that free() trims and the next call faults in again); it is advised for huge
/// pages, so its first touch costs one fault per 2 MiB instead of 512. Only address space is
/// reserved: pages that are never written cost no memory.
template <class T> void reserve_huge(std::vector<T>& v, std::size_t n) {
  constexpr std::size_t huge = kHugePage;
  std::size_t bytes = n * sizeof(T);
  if (bytes >= (std::size_t{1} << 20)) {
    bytes = std::max(bytes + 4096, std::size_t{17} * huge);
    bytes = (bytes + huge - 1) / huge * huge - 4096; // + malloc header → k · 2 MiB
    n = bytes / sizeof(T);
  }
  v.reserve(n);
  if (v.capacity() * sizeof(T) >= (std::size_t{1} << 20))
    advise_huge_pages(v.data(), v.capacity() * sizeof(T));
}

/// Gives the unused pages of [p + used, p + capacity) back to the system (Linux, blocks of 1 MiB
/// or more; a no-op elsewhere): the whole 2 MiB pages behind the used part, and, while less than
/// 2 MiB is used, also the tail of the partly used one (page by page), which reserve_huge's huge
/// pages would otherwise keep resident. So an array keeps at most one partly used huge page, and
/// only when it uses more than that page holds. The range reads as zeros afterwards and faults
/// in again if it is written.
void release_unused_pages(void* p, std::size_t used, std::size_t capacity);
/// Faults in (Linux 5.14+, MADV_POPULATE_WRITE; a no-op elsewhere or where refused) the whole
/// 4 KiB pages of [p + from, p + to), so that later writes there do not stop on page faults.
void prefault_pages(void* p, std::size_t from, std::size_t to);
template <class T> void release_unused_capacity(std::vector<T>& v) {
  release_unused_pages(v.data(), v.size() * sizeof(T), v.capacity() * sizeof(T));
}

/// The float threshold that classifies float samples as `iso` does: v > result ⇔ double(v) > iso
/// (the largest float ≤ iso; −inf below the float range, the largest float above it).
float float_cut(double iso);

/// Crossing parameter of iso on the edge from value va to value vb (which lie on either side),
/// in double, clamped to [kMinEdgeT, 1 − kMinEdgeT] so that no vertex lands on a sample.
inline double edge_parameter(double iso, float va, float vb) {
  const double t = (iso - double(va)) / (double(vb) - double(va));
  return t < kMinEdgeT ? kMinEdgeT : (t > 1.0 - kMinEdgeT ? 1.0 - kMinEdgeT : t);
}

/// Slices of the effective grid: the image itself, or (cap) the image with one virtual voxel of
/// padding on every side. A pad sample next to an in-image sample v takes 2·iso − v when v > iso
/// (so the crossing lies half a voxel outside) and iso otherwise; pad samples with no in-image
/// neighbour take iso. Values equal to iso count as below, so the pad is always outside. `iso`
/// here is the float classification threshold (`float_cut` of the extraction's iso).
/// With cap, slices are materialised in a ring of 4 (s−1 … s+2 may be live at once) held in one
/// WorkBuffer.
class SliceSource {
public:
  SliceSource(ImageView<const float> image, float iso, bool cap);
  ~SliceSource();
  SliceSource(const SliceSource&) = delete;
  SliceSource& operator=(const SliceSource&) = delete;
  /// Effective slice s (0 ≤ s < nz), nx·ny samples, x fastest.
  const float* slice(std::int64_t s);
  std::int64_t nx = 0, ny = 0, nz = 0;

private:
  float pad_value(float inside_neighbour) const;
  ImageView<const float> image_;
  float iso_;
  int pad_;
  std::int64_t inx_ = 0, iny_ = 0, inz_ = 0;
  WorkBuffer ring_buffer_;
  std::array<float*, 4> ring_{};
  std::array<std::int64_t, 4> tag_{-1, -1, -1, -1};
};

/// Effective index → world: world = origin + m · p; gradient (index space) → world gradient.
struct WorldMap {
  WorldMap(const ImageGeometry& g, int pad);
  Mat3d m;
  Vec3d origin;
  Mat3d gradient; ///< D · diag(1/spacing)
  bool flip = false; ///< det(direction) < 0: triangle order reversed
};

/// Where one slab's vertices and triangles start in a SlabMesh that holds several.
struct SlabSegment {
  std::size_t points = 0, tris = 0;
  std::int64_t slab = 0; ///< index of the slab (its order in the mesh)
};

/// Partial mesh of one or more slabs. Without segments it is one slab (or a run of slabs in
/// order) and triangle ids ≥ 0 are its vertices. With segments (in the order they were made,
/// not necessarily the slabs' order), a slab's triangle ids ≥ 0 are its own vertices or those of
/// the slab above when that one is in the same SlabMesh. Id −(f+1) is the f-th vertex of the
/// slab above that is in the next SlabMesh (the shared slice, created there in the same order).
struct SlabMesh {
  std::vector<Vec3d> points;
  std::vector<float> normals; ///< 3 per point when normals are computed
  std::vector<Tri> tris;
  std::vector<SlabSegment> segments;
  std::size_t foreign_from = 0; ///< triangles before this one hold no foreign id
};

/// `reserve_huge(v, n)` through a small process-wide pool of the arrays that merge_slabs copies
/// and drops (those of every slab but the first): the smallest pooled array of at least n
/// elements is taken, emptied, when there is one. Repeated extractions then neither fault
/// these arrays in again nor unmap them (on the machines of docs/performance.md an unmap with two threads costs
/// about 0.1 ms, the TLB shootdown on the other vCPU). The pool keeps at most 4 arrays of each
/// kind, the largest offered, with the pages they touched.
void reserve_pooled(std::vector<Vec3d>& v, std::size_t n);
void reserve_pooled(std::vector<Tri>& v, std::size_t n);
void reserve_pooled(std::vector<float>& v, std::size_t n);
/// Offers `v` to the pool (or frees it); `v` is left empty.
void return_to_pool(std::vector<Vec3d>& v);
void return_to_pool(std::vector<Tri>& v);
void return_to_pool(std::vector<float>& v);

/// Concatenates slabs in order into `mesh` (ids remapped), adding "normals" when asked. The
/// first slab's arrays are moved into the mesh (reserve them for the whole surface, through
/// reserve_huge, to make the merge a parallel copy of the others behind them); `slabs` is left
/// empty. Each array of another slab is returned to the pool, and the unused tail of each of the
/// mesh's arrays released, by the thread that copies its last piece, so that this work is
/// shared too.
void merge_slabs(std::vector<SlabMesh>& slabs, bool normals, TriMesh& mesh);

/// marching_cubes with `parts` parts (at most one a slab). With two parts and `bottom_slabs`
/// ≥ 0, part 0 takes only the lowest `bottom_slabs` slabs and part 1 the rest from the top
/// down (when the parts run one after the other: set_threads(1)), so that tests can put the
/// meeting point anywhere; −1: they share the slabs out as they go.
TriMesh marching_cubes_parts(ImageView<const float> image, double iso,
                             const MarchingCubesOptions& opt, std::int64_t parts,
                             std::int64_t bottom_slabs);

} // namespace anatomesh::detail
