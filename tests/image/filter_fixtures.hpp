#pragma once
// Test images for the filter tests: anisotropic, oblique (optionally left-handed) grids with
// smooth structure, a step edge and deterministic noise.
#include "anatomesh/image/image.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <random>

namespace anatomesh::test {

inline Mat3d oblique_direction(bool left_handed) {
  Mat3d d = (Eigen::AngleAxisd(0.4, Vec3d(1, 2, 3).normalized())).toRotationMatrix();
  if (left_handed) d.col(2) = -d.col(2);
  return d;
}

inline ImageGeometry make_geometry(std::int64_t nx, std::int64_t ny, std::int64_t nz, Vec3d sp,
                                   bool oblique = true, bool left_handed = false) {
  ImageGeometry g;
  g.dimension = nz > 1 ? 3 : 2;
  g.size = {nx, ny, nz, 1};
  g.spacing = sp;
  g.origin = Vec3d(-12.5, 7.25, 3.0);
  g.direction = oblique ? oblique_direction(left_handed) : Mat3d::Identity();
  if (nz == 1 && oblique) { // 2D: an in-plane rotation (ITK's 2D images have a 2×2 direction)
    g.direction = Mat3d::Identity();
    g.direction.topLeftCorner<2, 2>() =
        Eigen::Rotation2Dd(0.35).toRotationMatrix();
    if (left_handed) g.direction.col(1) = -g.direction.col(1);
  }
  return g;
}

/// Blob + step + noise, in index-space coordinates scaled by spacing (mm along axes).
inline Image<float> make_test_image(const ImageGeometry& g, unsigned seed = 1, double noise = 2.0) {
  Image<float> img(g);
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Vec3d c(0.5 * g.size[0] * g.spacing[0], 0.45 * g.size[1] * g.spacing[1],
                0.55 * g.size[2] * g.spacing[2]);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3d p(i * g.spacing[0], j * g.spacing[1], k * g.spacing[2]);
        const double r = (p - c).norm();
        double v = 100.0 * std::exp(-r * r / 60.0) + (p.x() > c.x() + 3 ? 40.0 : 0.0) +
                   0.5 * p.y();
        v += noise * n01(rng);
        img(i, j, k) = static_cast<float>(v);
      }
  return img;
}

inline Image<std::uint8_t> random_mask(const ImageGeometry& g, double p, unsigned seed) {
  Image<std::uint8_t> m(g, 0);
  std::mt19937 rng(seed);
  std::bernoulli_distribution b(p);
  for (auto& v : m.buffer()) v = b(rng) ? 1 : 0;
  return m;
}

template <class A, class B> double max_abs_diff(const A& a, const B& b, std::int64_t n) {
  double m = 0;
  for (std::int64_t i = 0; i < n; ++i) m = std::max(m, std::abs(double(a[i]) - double(b[i])));
  return m;
}

} // namespace anatomesh::test
