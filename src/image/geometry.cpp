#include "anatomesh/image/geometry.hpp"

#include <Eigen/LU>
#include <cmath>

namespace anatomesh {

Vec3d ImageGeometry::world_to_index(const Vec3d& p) const {
  // D is orthonormal, so (D·S)^-1 = S^-1 · D^T; this stays exact for left-handed D too.
  const Vec3d local = direction.transpose() * (p - origin);
  return local.cwiseQuotient(spacing);
}

Mat4d ImageGeometry::index_to_world_4x4() const {
  Mat4d m = Mat4d::Identity();
  m.topLeftCorner<3, 3>() = index_to_world_matrix();
  m.topRightCorner<3, 1>() = origin;
  return m;
}

bool ImageGeometry::valid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (dimension < 2 || dimension > 4) return fail("dimension must be 2, 3 or 4");
  for (int a = 0; a < 4; ++a)
    if (size[static_cast<std::size_t>(a)] < 1) return fail("every size must be at least 1");
  if (dimension < 4 && size[3] != 1) return fail("size[3] must be 1 below 4D");
  if (dimension < 3 && size[2] != 1) return fail("size[2] must be 1 in 2D");
  for (int a = 0; a < 3; ++a)
    if (!(spacing[a] > 0) || !std::isfinite(spacing[a]))
      return fail("spacing must be positive and finite");
  // Beyond a kilometre a voxel, or a thousand kilometres away, no image is medical, and the
  // extent (spacing × size, up to 2^31 samples) would overflow the arithmetic of later steps.
  for (int a = 0; a < 3; ++a)
    if (spacing[a] > 1e6) return fail("spacing must be at most 1e6 mm");
  if (!origin.allFinite()) return fail("origin must be finite");
  if (origin.cwiseAbs().maxCoeff() > 1e9) return fail("origin must lie within 1e9 mm");
  if (!direction.allFinite() ||
      !(direction.transpose() * direction).isApprox(Mat3d::Identity(), 1e-4))
    return fail("direction must be orthonormal");
  if (!(time_step > 0) || !std::isfinite(time_step)) return fail("time step must be positive");
  return true;
}

bool ImageGeometry::same_grid(const ImageGeometry& o, double tol) const {
  return size == o.size && (spacing - o.spacing).cwiseAbs().maxCoeff() <= tol &&
         (origin - o.origin).cwiseAbs().maxCoeff() <= tol &&
         (direction - o.direction).cwiseAbs().maxCoeff() <= tol;
}

double ImageGeometry::voxel_volume() const {
  return dimension == 2 ? spacing[0] * spacing[1] : spacing[0] * spacing[1] * spacing[2];
}

} // namespace anatomesh
