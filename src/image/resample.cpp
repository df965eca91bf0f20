// Resampling to a new spacing: (bi/tri)linear or nearest neighbour.
#include "anatomesh/image/resample.hpp"

#include "anatomesh/core/error.hpp"

#include "image/detail/filter_util.hpp"

#include <cmath>
#include <limits>
#include <type_traits>

namespace anatomesh {

ImageGeometry resampled_geometry(const ImageGeometry& in, const Vec3d& spacing) {
  const int axes = detail::spatial_axes(in);
  ImageGeometry g = in;
  double total = 1;
  for (int a = 0; a < axes; ++a) {
    const double s = spacing[a];
    if (!std::isfinite(s) || s <= 0 || s > 1e6)
      throw ParameterError("spacing must be finite and in (0, 1e6] mm on every axis, got " +
                           error_number(s) + " on axis " + std::to_string(a));
    const double n = std::max(1.0, std::round(static_cast<double>(in.size[static_cast<std::size_t>(a)]) *
                                              in.spacing[a] / s));
    total *= n;
    if (total > 2147483647.0)
      throw ParameterError("spacing: the resampled image would exceed 2^31 voxels");
    g.size[static_cast<std::size_t>(a)] = static_cast<std::int64_t>(n);
    g.spacing[a] = s;
  }
  return g;
}

template <class T> Image<T> resample(const Image<T>& in, const ResampleOptions& opt) {
  const ImageGeometry& gi = in.geometry();
  detail::check_filter_input(gi, in.count(), "resample");
  const ImageGeometry go = resampled_geometry(gi, opt.spacing);
  Image<T> out(go);
  const std::int64_t nx = go.size[0], ny = go.size[1], nz = go.size[2];
  const std::int64_t mx = gi.size[0], my = gi.size[1], mz = gi.size[2];
  // Output index → input continuous index is a per-axis scale (same origin and direction).
  const double f[3] = {go.spacing[0] / gi.spacing[0], go.spacing[1] / gi.spacing[1],
                       go.spacing[2] / gi.spacing[2]};
  const bool nearest = opt.interpolation == Interpolation::nearest;
  auto clampd = [](double x, std::int64_t m) {
    return std::min(std::max(x, 0.0), static_cast<double>(m - 1));
  };
  parallel_for(0, ny * nz, std::max<std::int64_t>(1, 8192 / nx), [&](std::int64_t r0,
                                                                     std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const std::int64_t j = r % ny, k = r / ny;
      const double y = clampd(static_cast<double>(j) * f[1], my);
      const double z = clampd(static_cast<double>(k) * f[2], mz);
      for (std::int64_t i = 0; i < nx; ++i) {
        const double x = clampd(static_cast<double>(i) * f[0], mx);
        if (nearest) {
          const auto xi = static_cast<std::int64_t>(std::floor(x + 0.5));
          const auto yi = static_cast<std::int64_t>(std::floor(y + 0.5));
          const auto zi = static_cast<std::int64_t>(std::floor(z + 0.5));
          out(i, j, k) = in(std::min(xi, mx - 1), std::min(yi, my - 1), std::min(zi, mz - 1));
          continue;
        }
        const auto x0 = std::min(static_cast<std::int64_t>(x), std::max<std::int64_t>(mx - 2, 0));
        const auto y0 = std::min(static_cast<std::int64_t>(y), std::max<std::int64_t>(my - 2, 0));
        const auto z0 = std::min(static_cast<std::int64_t>(z), std::max<std::int64_t>(mz - 2, 0));
        const std::int64_t x1 = std::min(x0 + 1, mx - 1), y1 = std::min(y0 + 1, my - 1),
                           z1 = std::min(z0 + 1, mz - 1);
        const double tx = x - static_cast<double>(x0), ty = y - static_cast<double>(y0),
                     tz = z - static_cast<double>(z0);
        auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
        const double c00 = lerp(in(x0, y0, z0), in(x1, y0, z0), tx);
        const double c10 = lerp(in(x0, y1, z0), in(x1, y1, z0), tx);
        const double c01 = lerp(in(x0, y0, z1), in(x1, y0, z1), tx);
        const double c11 = lerp(in(x0, y1, z1), in(x1, y1, z1), tx);
        const double v = lerp(lerp(c00, c10, ty), lerp(c01, c11, ty), tz);
        if constexpr (std::is_integral_v<T>) {
          const double lo = static_cast<double>(std::numeric_limits<T>::lowest());
          const double hi = static_cast<double>(std::numeric_limits<T>::max());
          out(i, j, k) = static_cast<T>(std::min(std::max(std::round(v), lo), hi));
        } else {
          out(i, j, k) = static_cast<T>(v);
        }
      }
    }
  });
  return out;
}

AnyImage resample(const AnyImage& in, const ResampleOptions& opt) {
  return std::visit([&](const auto& img) -> AnyImage { return resample(img, opt); }, in);
}

template Image<std::uint8_t> resample(const Image<std::uint8_t>&, const ResampleOptions&);
template Image<std::int16_t> resample(const Image<std::int16_t>&, const ResampleOptions&);
template Image<std::uint16_t> resample(const Image<std::uint16_t>&, const ResampleOptions&);
template Image<std::int32_t> resample(const Image<std::int32_t>&, const ResampleOptions&);
template Image<float> resample(const Image<float>&, const ResampleOptions&);
template Image<double> resample(const Image<double>&, const ResampleOptions&);

} // namespace anatomesh
