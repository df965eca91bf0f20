#pragma once
/// \file
/// Region growing from seeds: connected threshold and confidence connected.
///
/// Connected threshold: breadth-first flood fill from the seeds over the chosen neighbourhood,
/// accepting voxels with lower ≤ I ≤ upper (as ITK's ConnectedThresholdImageFilter). O(N).
///
/// Confidence connected (ITK's ConfidenceConnectedImageFilter): the mean and variance of the
/// box neighbourhood of radius `initial_radius` voxels around each seed are averaged over the
/// seeds; the region is the flood fill of [μ − kσ, μ + kσ] (widened to include the seeds); then,
/// `iterations` times, μ and σ² (unbiased) are recomputed from the voxels of the current region
/// and the flood fill is redone from scratch. Degenerate cases: a constant neighbourhood gives
/// σ = 0 and a region of exactly the seed intensity; a region that leaks into the whole image
/// stops nothing — lower the multiplier (k ≈ 2–2.5, iterations 1–5, radius 1–2 are typical).
///
/// Seeds are voxel indices (i, j, k); a seed outside the image is an InputError. Both work on 2D
/// (size[2] = 1) and 3D images.

#include "anatomesh/core/types.hpp"
#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

struct ConnectedThresholdOptions {
  double lower = 0, upper = 0;  ///< inclusive intensity band; lower ≤ upper
  int connectivity = 6;         ///< 6, 18 or 26 (4 / 8 in 2D)
};

/// Mask (1 = region) of the voxels connected to the seeds through voxels in [lower, upper].
/// Seeds outside the band start nothing. \throw InputError seed outside the image or no seeds.
Image<std::uint8_t> connected_threshold(ImageView<const float> image,
                                        const std::vector<Index3>& seeds,
                                        const ConnectedThresholdOptions& options);

struct ConfidenceConnectedOptions {
  double multiplier = 2.5;   ///< k, band half-width in standard deviations; > 0
  int iterations = 4;        ///< re-estimations of μ, σ from the region; 0..100
  int initial_radius = 1;    ///< box radius (voxels) of the seed statistics; 0..20
  int connectivity = 6;      ///< ITK uses face connectivity
};

struct ConfidenceConnectedResult {
  Image<std::uint8_t> mask;
  double mean = 0, variance = 0;  ///< statistics used for the last flood fill
  double lower = 0, upper = 0;    ///< the last band
};

ConfidenceConnectedResult confidence_connected(ImageView<const float> image,
                                               const std::vector<Index3>& seeds,
                                               const ConfidenceConnectedOptions& options = {});

} // namespace anatomesh
