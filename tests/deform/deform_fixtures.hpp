#pragma once
// Helpers shared by the deform tests: a simplex sphere, the field-of-view centre, binary Dice.
#include "anatomesh/deform/simplex_mesh.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include <cstdint>

namespace anatomesh::deform_test {

/// Dual of an icosphere of subdivision `level`, vertices on the sphere (centre `c`, radius `R` mm).
inline SimplexMesh sphere_mesh(const Vec3d& c, double R, int level) {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, level));
  for (auto& p : s.points) p = c + R * p.normalized();
  return s;
}

/// World position of the centre of the grid.
inline Vec3d fov_centre(const ImageGeometry& g) {
  return g.index_to_world(
      Vec3d((g.size[0] - 1) / 2.0, (g.size[1] - 1) / 2.0, (g.size[2] - 1) / 2.0));
}

/// Dice of the non-zero voxels of two masks on the same grid.
inline double dice(const Image<std::uint8_t>& a, const Image<std::uint8_t>& b) {
  std::int64_t na = 0, nb = 0, both = 0;
  for (std::int64_t i = 0; i < a.count(); ++i) {
    na += a[i] != 0;
    nb += b[i] != 0;
    both += a[i] != 0 && b[i] != 0;
  }
  return 2.0 * static_cast<double>(both) / static_cast<double>(na + nb);
}

} // namespace anatomesh::deform_test
