#pragma once
/// \file
/// Connected components of a mask, labelled by decreasing size, with a table; hole filling and
/// the largest component.
///
/// Labelling is a two-pass union–find over the raster order (Rosenfeld & Pfaltz) with the
/// chosen neighbourhood, O(N α(N)); labels are then sorted by size (voxel count) descending, ties
/// by the raster position of their first voxel, so label 1 is the largest. Fill-holes: background
/// components (in the complementary connectivity: 26 ↔ 6, 18 ↔ 6) that do not touch the image
/// border become foreground. Works on 2D and 3D images (4D: frame by frame is the caller's job).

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
