#pragma once
// Normalised Gaussian low-pass on a block-coarsened grid (for smooth fields such as a bias).
#include "anatomesh/image/geometry.hpp"

#include <vector>

namespace anatomesh::detail {

/// Returns F[num]/F[den] on the full grid of `g` (first frame), F a Gaussian of `sigma_mm`
/// (per-axis spacing honoured), computed on blocks of ~σ/3 mm and interpolated trilinearly.
/// Where F[den] ≤ 1e-9·max F[den] the result is 0.
std::vector<float> normalized_lowpass(const ImageGeometry& g, const std::vector<double>& num,
                                      const std::vector<double>& den, double sigma_mm);

} // namespace anatomesh::detail
