#pragma once
/// \file
/// Resampling onto a grid of new spacing (same origin and direction, same physical extent).
///
/// The output keeps the origin (centre of voxel 0) and the direction cosines; along axis a its
/// size is max(1, round(n_a h_a / h'_a)), so the field of view (n_a h_a mm) is kept to within one
/// new voxel. Each output voxel is mapped to a continuous input index and interpolated:
/// trilinear (bilinear in 2D) for intensities, nearest neighbour for label images. Points beyond
/// the last input sample (by less than one voxel) take the border value (clamped index), so no
/// background is invented. Cost O(N_out), parallel over slices.

#include "anatomesh/image/image.hpp"

namespace anatomesh {

enum class Interpolation { linear, nearest };

struct ResampleOptions {
  /// New spacing in mm along x, y, z (> 0, finite; z ignored for 2D images).
  Vec3d spacing{1.0, 1.0, 1.0};
  Interpolation interpolation = Interpolation::linear;
};

/// The output grid `resample` uses.
ImageGeometry resampled_geometry(const ImageGeometry& in, const Vec3d& spacing);

/// Resamples any image (linear interpolation runs in double, then rounds to the pixel type).
/// \throw ParameterError naming `spacing`, or when the output would exceed 2^31 voxels.
AnyImage resample(const AnyImage& in, const ResampleOptions& opt);
template <class T> Image<T> resample(const Image<T>& in, const ResampleOptions& opt);

} // namespace anatomesh
