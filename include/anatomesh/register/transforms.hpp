#pragma once
/// \file
/// Closed-form least-squares fits of global transforms to point correspondences, for ICP and for
/// globally constrained deformation (Montagnat & Delingette).
///
/// Given pairs (p_i, c_i) and weights w_i ≥ 0, each fit returns the 4×4 world transform T that
/// minimises Σ w_i ||T(p_i) − c_i||²:
/// - rigid: rotation + translation (Umeyama 1991 / Horn 1987: SVD of the weighted cross-covariance
///   with a reflection guard, so det R = +1 always);
/// - similarity: rigid plus one isotropic scale (Umeyama);
/// - affine: linear least squares A = (Σ w c̃ p̃ᵀ)(Σ w p̃ p̃ᵀ)⁻¹ on centred coordinates,
///   t = c̄ − A p̄.
/// Degenerate inputs (fewer than 3 non-collinear points for rigid/similarity, coplanar points for
/// affine) throw InputError. Cost O(n).

#include "anatomesh/core/types.hpp"

#include <span>
#include <string_view>

namespace anatomesh {

enum class TransformClass { rigid, similarity, affine };
TransformClass parse_transform_class(std::string_view name);
std::string_view transform_class_name(TransformClass c);

/// Fits T of class `cls` mapping `from` onto `to` (same length ≥ 3; `weights` empty or same length).
Mat4d fit_transform(TransformClass cls, std::span<const Vec3d> from, std::span<const Vec3d> to,
                    std::span<const double> weights = {});

inline Vec3d apply_transform(const Mat4d& T, const Vec3d& p) {
  return T.topLeftCorner<3, 3>() * p + T.topRightCorner<3, 1>();
}

} // namespace anatomesh
