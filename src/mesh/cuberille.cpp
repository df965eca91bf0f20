#include "anatomesh/mesh/cuberille.hpp"

#include "anatomesh/core/error.hpp"

#include <algorithm>
#include <numeric>
#include <string>
#include <utility>
#include <vector>

namespace anatomesh {
namespace {

struct Face {
  std::int64_t fg;        ///< padded linear index of the foreground voxel
  std::int64_t bg;        ///< padded linear index of the background voxel
  std::int64_t corner[4]; ///< lattice corner ids, counter-clockwise seen from outside
};

struct Lattice {
  std::int64_t nx, ny, nz;
  std::int64_t corner(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return i + (nx + 1) * (j + (ny + 1) * k);
  }
  /// Voxel index padded by one on every side (so that outside voxels have keys).
  std::int64_t padded(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return (i + 1) + (nx + 2) * ((j + 1) + (ny + 2) * (k + 1));
  }
  Vec3d corner_index(std::int64_t c) const {
    const std::int64_t i = c % (nx + 1);
    const std::int64_t j = (c / (nx + 1)) % (ny + 1);
    const std::int64_t k = c / ((nx + 1) * (ny + 1));
    return {static_cast<double>(i) - 0.5, static_cast<double>(j) - 0.5,
            static_cast<double>(k) - 0.5};
  }
  /// Lattice edge key of the edge between neighbouring corners a and b.
  std::int64_t edge_key(std::int64_t a, std::int64_t b) const {
    const std::int64_t lo = std::min(a, b), d = std::max(a, b) - lo;
    const int axis = d == 1 ? 0 : (d == nx + 1 ? 1 : 2);
    return lo * 3 + axis;
  }
};

struct UnionFind {
  std::vector<std::int64_t> parent;
  explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  std::int64_t find(std::int64_t x) {
    while (parent[static_cast<std::size_t>(x)] != x) {
      auto& p = parent[static_cast<std::size_t>(x)];
      p = parent[static_cast<std::size_t>(p)];
      x = p;
    }
    return x;
  }
  void unite(std::int64_t a, std::int64_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (a < b) std::swap(a, b);
    parent[static_cast<std::size_t>(a)] = b; // smallest slot is the representative
  }
};

void check_mask(ImageView<const std::uint8_t> mask, int label) {
  if (!mask.data || mask.count() == 0) throw InputError("cuberille: the mask is empty");
  if (mask.geometry.size[3] != 1)
    throw InputError("cuberille: the mask has " + std::to_string(mask.geometry.size[3]) +
                     " frames; a 2D or 3D mask is required");
  if (label < 0 || label > 255)
    throw ParameterError("cuberille: label " + std::to_string(label) +
                         " is outside [0, 255]");
}

} // namespace

std::int64_t cuberille_face_count(ImageView<const std::uint8_t> mask, int label) {
  check_mask(mask, label);
  const auto& g = mask.geometry;
  auto inside = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    if (!g.contains(i, j, k)) return false;
    const std::uint8_t v = mask(i, j, k);
    return label == 0 ? v != 0 : v == label;
  };
  std::int64_t n = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (inside(i, j, k))
          n += !inside(i - 1, j, k) + !inside(i + 1, j, k) + !inside(i, j - 1, k) +
               !inside(i, j + 1, k) + !inside(i, j, k - 1) + !inside(i, j, k + 1);
  return n;
}

TriMesh cuberille(ImageView<const std::uint8_t> mask, const CuberilleOptions& options) {
  check_mask(mask, options.label);
  const int conn = options.connectivity;
  if (conn != 6 && conn != 18 && conn != 26)
    throw ParameterError("cuberille: connectivity " + std::to_string(conn) +
                         " is not one of 6, 18, 26");
  const auto& g = mask.geometry;
  const Lattice lat{g.size[0], g.size[1], g.size[2]};
  const int label = options.label;
  auto inside = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    if (!g.contains(i, j, k)) return false;
    const std::uint8_t v = mask(i, j, k);
    return label == 0 ? v != 0 : v == label;
  };

  // 1. Faces between foreground and background voxels.
  std::vector<Face> faces;
  for (std::int64_t k = 0; k < lat.nz; ++k)
    for (std::int64_t j = 0; j < lat.ny; ++j)
      for (std::int64_t i = 0; i < lat.nx; ++i) {
        if (!inside(i, j, k)) continue;
        for (int axis = 0; axis < 3; ++axis)
          for (int s = -1; s <= 1; s += 2) {
            std::int64_t n[3] = {i, j, k};
            n[axis] += s;
            if (inside(n[0], n[1], n[2])) continue;
            Face f{};
            f.fg = lat.padded(i, j, k);
            f.bg = lat.padded(n[0], n[1], n[2]);
            const int u = (axis + 1) % 3, v = (axis + 2) % 3;
            // (u, v) offsets of the corners, counter-clockwise about +axis.
            static constexpr int du[4] = {0, 1, 1, 0}, dv[4] = {0, 0, 1, 1};
            for (int c = 0; c < 4; ++c) {
              const int cc = s > 0 ? c : (4 - c) % 4; // reversed order for the -axis face
              std::int64_t p[3] = {i, j, k};
              p[axis] += s > 0 ? 1 : 0;
              p[u] += du[cc];
              p[v] += dv[cc];
              f.corner[c] = lat.corner(p[0], p[1], p[2]);
            }
            faces.push_back(f);
          }
      }
  if (faces.empty())
    throw InputError(label == 0 ? std::string("cuberille: the mask has no foreground voxel")
                                : "cuberille: the mask has no voxel with label " +
                                      std::to_string(label));

  // 2. Group face edges by lattice edge (2 or 4 faces each).
  const std::size_t nf = faces.size();
  std::vector<std::pair<std::int64_t, std::int64_t>> edges; // (edge key, face*4 + local edge)
  edges.reserve(nf * 4);
  for (std::size_t f = 0; f < nf; ++f)
    for (int e = 0; e < 4; ++e)
      edges.emplace_back(lat.edge_key(faces[f].corner[e], faces[f].corner[(e + 1) % 4]),
                         static_cast<std::int64_t>(f * 4 + static_cast<std::size_t>(e)));
  std::sort(edges.begin(), edges.end());

  // 3. Pair the faces around each edge, union the corner slots of paired faces.
  UnionFind uf(nf * 4);
  std::vector<std::int64_t> partner(nf * 4, -1); // face*4+edge → partner face*4+edge
  auto slot_of = [&](std::int64_t fe, std::int64_t corner_id) {
    const std::int64_t f = fe / 4;
    for (int c = 0; c < 4; ++c)
      if (faces[static_cast<std::size_t>(f)].corner[c] == corner_id) return f * 4 + c;
    return std::int64_t{-1};
  };
  auto pair_up = [&](std::int64_t a, std::int64_t b) {
    partner[static_cast<std::size_t>(a)] = b;
    partner[static_cast<std::size_t>(b)] = a;
    const Face& fa = faces[static_cast<std::size_t>(a / 4)];
    const std::int64_t c0 = fa.corner[a % 4], c1 = fa.corner[(a % 4 + 1) % 4];
    uf.unite(a / 4 * 4 + a % 4, slot_of(b, c0));
    uf.unite(a / 4 * 4 + (a % 4 + 1) % 4, slot_of(b, c1));
  };
  std::vector<std::array<std::int64_t, 4>> quad_edges; // four-face edges: sheet pairs (a,b,c,d)
  for (std::size_t b = 0; b < edges.size();) {
    std::size_t e = b;
    while (e < edges.size() && edges[e].first == edges[b].first) ++e;
    const std::size_t n = e - b;
    if (n == 2) {
      pair_up(edges[b].second, edges[b + 1].second);
    } else if (n == 4) {
      std::int64_t s[4] = {edges[b].second, edges[b + 1].second, edges[b + 2].second,
                           edges[b + 3].second};
      auto key = [&](std::int64_t fe) {
        const Face& f = faces[static_cast<std::size_t>(fe / 4)];
        return conn == 6 ? f.fg : f.bg;
      };
      // Find the partner of s[0] by the connectivity rule.
      int m = 1;
      while (m < 4 && key(s[m]) != key(s[0])) ++m;
      if (m == 4) throw TopologyError("cuberille: internal error pairing a four-face edge");
      std::int64_t rest[2];
      int r = 0;
      for (int q = 1; q < 4; ++q)
        if (q != m) rest[r++] = s[q];
      pair_up(s[0], s[m]);
      pair_up(rest[0], rest[1]);
      quad_edges.push_back({s[0], s[m], rest[0], rest[1]});
    } else {
      throw TopologyError("cuberille: internal error: lattice edge with " + std::to_string(n) +
                          " faces");
    }
    b = e;
  }

  // 4. One vertex per class of corner slots.
  TriMesh mesh;
  std::vector<std::int32_t> vertex_of(nf * 4, -1);
  for (std::size_t sl = 0; sl < nf * 4; ++sl) {
    const auto root = static_cast<std::size_t>(uf.find(static_cast<std::int64_t>(sl)));
    if (vertex_of[root] < 0) {
      vertex_of[root] = static_cast<std::int32_t>(mesh.points.size());
      mesh.points.push_back(
          g.index_to_world(lat.corner_index(faces[sl / 4].corner[sl % 4])));
    }
    vertex_of[sl] = vertex_of[root];
  }

  // 5. Midpoints on four-face edges whose two sheets share both end vertices.
  std::vector<std::int32_t> midpoint(nf * 4, -1); // face*4+edge → midpoint vertex
  for (const auto& q : quad_edges) {
    auto ends = [&](std::int64_t fe) {
      const std::int64_t f = fe / 4, e = fe % 4;
      std::int32_t a = vertex_of[static_cast<std::size_t>(f * 4 + e)];
      std::int32_t b = vertex_of[static_cast<std::size_t>(f * 4 + (e + 1) % 4)];
      return std::pair<std::int32_t, std::int32_t>(std::min(a, b), std::max(a, b));
    };
    if (ends(q[0]) != ends(q[2])) continue;
    for (int sheet = 0; sheet < 2; ++sheet) {
      const std::int64_t fe = q[static_cast<std::size_t>(2 * sheet)];
      const Face& f = faces[static_cast<std::size_t>(fe / 4)];
      const Vec3d mid = 0.5 * (lat.corner_index(f.corner[fe % 4]) +
                               lat.corner_index(f.corner[(fe % 4 + 1) % 4]));
      const auto id = static_cast<std::int32_t>(mesh.points.size());
      mesh.points.push_back(g.index_to_world(mid));
      midpoint[static_cast<std::size_t>(fe)] = id;
      midpoint[static_cast<std::size_t>(q[static_cast<std::size_t>(2 * sheet + 1)])] = id;
    }
  }

  // 6. Triangles.
  const bool flip = g.index_to_world_matrix().determinant() < 0;
  auto& quad_attr = mesh.face_attributes.add<std::int32_t>("quad", 1, 0);
  auto emit = [&](std::int32_t a, std::int32_t b, std::int32_t c, std::size_t f) {
    mesh.triangles.push_back(flip ? Tri{a, c, b} : Tri{a, b, c});
    quad_attr.push_back(static_cast<std::int32_t>(f));
  };
  for (std::size_t f = 0; f < nf; ++f) {
    const std::int32_t* v = &vertex_of[f * 4];
    bool has_mid = false;
    for (int e = 0; e < 4; ++e) has_mid |= midpoint[f * 4 + static_cast<std::size_t>(e)] >= 0;
    if (!has_mid) {
      emit(v[0], v[1], v[2], f);
      emit(v[0], v[2], v[3], f);
      continue;
    }
    Vec3d centre = Vec3d::Zero();
    for (int c = 0; c < 4; ++c) centre += lat.corner_index(faces[f].corner[c]);
    const auto ctr = static_cast<std::int32_t>(mesh.points.size());
    mesh.points.push_back(g.index_to_world(centre / 4.0));
    std::vector<std::int32_t> ring;
    for (int e = 0; e < 4; ++e) {
      ring.push_back(v[e]);
      if (midpoint[f * 4 + static_cast<std::size_t>(e)] >= 0)
        ring.push_back(midpoint[f * 4 + static_cast<std::size_t>(e)]);
    }
    for (std::size_t r = 0; r < ring.size(); ++r) emit(ctr, ring[r], ring[(r + 1) % ring.size()], f);
  }
  return mesh;
}

} // namespace anatomesh
