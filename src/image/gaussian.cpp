// Recursive Gaussian (Deriche) along axes, and Gaussian smoothing.
#include "anatomesh/image/filters.hpp"
#include "image/detail/filter_util.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace anatomesh {
namespace {

struct Deriche {
  double n0 = 0, n1 = 0, n2 = 0, n3 = 0, d1 = 0, d2 = 0, d3 = 0, d4 = 0;
  double m1 = 0, m2 = 0, m3 = 0, m4 = 0;
  double bn1 = 0, bn2 = 0, bn3 = 0, bn4 = 0, bm1 = 0, bm2 = 0, bm3 = 0, bm4 = 0;
};

// Coefficients of the fourth-order recursive approximation (Deriche 1993) of the Gaussian of
// standard deviation `s` samples (order 0) or of its first derivative (order 1), normalised as in
// ITK's RecursiveGaussianImageFilter (unit DC gain / unit ramp slope).
Deriche deriche_coefficients(double s, int order) {
  const double a1[2] = {1.3530, -0.6724}, b1[2] = {1.8151, -3.4327};
  const double a2[2] = {-0.3531, 0.6724}, b2[2] = {0.0902, 0.6100};
  const double w1 = 0.6681, l1 = -1.3932, w2 = 2.0787, l2 = -1.3732;
  const double sin1 = std::sin(w1 / s), sin2 = std::sin(w2 / s);
  const double cos1 = std::cos(w1 / s), cos2 = std::cos(w2 / s);
  const double e1 = std::exp(l1 / s), e2 = std::exp(l2 / s);
  Deriche c;
  c.d4 = e1 * e1 * e2 * e2;
  c.d3 = -2 * cos1 * e1 * e2 * e2 - 2 * cos2 * e2 * e1 * e1;
  c.d2 = 4 * cos2 * cos1 * e1 * e2 + e1 * e1 + e2 * e2;
  c.d1 = -2 * (e2 * cos2 + e1 * cos1);
  const double sd = 1.0 + c.d1 + c.d2 + c.d3 + c.d4;
  const double dd = c.d1 + 2 * c.d2 + 3 * c.d3 + 4 * c.d4;
  const int o = order;
  const double A1 = a1[o], B1 = b1[o], A2 = a2[o], B2 = b2[o];
  c.n0 = A1 + A2;
  c.n1 = e2 * (B2 * sin2 - (A2 + 2 * A1) * cos2) + e1 * (B1 * sin1 - (A1 + 2 * A2) * cos1);
  c.n2 = 2 * e1 * e2 * ((A1 + A2) * cos2 * cos1 - B1 * cos2 * sin1 - B2 * cos1 * sin2) +
         A2 * e1 * e1 + A1 * e2 * e2;
  c.n3 = e2 * e1 * e1 * (B2 * sin2 - A2 * cos2) + e1 * e2 * e2 * (B1 * sin1 - A1 * cos1);
  const double sn = c.n0 + c.n1 + c.n2 + c.n3;
  const double dn = c.n1 + 2 * c.n2 + 3 * c.n3;
  const double alpha = order == 0 ? 2 * sn / sd - c.n0 : 2 * (sn * dd - dn * sd) / (sd * sd);
  c.n0 /= alpha;
  c.n1 /= alpha;
  c.n2 /= alpha;
  c.n3 /= alpha;
  const double sign = order == 0 ? 1.0 : -1.0;
  c.m1 = sign * (c.n1 - c.d1 * c.n0);
  c.m2 = sign * (c.n2 - c.d2 * c.n0);
  c.m3 = sign * (c.n3 - c.d3 * c.n0);
  c.m4 = -sign * c.d4 * c.n0;
  const double snn = c.n0 + c.n1 + c.n2 + c.n3;
  const double sm = c.m1 + c.m2 + c.m3 + c.m4;
  c.bn1 = c.d1 * snn / sd;
  c.bn2 = c.d2 * snn / sd;
  c.bn3 = c.d3 * snn / sd;
  c.bn4 = c.d4 * snn / sd;
  c.bm1 = c.d1 * sm / sd;
  c.bm2 = c.d2 * sm / sd;
  c.bm3 = c.d3 * sm / sd;
  c.bm4 = c.d4 * sm / sd;
  return c;
}

constexpr int kLanes = 16;

// Filters kLanes interleaved lines x[i*kLanes + l] of length n ≥ 4 into y (same layout). The
// recursions start in the steady state of a signal equal to its border sample beyond each end.
void deriche_block(const Deriche& c, const double* x, double* y, double* s, std::int64_t n) {
  constexpr int L = kLanes;
  for (int l = 0; l < L; ++l) {
    const double x0 = x[l];
    const double* X = x + l;
    double* S = s + l;
    S[0] = x0 * (c.n0 + c.n1 + c.n2 + c.n3) - x0 * (c.bn1 + c.bn2 + c.bn3 + c.bn4);
    S[L] = X[L] * c.n0 + x0 * (c.n1 + c.n2 + c.n3) - (S[0] * c.d1 + x0 * (c.bn2 + c.bn3 + c.bn4));
    S[2 * L] = X[2 * L] * c.n0 + X[L] * c.n1 + x0 * (c.n2 + c.n3) -
               (S[L] * c.d1 + S[0] * c.d2 + x0 * (c.bn3 + c.bn4));
    S[3 * L] = X[3 * L] * c.n0 + X[2 * L] * c.n1 + X[L] * c.n2 + x0 * c.n3 -
               (S[2 * L] * c.d1 + S[L] * c.d2 + S[0] * c.d3 + x0 * c.bn4);
  }
  for (std::int64_t i = 4; i < n; ++i) {
    const double* X = x + i * L;
    double* S = s + i * L;
    for (int l = 0; l < L; ++l)
      S[l] = X[l] * c.n0 + X[l - L] * c.n1 + X[l - 2 * L] * c.n2 + X[l - 3 * L] * c.n3 -
             (S[l - L] * c.d1 + S[l - 2 * L] * c.d2 + S[l - 3 * L] * c.d3 + S[l - 4 * L] * c.d4);
  }
  // Anti-causal pass into y, then y += s.
  for (int l = 0; l < L; ++l) {
    const double xe = x[(n - 1) * L + l];
    const double* X = x + l;
    double* A = y + l;
    const std::int64_t e = n - 1;
    A[e * L] = xe * (c.m1 + c.m2 + c.m3 + c.m4) - xe * (c.bm1 + c.bm2 + c.bm3 + c.bm4);
    A[(e - 1) * L] = X[e * L] * c.m1 + xe * (c.m2 + c.m3 + c.m4) -
                     (A[e * L] * c.d1 + xe * (c.bm2 + c.bm3 + c.bm4));
    A[(e - 2) * L] = X[(e - 1) * L] * c.m1 + X[e * L] * c.m2 + xe * (c.m3 + c.m4) -
                     (A[(e - 1) * L] * c.d1 + A[e * L] * c.d2 + xe * (c.bm3 + c.bm4));
    A[(e - 3) * L] = X[(e - 2) * L] * c.m1 + X[(e - 1) * L] * c.m2 + X[e * L] * c.m3 + xe * c.m4 -
                     (A[(e - 2) * L] * c.d1 + A[(e - 1) * L] * c.d2 + A[e * L] * c.d3 + xe * c.bm4);
  }
  for (std::int64_t i = n - 4; i > 0; --i) {
    const double* X = x + i * L;
    double* A = y + (i - 1) * L;
    for (int l = 0; l < L; ++l)
      A[l] = X[l] * c.m1 + X[l + L] * c.m2 + X[l + 2 * L] * c.m3 + X[l + 3 * L] * c.m4 -
             (A[l + L] * c.d1 + A[l + 2 * L] * c.d2 + A[l + 3 * L] * c.d3 + A[l + 4 * L] * c.d4);
  }
  for (std::int64_t i = 0; i < n * L; ++i) y[i] += s[i];
}

} // namespace

namespace detail {

void recursive_gaussian_axis(float* buf, const ImageGeometry& g, int axis, double sigma_mm,
                             int order) {
  const AxisLines lines(g, axis);
  const std::int64_t n = lines.length;
  if (n <= 1) {
    if (order == 1) std::fill(buf, buf + g.frame_voxels(), 0.0f);
    return;
  }
  const double h = g.spacing[axis];
  const Deriche c = deriche_coefficients(sigma_mm / h, order);
  const double scale = order == 1 ? 1.0 / h : 1.0;
  const std::int64_t np = std::max<std::int64_t>(n, 4); // short lines padded with the border
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  // Groups of kLanes lines: lanes run along the fastest axis other than `axis`.
  const std::int64_t lane_extent = axis == 0 ? ny : nx;
  const std::int64_t lane_stride = axis == 0 ? nx : 1;
  const std::int64_t blocks_per_row = (lane_extent + kLanes - 1) / kLanes;
  const std::int64_t rows = axis == 2 ? ny : nz; // the remaining axis
  const std::int64_t row_stride = axis == 2 ? nx : nx * ny;
  const std::int64_t groups = rows * blocks_per_row;
  const std::int64_t grain = std::max<std::int64_t>(1, 4096 / std::max<std::int64_t>(1, n));
  parallel_for(0, groups, grain, [&](std::int64_t g0, std::int64_t g1) {
    std::vector<double> x(static_cast<std::size_t>(np * kLanes)), y(x.size()), s(x.size());
    for (std::int64_t gi = g0; gi < g1; ++gi) {
      const std::int64_t row = gi / blocks_per_row, b = gi % blocks_per_row;
      const std::int64_t l0 = b * kLanes;
      const int lanes = static_cast<int>(std::min<std::int64_t>(kLanes, lane_extent - l0));
      const std::int64_t base = row * row_stride + l0 * lane_stride;
      for (std::int64_t i = 0; i < np; ++i) {
        const float* p = buf + base + std::min(i, n - 1) * lines.stride;
        double* xi = x.data() + i * kLanes;
        for (int l = 0; l < lanes; ++l) xi[l] = p[l * lane_stride];
        for (int l = lanes; l < kLanes; ++l) xi[l] = xi[0];
      }
      deriche_block(c, x.data(), y.data(), s.data(), np);
      for (std::int64_t i = 0; i < n; ++i) {
        float* p = buf + base + i * lines.stride;
        const double* yi = y.data() + i * kLanes;
        for (int l = 0; l < lanes; ++l) p[l * lane_stride] = static_cast<float>(yi[l] * scale);
      }
    }
  });
  (void)nz;
}

} // namespace detail

Image<float> gaussian(ImageView<const float> in, const GaussianOptions& opt) {
  detail::check_filter_input(in.geometry, in.count(), "gaussian");
  detail::check_finite_positive(opt.sigma_mm, "sigma (mm)");
  Image<float> out(in.geometry);
  std::copy(in.data, in.data + in.count(), out.data());
  const int axes = detail::spatial_axes(in.geometry);
  for (int a = 0; a < axes; ++a)
    detail::recursive_gaussian_axis(out.data(), in.geometry, a, opt.sigma_mm, 0);
  return out;
}

Image<float> VectorImage::magnitude() const {
  Image<float> out(geometry());
  const std::int64_t n = out.count();
  parallel_for(0, n, 1 << 16, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const double x = c[0][i], y = c[1][i], z = c[2][i];
      out[i] = static_cast<float>(std::sqrt(x * x + y * y + z * z));
    }
  });
  return out;
}

} // namespace anatomesh
