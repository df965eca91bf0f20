// Binary morphology with a ball in mm (through the exact EDT).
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
                         error_number(opt.radius_mm));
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

} // namespace anatomesh
