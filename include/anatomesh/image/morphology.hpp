#pragma once
/// \file
/// Binary morphology with a ball of radius r mm.
///
/// **Method.** The structuring element is the set of voxel offsets o with Σ_a (o_a h_a)² ≤ r²: a
/// ball in mm, hence an ellipsoid in voxels on anisotropic grids (direction cosines do not matter:
/// they rotate the ball onto itself). Dilation is computed exactly through the Euclidean distance
/// transform (distance.hpp): X ⊕ B = {p : d(p, X) ≤ r}, so the cost is O(N) whatever the radius,
/// instead of O(N r³) for a brute-force element. Erosion is the dual, X ⊖ B = ¬(¬X ⊕ B), where
/// voxels outside the image count as foreground (so an object touching the border is not eroded
/// from it — ITK's BinaryErodeImageFilter default). Opening = erode then dilate, closing = dilate
/// then erode.
///
/// Equivalence with ITK: ITK's BinaryBallStructuringElement of integer radius R_a voxels is the
/// ellipsoid Σ (o_a / (R_a + ½))² ≤ 1, which is our ball when r = (R_a + ½) h_a on every axis.
///
/// Hole filling, connected components and the largest component live in segment/components.hpp.
///
/// Masks are u8, nonzero = foreground; outputs are 0/1.

#include "anatomesh/image/image.hpp"

#include <cstdint>

namespace anatomesh {

enum class MorphOp { erode, dilate, open, close };

struct MorphologyOptions {
  /// Ball radius in mm, ≥ 0 and finite (0 leaves the mask unchanged).
  double radius_mm = 1.0;
};

/// Binary morphology. \throw ParameterError naming `radius`; InputError on a 4D or empty image.
Image<std::uint8_t> morphology(ImageView<const std::uint8_t> mask, MorphOp op,
                               const MorphologyOptions& opt = {});
inline Image<std::uint8_t> erode(ImageView<const std::uint8_t> m, double radius_mm) {
  return morphology(m, MorphOp::erode, {.radius_mm = radius_mm});
}
inline Image<std::uint8_t> dilate(ImageView<const std::uint8_t> m, double radius_mm) {
  return morphology(m, MorphOp::dilate, {.radius_mm = radius_mm});
}

} // namespace anatomesh
