#pragma once
/// \file
/// Adaptive face merging of block (cuberille) surfaces: coplanar voxel faces become large planar
/// polygons, the geometry stays exactly the block surface (Kalvin, Cutting, Haddad & Noz 1991,
/// "Alligator"; superfaces of Kalvin & Taylor 1996 restricted to exact planarity).
///
/// **Method.** Starting from `cuberille(mask)` (same connectivity rule, so the same manifold):
/// 1. *Regions (KEF).* Faces with the same plane (axis, plane coordinate and outward side) that
///    share an edge of the surface are merged: the shared edge is killed. Each region is a
///    planar polygon, possibly with holes; `polygons` counts them.
/// 2. *Collinear and interior vertices (KEV).* A vertex whose incident faces lie in one region
///    (a flat interior point) or in two regions of different axes (a point inside a straight
///    crease) is removed; every other vertex (polygon corners, points where three or more regions
///    meet) is kept. Vertices with exactly four incident voxel faces qualify; split vertices
///    (several copies at one lattice point, where the object touches itself) are always kept.
/// 3. *Exact triangulation of each polygon.* The region's unit squares are cut greedily into
///    maximal rectangles (rows, then equal rows stacked). Rectangle corners are kept as vertices
///    as well, everywhere, so both sides of every rectangle side see the same vertices (no
///    T-junctions). A rectangle whose sides carry only its four corners gives two triangles;
///    one with more boundary vertices is fanned around its centre (one new vertex), which is
///    exact and never degenerate. Holes need no special case: they are simply not covered.
/// Regions where one lattice point appears with two different vertex copies (a region pinched
/// at a point where the object touches itself) are left as unmerged quads.
///
/// **Guarantees.** Area and enclosed volume are exactly those of the block surface; closed,
/// oriented 2-manifold whenever cuberille's is. A 10×10×10 block gives 6 polygons and 12
/// triangles.
///
/// **Complexity.** O(F log F) for F voxel faces.

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>

namespace anatomesh {

struct FaceMergeOptions {
  /// Foreground connectivity 6, 18 or 26, as in CuberilleOptions. Default 6.
  int connectivity = 6;
  /// Foreground label (0 = every nonzero voxel). Range [0, 255].
  int label = 0;
};

struct MergedSurface {
  TriMesh mesh;                    ///< triangulated polygons, face attribute "polygon" (1 × i32)
  std::int64_t faces_before = 0;   ///< voxel faces (quads) of the block surface
  std::int64_t polygons = 0;       ///< planar polygons after merging
  std::int64_t triangles_before = 0, triangles_after = 0;
};

/// Block surface of the foreground of `mask` with coplanar faces merged.
/// \throw ParameterError / InputError as `cuberille`.
MergedSurface merged_block_surface(ImageView<const std::uint8_t> mask,
                                   const FaceMergeOptions& options = {});

} // namespace anatomesh
