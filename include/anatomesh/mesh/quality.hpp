#pragma once
/// \file
/// Triangle quality: minimum angle and aspect ratio, per triangle and as statistics.
///
/// **Definitions.** The minimum angle is the smallest interior angle, in degrees (60 for an
/// equilateral triangle, 0 for a degenerate one). The aspect ratio is the Verdict / VTK
/// (vtkMeshQuality "AspectRatio") definition l_max · (l0 + l1 + l2) / (4√3 · area), i.e. the
/// longest edge over 2√3 times the inradius: 1 for an equilateral triangle, growing without
/// bound as the triangle degenerates (+infinity at zero area). Both are invariant to rigid
/// motions and uniform scaling. O(n), parallel, deterministic.

#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

/// Smallest interior angle of each triangle (degrees, [0, 60]).
std::vector<double> triangle_min_angles(const TriMesh& mesh);
/// Aspect ratio of each triangle ([1, +inf]).
std::vector<double> triangle_aspect_ratios(const TriMesh& mesh);

struct TriangleQuality {
  std::int64_t triangles = 0;
  std::int64_t degenerate = 0;          ///< zero-area triangles
  double min_angle_min = 0;             ///< degrees
  double min_angle_mean = 0;            ///< degrees
  double aspect_ratio_max = 0;          ///< +inf when a triangle is degenerate
  double aspect_ratio_mean = 0;         ///< over non-degenerate triangles
  std::int64_t below_20_degrees = 0;    ///< triangles whose minimum angle is below 20°
};

/// Statistics of both measures. \throw InputError for an invalid mesh (bad indices, NaN).
TriangleQuality triangle_quality(const TriMesh& mesh);

} // namespace anatomesh
