#pragma once
/// \file
/// Exact voxelisation of a closed triangle mesh on an image grid: a voxel is inside when its
/// centre is inside the mesh (ray parity along the grid's i axis).
///
/// The mesh is mapped into continuous index space (the inverse of the grid's affine
/// index→world map, so oblique and left-handed grids are exact), every triangle is rasterised
/// onto the (j, k) rows it spans, and each row is filled between sorted crossings. Rows that pass
/// exactly through an edge or vertex are shifted by 1e-7 voxel so that each crossing is counted
/// once. Cost O(T · rows per triangle + voxels). The mesh must be closed (parity is meaningless
/// otherwise).

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

namespace anatomesh {

/// Label `value` inside the closed mesh, 0 outside, on `grid` (its first 3D frame).
Image<std::uint8_t> voxelize(const TriMesh& mesh, const ImageGeometry& grid,
                             std::uint8_t value = 1);

} // namespace anatomesh
