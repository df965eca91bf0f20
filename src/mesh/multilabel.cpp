#include "anatomesh/mesh/multilabel.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "mesh/detail/block_surface.hpp"

#include <algorithm>
#include <bit>
#include <map>
#include <string>
#include <vector>

namespace anatomesh {
namespace {

/// Packs `a[i] != b[i]` (b = nullptr: `a[i] != 0`) for i < n into padded bits (flag i at bit
/// i + 1 of `dst`, zeroed by the caller).
template <class T>
void pack_differ(const T* a, const T* b, std::int64_t n, std::uint64_t* dst, std::int64_t words) {
  std::int64_t i = 0;
  for (std::int64_t w = 0; i < n; ++w) {
    std::uint64_t u = 0;
    const std::int64_t m = n - i < 64 ? n - i : 64;
    bool done = false;
#if defined(__SSE2__)
    if constexpr (sizeof(T) == 1) {
      if (m == 64) {
        const __m128i zero = _mm_setzero_si128();
        for (int q = 0; q < 4; ++q) {
          const __m128i x = _mm_loadu_si128(reinterpret_cast<const __m128i*>(a + i + 16 * q));
          const __m128i y =
              b ? _mm_loadu_si128(reinterpret_cast<const __m128i*>(b + i + 16 * q)) : zero;
          u |= static_cast<std::uint64_t>(
                   static_cast<unsigned>(_mm_movemask_epi8(_mm_cmpeq_epi8(x, y))))
               << (16 * q);
        }
        u = ~u;
        done = true;
      }
    }
#endif
    if (!done)
      for (std::int64_t q = 0; q < m; ++q)
        u |= static_cast<std::uint64_t>(a[i + q] != (b ? b[i + q] : T{})) << q;
    dst[w] |= u << 1;
    if (w + 1 < words) dst[w + 1] |= u >> 63;
    i += m;
  }
}

inline std::uint64_t shr1(const std::uint64_t* x, std::int64_t w, std::int64_t words) {
  return (x[w] >> 1) | (w + 1 < words ? x[w + 1] << 63 : 0);
}

inline unsigned bit_at(const std::uint64_t* r, std::int64_t p) {
  return static_cast<unsigned>((r[p >> 6] >> (p & 63)) & 1u);
}

/// Set bits of `r` below bit p.
inline std::int64_t rank_below(const std::uint64_t* r, std::int64_t p) {
  std::int64_t n = 0;
  const std::int64_t w = p >> 6;
  for (std::int64_t q = 0; q < w; ++q) n += detail::popcount64(r[q]);
  const int s = static_cast<int>(p & 63);
  if (s) n += detail::popcount64(r[w] << (64 - s));
  return n;
}

struct BoxI {
  std::int64_t lo[3], hi[3];
};

/// Labels present and their bounding boxes, from the runs of equal labels in each row.
template <class T>
std::map<std::int64_t, BoxI> label_boxes(ImageView<const T> labels) {
  const auto& g = labels.geometry;
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  using Boxes = std::map<std::int64_t, BoxI>;
  auto parts = parallel_map_chunks<Boxes>(0, nz, 8, [&](std::int64_t k0, std::int64_t k1) {
    Boxes out;
    std::int64_t last = 0;
    BoxI* box = nullptr;
    for (std::int64_t k = k0; k < k1; ++k)
      for (std::int64_t j = 0; j < ny; ++j) {
        const T* r = &labels(0, j, k);
        for (std::int64_t i = 0; i < nx;) {
          const T v = r[i];
          std::int64_t e = i + 1;
          while (e < nx && r[e] == v) ++e;
          const auto l = static_cast<std::int64_t>(v);
          if (l != 0) {
            if (!box || l != last) {
              box = &out.try_emplace(l, BoxI{{i, j, k}, {e - 1, j, k}}).first->second;
              last = l;
            }
            box->lo[0] = std::min(box->lo[0], i);
            box->hi[0] = std::max(box->hi[0], e - 1);
            box->lo[1] = std::min(box->lo[1], j);
            box->hi[1] = std::max(box->hi[1], j);
            box->lo[2] = std::min(box->lo[2], k);
            box->hi[2] = std::max(box->hi[2], k);
          }
          i = e;
        }
      }
    return out;
  });
  Boxes all;
  for (const Boxes& part : parts)
    for (const auto& [l, b] : part) {
      auto [it, fresh] = all.try_emplace(l, b);
      if (!fresh)
        for (int c = 0; c < 3; ++c) {
          it->second.lo[c] = std::min(it->second.lo[c], b.lo[c]);
          it->second.hi[c] = std::max(it->second.hi[c], b.hi[c]);
        }
    }
  return all;
}

} // namespace

template <class T>
MultiLabelSurfaces multilabel_surfaces(ImageView<const T> labels,
                                       const MultiLabelOptions& options) {
  if (!labels.data || labels.count() == 0) throw InputError("multilabel: the label image is empty");
  if (labels.geometry.size[3] != 1)
    throw InputError("multilabel: the label image has " + std::to_string(labels.geometry.size[3]) +
                     " frames; a 2D or 3D image is required");
  const int conn = options.connectivity;
  if (conn != 6 && conn != 18 && conn != 26)
    throw ParameterError("multilabel: connectivity " + std::to_string(conn) +
                         " is not one of 6, 18, 26");
  const ImageGeometry& g = labels.geometry;
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) -> std::int64_t {
    return g.contains(i, j, k) ? static_cast<std::int64_t>(labels(i, j, k)) : 0;
  };
  const std::map<std::int64_t, BoxI> present = label_boxes(labels);
  if (present.empty()) throw InputError("multilabel: the label image has no nonzero label");

  // 1. Label-changing faces, one pass: per padded row (voxel row (j, k) at (j + 1, k + 1),
  //    j ∈ [−1, ny], k ∈ [−1, nz]) the bits of the faces whose lower voxel is in that row:
  //    dx between voxels i and i + 1 (i ∈ [−1, nx − 1], bit i + 1), dy and dz between voxel i of
  //    the row and of the next row in y / z (bit i + 1). Outside the image the label is 0.
  const std::int64_t W = (nx + 2 + 63) / 64, RY = ny + 2, rows = (ny + 2) * (nz + 2);
  std::vector<std::uint64_t> dx, dy, dz;
  for (auto* d : {&dx, &dy, &dz}) huge_resize(*d, static_cast<std::size_t>(rows * W));
  auto mask = [&](std::vector<std::uint64_t>& d, std::int64_t jp, std::int64_t kp) {
    return d.data() + (jp + RY * kp) * W;
  };
  auto crow = [&](const std::vector<std::uint64_t>& d, std::int64_t jp, std::int64_t kp) {
    return d.data() + (jp + RY * kp) * W;
  };
  auto row = [&](std::int64_t j, std::int64_t k) -> const T* {
    return j >= 0 && j < ny && k >= 0 && k < nz ? &labels(0, j, k) : nullptr;
  };
  std::vector<std::int64_t> row_faces(static_cast<std::size_t>(rows * 3), 0);
  parallel_for(-1, nz, 4, [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t k = k0; k < k1; ++k)
      for (std::int64_t j = -1; j < ny; ++j) {
        const T *r0 = row(j, k), *ry = row(j + 1, k), *rz = row(j, k + 1);
        const std::int64_t jp = j + 1, kp = k + 1;
        std::uint64_t *mx = mask(dx, jp, kp), *my = mask(dy, jp, kp), *mz = mask(dz, jp, kp);
        if (r0) {
          if (nx > 1) pack_differ(r0, r0 + 1, nx - 1, mx, W);
          mx[0] |= r0[0] != T{} ? 1u : 0u;
          mx[nx >> 6] |= static_cast<std::uint64_t>(r0[nx - 1] != T{}) << (nx & 63);
        }
        if (r0 || ry) pack_differ(r0 ? r0 : ry, r0 ? ry : nullptr, nx, my, W);
        if (r0 || rz) pack_differ(r0 ? r0 : rz, r0 ? rz : nullptr, nx, mz, W);
        std::int64_t* cnt = &row_faces[static_cast<std::size_t>((jp + RY * kp) * 3)];
        for (std::int64_t w = 0; w < W; ++w) {
          if (mx[w]) cnt[0] += detail::popcount64(mx[w]);
          if (my[w]) cnt[1] += detail::popcount64(my[w]);
          if (mz[w]) cnt[2] += detail::popcount64(mz[w]);
        }
      }
  });
  // Complex face order: rows in scan order (k, then j), within a row the x-, y-, then z-faces,
  // each by i. row_off[r] = index of the first face of row r.
  std::vector<std::int64_t> row_off(static_cast<std::size_t>(rows) + 1, 0);
  for (std::int64_t r = 0; r < rows; ++r) {
    const auto* c = &row_faces[static_cast<std::size_t>(r * 3)];
    row_off[static_cast<std::size_t>(r) + 1] = row_off[static_cast<std::size_t>(r)] + c[0] + c[1] + c[2];
  }
  const std::int64_t nfaces = row_off.back();
  // Complex index of the face between voxel (i, j, k) and its +axis neighbour.
  auto complex_index = [&](std::int64_t i, std::int64_t j, std::int64_t k, int axis) {
    const std::int64_t r = (j + 1) + RY * (k + 1);
    const auto* c = &row_faces[static_cast<std::size_t>(r * 3)];
    std::int64_t idx = row_off[static_cast<std::size_t>(r)];
    if (axis >= 1) idx += c[0];
    if (axis == 2) idx += c[1];
    const auto& d = axis == 0 ? dx : axis == 1 ? dy : dz;
    return idx + rank_below(crow(d, j + 1, k + 1), i + 1);
  };

  // 2. Complex vertices: lattice corner (ic, jc, kc) (voxel corner at index (ic, jc, kc) − ½) is
  //    used when the 2×2×2 voxels around it are not all of one label, i.e. one of its 12 faces
  //    changes label: the dx bits of its four rows at ic, or the dy / dz bits at ic − 1 or ic.
  const std::int64_t cx = nx + 1, cy = ny + 1, planes = nz + 1;
  auto used_word = [&](std::int64_t jc, std::int64_t kc, std::int64_t w) {
    const std::uint64_t *xa = crow(dx, jc, kc), *xb = crow(dx, jc + 1, kc),
                        *xc = crow(dx, jc, kc + 1), *xd = crow(dx, jc + 1, kc + 1);
    const std::uint64_t *ya = crow(dy, jc, kc), *yc = crow(dy, jc, kc + 1), *za = crow(dz, jc, kc),
                        *zb = crow(dz, jc + 1, kc);
    auto yz = [&](std::int64_t q) { return ya[q] | yc[q] | za[q] | zb[q]; };
    const std::uint64_t v = yz(w), vn = w + 1 < W ? yz(w + 1) : 0;
    return xa[w] | xb[w] | xc[w] | xd[w] | v | (v >> 1) | (vn << 63);
  };
  std::vector<std::int64_t> voff(static_cast<std::size_t>(planes) + 1, 0);
  parallel_for(0, planes, 8, [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t kc = k0; kc < k1; ++kc) {
      std::int64_t n = 0;
      for (std::int64_t jc = 0; jc < cy; ++jc)
        for (std::int64_t w = 0; w < W; ++w)
          if (const std::uint64_t u = used_word(jc, kc, w)) n += detail::popcount64(u);
      voff[static_cast<std::size_t>(kc) + 1] = n;
    }
  });
  for (std::int64_t kc = 0; kc < planes; ++kc) voff[static_cast<std::size_t>(kc) + 1] += voff[static_cast<std::size_t>(kc)];

  MultiLabelSurfaces out;
  TriMesh& cx_mesh = out.complex;
  huge_resize(cx_mesh.points, static_cast<std::size_t>(voff.back()));
  huge_resize(cx_mesh.triangles, static_cast<std::size_t>(2 * nfaces));
  auto& lab = cx_mesh.face_attributes.add<std::int32_t>("labels", 2, 0);
  huge_resize(lab, static_cast<std::size_t>(4 * nfaces));
  const Mat3d m = g.index_to_world_matrix();
  const Vec3d origin = g.origin - m * Vec3d::Constant(0.5);
  const bool flip = m.determinant() < 0;
  const Vec3d mx = m.col(0), my = m.col(1), mz = m.col(2);
  // Slices kp ∈ [0, nz] of lower voxels (k = kp − 1); slice kp uses corner planes kp − 1, kp.
  const int threads = std::max(1, thread_count());
  const std::int64_t grain =
      threads == 1 ? planes : std::max<std::int64_t>(4, planes / (4 * threads) + 1);
  parallel_for(0, planes, grain, [&](std::int64_t s0, std::int64_t s1) {
    const auto plane_size = static_cast<std::size_t>(cx * cy);
    std::vector<std::int32_t> ids_a(plane_size), ids_b(plane_size);
    std::int32_t *lower = ids_a.data(), *upper = ids_b.data();
    auto corner_plane = [&](std::int64_t kc, std::int32_t* ids, bool own) {
      auto id = static_cast<std::int32_t>(voff[static_cast<std::size_t>(kc)]);
      for (std::int64_t jc = 0; jc < cy; ++jc) {
        const Vec3d base = origin + my * double(jc) + mz * double(kc);
        std::int32_t* idr = ids + jc * cx;
        for (std::int64_t w = 0; w < W; ++w) {
          std::uint64_t u = used_word(jc, kc, w);
          while (u) {
            const std::int64_t p = w * 64 + std::countr_zero(u);
            u &= u - 1;
            idr[p] = id;
            if (own) cx_mesh.points[static_cast<std::size_t>(id)] = base + mx * double(p);
            ++id;
          }
        }
      }
    };
    if (s0 > 0) corner_plane(s0 - 1, lower, false);
    static constexpr int du_p[4] = {0, 1, 1, 0}, dv_p[4] = {0, 0, 1, 1};
    static constexpr int du_m[4] = {0, 0, 1, 1}, dv_m[4] = {0, 1, 1, 0};
    for (std::int64_t kp = s0; kp < s1; ++kp) {
      corner_plane(kp, upper, true);
      const std::int64_t k = kp - 1;
      for (std::int64_t jp = 0; jp <= ny; ++jp) {
        const std::int64_t j = jp - 1, r = jp + RY * kp;
        auto f = static_cast<std::size_t>(row_off[static_cast<std::size_t>(r)]);
        const T *r0 = row(j, k), *ry = row(j + 1, k), *rz = row(j, k + 1);
        auto value = [](const T* rr, std::int64_t i) -> std::int64_t {
          return rr ? static_cast<std::int64_t>(rr[i]) : 0;
        };
        // One face: lower voxel label lp, upper lq; corners (ic, jc, plane) for (du, dv).
        auto emit = [&](std::int64_t lp, std::int64_t lq, auto&& corner) {
          const bool plus = lp > lq;
          const int* du = plus ? du_p : du_m;
          const int* dv = plus ? dv_p : dv_m;
          std::int32_t v[4];
          for (int q = 0; q < 4; ++q) v[q] = corner(du[q], dv[q]);
          Tri* t = &cx_mesh.triangles[2 * f];
          t[0] = flip ? Tri{v[0], v[2], v[1]} : Tri{v[0], v[1], v[2]};
          t[1] = flip ? Tri{v[0], v[3], v[2]} : Tri{v[0], v[2], v[3]};
          const auto hi = static_cast<std::int32_t>(std::max(lp, lq)),
                     lo = static_cast<std::int32_t>(std::min(lp, lq));
          std::int32_t* l = &lab[4 * f];
          l[0] = l[2] = hi;
          l[1] = l[3] = lo;
          ++f;
        };
        auto id_at = [&](std::int64_t ic, std::int64_t jc, int up) {
          return (up ? upper : lower)[ic + cx * jc];
        };
        if (r0) { // x-faces at lattice x = p between voxels p − 1 and p (u = y, v = z)
          const std::uint64_t* d = crow(dx, jp, kp);
          for (std::int64_t w = 0; w < W; ++w)
            for (std::uint64_t x = d[w]; x; x &= x - 1) {
              const std::int64_t p = w * 64 + std::countr_zero(x);
              emit(p >= 1 ? value(r0, p - 1) : 0, p < nx ? value(r0, p) : 0,
                   [&](int du, int dv) { return id_at(p, j + du, dv); });
            }
        }
        if (k >= 0) { // y-faces at lattice y = jp (u = z, v = x)
          const std::uint64_t* d = crow(dy, jp, kp);
          for (std::int64_t w = 0; w < W; ++w)
            for (std::uint64_t x = d[w]; x; x &= x - 1) {
              const std::int64_t p = w * 64 + std::countr_zero(x), i = p - 1;
              emit(value(r0, i), value(ry, i), [&](int du, int dv) { return id_at(i + dv, jp, du); });
            }
        }
        if (j >= 0) { // z-faces at lattice z = kp (u = x, v = y)
          const std::uint64_t* d = crow(dz, jp, kp);
          for (std::int64_t w = 0; w < W; ++w)
            for (std::uint64_t x = d[w]; x; x &= x - 1) {
              const std::int64_t p = w * 64 + std::countr_zero(x), i = p - 1;
              emit(value(r0, i), value(rz, i), [&](int du, int dv) { return id_at(i + du, j + dv, 1); });
            }
        }
      }
      std::swap(lower, upper);
    }
  });

  // 3. Closed surface of each requested label: the block engine on the label's bounding box,
  //    then per face the neighbour's label and the complex quad it is.
  std::vector<std::int64_t> wanted = options.labels;
  if (wanted.empty())
    for (const auto& [l, b] : present)
      wanted.push_back(l);
  std::sort(wanted.begin(), wanted.end());
  wanted.erase(std::unique(wanted.begin(), wanted.end()), wanted.end());
  for (std::int64_t l : wanted)
    if (!present.count(l))
      throw InputError("multilabel: label " + std::to_string(l) + " is not in the label image");
  out.labels = wanted;
  out.surfaces.resize(wanted.size());
  Progress& progress = options.progress ? *options.progress : Progress::none();
  progress.report(0.0, "label surfaces");
  for (std::size_t w = 0; w < wanted.size(); ++w) {
    progress.report(double(w) / double(wanted.size()), "label surfaces");
    const std::int64_t l = wanted[w];
    const BoxI& b = present.at(l);
    const std::int64_t lo[3] = {b.lo[0], b.lo[1], b.lo[2]},
                       size[3] = {b.hi[0] - b.lo[0] + 1, b.hi[1] - b.lo[1] + 1, b.hi[2] - b.lo[2] + 1};
    const detail::VoxelBits bits =
        detail::make_voxel_bits(labels, lo, size, static_cast<T>(l), false);
    detail::BlockSurfaceExtras extras;
    const Vec3d box_origin = origin + m * Vec3d(double(lo[0]), double(lo[1]), double(lo[2]));
    TriMesh s = detail::block_surface(bits, conn != 6, m, box_origin, flip, &extras);
    const auto& quad = s.face_attributes.get<std::int32_t>("quad");
    auto& slab = s.face_attributes.add<std::int32_t>("labels", 2, 0);
    auto& ifc = s.face_attributes.add<std::int32_t>("interface", 1, 0);
    huge_resize(slab, 2 * s.triangles.size());
    huge_resize(ifc, s.triangles.size());
    // Per triangle: its voxel face → the neighbour's label and the complex quad.
    parallel_for(0, static_cast<std::int64_t>(s.triangles.size()), 1 << 14,
                 [&](std::int64_t t0, std::int64_t t1) {
                   for (std::int64_t t = t0; t < t1; ++t) {
                     const auto ti = static_cast<std::size_t>(t);
                     const std::int64_t key =
                         extras.face_keys[static_cast<std::size_t>(quad[ti])];
                     const std::int64_t vox = key / 6, axis = (key % 6) / 2;
                     const bool plus = key % 2 != 0;
                     const std::int64_t p[3] = {lo[0] + vox % size[0],
                                                lo[1] + (vox / size[0]) % size[1],
                                                lo[2] + vox / (size[0] * size[1])};
                     std::int64_t q[3] = {p[0], p[1], p[2]};
                     q[axis] += plus ? 1 : -1;
                     const std::int64_t* lower = plus ? p : q;
                     slab[2 * ti] = static_cast<std::int32_t>(l);
                     slab[2 * ti + 1] = static_cast<std::int32_t>(at(q[0], q[1], q[2]));
                     ifc[ti] = static_cast<std::int32_t>(
                         complex_index(lower[0], lower[1], lower[2], static_cast<int>(axis)));
                   }
                 });
    out.surfaces[w] = std::move(s);
  }
  progress.report(1.0, "label surfaces");
  return out;
}

template MultiLabelSurfaces multilabel_surfaces<std::uint8_t>(ImageView<const std::uint8_t>,
                                                              const MultiLabelOptions&);
template MultiLabelSurfaces multilabel_surfaces<std::int16_t>(ImageView<const std::int16_t>,
                                                              const MultiLabelOptions&);
template MultiLabelSurfaces multilabel_surfaces<std::uint16_t>(ImageView<const std::uint16_t>,
                                                               const MultiLabelOptions&);
template MultiLabelSurfaces multilabel_surfaces<std::int32_t>(ImageView<const std::int32_t>,
                                                              const MultiLabelOptions&);

} // namespace anatomesh
