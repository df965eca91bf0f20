// Gradients (recursive Gaussian derivatives or central differences) and the edge potential.
#include "anatomesh/image/filters.hpp"
#include "image/detail/filter_util.hpp"

#include <algorithm>
#include <cmath>

namespace anatomesh {

namespace detail {

void central_difference_axis(const float* in, float* out, const ImageGeometry& g, int axis) {
  const AxisLines lines(g, axis);
  const std::int64_t n = lines.length, st = lines.stride;
  const std::int64_t total = g.frame_voxels();
  if (n <= 1) {
    std::fill(out, out + total, 0.0f);
    return;
  }
  const double inv2h = 0.5 / g.spacing[axis];
  parallel_for(0, total, 1 << 15, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t o = b; o < e; ++o) {
      std::int64_t idx;
      if (axis == 0) idx = o % g.size[0];
      else if (axis == 1) idx = (o / g.size[0]) % g.size[1];
      else idx = o / (g.size[0] * g.size[1]);
      const float* p = in + o;
      const double hi = idx + 1 < n ? p[st] : p[0];
      const double lo = idx > 0 ? p[-st] : p[0];
      out[o] = static_cast<float>((hi - lo) * inv2h);
    }
  });
}

} // namespace detail

namespace {

void check_gradient_sigma(double sigma) {
  if (!std::isfinite(sigma) || sigma < 0 || sigma > 1e6)
    throw ParameterError("sigma (mm) must be a finite number in [0, 1e6] (0 = central "
                         "differences), got " +
                         error_number(sigma));
}

// Gradient components along the index axes (1/mm).
VectorImage axis_gradient(ImageView<const float> in, double sigma) {
  const ImageGeometry& g = in.geometry;
  const int axes = detail::spatial_axes(g);
  VectorImage v;
  for (int a = 0; a < 3; ++a) v.c[static_cast<std::size_t>(a)] = Image<float>(g, 0.0f);
  for (int a = 0; a < axes; ++a) {
    float* out = v.c[static_cast<std::size_t>(a)].data();
    if (sigma > 0) {
      std::copy(in.data, in.data + in.count(), out);
      for (int b = 0; b < axes; ++b)
        if (b != a) detail::recursive_gaussian_axis(out, g, b, sigma, 0);
      detail::recursive_gaussian_axis(out, g, a, sigma, 1);
    } else {
      detail::central_difference_axis(in.data, out, g, a);
    }
  }
  return v;
}

void rotate_to_world(VectorImage& v) {
  const Mat3d d = v.geometry().direction;
  if (d.isIdentity(0.0)) return;
  const std::int64_t n = v.c[0].count();
  parallel_for(0, n, 1 << 15, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const Vec3d a(v.c[0][i], v.c[1][i], v.c[2][i]);
      const Vec3d w = d * a;
      for (int c = 0; c < 3; ++c) v.c[static_cast<std::size_t>(c)][i] = static_cast<float>(w[c]);
    }
  });
}

} // namespace

VectorImage gradient(ImageView<const float> in, const GradientOptions& opt) {
  detail::check_filter_input(in.geometry, in.count(), "gradient");
  check_gradient_sigma(opt.sigma_mm);
  VectorImage v = axis_gradient(in, opt.sigma_mm);
  if (opt.frame == GradientFrame::world) rotate_to_world(v);
  return v;
}

Image<float> gradient_magnitude(ImageView<const float> in, const GradientOptions& opt) {
  detail::check_filter_input(in.geometry, in.count(), "gradient magnitude");
  check_gradient_sigma(opt.sigma_mm);
  return axis_gradient(in, opt.sigma_mm).magnitude();
}

Image<float> edge_potential(ImageView<const float> in, const EdgePotentialOptions& opt) {
  detail::check_filter_input(in.geometry, in.count(), "edge potential");
  detail::check_finite_positive(opt.sigma_mm, "sigma (mm)");
  Image<float> m = axis_gradient(in, opt.sigma_mm).magnitude();
  double scale = 1.0;
  if (opt.normalize) {
    const float mx = *std::max_element(m.buffer().begin(), m.buffer().end());
    if (mx > 0) scale = 1.0 / mx;
  }
  for (auto& x : m.buffer()) x = static_cast<float>(1.0 / (1.0 + scale * x));
  return m;
}

} // namespace anatomesh
