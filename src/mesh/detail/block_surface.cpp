#include "mesh/detail/block_surface.hpp"

#include "anatomesh/core/parallel.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <map>
#include <numeric>
#include <utility>

namespace anatomesh::detail {
namespace {

// ---- Corner tables ---------------------------------------------------------------------------
// Block voxel (x, y, z) ∈ {0,1}³ is configuration bit x + 2y + 4z. Local face ids:
//   0..3  x-faces between (0, y, z) and (1, y, z), id y + 2z
//   4..7  y-faces between (x, 0, z) and (x, 1, z), id 4 + x + 2z
//   8..11 z-faces between (x, y, 0) and (x, y, 1), id 8 + x + 2y
// Half-edge h = 2·axis + d: the lattice edge from the corner along −axis (d = 0) or +axis (d = 1),
// surrounded by the four block voxels with coordinate d on that axis.

constexpr int vox(int x, int y, int z) { return x + 2 * y + 4 * z; }

std::array<int, 2> face_voxels(int f) {
  const int g = f & 3, a = g & 1, b = g >> 1;
  if (f < 4) return {vox(0, a, b), vox(1, a, b)};
  if (f < 8) return {vox(a, 0, b), vox(a, 1, b)};
  return {vox(a, b, 0), vox(a, b, 1)};
}

std::array<int, 4> halfedge_faces(int h) {
  const int axis = h >> 1, d = h & 1;
  if (axis == 0) return {4 + d, 4 + d + 2, 8 + d, 8 + d + 2};
  if (axis == 1) return {d, d + 2, 8 + 2 * d, 8 + 1 + 2 * d};
  return {2 * d, 1 + 2 * d, 4 + 2 * d, 4 + 1 + 2 * d};
}

struct CornerTables {
  std::uint8_t nfans[256];
  std::int8_t fan[256][12];
  std::uint8_t merged[256]; ///< bit h: four-face half-edge whose two sheets share this vertex
};

CornerTables build_tables(bool background_pairs) {
  CornerTables t{};
  for (int c = 0; c < 256; ++c) {
    auto in = [&](int v) { return (c >> v) & 1; };
    bool exists[12];
    for (int f = 0; f < 12; ++f) {
      const auto [a, b] = face_voxels(f);
      exists[f] = in(a) != in(b);
    }
    int parent[12];
    std::iota(parent, parent + 12, 0);
    auto find = [&](int x) {
      while (parent[x] != x) x = parent[x];
      return x;
    };
    auto unite = [&](int a, int b) {
      a = find(a);
      b = find(b);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    };
    std::array<std::array<int, 4>, 6> sheets{}; // four-face half-edges: (a, b) and (c, d) paired
    std::uint8_t four = 0;
    for (int h = 0; h < 6; ++h) {
      const auto fs = halfedge_faces(h);
      int ex[4], n = 0;
      for (int f : fs)
        if (exists[f]) ex[n++] = f;
      if (n == 2) {
        unite(ex[0], ex[1]);
      } else if (n == 4) {
        // Pair the two faces of each voxel of the kept kind (fg for 6, bg for 18/26).
        int pairs[2][2], np = 0;
        for (int v = 0; v < 8; ++v) {
          if (((v >> (h >> 1)) & 1) != (h & 1)) continue; // not around this half-edge
          if (in(v) == (background_pairs ? 1 : 0)) continue;
          int m = 0;
          for (int f : fs) {
            const auto [a, b] = face_voxels(f);
            if (a == v || b == v) pairs[np][m++] = f;
          }
          ++np;
        }
        unite(pairs[0][0], pairs[0][1]);
        unite(pairs[1][0], pairs[1][1]);
        sheets[static_cast<std::size_t>(h)] = {pairs[0][0], pairs[0][1], pairs[1][0], pairs[1][1]};
        four |= static_cast<std::uint8_t>(1u << h);
      }
    }
    int count = 0;
    std::int8_t id_of_root[12];
    std::fill(id_of_root, id_of_root + 12, std::int8_t{-1});
    for (int f = 0; f < 12; ++f) {
      t.fan[c][f] = -1;
      if (!exists[f]) continue;
      const int r = find(f);
      if (id_of_root[r] < 0) id_of_root[r] = static_cast<std::int8_t>(count++);
      t.fan[c][f] = id_of_root[r];
    }
    t.nfans[c] = static_cast<std::uint8_t>(count);
    for (int h = 0; h < 6; ++h)
      if ((four >> h) & 1) {
        const auto& s = sheets[static_cast<std::size_t>(h)];
        if (find(s[0]) == find(s[2])) t.merged[c] |= static_cast<std::uint8_t>(1u << h);
      }
  }
  return t;
}

const CornerTables& tables(bool background_pairs) {
  static const CornerTables t6 = build_tables(false), t18 = build_tables(true);
  return background_pairs ? t18 : t6;
}

// ---- Bit helpers -----------------------------------------------------------------------------

/// Bits p and p + 1 of a padded row (p + 1 < 64 · words).
inline unsigned two_bits(const std::uint64_t* r, std::int64_t p) {
  const std::int64_t w = p >> 6;
  const int s = static_cast<int>(p & 63);
  std::uint64_t v = r[w] >> s;
  if (s == 63) v |= r[w + 1] << 1;
  return static_cast<unsigned>(v & 3u);
}

inline unsigned bit_at(const std::uint64_t* r, std::int64_t p) {
  return static_cast<unsigned>((r[p >> 6] >> (p & 63)) & 1u);
}

/// Word w of x >> 1 across words.
inline std::uint64_t shr1(const std::uint64_t* x, std::int64_t w, std::int64_t words) {
  return (x[w] >> 1) | (w + 1 < words ? x[w + 1] << 63 : 0);
}

/// Configuration of corner p given the rows around it: a (y0, z0), b (y1, z0), c (y0, z1),
/// d (y1, z1).
inline unsigned corner_config(const std::uint64_t* a, const std::uint64_t* b,
                              const std::uint64_t* c, const std::uint64_t* d, std::int64_t p) {
  return two_bits(a, p) | two_bits(b, p) << 2 | two_bits(c, p) << 4 | two_bits(d, p) << 6;
}

/// Word w of the corners of a corner row whose blocks are not uniform (rows as corner_config).
inline std::uint64_t active_corners(const std::uint64_t* a, const std::uint64_t* b,
                                    const std::uint64_t* c, const std::uint64_t* d,
                                    std::int64_t w, std::int64_t words) {
  const std::uint64_t any = a[w] | b[w] | c[w] | d[w], all = a[w] & b[w] & c[w] & d[w];
  const bool last = w + 1 >= words;
  const std::uint64_t anyn = last ? 0 : a[w + 1] | b[w + 1] | c[w + 1] | d[w + 1];
  const std::uint64_t alln = last ? 0 : a[w + 1] & b[w + 1] & c[w + 1] & d[w + 1];
  return (any | (any >> 1) | (anyn << 63)) & ~(all & ((all >> 1) | (alln << 63)));
}

/// A lattice edge (from corner (p, jc, kc) along +axis) where two sheets meet at both ends.
struct Special {
  std::int64_t p, jc, kc;
  int axis;
};

/// A voxel face fanned around its centre; `key` orders it within its plane's emission.
struct Fanned {
  std::int64_t key;
  std::int32_t centre;
};

/// A special edge after numbering: the sheet keys (padded voxel index) and their midpoints.
struct SpecialEdge {
  std::int64_t edge;       ///< lattice corner index · 3 + axis
  std::int64_t sheet[2];   ///< the voxels that identify the two sheets (ascending)
  std::int32_t mid[2];     ///< midpoint vertex of each sheet
};

} // namespace

void VoxelBits::reset(std::int64_t sx, std::int64_t sy, std::int64_t sz) {
  nx = sx;
  ny = sy;
  nz = sz;
  words = (nx + 2 + 63) / 64;
  bits.clear();
  huge_resize(bits, static_cast<std::size_t>((ny + 2) * (nz + 2) * words));
}

template <class T>
VoxelBits make_voxel_bits(ImageView<const T> image, const std::int64_t lo[3],
                          const std::int64_t size[3], T value, bool nonzero) {
  VoxelBits b;
  b.reset(size[0], size[1], size[2]);
  parallel_for(0, size[2], 4, [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t k = k0; k < k1; ++k)
      for (std::int64_t j = 0; j < size[1]; ++j)
        pack_row(&image(lo[0], lo[1] + j, lo[2] + k), size[0], value, nonzero,
                 b.row(j + 1, k + 1), b.words);
  });
  return b;
}

template VoxelBits make_voxel_bits<std::uint8_t>(ImageView<const std::uint8_t>,
                                                 const std::int64_t*, const std::int64_t*,
                                                 std::uint8_t, bool);
template VoxelBits make_voxel_bits<std::int16_t>(ImageView<const std::int16_t>,
                                                 const std::int64_t*, const std::int64_t*,
                                                 std::int16_t, bool);
template VoxelBits make_voxel_bits<std::uint16_t>(ImageView<const std::uint16_t>,
                                                  const std::int64_t*, const std::int64_t*,
                                                  std::uint16_t, bool);
template VoxelBits make_voxel_bits<std::int32_t>(ImageView<const std::int32_t>,
                                                 const std::int64_t*, const std::int64_t*,
                                                 std::int32_t, bool);

TriMesh block_surface(const VoxelBits& vb, bool background_pairs, const Mat3d& m,
                      const Vec3d& origin, bool flip, BlockSurfaceExtras* extras) {
  const CornerTables& tab = tables(background_pairs);
  const std::int64_t nx = vb.nx, ny = vb.ny, nz = vb.nz, W = vb.words;
  const std::int64_t planes = nz + 1, cx = nx + 1, cy = ny + 1;
  const int threads = std::max(1, thread_count());
  // Chunks of planes: one per thread share is plenty (the result does not depend on them).
  const std::int64_t grain = threads == 1 ? planes : std::max<std::int64_t>(4, planes / (4 * threads) + 1);

  // 1. Count pass: corner vertices, faces and special edges per plane.
  std::vector<std::int64_t> nvert(static_cast<std::size_t>(planes), 0),
      nface(static_cast<std::size_t>(planes), 0);
  std::vector<std::vector<Special>> specials(static_cast<std::size_t>(planes));
  parallel_for(0, planes, grain, [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t kc = k0; kc < k1; ++kc) {
      std::int64_t v = 0, f = 0;
      for (std::int64_t jc = 0; jc < cy; ++jc) {
        const std::uint64_t *a = vb.row(jc, kc), *b = vb.row(jc + 1, kc),
                            *c = vb.row(jc, kc + 1), *d = vb.row(jc + 1, kc + 1);
        for (std::int64_t w = 0; w < W; ++w) {
          std::uint64_t act = active_corners(a, b, c, d, w, W);
          while (act) {
            const std::int64_t p = w * 64 + std::countr_zero(act);
            act &= act - 1;
            const unsigned cfg = corner_config(a, b, c, d, p);
            v += tab.nfans[cfg];
            const unsigned mg = tab.merged[cfg];
            if (mg & 0b101010u) { // a +axis half-edge merges its sheets here: check the far end
              const std::uint64_t* rows_next[4];
              if (mg & 2u) { // +x: corner p + 1, its −x half-edge
                if (tab.merged[corner_config(a, b, c, d, p + 1)] & 1u)
                  specials[static_cast<std::size_t>(kc)].push_back({p, jc, kc, 0});
              }
              if (mg & 8u) { // +y: corner (p, jc + 1), its −y half-edge
                rows_next[0] = vb.row(jc + 1, kc);
                rows_next[1] = vb.row(jc + 2, kc);
                rows_next[2] = vb.row(jc + 1, kc + 1);
                rows_next[3] = vb.row(jc + 2, kc + 1);
                if (tab.merged[corner_config(rows_next[0], rows_next[1], rows_next[2],
                                             rows_next[3], p)] &
                    4u)
                  specials[static_cast<std::size_t>(kc)].push_back({p, jc, kc, 1});
              }
              if (mg & 32u) { // +z: corner (p, jc, kc + 1), its −z half-edge
                rows_next[0] = vb.row(jc, kc + 1);
                rows_next[1] = vb.row(jc + 1, kc + 1);
                rows_next[2] = vb.row(jc, kc + 2);
                rows_next[3] = vb.row(jc + 1, kc + 2);
                if (tab.merged[corner_config(rows_next[0], rows_next[1], rows_next[2],
                                             rows_next[3], p)] &
                    16u)
                  specials[static_cast<std::size_t>(kc)].push_back({p, jc, kc, 2});
              }
            }
          }
        }
      }
      // Faces owned by plane kc: z-faces at lattice z = kc; x- and y-faces of voxel slice kc.
      for (std::int64_t jp = 1; jp <= ny; ++jp) {
        const std::uint64_t *lo = vb.row(jp, kc), *hi = vb.row(jp, kc + 1);
        for (std::int64_t w = 0; w < W; ++w)
          if (const std::uint64_t x = lo[w] ^ hi[w]) f += popcount64(x);
      }
      if (kc < nz) {
        for (std::int64_t jp = 1; jp <= ny; ++jp) {
          const std::uint64_t* r = vb.row(jp, kc + 1);
          for (std::int64_t w = 0; w < W; ++w)
            if (const std::uint64_t x = r[w] ^ shr1(r, w, W)) f += popcount64(x);
        }
        for (std::int64_t jp = 0; jp <= ny; ++jp) {
          const std::uint64_t *r0 = vb.row(jp, kc + 1), *r1 = vb.row(jp + 1, kc + 1);
          for (std::int64_t w = 0; w < W; ++w)
            if (const std::uint64_t x = r0[w] ^ r1[w]) f += popcount64(x);
        }
      }
      nvert[static_cast<std::size_t>(kc)] = v;
      nface[static_cast<std::size_t>(kc)] = f;
    }
  });

  TriMesh mesh;
  std::vector<std::int64_t> voff(static_cast<std::size_t>(planes) + 1, 0),
      foff(static_cast<std::size_t>(planes) + 1, 0), toff(static_cast<std::size_t>(planes) + 1, 0);
  for (std::int64_t kc = 0; kc < planes; ++kc) {
    voff[static_cast<std::size_t>(kc) + 1] = voff[static_cast<std::size_t>(kc)] + nvert[static_cast<std::size_t>(kc)];
    foff[static_cast<std::size_t>(kc) + 1] = foff[static_cast<std::size_t>(kc)] + nface[static_cast<std::size_t>(kc)];
  }
  const std::int64_t corner_vertices = voff.back(), faces = foff.back();
  if (extras) extras->faces = faces;
  if (faces == 0) return mesh;

  // 2. Special edges (rare): midpoints per sheet, fanned faces with their centres.
  auto corner_index = [&](std::int64_t ic, std::int64_t jc, std::int64_t kc) {
    return ic + cx * (jc + cy * kc);
  };
  auto padded = [&](std::int64_t ip, std::int64_t jp, std::int64_t kp) {
    return ip + (nx + 2) * (jp + (ny + 2) * kp);
  };
  auto inside_p = [&](std::int64_t ip, std::int64_t jp, std::int64_t kp) {
    return bit_at(vb.row(jp, kp), ip) != 0;
  };
  // Emission key of a face within its plane: group (0 z, 1 x, 2 y), row jp, bit p.
  auto emission_key = [&](int group, std::int64_t jp, std::int64_t p) {
    return (group * (ny + 2) + jp) * (nx + 2) + p;
  };
  std::vector<SpecialEdge> special_edges;
  std::vector<std::vector<Fanned>> fanned(static_cast<std::size_t>(planes));
  std::vector<Vec3d> extra_points; // lattice coordinates of midpoints, then centres
  std::int64_t extra_tris_total = 0;
  std::vector<std::int64_t> extra_tris(static_cast<std::size_t>(planes), 0);
  {
    std::map<std::pair<std::int64_t, std::int64_t>, int> face_mids; // (plane, key) → midpoints
    std::int32_t next = static_cast<std::int32_t>(corner_vertices);
    for (std::int64_t kc = 0; kc < planes; ++kc)
      for (const Special& s : specials[static_cast<std::size_t>(kc)]) {
        // The ring of four voxels (padded coordinates) around the edge and its four faces.
        const std::int64_t p = s.p, jc = s.jc;
        std::array<std::array<std::int64_t, 3>, 4> ring{};
        std::array<std::pair<std::int64_t, std::int64_t>, 4> fs{}; // (owner plane, key)
        Vec3d mid(static_cast<double>(p), static_cast<double>(jc), static_cast<double>(kc));
        if (s.axis == 0) {
          // voxel i = p (padded p + 1), padded j ∈ {jc, jc + 1}, padded k ∈ {kc, kc + 1}
          ring = {{{p + 1, jc, kc}, {p + 1, jc + 1, kc}, {p + 1, jc, kc + 1}, {p + 1, jc + 1, kc + 1}}};
          fs = {{{kc - 1, emission_key(2, jc, p + 1)}, {kc, emission_key(2, jc, p + 1)},
                 {kc, emission_key(0, jc, p + 1)}, {kc, emission_key(0, jc + 1, p + 1)}}};
          mid[0] += 0.5;
        } else if (s.axis == 1) {
          // padded i ∈ {p, p + 1}, voxel j = jc (padded jc + 1), padded k ∈ {kc, kc + 1}
          ring = {{{p, jc + 1, kc}, {p + 1, jc + 1, kc}, {p, jc + 1, kc + 1}, {p + 1, jc + 1, kc + 1}}};
          fs = {{{kc - 1, emission_key(1, jc + 1, p)}, {kc, emission_key(1, jc + 1, p)},
                 {kc, emission_key(0, jc + 1, p)}, {kc, emission_key(0, jc + 1, p + 1)}}};
          mid[1] += 0.5;
        } else {
          // padded i ∈ {p, p + 1}, padded j ∈ {jc, jc + 1}, voxel k = kc (padded kc + 1)
          ring = {{{p, jc, kc + 1}, {p + 1, jc, kc + 1}, {p, jc + 1, kc + 1}, {p + 1, jc + 1, kc + 1}}};
          fs = {{{kc, emission_key(1, jc, p)}, {kc, emission_key(1, jc + 1, p)},
                 {kc, emission_key(2, jc, p)}, {kc, emission_key(2, jc, p + 1)}}};
          mid[2] += 0.5;
        }
        SpecialEdge e{};
        e.edge = corner_index(p, jc, kc) * 3 + s.axis;
        int n = 0;
        for (const auto& v : ring)
          if (inside_p(v[0], v[1], v[2]) == !background_pairs && n < 2)
            e.sheet[n++] = padded(v[0], v[1], v[2]);
        if (e.sheet[0] > e.sheet[1]) std::swap(e.sheet[0], e.sheet[1]);
        for (int q = 0; q < 2; ++q) {
          e.mid[q] = next++;
          extra_points.push_back(mid);
        }
        special_edges.push_back(e);
        for (const auto& f : fs) ++face_mids[f];
      }
    for (const auto& [pk, mids] : face_mids) {
      const auto plane = static_cast<std::size_t>(pk.first);
      fanned[plane].push_back({pk.second, next++});
      // Centre of the face from its key: group, row, bit.
      const std::int64_t key = pk.second, p = key % (nx + 2), gr = key / (nx + 2);
      const std::int64_t jp = gr % (ny + 2), group = gr / (ny + 2), kc = pk.first;
      Vec3d ctr;
      if (group == 0) ctr = Vec3d(double(p) - 0.5, double(jp) - 0.5, double(kc));
      else if (group == 1) ctr = Vec3d(double(p), double(jp) - 0.5, double(kc) + 0.5);
      else ctr = Vec3d(double(p) - 0.5, double(jp), double(kc) + 0.5);
      extra_points.push_back(ctr);
      extra_tris[plane] += 2 + mids;
      extra_tris_total += 2 + mids;
    }
    std::sort(special_edges.begin(), special_edges.end(),
              [](const SpecialEdge& a, const SpecialEdge& b) { return a.edge < b.edge; });
  }
  for (std::int64_t kc = 0; kc < planes; ++kc)
    toff[static_cast<std::size_t>(kc) + 1] = toff[static_cast<std::size_t>(kc)] +
                                             2 * nface[static_cast<std::size_t>(kc)] +
                                             extra_tris[static_cast<std::size_t>(kc)];

  huge_resize(mesh.points, static_cast<std::size_t>(corner_vertices) + extra_points.size());
  huge_resize(mesh.triangles, static_cast<std::size_t>(2 * faces + extra_tris_total));
  auto& quad = mesh.face_attributes.add<std::int32_t>("quad", 1, 0);
  huge_resize(quad, mesh.triangles.size());
  if (extras) {
    extras->face_keys.clear();
    huge_resize(extras->face_keys, static_cast<std::size_t>(faces));
  }
  for (std::size_t e = 0; e < extra_points.size(); ++e)
    mesh.points[static_cast<std::size_t>(corner_vertices) + e] = origin + m * extra_points[e];

  // 3. Write pass over chunks of planes.
  const Vec3d mx = m.col(0), my = m.col(1), mz = m.col(2);
  parallel_for(0, planes, grain, [&](std::int64_t k0, std::int64_t k1) {
    const auto plane_size = static_cast<std::size_t>(cx * cy);
    std::vector<std::int32_t> ids_a(plane_size), ids_b(plane_size);
    std::vector<std::uint8_t> cfg_a(plane_size), cfg_b(plane_size);
    std::int32_t *ids_cur = ids_a.data(), *ids_next = ids_b.data();
    std::uint8_t *cfg_cur = cfg_a.data(), *cfg_next = cfg_b.data();
    // Corner ids and configurations of plane kc (points written when `own`).
    auto corner_plane = [&](std::int64_t kc, std::int32_t* ids, std::uint8_t* cfgs, bool own) {
      auto id = static_cast<std::int32_t>(voff[static_cast<std::size_t>(kc)]);
      for (std::int64_t jc = 0; jc < cy; ++jc) {
        const std::uint64_t *a = vb.row(jc, kc), *b = vb.row(jc + 1, kc), *c = vb.row(jc, kc + 1),
                            *d = vb.row(jc + 1, kc + 1);
        const Vec3d base = origin + my * double(jc) + mz * double(kc);
        std::int32_t* idr = ids + jc * cx;
        std::uint8_t* cfr = cfgs + jc * cx;
        for (std::int64_t w = 0; w < W; ++w) {
          std::uint64_t act = active_corners(a, b, c, d, w, W);
          while (act) {
            const std::int64_t p = w * 64 + std::countr_zero(act);
            act &= act - 1;
            const unsigned cfg = corner_config(a, b, c, d, p);
            idr[p] = id;
            cfr[p] = static_cast<std::uint8_t>(cfg);
            const int nf = tab.nfans[cfg];
            if (own) {
              const Vec3d pos = base + mx * double(p);
              for (int q = 0; q < nf; ++q) mesh.points[static_cast<std::size_t>(id + q)] = pos;
            }
            id += nf;
          }
        }
      }
    };
    corner_plane(k0, ids_cur, cfg_cur, true);
    for (std::int64_t kc = k0; kc < k1; ++kc) {
      if (kc < nz) corner_plane(kc + 1, ids_next, cfg_next, kc + 1 < k1);
      const auto& fan_list = fanned[static_cast<std::size_t>(kc)];
      std::size_t fan_at = 0;
      auto face_index = foff[static_cast<std::size_t>(kc)];
      auto tri = static_cast<std::size_t>(toff[static_cast<std::size_t>(kc)]);
      // One face: its four (lattice corner, plane ids, plane cfgs, local face id) in order.
      struct CornerRef {
        std::int64_t ic, jc;
        int upper; // 0: plane kc, 1: plane kc + 1
        int local;
      };
      auto emit = [&](const CornerRef (&cr)[4], std::int64_t key, std::int64_t fg_p,
                      std::int64_t bg_p, int axis, bool plus, std::int64_t fg_box) {
        std::int32_t v[4];
        for (int q = 0; q < 4; ++q) {
          const std::int64_t at = cr[q].ic + cx * cr[q].jc;
          const std::int32_t* ids = cr[q].upper ? ids_next : ids_cur;
          const std::uint8_t* cfgs = cr[q].upper ? cfg_next : cfg_cur;
          v[q] = ids[at] + tab.fan[cfgs[at]][cr[q].local];
        }
        const auto f = static_cast<std::int32_t>(face_index++);
        if (extras)
          extras->face_keys[static_cast<std::size_t>(f)] = fg_box * 6 + axis * 2 + (plus ? 1 : 0);
        if (fan_at < fan_list.size() && fan_list[fan_at].key == key) {
          const std::int32_t ctr = fan_list[fan_at++].centre;
          std::int32_t ring[8];
          int n = 0;
          const std::int64_t sheet = background_pairs ? bg_p : fg_p;
          for (int q = 0; q < 4; ++q) {
            ring[n++] = v[q];
            const CornerRef &c0 = cr[q], &c1 = cr[(q + 1) % 4];
            const std::int64_t i0 = corner_index(c0.ic, c0.jc, kc + c0.upper),
                               i1 = corner_index(c1.ic, c1.jc, kc + c1.upper);
            const std::int64_t lo = std::min(i0, i1), dlt = std::max(i0, i1) - lo;
            const int ax = dlt == 1 ? 0 : (dlt == cx ? 1 : 2);
            const std::int64_t ek = lo * 3 + ax;
            const auto it = std::lower_bound(
                special_edges.begin(), special_edges.end(), ek,
                [](const SpecialEdge& e, std::int64_t k) { return e.edge < k; });
            if (it != special_edges.end() && it->edge == ek)
              ring[n++] = it->sheet[0] == sheet ? it->mid[0] : it->mid[1];
          }
          for (int r = 0; r < n; ++r) {
            const std::int32_t x = ring[r], y = ring[(r + 1) % n];
            mesh.triangles[tri] = flip ? Tri{ctr, y, x} : Tri{ctr, x, y};
            quad[tri++] = f;
          }
          return;
        }
        if (flip) {
          mesh.triangles[tri] = Tri{v[0], v[2], v[1]};
          mesh.triangles[tri + 1] = Tri{v[0], v[3], v[2]};
        } else {
          mesh.triangles[tri] = Tri{v[0], v[1], v[2]};
          mesh.triangles[tri + 1] = Tri{v[0], v[2], v[3]};
        }
        quad[tri] = quad[tri + 1] = f;
        tri += 2;
      };
      // (du, dv) of the corners, counter-clockwise about +axis (plus) or −axis.
      static constexpr int du_p[4] = {0, 1, 1, 0}, dv_p[4] = {0, 0, 1, 1};
      static constexpr int du_m[4] = {0, 0, 1, 1}, dv_m[4] = {0, 1, 1, 0};
      // z-faces at lattice z = kc (u = x, v = y): voxel (i, j) = (p − 1, jp − 1).
      for (std::int64_t jp = 1; jp <= ny; ++jp) {
        const std::uint64_t *lo = vb.row(jp, kc), *hi = vb.row(jp, kc + 1);
        for (std::int64_t w = 0; w < W; ++w) {
          std::uint64_t x = lo[w] ^ hi[w];
          while (x) {
            const std::int64_t p = w * 64 + std::countr_zero(x);
            x &= x - 1;
            const bool plus = bit_at(lo, p) != 0; // fg below: normal +z
            const int* du = plus ? du_p : du_m;
            const int* dv = plus ? dv_p : dv_m;
            CornerRef cr[4];
            for (int q = 0; q < 4; ++q)
              cr[q] = {p - 1 + du[q], jp - 1 + dv[q], 0, 8 + (1 - du[q]) + 2 * (1 - dv[q])};
            const std::int64_t fgk = plus ? kc : kc + 1, bgk = plus ? kc + 1 : kc;
            emit(cr, emission_key(0, jp, p), padded(p, jp, fgk), padded(p, jp, bgk), 2, plus,
                 (p - 1) + nx * ((jp - 1) + ny * (fgk - 1)));
          }
        }
      }
      if (kc < nz) {
        // x-faces of voxel slice kc at lattice x = p (u = y, v = z).
        for (std::int64_t jp = 1; jp <= ny; ++jp) {
          const std::uint64_t* r = vb.row(jp, kc + 1);
          for (std::int64_t w = 0; w < W; ++w) {
            std::uint64_t x = r[w] ^ shr1(r, w, W);
            while (x) {
              const std::int64_t p = w * 64 + std::countr_zero(x);
              x &= x - 1;
              const bool plus = bit_at(r, p) != 0; // fg is voxel p − 1 (padded p): normal +x
              const int* du = plus ? du_p : du_m;
              const int* dv = plus ? dv_p : dv_m;
              CornerRef cr[4];
              for (int q = 0; q < 4; ++q)
                cr[q] = {p, jp - 1 + du[q], dv[q], (1 - du[q]) + 2 * (1 - dv[q])};
              const std::int64_t fgi = plus ? p : p + 1, bgi = plus ? p + 1 : p;
              emit(cr, emission_key(1, jp, p), padded(fgi, jp, kc + 1), padded(bgi, jp, kc + 1), 0,
                   plus, (fgi - 1) + nx * ((jp - 1) + ny * kc));
            }
          }
        }
        // y-faces of voxel slice kc at lattice y = jp (u = z, v = x).
        for (std::int64_t jp = 0; jp <= ny; ++jp) {
          const std::uint64_t *r0 = vb.row(jp, kc + 1), *r1 = vb.row(jp + 1, kc + 1);
          for (std::int64_t w = 0; w < W; ++w) {
            std::uint64_t x = r0[w] ^ r1[w];
            while (x) {
              const std::int64_t p = w * 64 + std::countr_zero(x);
              x &= x - 1;
              const bool plus = bit_at(r0, p) != 0; // fg in row jp: normal +y
              const int* du = plus ? du_p : du_m;
              const int* dv = plus ? dv_p : dv_m;
              CornerRef cr[4];
              for (int q = 0; q < 4; ++q)
                cr[q] = {p - 1 + dv[q], jp, du[q], 4 + (1 - dv[q]) + 2 * (1 - du[q])};
              const std::int64_t fgj = plus ? jp : jp + 1, bgj = plus ? jp + 1 : jp;
              emit(cr, emission_key(2, jp, p), padded(p, fgj, kc + 1), padded(p, bgj, kc + 1), 1,
                   plus, (p - 1) + nx * ((fgj - 1) + ny * kc));
            }
          }
        }
      }
      std::swap(ids_cur, ids_next);
      std::swap(cfg_cur, cfg_next);
    }
  });
  return mesh;
}

} // namespace anatomesh::detail
