#pragma once
/// \file
/// Exact Euclidean distance transform (EDT) of a binary mask, in mm, with the feature transform.
///
/// **Method.** Felzenszwalb & Huttenlocher (2012, "Distance transforms of sampled functions",
/// Theory of Computing 8) separable squared EDT: one pass per axis computes the lower envelope of
/// the parabolas (w·(p − q))² + f(q) with w the spacing of that axis (mm), so anisotropic grids
/// are exact. The same passes carry the index of the site that realises each minimum, which gives
/// the feature transform (nearest site voxel) at no extra asymptotic cost. Cost: O(N) time per
/// axis, O(N) memory; lines are processed in parallel (deterministic: each line is independent).
///
/// **Sites.** Unsigned: the foreground voxels (distance 0 inside). Signed (as ITK's
/// SignedMaurerDistanceMapImageFilter with UseImageSpacing on, SquaredDistance off,
/// InsideIsPositive off): the sites are the *contour* voxels — foreground voxels with a background
/// voxel among their 3^d − 1 neighbours inside the image — the distance to the nearest contour
/// voxel is positive outside, negative inside and 0 on the contour. For a background voxel the
/// nearest contour voxel is also the nearest foreground voxel, so the outside values equal the
/// unsigned transform.
///
/// **Degenerate cases.** An empty mask has no sites: InputError. A mask without background has no
/// contour: the signed transform throws InputError, the unsigned one returns zeros. Distances are
/// measured in the image's index axes scaled by the spacing; the direction matrix is a rotation and
/// does not change them.

#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

struct DistanceOptions {
  /// Signed transform (inside negative, contour 0) instead of unsigned (0 on the foreground).
  bool signed_distance = false;
  /// Also return the feature transform (offset of the nearest site for every voxel).
  bool feature_transform = false;
};

struct DistanceResult {
  /// Distance in mm.
  Image<float> distance;
  /// When requested: linear offset (geometry().offset(i, j, k)) of the nearest site voxel.
  std::vector<std::int64_t> feature;
};

/// EDT of `mask != 0`. \throw InputError for an empty mask (names `mask`), a 4D image, or a signed
/// transform of a mask without background.
DistanceResult distance_transform(ImageView<const std::uint8_t> mask,
                                  const DistanceOptions& opt = {});

/// Squared EDT in mm² of arbitrary sites given as `site[n] != 0`, with the feature transform when
/// `feature` is not null. Returns +inf everywhere when there is no site. Building block of the
/// morphology filters.
std::vector<double> squared_distance_to_sites(const ImageGeometry& g,
                                              const std::vector<std::uint8_t>& site,
                                              std::vector<std::int64_t>* feature = nullptr);

} // namespace anatomesh
