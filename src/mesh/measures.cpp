#include "anatomesh/mesh/measures.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <numeric>
#include <utility>
#include <vector>

namespace anatomesh {
namespace {

/// Union-find over [0, n) with path halving and union by size.
class DisjointSets {
public:
  explicit DisjointSets(std::size_t n) : parent_(n), size_(n, 1) {
    std::iota(parent_.begin(), parent_.end(), std::int32_t{0});
  }
  std::int32_t find(std::int32_t x) {
    while (parent_[static_cast<std::size_t>(x)] != x) {
      auto& p = parent_[static_cast<std::size_t>(x)];
      p = parent_[static_cast<std::size_t>(p)];
      x = p;
    }
    return x;
  }
  void unite(std::int32_t a, std::int32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return;
    if (size_[static_cast<std::size_t>(a)] < size_[static_cast<std::size_t>(b)]) std::swap(a, b);
    parent_[static_cast<std::size_t>(b)] = a;
    size_[static_cast<std::size_t>(a)] += size_[static_cast<std::size_t>(b)];
  }

private:
  std::vector<std::int32_t> parent_;
  std::vector<std::int32_t> size_;
};

constexpr std::int64_t kGrain = 1 << 15;

void check_indices(const TriMesh& mesh) {
  const auto nv = static_cast<std::int32_t>(
      std::min<std::size_t>(mesh.points.size(), std::numeric_limits<std::int32_t>::max()));
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (const auto v : mesh.triangles[t])
      if (v < 0 || v >= nv)
        throw TopologyError("mesh: triangle " + std::to_string(t) + " has vertex index " +
                            std::to_string(v) + " outside [0, " + std::to_string(nv - 1) + "]");
}

/// Union-find of vertices joined by triangles.
DisjointSets vertex_sets(const TriMesh& mesh) {
  DisjointSets sets(mesh.points.size());
  for (const auto& f : mesh.triangles) {
    sets.unite(f[0], f[1]);
    sets.unite(f[1], f[2]);
  }
  return sets;
}

/// One directed half-edge (a→b) of triangle t, corner k (the edge runs from corner k to k+1).
struct HalfEdge {
  std::uint64_t key; ///< min(a,b) << 32 | max(a,b)
  std::int32_t tri;
  std::int8_t corner;
  bool forward; ///< a < b
};

} // namespace

MeshTopology mesh_topology(const TriMesh& mesh) {
  check_indices(mesh);
  MeshTopology topo;
  const std::size_t nv = mesh.points.size();
  const std::size_t nt = mesh.triangles.size();
  topo.triangles = static_cast<std::int64_t>(nt);

  std::vector<std::uint8_t> referenced(nv, 0);
  for (const auto& f : mesh.triangles)
    for (const auto v : f) referenced[static_cast<std::size_t>(v)] = 1;
  for (const auto r : referenced) topo.vertices += r;
  topo.unreferenced_vertices = static_cast<std::int64_t>(nv) - topo.vertices;

  // Half-edges grouped by undirected key (min << 32 | max) so that equal keys are adjacent:
  // a counting sort by the smaller vertex (O(n)), then a stable insertion sort by the larger one
  // inside each vertex's short bucket. Stable throughout, so ties keep triangle order.
  std::vector<std::uint32_t> bucket(nv + 1, 0);
  for (const auto& f : mesh.triangles)
    for (int k = 0; k < 3; ++k)
      ++bucket[std::min(static_cast<std::uint32_t>(f[static_cast<std::size_t>(k)]),
                        static_cast<std::uint32_t>(f[static_cast<std::size_t>((k + 1) % 3)])) +
               1];
  for (std::size_t v = 0; v < nv; ++v) bucket[v + 1] += bucket[v];
  std::vector<HalfEdge> he(3 * nt);
  {
    std::vector<std::uint32_t> fill(bucket.begin(), bucket.end() - 1);
    for (std::size_t t = 0; t < nt; ++t) {
      const auto& f = mesh.triangles[t];
      for (int k = 0; k < 3; ++k) {
        const auto a = static_cast<std::uint32_t>(f[static_cast<std::size_t>(k)]);
        const auto c = static_cast<std::uint32_t>(f[static_cast<std::size_t>((k + 1) % 3)]);
        const std::uint64_t lo = std::min(a, c), hi = std::max(a, c);
        he[fill[lo]++] = {(lo << 32) | hi, static_cast<std::int32_t>(t),
                          static_cast<std::int8_t>(k), a < c};
      }
    }
  }
  parallel_for(0, static_cast<std::int64_t>(nv), kGrain, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t v = b; v < e; ++v) {
      const auto first = he.begin() + bucket[static_cast<std::size_t>(v)];
      const auto last = he.begin() + bucket[static_cast<std::size_t>(v) + 1];
      if (last - first > 32) { // a high-degree vertex (fan apex): O(d log d)
        std::stable_sort(first, last,
                         [](const HalfEdge& x, const HalfEdge& y) { return x.key < y.key; });
        continue;
      }
      for (auto i = first + (first != last); i < last; ++i) // stable insertion sort by key
        for (auto j = i; j > first && (j - 1)->key > j->key; --j) std::iter_swap(j - 1, j);
    }
  });

  DisjointSets vsets = vertex_sets(mesh);
  // Corners (3t+k) joined across manifold edges: the fans around each vertex.
  DisjointSets corners(3 * nt);
  // Boundary graph: vertices joined by boundary edges.
  DisjointSets bsets(nv);
  std::vector<std::uint8_t> on_boundary(nv, 0);
  std::vector<std::uint8_t> on_nonmanifold_edge(nv, 0);
  bool oriented = true;
  std::int64_t boundary_vertex_count = 0;

  // Per component: edges and boundary edges (indexed by the component's root vertex).
  std::vector<std::int64_t> comp_edges(nv, 0), comp_bedges(nv, 0);

  for (std::size_t i = 0; i < he.size();) {
    std::size_t j = i + 1;
    while (j < he.size() && he[j].key == he[i].key) ++j;
    const std::size_t n = j - i;
    const auto a = static_cast<std::int32_t>(he[i].key >> 32);
    const auto b = static_cast<std::int32_t>(he[i].key & 0xffffffffu);
    ++topo.edges;
    ++comp_edges[static_cast<std::size_t>(vsets.find(a))];
    if (n == 1) {
      ++topo.boundary_edges;
      ++comp_bedges[static_cast<std::size_t>(vsets.find(a))];
      for (const auto v : {a, b})
        if (!on_boundary[static_cast<std::size_t>(v)]) {
          on_boundary[static_cast<std::size_t>(v)] = 1;
          ++boundary_vertex_count;
        }
      bsets.unite(a, b);
    } else if (n == 2) {
      if (he[i].forward == he[i + 1].forward) oriented = false;
      // Join the corners of the two triangles at a and at b.
      for (const auto v : {a, b}) {
        std::int32_t c[2];
        for (int s = 0; s < 2; ++s) {
          const auto& h = he[i + static_cast<std::size_t>(s)];
          const auto& f = mesh.triangles[static_cast<std::size_t>(h.tri)];
          int k = 0;
          while (f[static_cast<std::size_t>(k)] != v) ++k;
          c[s] = 3 * h.tri + k;
        }
        corners.unite(c[0], c[1]);
      }
    } else {
      ++topo.nonmanifold_edges;
      oriented = false;
      on_nonmanifold_edge[static_cast<std::size_t>(a)] = 1;
      on_nonmanifold_edge[static_cast<std::size_t>(b)] = 1;
    }
    i = j;
  }

  // Fans per vertex: corners that are their own root.
  std::vector<std::int32_t> fans(nv, 0);
  for (std::size_t t = 0; t < nt; ++t)
    for (int k = 0; k < 3; ++k) {
      const auto c = static_cast<std::int32_t>(3 * t + static_cast<std::size_t>(k));
      if (corners.find(c) == c) ++fans[static_cast<std::size_t>(mesh.triangles[t][static_cast<std::size_t>(k)])];
    }
  for (std::size_t v = 0; v < nv; ++v)
    if (referenced[v] && (fans[v] > 1 || on_nonmanifold_edge[v])) ++topo.nonmanifold_vertices;

  // Components, their vertex counts, triangle counts and boundary-graph components.
  std::vector<std::int64_t> comp_vertices(nv, 0), comp_tris(nv, 0), comp_bverts(nv, 0),
      comp_bcomps(nv, 0);
  std::int64_t boundary_graph_components = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    if (!referenced[v]) continue;
    const auto r = static_cast<std::size_t>(vsets.find(static_cast<std::int32_t>(v)));
    ++comp_vertices[r];
    if (r == v) ++topo.components;
    if (on_boundary[v]) {
      ++comp_bverts[r];
      if (bsets.find(static_cast<std::int32_t>(v)) == static_cast<std::int32_t>(v)) {
        ++comp_bcomps[r];
        ++boundary_graph_components;
      }
    }
  }
  for (const auto& f : mesh.triangles) ++comp_tris[static_cast<std::size_t>(vsets.find(f[0]))];

  // Loops = cycle rank of the boundary graph (E − V + C): the number of boundary cycles for a
  // manifold, and a well-defined count when loops touch at a vertex.
  topo.boundary_loops = topo.boundary_edges - boundary_vertex_count + boundary_graph_components;
  topo.euler = topo.vertices - topo.edges + topo.triangles;
  topo.closed = topo.boundary_edges == 0 && topo.nonmanifold_edges == 0;
  topo.oriented = oriented && nt > 0;

  if (topo.nonmanifold_edges > 0 || topo.nonmanifold_vertices > 0) {
    topo.genus = -1;
  } else {
    std::int64_t genus = 0;
    for (std::size_t r = 0; r < nv; ++r) {
      if (comp_vertices[r] == 0) continue;
      const std::int64_t chi = comp_vertices[r] - comp_edges[r] + comp_tris[r];
      const std::int64_t loops = comp_bedges[r] - comp_bverts[r] + comp_bcomps[r];
      const std::int64_t twice_g = 2 - loops - chi;
      if (twice_g < 0 || twice_g % 2 != 0) { // non-orientable (e.g. a Möbius strip)
        genus = -1;
        break;
      }
      genus += twice_g / 2;
    }
    topo.genus = genus;
  }
  return topo;
}

double mesh_area(const TriMesh& mesh) {
  check_indices(mesh);
  return parallel_reduce(
      0, static_cast<std::int64_t>(mesh.triangles.size()), kGrain, 0.0,
      [&](std::int64_t b, std::int64_t e) {
        double s = 0;
        for (std::int64_t t = b; t < e; ++t) {
          const auto& f = mesh.triangles[static_cast<std::size_t>(t)];
          const Vec3d& p0 = mesh.points[static_cast<std::size_t>(f[0])];
          s += (mesh.points[static_cast<std::size_t>(f[1])] - p0)
                   .cross(mesh.points[static_cast<std::size_t>(f[2])] - p0)
                   .norm();
        }
        return 0.5 * s;
      },
      [](double x, double y) { return x + y; });
}

double mesh_volume(const TriMesh& mesh) {
  check_indices(mesh);
  return parallel_reduce(
      0, static_cast<std::int64_t>(mesh.triangles.size()), kGrain, 0.0,
      [&](std::int64_t b, std::int64_t e) {
        double s = 0;
        for (std::int64_t t = b; t < e; ++t) {
          const auto& f = mesh.triangles[static_cast<std::size_t>(t)];
          s += mesh.points[static_cast<std::size_t>(f[0])].dot(
              mesh.points[static_cast<std::size_t>(f[1])].cross(
                  mesh.points[static_cast<std::size_t>(f[2])]));
        }
        return s / 6.0;
      },
      [](double x, double y) { return x + y; });
}

Bounds mesh_bounds(const TriMesh& mesh) {
  return point_bounds(mesh.points);
}

Bounds point_bounds(std::span<const Vec3d> points) {
  Bounds b;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    if (b.empty) {
      b.min = b.max = p;
      b.empty = false;
    } else {
      b.min = b.min.cwiseMin(p);
      b.max = b.max.cwiseMax(p);
    }
  }
  return b;
}

std::vector<std::int32_t> triangle_components(const TriMesh& mesh) {
  check_indices(mesh);
  DisjointSets vsets = vertex_sets(mesh);
  std::vector<std::int32_t> label_of_root(mesh.points.size(), -1);
  std::vector<std::int32_t> out(mesh.triangles.size());
  std::int32_t next = 0;
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t) {
    auto& l = label_of_root[static_cast<std::size_t>(vsets.find(mesh.triangles[t][0]))];
    if (l < 0) l = next++;
    out[t] = l;
  }
  return out;
}

} // namespace anatomesh
