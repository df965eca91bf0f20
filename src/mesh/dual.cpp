#include "anatomesh/mesh/dual.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/cuberille.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

namespace anatomesh {

TriMesh dual_surface(ImageView<const std::uint8_t> mask, const DualOptions& options) {
  if (options.iterations < 0 || options.iterations > 1000)
    throw ParameterError("dual: iterations " + std::to_string(options.iterations) +
                         " is outside [0, 1000]");
  if (!(options.relaxation > 0 && options.relaxation <= 1))
    throw ParameterError("dual: relaxation " + std::to_string(options.relaxation) +
                         " is outside (0, 1]");
  // Block form in index space (identity geometry), where cells are unit cubes.
  ImageView<const std::uint8_t> index_view = mask;
  const ImageGeometry g = mask.geometry;
  index_view.geometry.spacing = Vec3d::Ones();
  index_view.geometry.origin = Vec3d::Zero();
  index_view.geometry.direction = Mat3d::Identity();
  TriMesh m = cuberille(index_view, {.connectivity = options.connectivity, .label = options.label});
  const std::size_t nv = m.points.size();
  const auto& quad = m.face_attributes.get<std::int32_t>("quad");

  // Edge neighbours, without the internal diagonal of two-triangle quads.
  std::vector<std::pair<std::int32_t, std::int32_t>> edges;
  edges.reserve(m.triangles.size() * 3);
  // Triangles of one quad are consecutive; a run of two is a split quad (v0,v1,v2),(v0,v2,v3).
  std::vector<std::size_t> run_start(m.triangles.size()), run_len(m.triangles.size());
  for (std::size_t t = 0; t < m.triangles.size();) {
    std::size_t e = t;
    while (e < m.triangles.size() && quad[e] == quad[t]) ++e;
    for (std::size_t u = t; u < e; ++u) {
      run_start[u] = t;
      run_len[u] = e - t;
    }
    t = e;
  }
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const Tri& f = m.triangles[t];
    for (int c = 0; c < 3; ++c) {
      const std::int32_t a = f[static_cast<std::size_t>(c)], b = f[static_cast<std::size_t>((c + 1) % 3)];
      if (run_len[t] == 2 && (t == run_start[t] ? c == 2 : c == 0)) continue; // the diagonal
      edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  std::vector<std::size_t> start(nv + 1, 0);
  for (auto [a, b] : edges) {
    ++start[static_cast<std::size_t>(a) + 1];
    ++start[static_cast<std::size_t>(b) + 1];
  }
  for (std::size_t v = 0; v < nv; ++v) start[v + 1] += start[v];
  std::vector<std::int32_t> nbr(start[nv]);
  {
    std::vector<std::size_t> fill(start.begin(), start.end() - 1);
    for (auto [a, b] : edges) {
      nbr[fill[static_cast<std::size_t>(a)]++] = b;
      nbr[fill[static_cast<std::size_t>(b)]++] = a;
    }
  }

  // Relaxation within the cells.
  const std::vector<Vec3d> home = m.points;
  std::vector<Vec3d> cur = m.points, next(nv);
  const double lambda = options.relaxation;
  for (int it = 0; it < options.iterations; ++it) {
    parallel_for(0, static_cast<std::int64_t>(nv), 4096, [&](std::int64_t b, std::int64_t e) {
      for (std::int64_t vi = b; vi < e; ++vi) {
        const auto v = static_cast<std::size_t>(vi);
        Vec3d avg = Vec3d::Zero();
        for (std::size_t n = start[v]; n < start[v + 1]; ++n)
          avg += cur[static_cast<std::size_t>(nbr[n])];
        const std::size_t deg = start[v + 1] - start[v];
        Vec3d p = deg ? Vec3d(cur[v] + lambda * (avg / double(deg) - cur[v])) : cur[v];
        next[v] = p.cwiseMax(home[v] - Vec3d::Constant(0.5)).cwiseMin(home[v] + Vec3d::Constant(0.5));
      }
    });
    std::swap(cur, next);
  }

  // World coordinates, then shorter-diagonal splits.
  for (std::size_t v = 0; v < nv; ++v) m.points[v] = g.index_to_world(cur[v]);
  for (std::size_t t = 0; t + 1 < m.triangles.size(); ++t) {
    if (run_len[t] != 2 || run_start[t] != t) continue;
    const std::int32_t v0 = m.triangles[t][0], v1 = m.triangles[t][1], v2 = m.triangles[t][2],
                       v3 = m.triangles[t + 1][2];
    const double d02 = (m.points[static_cast<std::size_t>(v0)] - m.points[static_cast<std::size_t>(v2)]).squaredNorm();
    const double d13 = (m.points[static_cast<std::size_t>(v1)] - m.points[static_cast<std::size_t>(v3)]).squaredNorm();
    if (d13 < d02) {
      m.triangles[t] = {v0, v1, v3};
      m.triangles[t + 1] = {v1, v2, v3};
    }
    ++t;
  }
  if (g.index_to_world_matrix().determinant() < 0)
    for (auto& f : m.triangles) std::swap(f[1], f[2]);
  return m;
}

} // namespace anatomesh
