#pragma once
/// Independent topology checks for E2's surface tests (closed, manifold, oriented, χ, components),
/// written separately from the library's measures so that the tests do not grade themselves.
#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <random>
#include <utility>
#include <vector>

namespace anatomesh::test {

struct CheckedTopology {
  std::int64_t vertices = 0, edges = 0, faces = 0, components = 0;
  std::int64_t bad_edges = 0;     ///< undirected edges without exactly two triangles
  std::int64_t misoriented = 0;   ///< directed edges used more than once
  std::int64_t bad_vertices = 0;  ///< referenced vertices whose link is not one cycle
  std::int64_t euler() const { return vertices - edges + faces; }
  bool manifold() const { return bad_edges == 0 && misoriented == 0 && bad_vertices == 0; }
};

inline CheckedTopology check_topology(const TriMesh& m) {
  CheckedTopology t;
  t.faces = static_cast<std::int64_t>(m.triangles.size());
  const std::size_t nv = m.points.size();
  std::vector<int> parent(nv);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[static_cast<std::size_t>(x)] != x) x = parent[static_cast<std::size_t>(x)] =
        parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
    return x;
  };
  std::vector<std::uint64_t> directed;
  std::vector<std::size_t> start(nv + 1, 0);
  for (const auto& f : m.triangles)
    for (int c = 0; c < 3; ++c) ++start[static_cast<std::size_t>(f[static_cast<std::size_t>(c)]) + 1];
  for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
  std::vector<std::pair<int, int>> link(start[nv]);
  std::vector<std::size_t> fill(start.begin(), start.end() - 1);
  for (const auto& f : m.triangles)
    for (int c = 0; c < 3; ++c) {
      const int a = f[static_cast<std::size_t>(c)], b = f[static_cast<std::size_t>((c + 1) % 3)],
                d = f[static_cast<std::size_t>((c + 2) % 3)];
      directed.push_back((std::uint64_t(std::uint32_t(a)) << 32) | std::uint32_t(b));
      link[fill[static_cast<std::size_t>(a)]++] = {b, d};
      parent[static_cast<std::size_t>(find(a))] = find(b);
    }
  std::sort(directed.begin(), directed.end());
  for (std::size_t i = 1; i < directed.size(); ++i)
    if (directed[i] == directed[i - 1]) ++t.misoriented;
  std::vector<std::uint64_t> undirected(directed.size());
  for (std::size_t i = 0; i < directed.size(); ++i) {
    const std::uint64_t a = directed[i] >> 32, b = directed[i] & 0xffffffffu;
    undirected[i] = (std::min(a, b) << 32) | std::max(a, b);
  }
  std::sort(undirected.begin(), undirected.end());
  for (std::size_t i = 0; i < undirected.size();) {
    std::size_t j = i;
    while (j < undirected.size() && undirected[j] == undirected[i]) ++j;
    ++t.edges;
    if (j - i != 2) ++t.bad_edges;
    i = j;
  }
  std::vector<char> root_seen(nv, 0);
  for (std::size_t v = 0; v < nv; ++v) {
    const std::size_t n = start[v + 1] - start[v];
    if (n == 0) continue;
    ++t.vertices;
    const auto r = static_cast<std::size_t>(find(static_cast<int>(v)));
    if (!root_seen[r]) {
      root_seen[r] = 1;
      ++t.components;
    }
    // The link edges b→d must form exactly one cycle.
    std::vector<std::pair<int, int>> l(link.begin() + static_cast<std::ptrdiff_t>(start[v]),
                                       link.begin() + static_cast<std::ptrdiff_t>(start[v + 1]));
    std::sort(l.begin(), l.end());
    bool ok = true;
    for (std::size_t i = 1; i < n; ++i)
      if (l[i].first == l[i - 1].first) ok = false;
    if (ok) {
      const int first = l[0].first;
      int cur = first;
      std::size_t steps = 0;
      do {
        auto it = std::lower_bound(l.begin(), l.end(), std::pair<int, int>{cur, -1});
        if (it == l.end() || it->first != cur) {
          ok = false;
          break;
        }
        cur = it->second;
        ++steps;
      } while (cur != first && steps <= n);
      ok = ok && cur == first && steps == n;
    }
    if (!ok) ++t.bad_vertices;
  }
  return t;
}

inline double signed_volume(const TriMesh& m) {
  double v = 0;
  for (const auto& f : m.triangles)
    v += m.points[static_cast<std::size_t>(f[0])].dot(
             m.points[static_cast<std::size_t>(f[1])].cross(m.points[static_cast<std::size_t>(f[2])])) /
         6.0;
  return v;
}

inline double surface_area(const TriMesh& m) {
  double a = 0;
  for (const auto& f : m.triangles) {
    const Vec3d& p = m.points[static_cast<std::size_t>(f[0])];
    a += 0.5 * (m.points[static_cast<std::size_t>(f[1])] - p)
                   .cross(m.points[static_cast<std::size_t>(f[2])] - p)
                   .norm();
  }
  return a;
}

/// An oblique, anisotropic, left-handed geometry for the "every test family" case.
inline ImageGeometry oblique_geometry(std::int64_t nx, std::int64_t ny, std::int64_t nz,
                                      bool left_handed = true) {
  ImageGeometry g;
  g.size = {nx, ny, nz, 1};
  g.spacing = {0.7, 1.3, 2.1};
  g.origin = {-12.5, 3.25, 40.0};
  const double a = 0.4, b = -0.7;
  Mat3d rz, rx;
  rz << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
  rx << 1, 0, 0, 0, std::cos(b), -std::sin(b), 0, std::sin(b), std::cos(b);
  g.direction = rz * rx;
  if (left_handed) g.direction.col(1) *= -1.0;
  return g;
}

/// A binary mask from a predicate on voxel indices.
template <class F> Image<std::uint8_t> make_mask(const ImageGeometry& g, F&& inside) {
  Image<std::uint8_t> img(g, 0);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) img(i, j, k) = inside(i, j, k) ? 1 : 0;
  return img;
}

/// Seeded uniform random binary field with a one-voxel empty border.
inline Image<std::uint8_t> random_field(std::int64_t n, std::uint32_t seed, double p = 0.5) {
  ImageGeometry g;
  g.size = {n, n, n, 1};
  std::mt19937 rng(seed);
  std::bernoulli_distribution coin(p);
  return make_mask(g, [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    const bool border = i == 0 || j == 0 || k == 0 || i == n - 1 || j == n - 1 || k == n - 1;
    const bool c = coin(rng);
    return !border && c;
  });
}

} // namespace anatomesh::test
