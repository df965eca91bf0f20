// Marching cubes with MC33 topology (tables derived in detail/mc33_tables.cpp), flying-edges
// style passes over slabs of z. See include/anatomesh/mesh/marching.hpp.
#include "anatomesh/mesh/marching.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/memory.hpp"
#include "anatomesh/core/parallel.hpp"
#include "mesh/detail/marching_common.hpp"
#include "mesh/detail/mc33_tables.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <mutex>
#include <new>
#include <string>
#include <utility>

#if defined(__SSE2__)
#include <immintrin.h>
#endif
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace anatomesh {
namespace detail {

void check_iso_input(const ImageGeometry& g, double iso, bool cap, const char* what) {
  std::string why;
  if (!g.valid(&why))
    throw ParameterError(std::string(what) + ": invalid image geometry (" + why + ")");
  if (!std::isfinite(iso))
    throw ParameterError(std::string(what) + ": iso-value must be finite (got " +
                         error_number(iso) + ")");
  if (g.size[3] != 1)
    throw ParameterError(std::string(what) + ": image must be 3D (got " +
                         std::to_string(g.size[3]) + " frames; extract one frame first)");
  if (!cap && (g.size[0] < 2 || g.size[1] < 2 || g.size[2] < 2))
    throw ParameterError(std::string(what) + ": image must have at least 2 samples along each " +
                         "axis without cap (size " + std::to_string(g.size[0]) + "x" +
                         std::to_string(g.size[1]) + "x" + std::to_string(g.size[2]) + ")");
}

float float_cut(double iso) {
  constexpr double fmax = static_cast<double>(std::numeric_limits<float>::max());
  if (std::isnan(iso)) return std::numeric_limits<float>::quiet_NaN();
  if (iso >= fmax) return std::numeric_limits<float>::max();
  if (iso < -fmax) return -std::numeric_limits<float>::infinity();
  float f = static_cast<float>(iso);
  if (static_cast<double>(f) > iso) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}

WorkBuffer::WorkBuffer(std::size_t bytes) : size_(bytes) {
  if (bytes == 0) return;
#if defined(__linux__)
  constexpr std::size_t huge = kHugePage;
  if (bytes >= (std::size_t{256} << 10)) {
    // map one huge page more than needed and trim the ends, so that the block is 2 MiB aligned
    const std::size_t len = (bytes + huge - 1) / huge * huge;
    void* p = mmap(nullptr, len + huge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) throw std::bad_alloc();
    const auto a = reinterpret_cast<std::uintptr_t>(p);
    const std::uintptr_t b = (a + huge - 1) & ~std::uintptr_t{huge - 1};
    if (b > a) munmap(p, b - a);
    if (b + len < a + len + huge) munmap(reinterpret_cast<void*>(b + len), a + huge - b);
    data_ = reinterpret_cast<std::byte*>(b);
    mapped_ = len;
#if defined(MADV_HUGEPAGE)
    (void)madvise(data_, len, MADV_HUGEPAGE); // a hint only
#endif
    return;
  }
#endif
  data_ = static_cast<std::byte*>(::operator new(bytes));
}

WorkBuffer::WorkBuffer(WorkBuffer&& o) noexcept
    : data_(std::exchange(o.data_, nullptr)), size_(std::exchange(o.size_, 0)),
      mapped_(std::exchange(o.mapped_, 0)) {}

WorkBuffer& WorkBuffer::operator=(WorkBuffer&& o) noexcept {
  if (this != &o) {
    release();
    data_ = std::exchange(o.data_, nullptr);
    size_ = std::exchange(o.size_, 0);
    mapped_ = std::exchange(o.mapped_, 0);
  }
  return *this;
}

WorkBuffer::~WorkBuffer() { release(); }

void WorkBuffer::release() {
  if (!data_) return;
#if defined(__linux__)
  if (mapped_) {
    munmap(data_, mapped_);
    data_ = nullptr;
    return;
  }
#endif
  ::operator delete(data_);
  data_ = nullptr;
}

namespace {
/// Two work blocks kept per thread between calls (at most a few slices each), so that repeated
/// extractions (one per label, per slab of a label map, per benchmark iteration) reuse memory
/// that is already faulted in.
std::array<WorkBuffer, 2>& work_cache() {
  thread_local std::array<WorkBuffer, 2> cache;
  return cache;
}
} // namespace

WorkBuffer WorkBuffer::take(std::size_t bytes) {
  for (WorkBuffer& b : work_cache())
    if (b.data_ && b.size_ >= bytes && (b.size_ <= 4 * bytes + kHugePage)) return std::move(b);
  return WorkBuffer(bytes);
}

void WorkBuffer::give_back(WorkBuffer&& b) {
  if (!b.data_) return;
  auto& cache = work_cache();
  WorkBuffer* slot = &cache[0];
  for (WorkBuffer& c : cache)
    if (!c.data_ || c.size_ < slot->size_) slot = &c;
  if (!slot->data_ || slot->size_ <= b.size_) *slot = std::move(b);
}

namespace {
#if defined(__linux__) && defined(__GLIBC__) && defined(MADV_HUGEPAGE) && defined(MREMAP_FIXED)
/// When [a, a + bytes) is the user part of a glibc chunk of at least 2 MiB that has a mapping of
/// its own starting at a 2 MiB boundary (header of 16 bytes: prev_size 0, size with IS_MMAPPED),
/// the first 2 MiB block of that mapping is replaced by a huge page holding the same first page
/// (the header, written by malloc, has already faulted a 4 KiB page there, which would keep the
/// whole block on 4 KiB pages: 511 more faults). Returns whether it did.
bool huge_first_block(std::uintptr_t a, std::size_t bytes) {
  constexpr std::uintptr_t huge = kHugePage;
  const std::uintptr_t base = a - 16;
  if ((base & (huge - 1)) != 0 || bytes + 16 < huge) return false;
  std::size_t head[2];
  std::memcpy(head, reinterpret_cast<const void*>(base), sizeof head);
  if (head[0] != 0 || (head[1] & 2) == 0 || (head[1] & ~std::size_t{7}) < huge) return false;
  void* r = mmap(nullptr, 2 * huge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (r == MAP_FAILED) return false;
  const auto ra = reinterpret_cast<std::uintptr_t>(r);
  const std::uintptr_t b = (ra + huge - 1) & ~(huge - 1);
  bool moved = false;
  if (madvise(reinterpret_cast<void*>(b), huge, MADV_HUGEPAGE) == 0) {
    std::memcpy(reinterpret_cast<void*>(b), reinterpret_cast<const void*>(base), 4096);
    moved = mremap(reinterpret_cast<void*>(b), huge, huge, MREMAP_MAYMOVE | MREMAP_FIXED,
                   reinterpret_cast<void*>(base)) != MAP_FAILED;
  }
  if (b > ra) munmap(r, b - ra);
  if (!moved) munmap(reinterpret_cast<void*>(b), huge);
  munmap(reinterpret_cast<void*>(b + huge), ra + huge - b);
  return moved;
}
#endif
} // namespace

void advise_huge_pages([[maybe_unused]] void* p, [[maybe_unused]] std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t huge = kHugePage;
  const auto a = reinterpret_cast<std::uintptr_t>(p);
  std::uintptr_t begin = (a + huge - 1) & ~(huge - 1);
#if defined(__GLIBC__) && defined(MREMAP_FIXED)
  if (huge_first_block(a, bytes)) begin = a - 16 + huge;
#endif
  if (a + bytes > begin) madvise_huge_blocks(reinterpret_cast<const void*>(begin), a + bytes - begin);
#endif
}

SliceSource::SliceSource(ImageView<const float> image, float iso, bool cap)
    : image_(image), iso_(iso), pad_(cap ? 1 : 0) {
  const auto& g = image.geometry;
  inx_ = g.size[0];
  iny_ = g.size[1];
  inz_ = g.size[2];
  nx = inx_ + 2 * pad_;
  ny = iny_ + 2 * pad_;
  nz = inz_ + 2 * pad_;
  if (pad_) {
    // every sample of a ring slice is written when the slice is made: no initialisation
    const auto n = static_cast<std::size_t>(nx * ny);
    ring_buffer_ = WorkBuffer::take(4 * n * sizeof(float));
    for (std::size_t r = 0; r < 4; ++r) ring_[r] = reinterpret_cast<float*>(ring_buffer_.data()) + r * n;
    for (auto& t : tag_) t = -1;
  }
}

SliceSource::~SliceSource() { WorkBuffer::give_back(std::move(ring_buffer_)); }

float SliceSource::pad_value(float inside_neighbour) const {
  // makes the crossing between a border sample above iso and the pad sit half-way
  return inside_neighbour > iso_ ? 2.0f * iso_ - inside_neighbour : iso_;
}

const float* SliceSource::slice(std::int64_t s) {
  if (!pad_) return image_.data + s * nx * ny;
  const auto slot = static_cast<std::size_t>(s & 3);
  float* const buf = ring_[slot];
  const std::int64_t n = nx * ny;
  if (tag_[slot] == s) return buf;
  tag_[slot] = s;
  const std::int64_t z = s - 1;
  const float* img = image_.data;
  if (z < 0 || z >= inz_) {
    // face layer below/above the image: one in-image neighbour along z
    const std::int64_t zn = z < 0 ? 0 : inz_ - 1;
    std::fill(buf, buf + n, iso_);
    for (std::int64_t j = 0; j < iny_; ++j) {
      const float* row = img + (zn * iny_ + j) * inx_;
      float* out = buf + (j + 1) * nx + 1;
      for (std::int64_t i = 0; i < inx_; ++i) out[i] = pad_value(row[i]);
    }
    return buf;
  }
  std::fill(buf, buf + nx, iso_);
  std::fill(buf + n - nx, buf + n, iso_);
  for (std::int64_t j = 0; j < iny_; ++j) {
    const float* row = img + (z * iny_ + j) * inx_;
    float* out = buf + (j + 1) * nx;
    out[0] = pad_value(row[0]);
    std::copy(row, row + inx_, out + 1);
    out[nx - 1] = pad_value(row[inx_ - 1]);
  }
  {
    const float* row0 = img + (z * iny_) * inx_;
    const float* row1 = img + (z * iny_ + iny_ - 1) * inx_;
    float* out0 = buf + 1;
    float* out1 = buf + (ny - 1) * nx + 1;
    for (std::int64_t i = 0; i < inx_; ++i) {
      out0[i] = pad_value(row0[i]);
      out1[i] = pad_value(row1[i]);
    }
  }
  return buf;
}

WorldMap::WorldMap(const ImageGeometry& g, int pad) {
  m = g.index_to_world_matrix();
  origin = g.origin - m * Vec3d(pad, pad, pad);
  flip = g.direction.determinant() < 0;
  Mat3d inv_s = Mat3d::Zero();
  for (int a = 0; a < 3; ++a) inv_s(a, a) = 1.0 / g.spacing[a];
  gradient = g.direction * inv_s;
}

void release_unused_pages([[maybe_unused]] void* p, [[maybe_unused]] std::size_t used,
                          [[maybe_unused]] std::size_t capacity) {
#if defined(__linux__)
  if (capacity < (std::size_t{1} << 20)) return;
  const auto a = reinterpret_cast<std::uintptr_t>(p);
  // From 2 MiB used on, the partly used huge page stays whole: giving back its tail splits it,
  // which cost 0.04–0.18 ms an array on the machines of docs/performance.md (3–6 % of an extraction of the real
  // MR), for less than the memory in use. Smaller arrays give back their tail page by page.
  const std::uintptr_t page = used >= kHugePage ? kHugePage : 4096;
  const std::uintptr_t begin = (a + used + page - 1) & ~(page - 1);
  const std::uintptr_t end = (a + capacity) & ~std::uintptr_t{4095};
  if (end > begin) (void)madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
#endif
}

void prefault_pages([[maybe_unused]] void* p, [[maybe_unused]] std::size_t from,
                    [[maybe_unused]] std::size_t to) {
#if defined(__linux__) && defined(MADV_POPULATE_WRITE)
  const auto a = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t begin = (a + from + 4095) & ~std::uintptr_t{4095};
  const std::uintptr_t end = (a + to) & ~std::uintptr_t{4095};
  if (end > begin) (void)madvise(reinterpret_cast<void*>(begin), end - begin, MADV_POPULATE_WRITE);
#endif
}

namespace {
template <class T> struct Pool {
  std::mutex m;
  std::array<std::vector<T>, 4> arrays;
};
template <class T> Pool<T>& pool() {
  static Pool<T> p;
  return p;
}
template <class T> void reserve_from_pool(std::vector<T>& v, std::size_t n) {
  {
    Pool<T>& p = pool<T>();
    const std::lock_guard lock(p.m);
    std::vector<T>* best = nullptr;
    for (auto& a : p.arrays)
      if (a.capacity() >= n && (!best || a.capacity() < best->capacity())) best = &a;
    if (best) {
      v.swap(*best);
      v.clear();
      return;
    }
  }
  reserve_huge(v, n);
}
template <class T> void give_to_pool(std::vector<T>& v) {
  std::vector<T> dropped; // freed outside the lock
  {
    Pool<T>& p = pool<T>();
    const std::lock_guard lock(p.m);
    std::vector<T>* slot = &p.arrays[0];
    for (auto& a : p.arrays)
      if (a.capacity() < slot->capacity()) slot = &a;
    if (slot->capacity() < v.capacity()) {
      dropped.swap(*slot);
      slot->swap(v);
    }
  }
  std::vector<T>().swap(v);
}

/// Foreign ids −(f + 1) of the triangles from `from` on become base + f.
void resolve_foreign_ids(std::vector<Tri>& tris, std::size_t from, std::int64_t base) {
  for (std::size_t t = from; t < tris.size(); ++t)
    for (std::int32_t& id : tris[t])
      if (id < 0) id = static_cast<std::int32_t>(base + (-std::int64_t{id} - 1));
}

void resolve_first_foreign(SlabMesh& first) {
  resolve_foreign_ids(first.tris, first.foreign_from,
                      static_cast<std::int64_t>(first.points.size()));
  first.foreign_from = first.tris.size();
}

} // namespace

void reserve_pooled(std::vector<Vec3d>& v, std::size_t n) {
  reserve_from_pool(v, n);
}
void reserve_pooled(std::vector<Tri>& v, std::size_t n) {
  reserve_from_pool(v, n);
}
void reserve_pooled(std::vector<float>& v, std::size_t n) {
  reserve_from_pool(v, n);
}
void return_to_pool(std::vector<Vec3d>& v) {
  give_to_pool(v);
}
void return_to_pool(std::vector<Tri>& v) {
  give_to_pool(v);
}
void return_to_pool(std::vector<float>& v) {
  give_to_pool(v);
}

void merge_slabs(std::vector<SlabMesh>& slabs, bool normals, TriMesh& mesh) {
  if (slabs.empty()) {
    if (normals) mesh.vertex_attributes.add<float>("normals", 3, 0);
    return;
  }
  // Units in the mesh's order: the segments of each output by slab (an output without
  // segments is one unit). Unit u occupies [pb, pe) and [tb, te) of its output and goes to
  // [dst, …) and [tdst, …) of the mesh. Its ids lie in itself, in the next unit (the slab
  // above) when that is in the same output, or are foreign (−(f + 1): the next unit's f-th).
  struct Unit {
    std::size_t out, pb, pe, tb, te;
    std::int64_t dst = 0, tdst = 0;
  };
  std::vector<Unit> units;
  for (std::size_t o = 0; o < slabs.size(); ++o) {
    const SlabMesh& m = slabs[o];
    if (m.segments.empty()) {
      units.push_back({o, 0, m.points.size(), 0, m.tris.size()});
      continue;
    }
    std::vector<std::size_t> order(m.segments.size());
    for (std::size_t g = 0; g < order.size(); ++g)
      order[g] = g;
    std::sort(order.begin(), order.end(), [&](std::size_t x, std::size_t y) {
      return m.segments[x].slab < m.segments[y].slab;
    });
    for (std::size_t g : order) {
      const bool last = g + 1 == m.segments.size();
      units.push_back({o, m.segments[g].points, last ? m.points.size() : m.segments[g + 1].points,
                       m.segments[g].tris, last ? m.tris.size() : m.segments[g + 1].tris});
    }
  }
  std::int64_t np = 0, nt = 0;
  for (Unit& u : units) {
    u.dst = np;
    u.tdst = nt;
    np += static_cast<std::int64_t>(u.pe - u.pb);
    nt += static_cast<std::int64_t>(u.te - u.tb);
  }
  if (np > std::int64_t{0x7fffffff})
    throw ParameterError("marching: more than 2^31 vertices; crop or downsample the image");
  // the first output's arrays become the mesh's (its units are the lowest slabs, in place):
  // only its foreign ids (last layer) are resolved
  SlabMesh& first = slabs[0];
  resolve_first_foreign(first);
  // the other units are copied behind it in pieces of 32 Ki elements, in parallel; the thread
  // that finishes an output's last piece of a kind frees that array (points with normals), and
  // the one that finishes the last piece of a kind releases the unused tail of the mesh's array
  struct Piece {
    std::size_t unit;
    bool tris;
    std::size_t begin, end; // within the unit's range of its output
  };
  constexpr std::size_t kPiece = std::size_t{1} << 15;
  std::vector<Piece> pieces;
  std::vector<std::atomic<int>> left(2 * slabs.size()); // pieces left of (output, kind)
  std::atomic<int> kind_left[2] = {0, 0};
  for (std::size_t u = 0; u < units.size(); ++u) {
    if (units[u].out == 0) continue;
    for (int kind = 0; kind < 2; ++kind) {
      const std::size_t n = kind ? units[u].te - units[u].tb : units[u].pe - units[u].pb;
      for (std::size_t b = 0; b < n; b += kPiece) {
        pieces.push_back({u, kind == 1, b, std::min(b + kPiece, n)});
        ++left[2 * units[u].out + std::size_t(kind)];
        ++kind_left[kind];
      }
    }
  }
  first.points.resize(static_cast<std::size_t>(np));
  first.tris.resize(static_cast<std::size_t>(nt));
  if (normals) first.normals.resize(3 * static_cast<std::size_t>(np));
  const bool had_pieces[2] = {kind_left[0] > 0, kind_left[1] > 0};
  auto release_kind = [&](bool tris) {
    if (tris) {
      release_unused_capacity(first.tris);
    } else {
      release_unused_capacity(first.points);
      release_unused_capacity(first.normals);
    }
  };
  parallel_for(0, static_cast<std::int64_t>(pieces.size()), 1, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t q = b; q < e; ++q) {
      const Piece& pc = pieces[static_cast<std::size_t>(q)];
      const Unit& u = units[pc.unit];
      SlabMesh& src = slabs[u.out];
      if (!pc.tris) {
        std::copy(src.points.begin() + static_cast<std::ptrdiff_t>(u.pb + pc.begin),
                  src.points.begin() + static_cast<std::ptrdiff_t>(u.pb + pc.end),
                  first.points.begin() + u.dst + static_cast<std::ptrdiff_t>(pc.begin));
        if (normals)
          std::copy(src.normals.begin() + static_cast<std::ptrdiff_t>(3 * (u.pb + pc.begin)),
                    src.normals.begin() + static_cast<std::ptrdiff_t>(3 * (u.pb + pc.end)),
                    first.normals.begin() + 3 * std::ptrdiff_t{u.dst} +
                        static_cast<std::ptrdiff_t>(3 * pc.begin));
      } else {
        // own ids shift by own, ids of the next unit (same output) by up, foreign ones go to it
        const auto own = static_cast<std::int32_t>(u.dst - static_cast<std::int64_t>(u.pb));
        const Unit* nu = pc.unit + 1 < units.size() ? &units[pc.unit + 1] : nullptr;
        const auto next = static_cast<std::int32_t>(nu ? nu->dst : np);
        const auto up =
            static_cast<std::int32_t>(nu ? nu->dst - static_cast<std::int64_t>(nu->pb) : 0);
        const auto lo = static_cast<std::int32_t>(u.pb), hi = static_cast<std::int32_t>(u.pe);
        Tri* out = first.tris.data() + u.tdst + static_cast<std::ptrdiff_t>(pc.begin);
        for (std::size_t t = u.tb + pc.begin; t < u.tb + pc.end; ++t) {
          const Tri& in = src.tris[t];
          Tri r;
          for (int k = 0; k < 3; ++k)
            r[k] = in[k] < 0 ? next + (-in[k] - 1)
                             : (in[k] >= lo && in[k] < hi ? in[k] + own : in[k] + up);
          *out++ = r;
        }
      }
      if (--left[2 * u.out + std::size_t(pc.tris)] == 0) {
        if (pc.tris) {
          return_to_pool(src.tris);
        } else {
          return_to_pool(src.points);
          return_to_pool(src.normals);
        }
      }
      if (--kind_left[pc.tris ? 1 : 0] == 0) release_kind(pc.tris);
    }
  });
  for (int kind = 0; kind < 2; ++kind)
    if (!had_pieces[kind]) release_kind(kind == 1);
  for (std::size_t o = 1; o < slabs.size(); ++o) { // those that had no piece to copy
    return_to_pool(slabs[o].points);
    return_to_pool(slabs[o].tris);
    return_to_pool(slabs[o].normals);
    slabs[o] = SlabMesh{};
  }
  mesh.points = std::move(first.points);
  mesh.triangles = std::move(first.tris);
  if (normals) mesh.vertex_attributes.add<float>("normals", 3, 0).swap(first.normals);
  first = SlabMesh{};
}

} // namespace detail

namespace {

using detail::SlabMesh;
using detail::SliceSource;
using detail::WorldMap;
using detail::mc33::LocalTri;

constexpr double kTiny = 1e-30; // stands in for value − iso == 0 ("equal counts as below")

/// Sign bits of one row: bit i of word i / 64 is set when r[i] > iso (bits past n stay 0).
/// Sets `nan` when the row holds a NaN (which compares below iso).
void row_signs(const float* r, std::int64_t n, float iso, std::uint64_t* out, bool& nan) {
  std::int64_t i = 0, w = 0;
#if defined(__SSE2__)
  const __m128 vi = _mm_set1_ps(iso);
  __m128 bad = _mm_setzero_ps();
  for (; i + 64 <= n; i += 64, ++w) {
    std::uint64_t bits = 0;
    for (int q = 0; q < 16; ++q) {
      const __m128 v = _mm_loadu_ps(r + i + 4 * q);
      bad = _mm_or_ps(bad, _mm_cmpunord_ps(v, v));
      bits |= std::uint64_t(unsigned(_mm_movemask_ps(_mm_cmpgt_ps(v, vi)))) << (4 * q);
    }
    out[w] = bits;
  }
  if (_mm_movemask_ps(bad) != 0) nan = true;
#endif
  for (; i < n; ++w) {
    std::uint64_t bits = 0;
    for (int b = 0; b < 64 && i < n; ++b, ++i) {
      bits |= std::uint64_t(r[i] > iso) << b;
      if (r[i] != r[i]) nan = true;
    }
    out[w] = bits;
  }
}

/// Calls f(i) for every set bit of `word`, the w-th word of a bit row (bit b is i = 64 w + b).
template <class F> inline void for_bits(std::uint64_t word, std::int64_t w, F&& f) {
  while (word) {
    const int b = std::countr_zero(word);
    word &= word - 1;
    f(64 * w + b);
  }
}

/// A raw view of a slice-sized work array (storage in the extractor's WorkBuffer).
template <class T> struct WorkArray {
  T* p = nullptr;
  T* data() const { return p; }
  T& operator[](std::size_t i) const { return p[i]; }
};

/// Grows an output array through reserve_huge (so that a regrown array is still backed by huge
/// pages) when fewer than `headroom` elements are left.
template <class T> void ensure_headroom(std::vector<T>& v, std::size_t headroom) {
  if (v.capacity() - v.size() >= headroom) return;
  std::vector<T> bigger;
  detail::reserve_huge(bigger, std::max(2 * v.capacity(), v.size() + headroom));
  bigger.insert(bigger.end(), v.begin(), v.end());
  v.swap(bigger);
}

class SlabExtractor {
public:
  SlabExtractor(SliceSource& src, double iso, const WorldMap& world, bool normals)
      : src_(src), iso_(iso), cut_(detail::float_cut(iso)), world_(world), normals_(normals),
        nx_(src.nx), ny_(src.ny),
        nz_(src.nz), words_((src.nx + 63) / 64) {
    // the five edge-id caches and the two sign-bit slices in one block (huge pages when large);
    // entries are only read where the same slice wrote them, so nothing is initialised
    const auto n = static_cast<std::size_t>(nx_ * ny_);
    const auto nw = static_cast<std::size_t>(ny_ * words_);
    work_ = detail::WorkBuffer::take(2 * nw * sizeof(std::uint64_t) + 5 * n * sizeof(std::int32_t));
    auto* sg = reinterpret_cast<std::uint64_t*>(work_.data());
    auto* id = reinterpret_cast<std::int32_t*>(sg + 2 * nw);
    for (int a = 0; a < 2; ++a) {
      signs_[a].p = sg + static_cast<std::size_t>(a) * nw;
      xid_[a].p = id + static_cast<std::size_t>(2 * a) * n;
      yid_[a].p = id + static_cast<std::size_t>(2 * a + 1) * n;
    }
    zid_.p = id + 4 * n;
    // valid cell / x-edge bits (i < nx − 1) of the last word
    const std::int64_t rem = (nx_ - 1) - 64 * (words_ - 1);
    last_cells_ = rem >= 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << rem) - 1;
  }
  ~SlabExtractor() { detail::WorkBuffer::give_back(std::move(work_)); }
  SlabExtractor(const SlabExtractor&) = delete;
  SlabExtractor& operator=(const SlabExtractor&) = delete;

  /// Slabs of cell layers (slab m: [m·slab, min((m + 1)·slab, layers))) into one output, in the
  /// order `next()` hands them out (−1: no more), either upwards or downwards one by one. Within
  /// a slab the vertices of slice k + 1 are made before the z-edges and cells of layer k; the
  /// first slice of a slab is made at the slab's start and the slab below refers to it by
  /// foreign ids. These are resolved in place when the slab below is made just before (going
  /// up) or just after (going down) by this call; the top slice of the last slab made upwards
  /// stays foreign unless it is the grid's (id −(f+1): the f-th vertex of the slab above, made
  /// by another call, resolved by merge_slabs). So the vertex order of a slab never depends on
  /// how the slabs are shared out. Each slab is recorded as a segment. The arrays are reserved
  /// for `reserve_points` vertices (2 triangles a vertex; from the pool of merged-away arrays
  /// when `pooled`) and regrown through huge pages when a layer nears the end.
  template <class Next, class OnSlab>
  SlabMesh run(Next&& next, std::int64_t slab, std::int64_t layers, std::size_t reserve_points,
               bool pooled, OnSlab&& on_slab) {
    reserve(reserve_points, pooled);
    int bot = 0, top = 1;
    std::int64_t prev_s0 = -1, prev_s1 = -1; // the slab made last
    std::size_t prev_base = 0;
    std::size_t fix_from = 0; // first triangle of the last layer of the slab made last
    bool top_open = false;    // whether that layer still holds foreign ids
    std::size_t layer_points = 1024, layer_tris = 2048; // most a layer added so far, at least
    for (std::int64_t m = next(); m >= 0; m = next()) {
      const std::int64_t s0 = m * slab, s1 = std::min(s0 + slab, layers);
      const auto base = static_cast<std::int64_t>(out_.points.size());
      const bool above = s0 == prev_s1; // continues upwards: slice s0's signs are in `bot`
      if (!above) signs(s0, bot);
      xy_vertices(s0, bot, true);
      if (above && top_open) detail::resolve_foreign_ids(out_.tris, fix_from, base);
      out_.segments.push_back({static_cast<std::size_t>(base), out_.tris.size(), m});
      foreign_ = 0;
      for (std::int64_t k = s0; k < s1; ++k) {
        const std::size_t p0 = out_.points.size(), t0 = out_.tris.size();
        ensure_headroom(out_.points, 2 * layer_points);
        ensure_headroom(out_.tris, 2 * layer_tris);
        if (normals_) ensure_headroom(out_.normals, 6 * layer_points);
        signs(k + 1, top);
        xy_vertices(k + 1, top, k + 1 < s1 || s1 == layers);
        scan_z(k, bot, top);
        if (k + 1 == s1) fix_from = out_.tris.size();
        cells(k, bot, top);
        std::swap(bot, top);
        layer_points = std::max(layer_points, out_.points.size() - p0);
        layer_tris = std::max(layer_tris, out_.tris.size() - t0);
      }
      top_open = s1 < layers;
      if (top_open && s1 == prev_s0) { // going down: the slab above was made just before
        detail::resolve_foreign_ids(out_.tris, fix_from, static_cast<std::int64_t>(prev_base));
        top_open = false;
      }
      if (out_.points.size() > std::size_t{0x7fffffff})
        throw ParameterError("marching: more than 2^31 vertices; crop or downsample the image");
      prev_s0 = s0;
      prev_s1 = s1;
      prev_base = static_cast<std::size_t>(base);
      on_slab(s1 - s0);
    }
    out_.foreign_from = top_open ? fix_from : out_.tris.size();
    return std::move(out_);
  }

  void reserve(std::size_t points, bool pooled) {
    if (pooled) {
      detail::reserve_pooled(out_.points, points);
      detail::reserve_pooled(out_.tris, 2 * points);
      if (normals_) detail::reserve_pooled(out_.normals, 3 * points);
      return;
    }
    detail::reserve_huge(out_.points, points);
    detail::reserve_huge(out_.tris, 2 * points);
    if (normals_) detail::reserve_huge(out_.normals, 3 * points);
  }

  bool saw_nan() const { return nan_; }
  /// The output made so far (only for the thread running run()).
  const SlabMesh& output() const { return out_; }

private:
  // gradient (index space) at sample (i, j, s)
  Vec3d grad(std::int64_t i, std::int64_t j, std::int64_t s) {
    const float* c = src_.slice(s);
    const std::int64_t o = j * nx_ + i;
    Vec3d g;
    if (i == 0) g[0] = c[o + 1] - c[o];
    else if (i == nx_ - 1) g[0] = c[o] - c[o - 1];
    else g[0] = 0.5 * (double(c[o + 1]) - double(c[o - 1]));
    if (j == 0) g[1] = c[o + nx_] - c[o];
    else if (j == ny_ - 1) g[1] = c[o] - c[o - nx_];
    else g[1] = 0.5 * (double(c[o + nx_]) - double(c[o - nx_]));
    if (s == 0) g[2] = double(src_.slice(1)[o]) - c[o];
    else if (s == nz_ - 1) g[2] = double(c[o]) - src_.slice(s - 1)[o];
    else g[2] = 0.5 * (double(src_.slice(s + 1)[o]) - double(src_.slice(s - 1)[o]));
    return g;
  }

  std::int32_t add_vertex(const Vec3d& p_index, const Vec3d& g_index) {
    out_.points.push_back(world_.origin + world_.m * p_index);
    if (normals_) {
      Vec3d n = -(world_.gradient * g_index);
      const double len = n.norm();
      if (len > 0) n /= len;
      out_.normals.push_back(static_cast<float>(n[0]));
      out_.normals.push_back(static_cast<float>(n[1]));
      out_.normals.push_back(static_cast<float>(n[2]));
    }
    return static_cast<std::int32_t>(out_.points.size() - 1);
  }

  // vertex on the edge from sample a (value va) to sample b (value vb) along axis `axis`
  std::int32_t edge_vertex(bool owned, std::int64_t i, std::int64_t j, std::int64_t s, int axis,
                           float va, float vb) {
    if (!owned) return -(++foreign_);
    const double t = detail::edge_parameter(iso_, va, vb);
    Vec3d p(static_cast<double>(i), static_cast<double>(j), static_cast<double>(s));
    p[axis] += t;
    Vec3d g = Vec3d::Zero();
    if (normals_) {
      std::int64_t d[3] = {0, 0, 0};
      d[axis] = 1;
      g = (1.0 - t) * grad(i, j, s) + t * grad(i + d[0], j + d[1], s + d[2]);
    }
    return add_vertex(p, g);
  }

  // x-crossings of a sign row (bit i: samples i and i + 1 differ), word w
  std::uint64_t x_crossings(const std::uint64_t* row, std::int64_t w) const {
    const std::uint64_t next = w + 1 < words_ ? row[w + 1] : 0;
    std::uint64_t x = row[w] ^ ((row[w] >> 1) | (next << 63));
    if (w + 1 == words_) x &= last_cells_;
    return x;
  }

  // Pass 1 of a slice: sign bits of every row (one vectorised sweep over the samples).
  void signs(std::int64_t s, int slot) {
    const float* c = src_.slice(s);
    std::uint64_t* sg = signs_[slot].data();
    for (std::int64_t j = 0; j < ny_; ++j) row_signs(c + j * nx_, nx_, cut_, sg + j * words_, nan_);
  }

  // The vertices of the crossed x- and y-edges of slice s in scan order (set bits of sign
  // differences).
  void xy_vertices(std::int64_t s, int slot, bool owned) {
    const float* c = src_.slice(s);
    const std::uint64_t* sg = signs_[slot].data();
    std::int32_t* xid = xid_[slot].data();
    std::int32_t* yid = yid_[slot].data();
    for (std::int64_t j = 0; j < ny_; ++j) {
      const float* r = c + j * nx_;
      const std::uint64_t* row = sg + j * words_;
      for (std::int64_t w = 0; w < words_; ++w)
        for_bits(x_crossings(row, w), w, [&](std::int64_t i) {
          xid[j * nx_ + i] = edge_vertex(owned, i, j, s, 0, r[i], r[i + 1]);
        });
    }
    for (std::int64_t j = 0; j + 1 < ny_; ++j) {
      const float* r0 = c + j * nx_;
      const float* r1 = r0 + nx_;
      const std::uint64_t* a = sg + j * words_;
      const std::uint64_t* b = a + words_;
      for (std::int64_t w = 0; w < words_; ++w)
        for_bits(a[w] ^ b[w], w, [&](std::int64_t i) {
          yid[j * nx_ + i] = edge_vertex(owned, i, j, s, 1, r0[i], r1[i]);
        });
    }
  }

  void scan_z(std::int64_t s, int bot, int top) {
    const float* c0 = src_.slice(s);
    const float* c1 = src_.slice(s + 1);
    const std::uint64_t* sb = signs_[bot].data();
    const std::uint64_t* st = signs_[top].data();
    for (std::int64_t j = 0; j < ny_; ++j) {
      const float* r0 = c0 + j * nx_;
      const float* r1 = c1 + j * nx_;
      const std::uint64_t* a = sb + j * words_;
      const std::uint64_t* b = st + j * words_;
      for (std::int64_t w = 0; w < words_; ++w)
        for_bits(a[w] ^ b[w], w, [&](std::int64_t i) {
          zid_[static_cast<std::size_t>(j * nx_ + i)] = edge_vertex(true, i, j, s, 2, r0[i], r1[i]);
        });
    }
  }

  // Pass 2 of a cell layer: only cells whose 8 corners are not all of one sign are visited (set
  // bits of the OR of the sign differences of the four sample rows); the case comes from the
  // sign bits, the sample values are read only for the face and interior tests.
  void cells(std::int64_t s, int bot, int top) {
    const auto& tab = detail::mc33::tables();
    const float* c0 = src_.slice(s);
    const float* c1 = src_.slice(s + 1);
    const double iso = iso_;
    const std::int32_t* xb = xid_[bot].data();
    const std::int32_t* yb = yid_[bot].data();
    const std::int32_t* xt = xid_[top].data();
    const std::int32_t* yt = yid_[top].data();
    const std::int32_t* zc = zid_.data();
    const std::uint64_t* sb = signs_[bot].data();
    const std::uint64_t* st = signs_[top].data();
    for (std::int64_t j = 0; j + 1 < ny_; ++j) {
      const std::uint64_t* A = sb + j * words_; // (j, s)
      const std::uint64_t* B = A + words_;      // (j + 1, s)
      const std::uint64_t* C = st + j * words_; // (j, s + 1)
      const std::uint64_t* D = C + words_;      // (j + 1, s + 1)
      const float* r00 = c0 + j * nx_;
      const float* r10 = r00 + nx_;
      const float* r01 = c1 + j * nx_;
      const float* r11 = r01 + nx_;
      const std::int64_t o0 = j * nx_, o1 = (j + 1) * nx_;
      // edge id arrays per local edge, with the i offset
      const std::int32_t* ebase[12] = {xb + o0,     yb + o0 + 1, xb + o1,     yb + o0,
                                       xt + o0,     yt + o0 + 1, xt + o1,     yt + o0,
                                       zc + o0,     zc + o0 + 1, zc + o1 + 1, zc + o1};
      auto column_diff = [&](std::int64_t w) -> std::uint64_t {
        if (w >= words_) return 0;
        return (A[w] ^ B[w]) | (A[w] ^ C[w]) | (A[w] ^ D[w]);
      };
      std::uint64_t diff = column_diff(0);
      for (std::int64_t w = 0; w < words_; ++w) {
        const std::uint64_t next = column_diff(w + 1);
        std::uint64_t active = diff | (diff >> 1) | (next << 63) | x_crossings(A, w);
        if (w + 1 == words_) active &= last_cells_;
        diff = next;
        const std::uint64_t a = A[w], b = B[w], c = C[w], d = D[w];
        const std::uint64_t an = w + 1 < words_ ? A[w + 1] : 0, bn = w + 1 < words_ ? B[w + 1] : 0;
        const std::uint64_t cn = w + 1 < words_ ? C[w + 1] : 0, dn = w + 1 < words_ ? D[w + 1] : 0;
        while (active) {
          const int bit = std::countr_zero(active);
          active &= active - 1;
          const std::int64_t i = 64 * w + bit;
          // sign bits of columns i and i + 1 of the four rows
          auto two = [&](std::uint64_t lo, std::uint64_t hi) -> unsigned {
            return unsigned(((lo >> bit) | (bit == 63 ? hi << 1 : 0)) & 3u);
          };
          const unsigned ra = two(a, an), rb = two(b, bn), rc = two(c, cn), rd = two(d, dn);
          const int cc = int((ra & 1) | (ra >> 1) << 1 | (rb >> 1) << 2 | (rb & 1) << 3 |
                             (rc & 1) << 4 | (rc >> 1) << 5 | (rd >> 1) << 6 | (rd & 1) << 7);
          emit_cell(cc, tab, i, j, s, r00, r10, r01, r11, ebase, iso);
        }
      }
    }
  }

  void emit_cell(int cc, const detail::mc33::Tables& tab, std::int64_t i, std::int64_t j,
                 std::int64_t s, const float* r00, const float* r10, const float* r01,
                 const float* r11, const std::int32_t* const* ebase, double iso) {
    const LocalTri* tb;
    const LocalTri* te;
    float v[8] = {}; // sample values, read only for the tested (ambiguous) cases
    if (!tab.needs_test[cc]) {
      const auto idx = static_cast<std::size_t>(cc * 64);
      tb = tab.flat.data() + tab.flat_begin[idx];
      te = tab.flat.data() + tab.flat_begin[idx + 1];
    } else {
      const float vv[8] = {r00[i], r00[i + 1], r10[i + 1], r10[i],
                           r01[i], r01[i + 1], r11[i + 1], r11[i]};
      double b[8];
      for (int k = 0; k < 8; ++k) {
        v[k] = vv[k];
        b[k] = double(v[k]) - iso;
        if (b[k] == 0) b[k] = -kTiny;
      }
      scratch_.clear();
      const bool interior = detail::mc33::cell_triangles(b, cc, scratch_, interior_);
      tb = scratch_.data();
      te = tb + scratch_.size();
      if (interior) std::fill(std::begin(derived_ids_), std::end(derived_ids_), -1);
    }
    // The ids are gathered in registers and stored straight into the output: a Tri assembled on
    // the stack by three 4-byte stores and copied out by wider loads stalls on store forwarding
    // (perf put 40 % of this function's samples on that reload; the whole extraction of the
    // real MR got 1–2 % faster).
    const bool flip = world_.flip;
    auto vertex_id = [&](int e) -> std::int32_t {
      if (e < 12) return ebase[e][i];
      std::int32_t& d = derived_ids_[e - 12];
      if (d < 0) d = derived_vertex(interior_.at[static_cast<std::size_t>(e - 12)], v, i, j, s);
      return d;
    };
    for (const LocalTri* t = tb; t != te; ++t) {
      const std::int32_t a = vertex_id((*t)[0]), b = vertex_id((*t)[1]), c = vertex_id((*t)[2]);
      Tri& out = out_.tris.emplace_back();
      out[0] = a;
      out[1] = flip ? c : b;
      out[2] = flip ? b : c;
    }
  }

  // an interior vertex at local cell position `at` (placed by the MC33 logic), normal from the
  // trilinear gradient there
  std::int32_t derived_vertex(const std::array<double, 3>& at, const float v[8], std::int64_t i,
                              std::int64_t j, std::int64_t s) {
    const Vec3d u(at[0], at[1], at[2]);
    Vec3d g = Vec3d::Zero();
    for (int c = 0; c < 8; ++c) {
      const double wx = detail::mc33::corner_x[c] ? u[0] : 1 - u[0];
      const double wy = detail::mc33::corner_y[c] ? u[1] : 1 - u[1];
      const double wz = detail::mc33::corner_z[c] ? u[2] : 1 - u[2];
      const double sx = detail::mc33::corner_x[c] ? 1 : -1;
      const double sy = detail::mc33::corner_y[c] ? 1 : -1;
      const double sz = detail::mc33::corner_z[c] ? 1 : -1;
      g += double(v[c]) * Vec3d(sx * wy * wz, wx * sy * wz, wx * wy * sz);
    }
    return add_vertex(Vec3d(static_cast<double>(i), static_cast<double>(j), static_cast<double>(s)) + u, g);
  }

  SliceSource& src_;
  double iso_; // the extraction's iso (interpolation, face and interior tests)
  float cut_;  // float_cut(iso_): classifies the float samples exactly as iso_ does
  const WorldMap& world_;
  bool normals_;
  std::int64_t nx_, ny_, nz_;
  std::int64_t words_;           // 64-bit words of sign bits per row
  std::uint64_t last_cells_ = 0; // valid cell bits of a row's last word
  detail::WorkBuffer work_;            // storage of the edge-id caches and sign bits
  WorkArray<std::int32_t> xid_[2], yid_[2], zid_;
  WorkArray<std::uint64_t> signs_[2]; // sign bits of the bottom / top slice, per row
  std::vector<LocalTri> scratch_;
  detail::mc33::Interior interior_{};
  std::int32_t derived_ids_[detail::mc33::kMaxDerived] = {};
  SlabMesh out_;
  std::int32_t foreign_ = 0;
  bool nan_ = false;
};

/// Estimated vertices of each cell layer of the effective grid: 1.5 × the x- and y-crossings of
/// the nearest sampled image slice below (about 33 slices, sign bits only; runs in parallel).
std::vector<double> layer_vertex_estimate(ImageView<const float> image, float iso, int pad,
                                          std::int64_t layers) {
  const auto& g = image.geometry;
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const std::int64_t stride = std::max<std::int64_t>(4, nz / 32);
  const std::int64_t samples = (nz + stride - 1) / stride;
  const std::int64_t words = (nx + 63) / 64;
  const std::int64_t rem = (nx - 1) - 64 * (words - 1); // valid x-edge bits of a row's last word
  const std::uint64_t last = rem >= 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << rem) - 1;
  const auto counts = parallel_map_chunks<std::uint64_t>(0, samples, 1, [&](std::int64_t c, std::int64_t) {
    std::vector<std::uint64_t> rows(static_cast<std::size_t>(2 * words) + 1, 0);
    std::uint64_t* prev = rows.data();
    std::uint64_t* cur = prev + words;
    const float* slice = image.data + c * stride * nx * ny;
    bool nan = false;
    std::uint64_t n = 0;
    for (std::int64_t j = 0; j < ny; ++j) {
      row_signs(slice + j * nx, nx, iso, cur, nan);
      for (std::int64_t w = 0; w < words; ++w) {
        const std::uint64_t next = w + 1 < words ? cur[w + 1] : 0;
        std::uint64_t x = cur[w] ^ ((cur[w] >> 1) | (next << 63));
        if (w + 1 == words) x &= last;
        n += std::uint64_t(std::popcount(x));
        if (j > 0) n += std::uint64_t(std::popcount(cur[w] ^ prev[w]));
      }
      std::swap(prev, cur);
    }
    return n;
  });
  std::vector<double> est(static_cast<std::size_t>(layers));
  for (std::int64_t k = 0; k < layers; ++k) {
    const std::int64_t z = std::clamp<std::int64_t>(k - pad, 0, nz - 1);
    est[static_cast<std::size_t>(k)] = 1.5 * double(counts[static_cast<std::size_t>(z / stride)]);
  }
  return est;
}

/// Cuts the slabs [m·slab, (m + 1)·slab) of `layers` cell layers into `parts` (≤ slabs) runs of
/// whole slabs of about equal estimated cost (a cost per voxel of a layer plus one per estimated
/// vertex); returns the parts + 1 layer boundaries.
std::vector<std::int64_t> balanced_parts(const std::vector<double>& est, std::int64_t slab,
                                         std::int64_t parts, std::int64_t voxels_per_layer) {
  // relative costs fitted to the per-part CPU times of 2-part runs on the smooth 256³ and 512³
  // benchmark fields (about 0.3 ns a voxel for the sign pass, 70–120 ns a vertex for the rest)
  constexpr double kVoxelCost = 1.0, kVertexCost = 250.0;
  const auto layers = static_cast<std::int64_t>(est.size());
  std::vector<double> cum(1, 0.0); // cost before each slab boundary
  for (std::int64_t k0 = 0; k0 < layers; k0 += slab) {
    double c = 0;
    for (std::int64_t k = k0; k < std::min(k0 + slab, layers); ++k)
      c += kVoxelCost * double(voxels_per_layer) + kVertexCost * est[static_cast<std::size_t>(k)];
    cum.push_back(cum.back() + c);
  }
  const auto slabs = static_cast<std::int64_t>(cum.size()) - 1;
  std::vector<std::int64_t> bounds(1, 0);
  std::int64_t m = 0;
  for (std::int64_t p = 1; p < parts; ++p) {
    // the slab boundary nearest the target, after the previous one and leaving one slab for
    // every later part
    const double target = cum.back() * double(p) / double(parts);
    const std::int64_t hi = slabs - (parts - p);
    ++m;
    while (m + 1 <= hi && cum[static_cast<std::size_t>(m + 1)] <= target) ++m;
    if (m + 1 <= hi && cum[static_cast<std::size_t>(m + 1)] - target < target - cum[static_cast<std::size_t>(m)]) ++m;
    bounds.push_back(std::min(m * slab, layers));
  }
  bounds.push_back(layers);
  return bounds;
}

} // namespace

namespace detail {
TriMesh marching_cubes_parts(ImageView<const float> image, double iso,
                             const MarchingCubesOptions& opt, std::int64_t want_parts,
                             std::int64_t bottom_slabs) {
  detail::check_iso_input(image.geometry, iso, opt.cap, "marching_cubes");
  if (opt.slab_layers < 1)
    throw ParameterError("marching_cubes: slab_layers must be >= 1 (got " +
                         std::to_string(opt.slab_layers) + ")");
  const int pad = opt.cap ? 1 : 0;
  const WorldMap world(image.geometry, pad);
  const std::int64_t layers = image.geometry.size[2] + 2 * pad - 1;
  const std::int64_t slab = opt.slab_layers;
  const std::int64_t voxels_per_layer = (image.geometry.size[0] + 2 * pad) * (image.geometry.size[1] + 2 * pad);
  Progress& progress = opt.progress ? *opt.progress : Progress::none();
  progress.check();
  TriMesh mesh;
  // One part per thread, extracted by one extractor into one output; part 0 goes straight into
  // the arrays that become the mesh's (reserved for the whole surface), the others are then
  // copied behind it in parallel. Two parts share the slabs out as they go: part 0 takes them
  // from the bottom up and part 1 from the top down until they meet, so that a thread that runs
  // slower (on the 2-vCPU machines measured one of two threads often runs up to 1.4× slower) does less. More
  // parts are runs of whole slabs of about equal estimated cost.
  const std::int64_t slabs = (layers + slab - 1) / slab;
  const std::int64_t parts = std::clamp<std::int64_t>(want_parts, 1, slabs);
  // Up to two parts take slabs as they go (one part: all of them, from the bottom up). More
  // parts are static, balanced by the sampled estimate, which also sizes their outputs. Without
  // it, outputs are reserved for 4 vertices a column: reserve_huge reserves at least 34 MiB of
  // address space (1.4 M vertices) anyway, and they regrow through huge pages beyond.
  const bool static_parts = parts > 2;
  const std::vector<double> est =
      static_parts ? layer_vertex_estimate(image, detail::float_cut(iso), pad, layers)
                   : std::vector<double>{};
  const std::vector<std::int64_t> bounds = static_parts
                                               ? balanced_parts(est, slab, parts, voxels_per_layer)
                                               : std::vector<std::int64_t>{};
  auto reserve_for = [&](std::int64_t k0, std::int64_t k1) {
    double v = 0;
    for (std::int64_t k = k0; k < k1; ++k)
      v += est[static_cast<std::size_t>(k)];
    return static_cast<std::size_t>(1.25 * v) + 4096;
  };
  const std::size_t whole =
      static_parts ? reserve_for(0, layers)
                   : static_cast<std::size_t>(1.25 * 4.0 * double(voxels_per_layer)) + 4096;
  // slabs [lo, hi) not taken yet, as lo | hi << 32
  std::atomic<std::uint64_t> untaken{std::uint64_t(slabs) << 32};
  auto take = [&](bool from_top) -> std::int64_t {
    std::uint64_t cur = untaken.load();
    for (;;) {
      const std::uint64_t lo = cur & 0xffffffffu, hi = cur >> 32;
      if (lo >= hi ||
          (!from_top && parts == 2 && bottom_slabs >= 0 && std::int64_t(lo) >= bottom_slabs))
        return -1;
      const std::uint64_t to = from_top ? (lo | (hi - 1) << 32) : ((lo + 1) | hi << 32);
      if (untaken.compare_exchange_weak(cur, to)) return std::int64_t(from_top ? hi - 1 : lo);
    }
  };
  std::vector<SlabMesh> out(static_cast<std::size_t>(parts));
  std::atomic<std::int64_t> done{0};
  // vertices and triangles the other parts have made so far (each adds its own after a slab)
  std::atomic<std::size_t> others_points{0}, others_tris{0};
  std::atomic<bool> nan{false};
  parallel_for(0, parts, 1, [&](std::int64_t p0, std::int64_t p1) {
    for (std::int64_t p = p0; p < p1; ++p) {
      progress.check();
      const auto ps = static_cast<std::size_t>(p);
      // static parts: the slabs of [bounds[p], bounds[p + 1])
      std::int64_t m = static_parts ? bounds[ps] / slab : 0;
      const std::int64_t m_end = static_parts ? (bounds[ps + 1] + slab - 1) / slab : 0;
      SliceSource src(image, detail::float_cut(iso), opt.cap);
      SlabExtractor ex(src, iso, world, opt.compute_normals);
      // Part 0 writes into the arrays that become the mesh's; before each slab it faults in the
      // room behind its own output that the others' output so far will be copied into, so that
      // the merge (whose copies would otherwise stop on these faults, one 2 MiB page at a time)
      // does not, and the slabs shared out as they go balance this work too.
      std::size_t room[3] = {0, 0, 0}; // bytes of each array faulted in (points, tris, normals)
      const void* room_of[3] = {nullptr, nullptr, nullptr};
      auto fault_room = [&](int a, const auto& v, std::size_t others) {
        using T = typename std::decay_t<decltype(v)>::value_type;
        if (v.capacity() * sizeof(T) < (std::size_t{1} << 20)) return;
        if (room_of[a] != v.data()) room_of[a] = v.data(), room[a] = 0; // regrown
        const std::size_t want = std::min(v.capacity(), v.size() + others) * sizeof(T);
        const std::size_t from = std::max(room[a], v.size() * sizeof(T));
        if (want < from + (std::size_t{256} << 10)) return;
        detail::prefault_pages(const_cast<T*>(v.data()), from, want);
        room[a] = want;
      };
      auto next = [&]() -> std::int64_t {
        if (p == 0 && parts > 1) {
          const SlabMesh& o = ex.output();
          const std::size_t op = others_points.load(std::memory_order_relaxed);
          fault_room(0, o.points, op);
          fault_room(1, o.tris, others_tris.load(std::memory_order_relaxed));
          if (opt.compute_normals) fault_room(2, o.normals, 3 * op);
        }
        if (!static_parts) return take(p == 1);
        return m < m_end ? m++ : -1;
      };
      std::size_t made_points = 0, made_tris = 0;
      out[ps] = ex.run(next, slab, layers,
                       p == 0 || !static_parts ? whole : reserve_for(bounds[ps], bounds[ps + 1]),
                       p > 0, [&](std::int64_t n) {
                         if (p > 0) {
                           const SlabMesh& o = ex.output();
                           others_points += o.points.size() - made_points;
                           others_tris += o.tris.size() - made_tris;
                           made_points = o.points.size();
                           made_tris = o.tris.size();
                         }
                         progress.report(double(done += n) / double(layers), "marching cubes");
                       });
      if (ex.saw_nan()) nan = true;
    }
  });
  if (nan) throw InputError("marching_cubes: the image contains NaN samples");
  detail::merge_slabs(out, opt.compute_normals, mesh);
  return mesh;
}
} // namespace detail

TriMesh marching_cubes(ImageView<const float> image, double iso, const MarchingCubesOptions& opt) {
  return detail::marching_cubes_parts(image, iso, opt, thread_count(), -1);
}

TriMesh marching_cubes(ImageView<const double> image, double iso,
                       const MarchingCubesOptions& options) {
  std::vector<float> copy(static_cast<std::size_t>(image.count()));
  for (std::size_t n = 0; n < copy.size(); ++n) copy[n] = static_cast<float>(image.data[n]);
  return marching_cubes(ImageView<const float>{copy.data(), image.geometry}, iso, options);
}

double iso_between_samples(double iso, bool integer_samples) {
  if (!std::isfinite(iso))
    throw ParameterError("iso-value must be finite (got " + error_number(iso) + ")");
  if (integer_samples) return std::floor(iso) == iso ? iso - 0.5 : iso;
  constexpr double fmax = static_cast<double>(std::numeric_limits<float>::max());
  if (std::abs(iso) > fmax) return iso;
  const auto f = static_cast<float>(iso);
  if (static_cast<double>(f) != iso) return iso; // no float sample equals it
  const float below = std::nextafter(f, -std::numeric_limits<float>::infinity());
  const double gap = std::isfinite(below) ? iso - static_cast<double>(below)
                                          : static_cast<double>(std::nextafter(f, 0.0f)) - iso;
  return iso - 0.5 * std::abs(gap);
}

namespace detail {
std::vector<std::array<int, 3>> mc33_cell_triangles(const std::array<float, 8>& v, float iso) {
  double b[8];
  int cc = 0;
  for (int k = 0; k < 8; ++k) {
    b[k] = double(v[static_cast<std::size_t>(k)]) - double(iso);
    if (b[k] == 0) b[k] = -kTiny;
    if (b[k] > 0) cc |= 1 << k;
  }
  std::vector<mc33::LocalTri> tris;
  mc33::Interior interior{};
  mc33::cell_triangles(b, cc, tris, interior);
  std::vector<std::array<int, 3>> out;
  for (const auto& t : tris) out.push_back({t[0], t[1], t[2]});
  return out;
}
} // namespace detail

} // namespace anatomesh
