#pragma once
/// \file
/// Connected components of a mask, labelled by decreasing size, with a table; hole filling and
/// the largest component.
///
/// Method: run-length union–find. Each image row is cut into maximal x-runs of foreground
/// (one pass, in parallel over rows); a run is united with the runs it touches in the earlier
/// rows of its neighbourhood (row j−1 of its slice; rows j−1, j, j+1 of the previous slice in 3D),
/// found by a two-pointer sweep over the two sorted run lists — a run widened by one voxel on each
/// side models the diagonal (edge/corner) neighbours. Unions link the larger root below the
/// smaller with path halving, so every component's root is its first run in raster order, whatever
/// the order of the unions. The rows are processed in fixed slabs (8 z-slices in 3D, 64 rows in
/// 2D) in parallel, then the slabs are joined along their seams, so the result is bit-identical
/// for any thread count. Cost O(N) to scan plus O(R α(R)) for R runs — far fewer than voxels on
/// compact shapes. Labels are then sorted by size (voxel count) descending, ties by the raster
/// position of their first voxel, so label 1 is the largest (ITK's ConnectedComponentImageFilter
/// + RelabelComponentImageFilter give the same partition; ITK breaks size ties by its own
/// label order). The table (voxels, volume, centroid, bounding box) is summed exactly from runs.
/// Fill-holes: background components (in the complementary connectivity: 26 ↔ 6, 18 → 6) that
/// do not touch the image border become foreground. Works on 2D and 3D images; a 4D image is an
/// InputError (label frame by frame).

#include "anatomesh/core/types.hpp"
#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

struct ComponentInfo {
  std::int32_t label = 0;
  std::int64_t voxels = 0;
  double volume_mm3 = 0;             ///< voxels × voxel volume (mm² in 2D)
  Vec3d centroid_mm{0, 0, 0};        ///< world (LPS) centroid of voxel centres
  Index3 bbox_min{0, 0, 0}, bbox_max{0, 0, 0};  ///< inclusive voxel-index bounding box
};

struct Components {
  Image<std::int32_t> labels;        ///< 0 background, 1 = largest component, ...
  std::vector<ComponentInfo> table;  ///< table[i].label == i + 1
};

/// Components of {mask ≠ 0}. \throw ParameterError for a bad connectivity.
Components connected_components(ImageView<const std::uint8_t> mask, int connectivity = 26);

/// The largest component as a 0/1 mask. \throw InputError when the mask is empty.
Image<std::uint8_t> largest_component(ImageView<const std::uint8_t> mask, int connectivity = 26);

/// Mask with every enclosed background cavity filled (foreground connectivity `connectivity`;
/// background uses the complementary one).
Image<std::uint8_t> fill_holes(ImageView<const std::uint8_t> mask, int connectivity = 26);

} // namespace anatomesh
