// Marching cubes with MC33 topology (tables derived in detail/mc33_tables.cpp), flying-edges
// style passes over slabs of z. See include/anatomesh/mesh/marching.hpp.
#include "anatomesh/mesh/marching.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "mesh/detail/marching_common.hpp"
#include "mesh/detail/mc33_tables.hpp"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <string>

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
                         std::to_string(iso) + ")");
  if (g.size[3] != 1)
    throw ParameterError(std::string(what) + ": image must be 3D (got " +
                         std::to_string(g.size[3]) + " frames; extract one frame first)");
  if (!cap && (g.size[0] < 2 || g.size[1] < 2 || g.size[2] < 2))
    throw ParameterError(std::string(what) + ": image must have at least 2 samples along each " +
                         "axis without cap (size " + std::to_string(g.size[0]) + "x" +
                         std::to_string(g.size[1]) + "x" + std::to_string(g.size[2]) + ")");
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
    for (auto& r : ring_) r.assign(static_cast<std::size_t>(nx * ny), iso);
    for (auto& t : tag_) t = -1;
  }
}

float SliceSource::pad_value(float inside_neighbour) const {
  // makes the crossing between a border sample above iso and the pad sit half-way
  return inside_neighbour > iso_ ? 2.0f * iso_ - inside_neighbour : iso_;
}

const float* SliceSource::slice(std::int64_t s) {
  if (!pad_) return image_.data + s * nx * ny;
  const auto slot = static_cast<std::size_t>(s & 3);
  auto& buf = ring_[slot];
  if (tag_[slot] == s) return buf.data();
  tag_[slot] = s;
  const std::int64_t z = s - 1;
  const float* img = image_.data;
  if (z < 0 || z >= inz_) {
    // face layer below/above the image: one in-image neighbour along z
    const std::int64_t zn = z < 0 ? 0 : inz_ - 1;
    std::fill(buf.begin(), buf.end(), iso_);
    for (std::int64_t j = 0; j < iny_; ++j) {
      const float* row = img + (zn * iny_ + j) * inx_;
      float* out = buf.data() + (j + 1) * nx + 1;
      for (std::int64_t i = 0; i < inx_; ++i) out[i] = pad_value(row[i]);
    }
    return buf.data();
  }
  std::fill(buf.begin(), buf.begin() + nx, iso_);
  std::fill(buf.end() - nx, buf.end(), iso_);
  for (std::int64_t j = 0; j < iny_; ++j) {
    const float* row = img + (z * iny_ + j) * inx_;
    float* out = buf.data() + (j + 1) * nx;
    out[0] = pad_value(row[0]);
    std::copy(row, row + inx_, out + 1);
    out[nx - 1] = pad_value(row[inx_ - 1]);
  }
  {
    const float* row0 = img + (z * iny_) * inx_;
    const float* row1 = img + (z * iny_ + iny_ - 1) * inx_;
    float* out0 = buf.data() + 1;
    float* out1 = buf.data() + (ny - 1) * nx + 1;
    for (std::int64_t i = 0; i < inx_; ++i) {
      out0[i] = pad_value(row0[i]);
      out1[i] = pad_value(row1[i]);
    }
  }
  return buf.data();
}

WorldMap::WorldMap(const ImageGeometry& g, int pad) {
  m = g.index_to_world_matrix();
  origin = g.origin - m * Vec3d(pad, pad, pad);
  flip = g.direction.determinant() < 0;
  Mat3d inv_s = Mat3d::Zero();
  for (int a = 0; a < 3; ++a) inv_s(a, a) = 1.0 / g.spacing[a];
  gradient = g.direction * inv_s;
}

void merge_slabs(std::vector<SlabMesh>& slabs, bool normals, TriMesh& mesh) {
  std::vector<std::int64_t> offset(slabs.size() + 1, 0);
  for (std::size_t s = 0; s < slabs.size(); ++s)
    offset[s + 1] = offset[s] + static_cast<std::int64_t>(slabs[s].points.size());
  std::vector<std::int64_t> toff(slabs.size() + 1, 0);
  for (std::size_t s = 0; s < slabs.size(); ++s)
    toff[s + 1] = toff[s] + static_cast<std::int64_t>(slabs[s].tris.size());
  if (offset.back() > std::int64_t{0x7fffffff})
    throw ParameterError("marching: more than 2^31 vertices; crop or downsample the image");
  mesh.points.resize(static_cast<std::size_t>(offset.back()));
  mesh.triangles.resize(static_cast<std::size_t>(toff.back()));
  float* nrm = nullptr;
  if (normals)
    nrm = mesh.vertex_attributes.add<float>("normals", 3, mesh.points.size()).data();
  parallel_for(0, static_cast<std::int64_t>(slabs.size()), 1, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t s = b; s < e; ++s) {
      auto& slab = slabs[static_cast<std::size_t>(s)];
      const auto base = static_cast<std::int32_t>(offset[static_cast<std::size_t>(s)]);
      const auto next = static_cast<std::int32_t>(offset[static_cast<std::size_t>(s) + 1]);
      std::copy(slab.points.begin(), slab.points.end(), mesh.points.begin() + base);
      if (nrm) std::copy(slab.normals.begin(), slab.normals.end(), nrm + 3 * std::int64_t{base});
      Tri* out = mesh.triangles.data() + toff[static_cast<std::size_t>(s)];
      for (const Tri& t : slab.tris) {
        Tri r;
        for (int k = 0; k < 3; ++k) r[k] = t[k] >= 0 ? t[k] + base : next + (-t[k] - 1);
        *out++ = r;
      }
      slab = SlabMesh{};
    }
  });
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

class SlabExtractor {
public:
  SlabExtractor(SliceSource& src, float iso, const WorldMap& world, bool normals, bool owns_top)
      : src_(src), iso_(iso), world_(world), normals_(normals), owns_top_(owns_top),
        nx_(src.nx), ny_(src.ny), nz_(src.nz), words_((src.nx + 63) / 64) {
    const auto n = static_cast<std::size_t>(nx_ * ny_);
    for (int a = 0; a < 2; ++a) {
      xid_[a].resize(n);
      yid_[a].resize(n);
      signs_[a].resize(static_cast<std::size_t>(ny_ * words_));
    }
    zid_.resize(n);
    // valid cell / x-edge bits (i < nx − 1) of the last word
    const std::int64_t rem = (nx_ - 1) - 64 * (words_ - 1);
    last_cells_ = rem >= 64 ? ~std::uint64_t{0} : (std::uint64_t{1} << rem) - 1;
  }

  /// Extracts cell layers [k0, k1) (a slab of the parallel path).
  SlabMesh run(std::int64_t k0, std::int64_t k1) {
    int bot = 0, top = 1;
    signs(k0, bot);
    xy_vertices(k0, bot, true);
    // estimate: the first slice's crossings are about 2/3 of a layer's vertices, about 2
    // triangles a vertex; twice that, so that the arrays rarely regrow (pages that are reserved
    // but never written cost no memory)
    reserve(2 * static_cast<std::size_t>(out_.points.size() * 3 / 2 + 16) *
            static_cast<std::size_t>(k1 - k0));
    for (std::int64_t k = k0; k < k1; ++k) {
      signs(k + 1, top);
      xy_vertices(k + 1, top, k + 1 < k1 || owns_top_);
      scan_z(k, bot, top);
      cells(k, bot, top);
      std::swap(bot, top);
    }
    return std::move(out_);
  }

  /// All `layers` cell layers in one output, slab by slab exactly as the parallel path does
  /// (each slab's first slice makes its vertices, the previous slab's last layer refers to them
  /// by foreign ids that are resolved in place), so the result is the same as the merge of the
  /// parallel slabs, without the copy. `reserve_points` sizes the arrays up front.
  SlabMesh run_all(std::int64_t layers, std::int64_t slab, std::size_t reserve_points) {
    reserve(reserve_points);
    int bot = 0, top = 1;
    signs(0, bot);
    std::size_t fix_from = 0; // first triangle of the previous slab's last layer
    for (std::int64_t k0 = 0; k0 < layers; k0 += slab) {
      const std::int64_t k1 = std::min(k0 + slab, layers);
      const auto base = static_cast<std::int64_t>(out_.points.size());
      xy_vertices(k0, bot, true);
      if (k0 > 0) {
        for (std::size_t t = fix_from; t < out_.tris.size(); ++t)
          for (std::int32_t& id : out_.tris[t])
            if (id < 0) id = static_cast<std::int32_t>(base + (-std::int64_t{id} - 1));
        foreign_ = 0;
      }
      for (std::int64_t k = k0; k < k1; ++k) {
        signs(k + 1, top);
        xy_vertices(k + 1, top, k + 1 < k1 || k1 == layers);
        scan_z(k, bot, top);
        if (k + 1 == k1) fix_from = out_.tris.size();
        cells(k, bot, top);
        std::swap(bot, top);
      }
      if (out_.points.size() > std::size_t{0x7fffffff})
        throw ParameterError("marching: more than 2^31 vertices; crop or downsample the image");
    }
    return std::move(out_);
  }

  void reserve(std::size_t points) {
    out_.points.reserve(points);
    out_.tris.reserve(2 * points);
    if (normals_) out_.normals.reserve(3 * points);
    advise_huge_pages(out_.points.data(), out_.points.capacity() * sizeof(Vec3d));
    advise_huge_pages(out_.tris.data(), out_.tris.capacity() * sizeof(Tri));
    if (normals_) advise_huge_pages(out_.normals.data(), out_.normals.capacity() * sizeof(float));
  }

  // Large output arrays are first touched page by page; on Linux with transparent huge pages in
  // "madvise" mode, asking for 2 MiB pages on the whole 2 MiB blocks of the reserved range saves
  // most of those page faults (at most one partly used huge page of resident memory per array).
  static void advise_huge_pages([[maybe_unused]] void* p, [[maybe_unused]] std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    constexpr std::uintptr_t huge = std::uintptr_t{2} << 20;
    const auto begin = (reinterpret_cast<std::uintptr_t>(p) + huge - 1) & ~(huge - 1);
    const auto end = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(huge - 1);
    if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#endif
  }

  /// About how many vertices the whole surface has, from the x- and y-crossings of every
  /// `stride`-th slice (sign bits only, no vertex is made).
  std::size_t estimate_vertices(std::int64_t stride) {
    std::uint64_t crossings = 0;
    std::int64_t sampled = 0;
    for (std::int64_t s = 0; s < nz_; s += stride, ++sampled) {
      signs(s, 0);
      const std::uint64_t* sg = signs_[0].data();
      for (std::int64_t j = 0; j < ny_; ++j) {
        const std::uint64_t* row = sg + j * words_;
        for (std::int64_t w = 0; w < words_; ++w) {
          crossings += std::uint64_t(std::popcount(x_crossings(row, w)));
          if (j + 1 < ny_) crossings += std::uint64_t(std::popcount(row[w] ^ row[w + words_]));
        }
      }
    }
    return static_cast<std::size_t>(double(crossings) * 1.5 * double(nz_) / double(sampled));
  }

  bool saw_nan() const { return nan_; }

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
    const float t = (iso_ - va) / (vb - va);
    Vec3d p(static_cast<double>(i), static_cast<double>(j), static_cast<double>(s));
    p[axis] += t;
    Vec3d g = Vec3d::Zero();
    if (normals_) {
      std::int64_t d[3] = {0, 0, 0};
      d[axis] = 1;
      g = (1.0 - t) * grad(i, j, s) + double(t) * grad(i + d[0], j + d[1], s + d[2]);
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
    for (std::int64_t j = 0; j < ny_; ++j) row_signs(c + j * nx_, nx_, iso_, sg + j * words_, nan_);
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
    const float iso = iso_;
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
                 const float* r11, const std::int32_t* const* ebase, float iso) {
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
        b[k] = double(v[k]) - double(iso);
        if (b[k] == 0) b[k] = -kTiny;
      }
      scratch_.clear();
      const bool interior = detail::mc33::cell_triangles(b, cc, scratch_, derived_);
      tb = scratch_.data();
      te = tb + scratch_.size();
      if (interior) std::fill(std::begin(derived_ids_), std::end(derived_ids_), -1);
    }
    for (const LocalTri* t = tb; t != te; ++t) {
      Tri out;
      for (int k = 0; k < 3; ++k) {
        const int e = (*t)[k];
        if (e < 12) {
          out[k] = ebase[e][i];
        } else {
          std::int32_t& id = derived_ids_[e - 12];
          if (id < 0) id = derived_vertex(derived_[static_cast<std::size_t>(e - 12)], v, i, j, s);
          out[k] = id;
        }
      }
      if (world_.flip) std::swap(out[1], out[2]);
      out_.tris.push_back(out);
    }
  }

  // an interior vertex: mean of the crossings on the edges in `edges`, normal from the
  // trilinear gradient there
  std::int32_t derived_vertex(std::uint32_t edges, const float v[8], std::int64_t i,
                              std::int64_t j, std::int64_t s) {
    Vec3d sum = Vec3d::Zero();
    int n = 0;
    for (int e = 0; e < 12; ++e) {
      if (!((edges >> e) & 1)) continue;
      const int a = detail::mc33::edge_corners[e][0], b = detail::mc33::edge_corners[e][1];
      const double t = (double(iso_) - v[a]) / (double(v[b]) - v[a]);
      Vec3d pa(detail::mc33::corner_x[a], detail::mc33::corner_y[a], detail::mc33::corner_z[a]);
      Vec3d pb(detail::mc33::corner_x[b], detail::mc33::corner_y[b], detail::mc33::corner_z[b]);
      sum += pa + t * (pb - pa);
      ++n;
    }
    const Vec3d u = sum / std::max(n, 1);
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
  float iso_;
  const WorldMap& world_;
  bool normals_, owns_top_;
  std::int64_t nx_, ny_, nz_;
  std::int64_t words_;           // 64-bit words of sign bits per row
  std::uint64_t last_cells_ = 0; // valid cell bits of a row's last word
  std::vector<std::int32_t> xid_[2], yid_[2], zid_;
  std::vector<std::uint64_t> signs_[2]; // sign bits of the bottom / top slice, per row
  std::vector<LocalTri> scratch_;
  detail::mc33::Derived derived_{};
  std::int32_t derived_ids_[detail::mc33::kMaxDerived] = {};
  SlabMesh out_;
  std::int32_t foreign_ = 0;
  bool nan_ = false;
};

} // namespace

TriMesh marching_cubes(ImageView<const float> image, float iso, const MarchingCubesOptions& opt) {
  detail::check_iso_input(image.geometry, iso, opt.cap, "marching_cubes");
  if (opt.slab_layers < 1)
    throw ParameterError("marching_cubes: slab_layers must be >= 1 (got " +
                         std::to_string(opt.slab_layers) + ")");
  const int pad = opt.cap ? 1 : 0;
  const WorldMap world(image.geometry, pad);
  const std::int64_t layers = image.geometry.size[2] + 2 * pad - 1;
  Progress& progress = opt.progress ? *opt.progress : Progress::none();
  std::atomic<std::int64_t> done{0};
  std::atomic<bool> nan{false};
  TriMesh mesh;
  if (thread_count() <= 1) {
    // one thread: the slabs in sequence into one output, its arrays sized from a sample of
    // every 8th slice and moved into the mesh (no merge copy, the same result)
    progress.check();
    SliceSource src(image, iso, opt.cap);
    SlabExtractor ex(src, iso, world, opt.compute_normals, true);
    const std::size_t estimate = ex.estimate_vertices(8);
    SlabMesh m = ex.run_all(layers, opt.slab_layers, estimate + estimate / 2 + 1024);
    if (ex.saw_nan()) throw InputError("marching_cubes: the image contains NaN samples");
    mesh.points = std::move(m.points);
    mesh.triangles = std::move(m.tris);
    if (opt.compute_normals) {
      auto& nrm = mesh.vertex_attributes.add<float>("normals", 3, mesh.points.size());
      nrm.swap(m.normals);
    }
    progress.report(1.0, "marching cubes");
    return mesh;
  }
  auto slabs = parallel_map_chunks<SlabMesh>(
      0, layers, opt.slab_layers, [&](std::int64_t k0, std::int64_t k1) {
        progress.check();
        SliceSource src(image, iso, opt.cap);
        SlabExtractor ex(src, iso, world, opt.compute_normals, k1 == layers);
        SlabMesh m = ex.run(k0, k1);
        if (ex.saw_nan()) nan = true;
        progress.report(double(done += k1 - k0) / double(layers), "marching cubes");
        return m;
      });
  if (nan) throw InputError("marching_cubes: the image contains NaN samples");
  detail::merge_slabs(slabs, opt.compute_normals, mesh);
  return mesh;
}

TriMesh marching_cubes(ImageView<const double> image, double iso,
                       const MarchingCubesOptions& options) {
  std::vector<float> copy(static_cast<std::size_t>(image.count()));
  for (std::size_t n = 0; n < copy.size(); ++n) copy[n] = static_cast<float>(image.data[n]);
  return marching_cubes(ImageView<const float>{copy.data(), image.geometry},
                        static_cast<float>(iso), options);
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
  mc33::Derived derived{};
  mc33::cell_triangles(b, cc, tris, derived);
  std::vector<std::array<int, 3>> out;
  for (const auto& t : tris) out.push_back({t[0], t[1], t[2]});
  return out;
}
} // namespace detail

} // namespace anatomesh
