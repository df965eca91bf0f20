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

CoarseLowpass coarse_lowpass(const ImageGeometry& g, const std::vector<std::int64_t>& index,
                             const std::vector<double>& num, const std::vector<double>& den,
                             double sigma_mm) {
  CoarseLowpass f;
  auto& b = f.block;
  auto& c = f.cells;
  for (std::size_t a = 0; a < 3; ++a) {
    const double sp = g.spacing[static_cast<int>(a)];
    b[a] = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::floor(sigma_mm / (3 * sp))));
    b[a] = std::min(b[a], g.size[a]);
    c[a] = (g.size[a] + b[a] - 1) / b[a];
  }
  const std::int64_t nx = g.size[0], ny = g.size[1];
  f.num.assign(static_cast<std::size_t>(c[0] * c[1] * c[2]), 0.0);
  f.den = f.num;
  // Block sums, one coarse z-layer per task: the samples of a layer are a contiguous range of
  // the sorted offsets, and each task writes only its own layer.
  std::vector<std::size_t> first(static_cast<std::size_t>(c[2]) + 1, index.size());
  for (std::int64_t kb = 0; kb <= c[2]; ++kb)
    first[static_cast<std::size_t>(kb)] = static_cast<std::size_t>(
        std::lower_bound(index.begin(), index.end(), kb * b[2] * nx * ny) - index.begin());
  parallel_for(0, c[2], 1, [&](std::int64_t k0, std::int64_t k1) {
    for (std::int64_t kb = k0; kb < k1; ++kb)
      for (std::size_t n = first[static_cast<std::size_t>(kb)];
           n < first[static_cast<std::size_t>(kb) + 1]; ++n) {
        const std::int64_t o = index[n];
        const std::int64_t i = o % nx, j = (o / nx) % ny;
        const auto q = static_cast<std::size_t>((kb * c[1] + j / b[1]) * c[0] + i / b[0]);
        f.num[q] += num[n];
        f.den[q] += den[n];
      }
  });
  for (int a = 0; a < 3; ++a) {
    const double sv = sigma_mm / (g.spacing[a] * double(b[static_cast<std::size_t>(a)]));
    blur_axis(f.num, c, a, sv);
    blur_axis(f.den, c, a, sv);
  }
  f.den_max = f.den.empty() ? 0 : *std::max_element(f.den.begin(), f.den.end());
  return f;
}

namespace {

/// Trilinear sample of F[num]/F[den] at voxel (i, j, k).
struct Sampler {
  const CoarseLowpass& f;
  void coord(std::int64_t i, std::size_t a, std::int64_t& i0, double& t) const {
    const double bb = double(f.block[a]);
    double x = (double(i) - (bb - 1) / 2) / bb;
    x = std::clamp(x, 0.0, double(f.cells[a] - 1));
    i0 = std::min<std::int64_t>(static_cast<std::int64_t>(std::floor(x)), f.cells[a] - 1);
    t = x - double(i0);
    if (i0 == f.cells[a] - 1) t = 0;
  }
  /// Returns false (and 0) where F[den] is negligible.
  bool operator()(std::int64_t i, std::int64_t j, std::int64_t k, double& v) const {
    std::int64_t i0, j0, k0;
    double fi, fj, fk;
    coord(i, 0, i0, fi);
    coord(j, 1, j0, fj);
    coord(k, 2, k0, fk);
    const auto& c = f.cells;
    double sn = 0, sd = 0;
    for (int dk = 0; dk < 2; ++dk)
      for (int dj = 0; dj < 2; ++dj)
        for (int di = 0; di < 2; ++di) {
          const double w = (dk ? fk : 1 - fk) * (dj ? fj : 1 - fj) * (di ? fi : 1 - fi);
          if (w == 0) continue;
          const auto q = static_cast<std::size_t>(((k0 + dk) * c[1] + j0 + dj) * c[0] + i0 + di);
          sn += w * f.num[q];
          sd += w * f.den[q];
        }
    const bool ok = sd > 1e-9 * f.den_max;
    v = ok ? sn / sd : 0.0;
    return ok;
  }
};

} // namespace

void sample_lowpass(const CoarseLowpass& f, const ImageGeometry& g,
                    const std::vector<std::int64_t>& index, std::vector<double>& out) {
  const std::int64_t nx = g.size[0], ny = g.size[1];
  out.resize(index.size());
  const Sampler s{f};
  parallel_for(0, static_cast<std::int64_t>(index.size()), 1 << 14,
               [&](std::int64_t a, std::int64_t e) {
                 for (std::int64_t n = a; n < e; ++n) {
                   const std::int64_t o = index[static_cast<std::size_t>(n)];
                   (void)s(o % nx, (o / nx) % ny, o / (nx * ny), out[static_cast<std::size_t>(n)]);
                 }
               });
}

std::vector<float> sample_lowpass_full(const CoarseLowpass& f, const ImageGeometry& g,
                                       double offset) {
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  std::vector<float> out(static_cast<std::size_t>(nx * ny * nz), 0.0f);
  if (f.empty()) return out;
  const Sampler s{f};
  parallel_for(0, nz * ny, 16, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r)
      for (std::int64_t i = 0; i < nx; ++i) {
        double v;
        if (s(i, r % ny, r / ny, v))
          out[static_cast<std::size_t>(r * nx + i)] = static_cast<float>(v - offset);
      }
  });
  return out;
}

} // namespace anatomesh::detail
