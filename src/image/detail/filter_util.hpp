#pragma once
// Private helpers shared by the image filters: input checks and axis-line iteration.
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/image.hpp"

#include <cmath>
#include <cstdint>
#include <string>

namespace anatomesh::detail {

/// Number of spatial axes to filter: 2 when size[2] == 1 (or dimension 2), else 3.
inline int spatial_axes(const ImageGeometry& g) { return g.size[2] > 1 ? 3 : 2; }

/// Rejects empty, 4D and invalid-geometry images with InputError naming `what` and `who`.
inline void check_filter_input(const ImageGeometry& g, std::int64_t count, const char* who) {
  if (count <= 0) throw InputError(std::string(who) + ": the input image is empty");
  if (g.size[3] > 1 || g.dimension > 3)
    throw InputError(std::string(who) + ": a 2D or 3D image is needed, got a 4D image (" +
                     std::to_string(g.size[3]) + " frames); filter one frame at a time");
  std::string why;
  if (!g.valid(&why)) throw InputError(std::string(who) + ": invalid image geometry: " + why);
}

inline void check_finite_positive(double v, const char* name, double max = 1e6) {
  if (!std::isfinite(v) || v <= 0 || v > max)
    throw ParameterError(std::string(name) + " must be a finite number in (0, " +
                         error_number(max) + "], got " + error_number(v));
}

/// Geometry of the lines along `axis`: `count` lines of `length` samples with `stride`; line l
/// starts at offset line_start(l).
struct AxisLines {
  std::int64_t length = 1, stride = 1, count = 1, nx = 1, ny = 1, nz = 1;
  int axis = 0;
  AxisLines(const ImageGeometry& g, int a) : axis(a) {
    nx = g.size[0];
    ny = g.size[1];
    nz = g.size[2];
    length = g.size[static_cast<std::size_t>(a)];
    stride = a == 0 ? 1 : (a == 1 ? nx : nx * ny);
    count = nx * ny * nz / length;
  }
  /// Lines are numbered so that consecutive numbers are adjacent in memory for axes 1 and 2
  /// (lines along y: l = i + nx·k; along z: l = i + nx·j; along x: l = j + ny·k).
  std::int64_t line_start(std::int64_t l) const {
    if (axis == 0) return l * nx;
    if (axis == 1) {
      const std::int64_t i = l % nx, k = l / nx;
      return i + k * nx * ny;
    }
    return l; // axis 2: i + nx*j
  }
};

} // namespace anatomesh::detail

namespace anatomesh::detail {

/// Filters every line along `axis` of `buf` (in place, float) with Deriche's recursive Gaussian
/// of σ = sigma_mm (order 0) or its first derivative divided by the spacing (order 1: d/du in
/// mm). Lines of one sample are left unchanged (order 0) or zeroed (order 1).
void recursive_gaussian_axis(float* buf, const ImageGeometry& g, int axis, double sigma_mm,
                             int order);

/// Central differences along `axis` in 1/mm (one-sided halves at the borders, as ITK's
/// GradientImageFilter with zero-flux Neumann borders): out may not alias in.
void central_difference_axis(const float* in, float* out, const ImageGeometry& g, int axis);

} // namespace anatomesh::detail
