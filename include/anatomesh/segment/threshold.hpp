#pragma once
/// \file
/// Global intensity thresholds: a band [lower, upper], Otsu's threshold and multi-level Otsu.
///
/// Otsu (1979) picks the threshold maximising the between-class variance
/// σ_B² = Σ_k ω_k (μ_k − μ)² over a histogram of `bins` equal bins spanning [min, max] of the
/// (masked, finite) samples. Multi-Otsu with K classes searches the K − 1 thresholds exactly, by
/// dynamic programming over bins (O(K · bins²)), which gives the same optimum as ITK's exhaustive
/// OtsuMultipleThresholdsCalculator (O(bins^(K−1))). A threshold is reported as the upper edge of
/// the last bin of the lower class, as ITK does; a sample x belongs to class k when
/// t_{k−1} < x ≤ t_k. Degenerate cases: a constant image has no threshold (InputError); K larger
/// than the number of distinct values (ParameterError). Advice: 128–256 bins; K ≤ 5.

#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

/// Mask of lower ≤ I ≤ upper (1 inside, 0 outside; NaN → 0). Throws ParameterError (naming
/// --lower/--upper) when lower > upper or either is NaN.
Image<std::uint8_t> binary_threshold(ImageView<const float> image, double lower, double upper);

struct OtsuOptions {
  int bins = 128;                              ///< histogram bins, 2..65536
  const Image<std::uint8_t>* mask = nullptr;   ///< optional: only voxels with mask ≠ 0 count
};

/// Otsu's threshold (intensity units). Foreground is I > t.
double otsu_threshold(ImageView<const float> image, const OtsuOptions& options = {});

/// The K − 1 thresholds (ascending) of multi-level Otsu with `classes` = K ≥ 2.
/// \throw ParameterError (--multi-otsu) for K < 2, K > 16 or K > distinct values;
///        InputError for an empty mask or a constant image.
std::vector<double> multi_otsu_thresholds(ImageView<const float> image, int classes,
                                          const OtsuOptions& options = {});

/// Labels 0..K−1 (or 1..K inside a mask, 0 outside when `mask_zero` is true): class of each voxel
/// for ascending thresholds t (x ≤ t_0 → 0, t_0 < x ≤ t_1 → 1, ...).
Image<std::uint8_t> apply_thresholds(ImageView<const float> image, const std::vector<double>& t,
                                     const Image<std::uint8_t>* mask = nullptr);

} // namespace anatomesh
