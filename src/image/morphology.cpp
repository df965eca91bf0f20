// Binary morphology with a ball in mm (through the exact EDT) and hole filling.
#include "anatomesh/image/morphology.hpp"
#include "anatomesh/image/distance.hpp"
#include "image/detail/filter_util.hpp"

#include <cmath>
#include <vector>

namespace anatomesh {
namespace {

// {p : d(p, sites) ≤ r} when keep_near, else {p : d(p, sites) > r}.
Image<std::uint8_t> threshold_distance(const ImageGeometry& g, const std::vector<std::uint8_t>& s,
                                       double r, bool keep_near) {
  Image<std::uint8_t> out(g, 0);
  bool any = false;
  for (auto v : s) any = any || v;
  if (!any) {
    if (!keep_near) std::fill(out.buffer().begin(), out.buffer().end(), std::uint8_t{1});
    return out;
  }
  const std::vector<double> d2 = squared_distance_to_sites(g, s);
  const double r2 = r * r * (1.0 + 1e-9) + 1e-12;
  for (std::size_t i = 0; i < d2.size(); ++i)
    out.buffer()[i] = static_cast<std::uint8_t>(keep_near ? d2[i] <= r2 : d2[i] > r2);
  return out;
}

Image<std::uint8_t> dilate_impl(const ImageGeometry& g, const std::uint8_t* m, double r) {
  std::vector<std::uint8_t> s(static_cast<std::size_t>(g.frame_voxels()));
  for (std::size_t i = 0; i < s.size(); ++i) s[i] = m[i] != 0;
  return threshold_distance(g, s, r, true);
}

Image<std::uint8_t> erode_impl(const ImageGeometry& g, const std::uint8_t* m, double r) {
  std::vector<std::uint8_t> s(static_cast<std::size_t>(g.frame_voxels()));
  for (std::size_t i = 0; i < s.size(); ++i) s[i] = m[i] == 0;
  return threshold_distance(g, s, r, false);
}

} // namespace

Image<std::uint8_t> morphology(ImageView<const std::uint8_t> mask, MorphOp op,
                               const MorphologyOptions& opt) {
  const ImageGeometry& g = mask.geometry;
  detail::check_filter_input(g, mask.count(), "morphology");
  if (!std::isfinite(opt.radius_mm) || opt.radius_mm < 0 || opt.radius_mm > 1e5)
    throw ParameterError("radius (mm) must be a finite number in [0, 1e5], got " +
                         std::to_string(opt.radius_mm));
  const double r = opt.radius_mm;
  switch (op) {
  case MorphOp::dilate: return dilate_impl(g, mask.data, r);
  case MorphOp::erode: return erode_impl(g, mask.data, r);
  case MorphOp::open: {
    const Image<std::uint8_t> e = erode_impl(g, mask.data, r);
    return dilate_impl(g, e.data(), r);
  }
  case MorphOp::close: {
    const Image<std::uint8_t> d = dilate_impl(g, mask.data, r);
    return erode_impl(g, d.data(), r);
  }
  }
  throw ParameterError("morphology: unknown operation");
}

Image<std::uint8_t> fill_holes(ImageView<const std::uint8_t> mask) {
  const ImageGeometry& g = mask.geometry;
  detail::check_filter_input(g, mask.count(), "fill holes");
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  Image<std::uint8_t> out(g, 1);
  std::vector<std::int64_t> stack;
  auto push = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    const std::int64_t o = g.offset(i, j, k);
    if (mask[o] == 0 && out[o] == 1) {
      out[o] = 0;
      stack.push_back(o);
    }
  };
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const bool border = i == 0 || j == 0 || i == nx - 1 || j == ny - 1 ||
                            (nz > 1 && (k == 0 || k == nz - 1));
        if (border) push(i, j, k);
      }
  while (!stack.empty()) {
    const std::int64_t o = stack.back();
    stack.pop_back();
    const std::int64_t i = o % nx, j = (o / nx) % ny, k = o / (nx * ny);
    if (i > 0) push(i - 1, j, k);
    if (i + 1 < nx) push(i + 1, j, k);
    if (j > 0) push(i, j - 1, k);
    if (j + 1 < ny) push(i, j + 1, k);
    if (k > 0) push(i, j, k - 1);
    if (k + 1 < nz) push(i, j, k + 1);
  }
  return out;
}

} // namespace anatomesh
