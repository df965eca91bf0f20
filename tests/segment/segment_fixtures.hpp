#pragma once
// Shared helpers of the segment tests: small images from literals, oblique geometry, Dice.
#include "anatomesh/image/image.hpp"

#include <cmath>
#include <cstdint>
#include <vector>

namespace anatomesh::test {

/// A rotation about an oblique axis (det +1), built without Eigen/Geometry.
inline Mat3d oblique_direction(double angle = 0.5) {
  Vec3d u(1, 2, 3);
  u.normalize();
  const double c = std::cos(angle), s = std::sin(angle);
  Mat3d k;
  k << 0, -u.z(), u.y(), u.z(), 0, -u.x(), -u.y(), u.x(), 0;
  return Mat3d::Identity() * c + s * k + (1 - c) * u * u.transpose();
}

/// 2D image (size nx × ny) from row-major values, anisotropic spacing, oblique in-plane direction.
inline Image<float> image_2d(int nx, int ny, const std::vector<float>& rows) {
  ImageGeometry g;
  g.dimension = 2;
  g.size = {nx, ny, 1, 1};
  g.spacing = {0.7, 1.3, 1.0};
  g.origin = {5, -3, 2};
  const double a = 0.4;
  g.direction << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, 1;
  Image<float> img(g);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) img(i, j) = rows[static_cast<std::size_t>(j * nx + i)];
  return img;
}

template <class A, class B> double dice(const Image<A>& a, const Image<B>& b, int la = 1, int lb = 1) {
  double inter = 0, na = 0, nb = 0;
  for (std::int64_t i = 0; i < a.count(); ++i) {
    const bool x = a[i] == la, y = b[i] == lb;
    inter += x && y;
    na += x;
    nb += y;
  }
  return na + nb > 0 ? 2 * inter / (na + nb) : 1.0;
}

} // namespace anatomesh::test
