#include "anatomesh/mesh/voxelize.hpp"

#include "anatomesh/core/parallel.hpp"

#include <algorithm>
#include <cmath>

namespace anatomesh {

Image<std::uint8_t> voxelize(const TriMesh& mesh, const ImageGeometry& grid_in,
                             std::uint8_t value) {
  ImageGeometry grid = grid_in;
  grid.size[3] = 1;
  if (grid.dimension == 4) grid.dimension = 3;
  Image<std::uint8_t> out(grid, 0);
  const auto nx = grid.size[0], ny = grid.size[1], nz = grid.size[2];
  std::vector<Vec3d> q(mesh.points.size());
  for (std::size_t i = 0; i < q.size(); ++i) q[i] = grid.world_to_index(mesh.points[i]);

  // Crossings per row (j, k): x position of the ray y = j + δ, z = k + δ through each triangle.
  const double delta = 1e-7;
  std::vector<std::vector<double>> rows(static_cast<std::size_t>(ny * nz));
  for (const auto& t : mesh.triangles) {
    const Vec3d& a = q[static_cast<std::size_t>(t[0])];
    const Vec3d& b = q[static_cast<std::size_t>(t[1])];
    const Vec3d& c = q[static_cast<std::size_t>(t[2])];
    const double ymin = std::min({a.y(), b.y(), c.y()}), ymax = std::max({a.y(), b.y(), c.y()});
    const double zmin = std::min({a.z(), b.z(), c.z()}), zmax = std::max({a.z(), b.z(), c.z()});
    const auto j0 = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(ymin - delta)));
    const auto j1 = std::min<std::int64_t>(ny - 1, static_cast<std::int64_t>(std::floor(ymax - delta)));
    const auto k0 = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(zmin - delta)));
    const auto k1 = std::min<std::int64_t>(nz - 1, static_cast<std::int64_t>(std::floor(zmax - delta)));
    if (j0 > j1 || k0 > k1) continue;
    // 2D barycentric coordinates in the (y, z) plane.
    const double det = (b.y() - a.y()) * (c.z() - a.z()) - (c.y() - a.y()) * (b.z() - a.z());
    if (det == 0.0) continue; // triangle parallel to the rays: no transversal crossing
    for (auto k = k0; k <= k1; ++k)
      for (auto j = j0; j <= j1; ++j) {
        const double py = static_cast<double>(j) + delta, pz = static_cast<double>(k) + delta;
        const double l1 = ((py - a.y()) * (c.z() - a.z()) - (c.y() - a.y()) * (pz - a.z())) / det;
        const double l2 = ((b.y() - a.y()) * (pz - a.z()) - (py - a.y()) * (b.z() - a.z())) / det;
        const double l0 = 1.0 - l1 - l2;
        if (l0 < 0 || l1 < 0 || l2 < 0) continue;
        const double x = l0 * a.x() + l1 * b.x() + l2 * c.x();
        rows[static_cast<std::size_t>(k * ny + j)].push_back(x);
      }
  }
  parallel_for(0, ny * nz, 256, [&](std::int64_t r0, std::int64_t r1) {
    for (auto r = r0; r < r1; ++r) {
      auto& xs = rows[static_cast<std::size_t>(r)];
      if (xs.size() < 2) continue;
      std::sort(xs.begin(), xs.end());
      std::uint8_t* row = out.data() + r * nx;
      for (std::size_t s = 0; s + 1 < xs.size(); s += 2) {
        const auto i0 = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(xs[s])));
        const auto i1 =
            std::min<std::int64_t>(nx - 1, static_cast<std::int64_t>(std::floor(xs[s + 1])));
        for (auto i = i0; i <= i1; ++i) row[i] = value;
      }
    }
  });
  return out;
}

} // namespace anatomesh
