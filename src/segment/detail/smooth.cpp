#include "segment/detail/smooth.hpp"

#include "anatomesh/core/parallel.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace anatomesh::detail {

namespace {

/// In-place separable Gaussian along `axis` of a 3D array of dims n (zero padding).
void blur_axis(std::vector<double>& a, const std::array<std::int64_t, 3>& n, int axis,
               double sigma_vox) {
  if (sigma_vox < 1e-3 || n[static_cast<std::size_t>(axis)] == 1) return;
  const int r = static_cast<int>(std::ceil(3 * sigma_vox));
  std::vector<double> k(static_cast<std::size_t>(2 * r + 1));
  for (int i = -r; i <= r; ++i)
    k[static_cast<std::size_t>(i + r)] = std::exp(-0.5 * i * i / (sigma_vox * sigma_vox));
  const std::int64_t len = n[static_cast<std::size_t>(axis)];
  const std::int64_t stride = axis == 0 ? 1 : axis == 1 ? n[0] : n[0] * n[1];
  const std::int64_t lines = n[0] * n[1] * n[2] / len;
  parallel_for(0, lines, 64, [&](std::int64_t l0, std::int64_t l1) {
    std::vector<double> line(static_cast<std::size_t>(len)), out(line);
    for (std::int64_t l = l0; l < l1; ++l) {
      // Start offset of line l: enumerate the other two axes.
      std::int64_t start;
      if (axis == 0) start = l * n[0];
      else if (axis == 1) start = (l / n[0]) * n[0] * n[1] + l % n[0];
      else start = l;
      for (std::int64_t i = 0; i < len; ++i)
        line[static_cast<std::size_t>(i)] = a[static_cast<std::size_t>(start + i * stride)];
      for (std::int64_t i = 0; i < len; ++i) {
        double s = 0;
        const std::int64_t lo = std::max<std::int64_t>(0, i - r), hi = std::min(len - 1, i + r);
        for (std::int64_t m = lo; m <= hi; ++m)
          s += k[static_cast<std::size_t>(m - i + r)] * line[static_cast<std::size_t>(m)];
        out[static_cast<std::size_t>(i)] = s;
      }
      for (std::int64_t i = 0; i < len; ++i)
        a[static_cast<std::size_t>(start + i * stride)] = out[static_cast<std::size_t>(i)];
    }
  });
}

} // namespace

std::vector<float> normalized_lowpass(const ImageGeometry& g, const std::vector<double>& num,
                                      const std::vector<double>& den, double sigma_mm) {
  std::array<std::int64_t, 3> b{}, c{};
  for (std::size_t a = 0; a < 3; ++a) {
    const double sp = g.spacing[static_cast<int>(a)];
    b[a] = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::floor(sigma_mm / (3 * sp))));
    b[a] = std::min(b[a], g.size[a]);
    c[a] = (g.size[a] + b[a] - 1) / b[a];
  }
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  std::vector<double> cn(static_cast<std::size_t>(c[0] * c[1] * c[2]), 0.0), cd(cn);
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::size_t o = static_cast<std::size_t>((k * ny + j) * nx + i);
        if (den[o] == 0 && num[o] == 0) continue;
        const std::size_t q =
            static_cast<std::size_t>(((k / b[2]) * c[1] + j / b[1]) * c[0] + i / b[0]);
        cn[q] += num[o];
        cd[q] += den[o];
      }
  for (int a = 0; a < 3; ++a) {
    const double sv = sigma_mm / (g.spacing[a] * double(b[static_cast<std::size_t>(a)]));
    blur_axis(cn, c, a, sv);
    blur_axis(cd, c, a, sv);
  }
  const double dmax = *std::max_element(cd.begin(), cd.end());
  std::vector<float> out(static_cast<std::size_t>(nx * ny * nz), 0.0f);
  auto coord = [&](std::int64_t i, std::size_t a, std::int64_t& i0, double& f) {
    double x = (double(i) - (double(b[a]) - 1) / 2) / double(b[a]);
    x = std::clamp(x, 0.0, double(c[a] - 1));
    i0 = std::min<std::int64_t>(static_cast<std::int64_t>(std::floor(x)), c[a] - 1);
    f = x - double(i0);
    if (i0 == c[a] - 1) f = 0;
  };
  parallel_for(0, nz * ny, 16, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const std::int64_t k = r / ny, j = r % ny;
      std::int64_t k0, j0;
      double fk, fj;
      coord(k, 2, k0, fk);
      coord(j, 1, j0, fj);
      for (std::int64_t i = 0; i < nx; ++i) {
        std::int64_t i0;
        double fi;
        coord(i, 0, i0, fi);
        double sn = 0, sd = 0;
        for (int dk = 0; dk < 2; ++dk)
          for (int dj = 0; dj < 2; ++dj)
            for (int di = 0; di < 2; ++di) {
              const double w = (dk ? fk : 1 - fk) * (dj ? fj : 1 - fj) * (di ? fi : 1 - fi);
              if (w == 0) continue;
              const std::size_t q = static_cast<std::size_t>(
                  ((k0 + dk) * c[1] + j0 + dj) * c[0] + i0 + di);
              sn += w * cn[q];
              sd += w * cd[q];
            }
        out[static_cast<std::size_t>((k * ny + j) * nx + i)] =
            sd > 1e-9 * dmax ? static_cast<float>(sn / sd) : 0.0f;
      }
    }
  });
  return out;
}

} // namespace anatomesh::detail
