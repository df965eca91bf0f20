#include "anatomesh/mesh/mesh_check.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <algorithm>
#include <array>
#include <numeric>
#include <string>

namespace anatomesh {
namespace {

constexpr std::int64_t kChunk = 1 << 15;

bool less_point(const Vec3d& a, const Vec3d& b) {
  if (a[0] != b[0]) return a[0] < b[0];
  if (a[1] != b[1]) return a[1] < b[1];
  return a[2] < b[2];
}

/// Triangles with the same vertex set as an earlier one (vertex ids through `rep`).
std::int64_t count_duplicate_triangles(const TriMesh& mesh, const std::vector<std::int32_t>& rep) {
  std::vector<std::array<std::int32_t, 3>> keys(mesh.triangles.size());
  parallel_for(0, static_cast<std::int64_t>(keys.size()), kChunk, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t t = b; t < e; ++t) {
      const Tri& f = mesh.triangles[static_cast<std::size_t>(t)];
      std::array<std::int32_t, 3> k{rep[static_cast<std::size_t>(f[0])],
                                    rep[static_cast<std::size_t>(f[1])],
                                    rep[static_cast<std::size_t>(f[2])]};
      std::sort(k.begin(), k.end());
      keys[static_cast<std::size_t>(t)] = k;
    }
  });
  std::sort(keys.begin(), keys.end());
  std::int64_t dup = 0;
  for (std::size_t i = 1; i < keys.size(); ++i) dup += keys[i] == keys[i - 1];
  return dup;
}

void check_indices(const TriMesh& mesh) {
  const auto nv = static_cast<std::int64_t>(mesh.points.size());
  for (std::size_t t = 0; t < mesh.triangles.size(); ++t)
    for (const auto v : mesh.triangles[t])
      if (v < 0 || v >= nv)
        throw TopologyError("mesh: triangle " + std::to_string(t) + " has vertex index " +
                            std::to_string(v) + " outside [0, " + std::to_string(nv - 1) + "]");
  for (std::size_t i = 0; i < mesh.points.size(); ++i)
    if (!mesh.points[i].allFinite())
      throw InputError("mesh: point " + std::to_string(i) + " is not finite");
}

} // namespace

std::vector<std::int32_t> weld_map(const TriMesh& mesh) {
  const std::size_t n = mesh.points.size();
  std::vector<std::int32_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) {
    const Vec3d &p = mesh.points[static_cast<std::size_t>(a)],
                &q = mesh.points[static_cast<std::size_t>(b)];
    if (less_point(p, q)) return true;
    if (less_point(q, p)) return false;
    return a < b;
  });
  std::vector<std::int32_t> rep(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::int32_t v = order[i];
    const bool same = i > 0 && mesh.points[static_cast<std::size_t>(order[i - 1])] ==
                                   mesh.points[static_cast<std::size_t>(v)];
    rep[static_cast<std::size_t>(v)] = same ? rep[static_cast<std::size_t>(order[i - 1])] : v;
  }
  return rep;
}

MeshCheck check_mesh(const TriMesh& mesh, const MeshCheckOptions& options) {
  if (options.max_listed < 0)
    throw ParameterError("max_listed " + std::to_string(options.max_listed) + " is below 0");
  check_indices(mesh);
  MeshCheck c;
  c.topology = mesh_topology(mesh);

  const std::vector<std::int32_t> rep = weld_map(mesh);
  for (std::size_t i = 0; i < rep.size(); ++i) c.duplicate_vertices += rep[i] != std::int32_t(i);
  c.duplicate_triangles = count_duplicate_triangles(mesh, rep);

  // Degenerate triangles: a repeated index or three collinear points (exact).
  const auto nt = static_cast<std::int64_t>(mesh.triangles.size());
  auto parts = parallel_map_chunks<std::vector<std::int32_t>>(
      0, nt, kChunk, [&](std::int64_t b, std::int64_t e) {
        std::vector<std::int32_t> found;
        for (std::int64_t t = b; t < e; ++t) {
          const Tri& f = mesh.triangles[static_cast<std::size_t>(t)];
          const bool bad = f[0] == f[1] || f[1] == f[2] || f[0] == f[2] ||
                           collinear(mesh.points[static_cast<std::size_t>(f[0])],
                                     mesh.points[static_cast<std::size_t>(f[1])],
                                     mesh.points[static_cast<std::size_t>(f[2])]);
          if (bad) found.push_back(static_cast<std::int32_t>(t));
        }
        return found;
      });
  for (const auto& p : parts) {
    c.degenerate_triangles += static_cast<std::int64_t>(p.size());
    for (const auto t : p)
      if (static_cast<std::int64_t>(c.degenerate.size()) < options.max_listed) c.degenerate.push_back(t);
  }

  if (options.intersections) {
    const IntersectOptions io{.ignore_touching = false, .max_listed = options.max_listed};
    if (options.weld && c.duplicate_vertices > 0) {
      TriMesh welded;
      welded.points = mesh.points;
      welded.triangles = mesh.triangles;
      for (auto& f : welded.triangles)
        for (auto& v : f) v = rep[static_cast<std::size_t>(v)];
      c.intersections = self_intersections(welded, io);
    } else {
      c.intersections = self_intersections(mesh, io);
    }
    c.intersections_checked = true;
  }
  return c;
}

} // namespace anatomesh
