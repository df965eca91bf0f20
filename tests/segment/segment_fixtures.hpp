#pragma once
// Shared helpers of the segment tests (and bench/segment_bench.cpp): small images from literals,
// oblique geometry, Dice, a brain3 phantom with partial volume.
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/image/phantom.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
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

/// brain3 made harder, closer to MR: the noise-free tissue image is blurred by a Gaussian PSF of
/// `psf_mm` (partial volume: boundary voxels mix the two classes, smooth boundaries), then
/// multiplied by the phantom's ±`options.bias` gain and given Gaussian noise of
/// `options.noise_sigma` (std::mt19937_64 seeded with `options.seed`), clipped below at 1 (MR
/// magnitudes are positive). Labels stay the exact voxel-centre labels; `bias_field` is the
/// gain applied.
inline Phantom partial_volume_brain3(PhantomOptions options, double psf_mm) {
  const double noise = options.noise_sigma;
  options.noise_sigma = 0;
  Phantom ph = make_phantom(PhantomKind::brain3, options);
  if (ph.bias_field.empty()) ph.bias_field = Image<float>(ph.image.geometry(), 1.0f);
  Image<float> clean = ph.image;
  for (std::int64_t i = 0; i < clean.count(); ++i) clean[i] /= ph.bias_field[i];
  const Image<float> blurred = gaussian(clean.cview(), {.sigma_mm = psf_mm});
  std::mt19937_64 rng(options.seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (std::int64_t i = 0; i < clean.count(); ++i)
    ph.image[i] = static_cast<float>(
        std::max(1.0, double(blurred[i]) * ph.bias_field[i] + noise * n01(rng)));
  return ph;
}

/// The EM tests' brain3 (64³ on an anisotropic oblique grid): ±25 % bias, noise σ `noise`,
/// partial volume from a PSF of σ `psf_mm`.
inline Phantom em_test_brain3(double bias = 0.25, double noise = 6.0, double psf_mm = 0.9,
                              std::uint64_t seed = 4) {
  return partial_volume_brain3({.size = 64, .spacing = {1.5, 1.3, 1.8}, .origin = {-40, 10, 3},
                                .direction = oblique_direction(), .noise_sigma = noise,
                                .bias = bias, .seed = seed},
                               psf_mm);
}

} // namespace anatomesh::test
