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
///
/// **Multi-label (`merged_multilabel_surfaces`).** The same three steps on the interface complex
/// of `multilabel_surfaces` (connectivity 6): a region is a set of edge-adjacent complex quads
/// with the same plane, orientation and label pair (i, j); a vertex is removed only where exactly
/// four complex quads meet (so only two labels, and no label touching itself there) and they lie
/// in one region or in two regions of different axes; rectangle corners are kept everywhere.
/// Each merged triangle is one triangle of the complex, and the surface of label L takes exactly
/// the merged triangles with L on one side (oriented out of L), using L's own vertex copies where
/// L touches itself (from its unmerged cuberille surface). So neighbouring labels still share
/// identical triangles, each label's surface is a closed oriented 2-manifold with its exact
/// voxel volume, and the volumes add up to the union's. A region pinched in some label's surface
/// (two copies of one lattice point) stays unmerged. One exception to identical triangles, the
/// same as in `multilabel_surfaces`: where cuberille had to put midpoints on a lattice edge along
/// which a label touches itself (both sheets ending at the same two vertices), that label's quads
/// at the edge are fans around their centres in its surface while the complex (and the label on
/// the other side) keeps the two-triangle quad; such quads are never merged. The surfaces still
/// coincide there geometrically (same squares), without gaps or overlaps.

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/multilabel.hpp"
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

struct MergedMultiLabel {
  /// The merged complex (face attributes "labels" (2 × i32, high > low, normal from high into
  /// low) and "polygon" (1 × i32)) and the per-label surfaces (face attributes "labels"
  /// (L, neighbour) and "polygon": the complex polygon the triangle belongs to).
  MultiLabelSurfaces surfaces;
  std::int64_t faces_before = 0;   ///< interface quads (voxel faces) of the complex
  std::int64_t polygons = 0;       ///< planar polygons of the merged complex
  std::int64_t triangles_before = 0, triangles_after = 0; ///< of the complex
};

/// Interface complex of a label map with coplanar faces of one label pair merged, and the closed
/// per-label surfaces made of its triangles (see the file comment).
/// \throw ParameterError connectivity other than 6; otherwise as `multilabel_surfaces`.
template <class T>
MergedMultiLabel merged_multilabel_surfaces(ImageView<const T> labels,
                                            const MultiLabelOptions& options = {});

} // namespace anatomesh
