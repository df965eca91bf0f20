// Perona–Malik and curvature anisotropic diffusion with ITK's ND discretisation.
#include "anatomesh/image/filters.hpp"
#include "image/detail/filter_util.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace anatomesh {
namespace {

// Mean over voxels of Σ_a ((u[+a] − u[−a]) / (2 h_a))², replicate borders.
double mean_gradient_squared(const std::vector<float>& u, const ImageGeometry& g, int axes) {
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const double s[3] = {1.0 / g.spacing[0], 1.0 / g.spacing[1], 1.0 / g.spacing[2]};
  const double total = parallel_reduce(
      0, ny * nz, std::max<std::int64_t>(1, 16384 / nx), 0.0,
      [&](std::int64_t r0, std::int64_t r1) {
        double acc = 0;
        for (std::int64_t r = r0; r < r1; ++r) {
          const std::int64_t j = r % ny, k = r / ny, o = r * nx;
          const float* c = u.data() + o;
          const float* ym = u.data() + (j > 0 ? o - nx : o);
          const float* yp = u.data() + (j + 1 < ny ? o + nx : o);
          const float* zm = u.data() + (k > 0 ? o - nx * ny : o);
          const float* zp = u.data() + (k + 1 < nz ? o + nx * ny : o);
          for (std::int64_t i = 0; i < nx; ++i) {
            const double dx = 0.5 * (double(c[std::min(i + 1, nx - 1)]) - c[std::max<std::int64_t>(i - 1, 0)]) * s[0];
            const double dy = 0.5 * (double(yp[i]) - ym[i]) * s[1];
            acc += dx * dx + dy * dy;
            if (axes == 3) {
              const double dz = 0.5 * (double(zp[i]) - zm[i]) * s[2];
              acc += dz * dz;
            }
          }
        }
        return acc;
      },
      [](double a, double b) { return a + b; });
  return total / static_cast<double>(nx * ny * nz);
}

} // namespace

double diffusion_stable_time_step(const ImageGeometry& g) {
  const int d = detail::spatial_axes(g);
  double hmin = g.spacing[0];
  for (int a = 1; a < d; ++a) hmin = std::min(hmin, g.spacing[a]);
  return hmin / std::pow(2.0, d + 1);
}

Image<float> anisotropic_diffusion(ImageView<const float> in, const DiffusionOptions& opt,
                                   Progress& progress) {
  const ImageGeometry& g = in.geometry;
  detail::check_filter_input(g, in.count(), "anisotropic diffusion");
  if (opt.iterations < 1 || opt.iterations > 10000)
    throw ParameterError("iterations must be in [1, 10000], got " + std::to_string(opt.iterations));
  detail::check_finite_positive(opt.conductance, "conductance", 1e6);
  const double bound = diffusion_stable_time_step(g);
  if (!std::isfinite(opt.time_step) || opt.time_step < 0 || opt.time_step > bound * (1 + 1e-9))
    throw ParameterError("time_step must be in [0, " + error_number(bound) +
                         "] (h_min / 2^(d+1); 0 = that bound), got " + error_number(opt.time_step));
  const double dt = opt.time_step > 0 ? opt.time_step : bound;
  for (std::int64_t i = 0; i < in.count(); ++i)
    if (!std::isfinite(in[i]))
      throw InputError("anisotropic diffusion: the image has non-finite values");
  const int axes = detail::spatial_axes(g);
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const double sc[3] = {1.0 / g.spacing[0], 1.0 / g.spacing[1], 1.0 / g.spacing[2]};
  const bool curvature = opt.kind == DiffusionKind::curvature;
  std::vector<float> u(in.data, in.data + in.count()), un(u.size());
  for (int it = 0; it < opt.iterations; ++it) {
    const double avg = mean_gradient_squared(u, g, axes);
    const double K = -2.0 * avg * opt.conductance * opt.conductance;
    parallel_for(0, ny * nz, std::max<std::int64_t>(1, 4096 / nx), [&](std::int64_t r0,
                                                                       std::int64_t r1) {
      for (std::int64_t r = r0; r < r1; ++r) {
        const std::int64_t j = r % ny, k = r / ny;
        // rows[dj+1][dk+1]: the row at (j+dj, k+dk), clamped.
        const float* rows[3][3];
        for (int dj = -1; dj <= 1; ++dj)
          for (int dk = -1; dk <= 1; ++dk) {
            const std::int64_t jj = std::clamp<std::int64_t>(j + dj, 0, ny - 1);
            const std::int64_t kk = std::clamp<std::int64_t>(k + dk, 0, nz - 1);
            rows[dj + 1][dk + 1] = u.data() + (kk * ny + jj) * nx;
          }
        for (std::int64_t i = 0; i < nx; ++i) {
          const std::int64_t xi[3] = {std::max<std::int64_t>(i - 1, 0), i,
                                      std::min<std::int64_t>(i + 1, nx - 1)};
          // v(d) with d = offsets along x, y, z in {−1, 0, 1}.
          auto v = [&](int dx, int dy, int dz) -> double {
            return rows[dy + 1][dz + 1][xi[dx + 1]];
          };
          auto at = [&](int a, int s, int b, int t) -> double { // s along axis a, t along b
            int d[3] = {0, 0, 0};
            d[a] += s;
            d[b] += t;
            return v(d[0], d[1], d[2]);
          };
          const double v0 = v(0, 0, 0);
          double dxc[3];
          for (int a = 0; a < axes; ++a) dxc[a] = 0.5 * (at(a, 1, a, 0) - at(a, -1, a, 0)) * sc[a];
          double fwd[3], bwd[3];
          double delta = 0;
          for (int a = 0; a < axes; ++a) {
            fwd[a] = (at(a, 1, a, 0) - v0) * sc[a];
            bwd[a] = (v0 - at(a, -1, a, 0)) * sc[a];
            double acc = 0, accd = 0;
            for (int b = 0; b < axes; ++b) {
              if (b == a) continue;
              const double aug = 0.5 * (at(a, 1, b, 1) - at(a, 1, b, -1)) * sc[b];
              const double dim = 0.5 * (at(a, -1, b, 1) - at(a, -1, b, -1)) * sc[b];
              acc += 0.25 * (dxc[b] + aug) * (dxc[b] + aug);
              accd += 0.25 * (dxc[b] + dim) * (dxc[b] + dim);
            }
            const double gf = fwd[a] * fwd[a] + acc, gb = bwd[a] * bwd[a] + accd;
            const double cx = K == 0 ? 0.0 : std::exp(gf / K);
            const double cxd = K == 0 ? 0.0 : std::exp(gb / K);
            if (curvature)
              delta += fwd[a] / std::sqrt(1e-10 + gf) * cx - bwd[a] / std::sqrt(1e-10 + gb) * cxd;
            else
              delta += fwd[a] * cx - bwd[a] * cxd;
          }
          if (curvature) {
            double pg = 0;
            for (int a = 0; a < axes; ++a) {
              if (delta > 0)
                pg += std::pow(std::min(bwd[a], 0.0), 2) + std::pow(std::max(fwd[a], 0.0), 2);
              else
                pg += std::pow(std::max(bwd[a], 0.0), 2) + std::pow(std::min(fwd[a], 0.0), 2);
            }
            delta = std::sqrt(pg) * delta;
          }
          un[static_cast<std::size_t>(r * nx + i)] = static_cast<float>(v0 + dt * delta);
        }
      }
    });
    u.swap(un);
    progress.report(static_cast<double>(it + 1) / opt.iterations, "anisotropic diffusion");
  }
  Image<float> out(g);
  std::copy(u.begin(), u.end(), out.data());
  return out;
}

} // namespace anatomesh
