#pragma once
/// \file
/// Multi-label surfaces: one conforming interface complex for a whole label map, and closed
/// per-label surfaces that share its triangles exactly.
///
/// **Method (cuberille-based).** Every face between two face-adjacent voxels of different
/// labels (voxels outside the image have label 0, the background) is one interface quad,
/// split into two triangles along the diagonal through its first corner — the same split
/// `cuberille` makes, so the geometry is the exact block form.
/// - The **complex** welds all quad corners on the voxel-corner lattice (one vertex per lattice
///   point) and keeps each interface quad once, with the face attribute "labels" (2 × i32) =
///   (a, b), a > b, oriented so that its normal points from label a into label b (for faces on
///   the background, b = 0 and the normal points out of the object). The complex is in general
///   non-manifold (three labels meeting along an edge) — that is what an interface complex is.
/// - The **surface of label L** takes every face of the complex with L on one side, oriented out
///   of L, and resolves edge/corner contacts of L with itself by `cuberille`'s `connectivity`
///   rule (vertices duplicated where L touches itself only along an edge or at a corner), so each
///   is a closed oriented 2-manifold. Its face attribute "labels" is (L, neighbour label) and
///   "interface" (1 × i32) is the index of the complex quad (triangles 2q and 2q + 1 of the
///   complex) it comes from.
/// Because the triangles are the complex's, neighbouring labels share identical triangles
/// (reversed), never overlap and never leave gaps; per-label volumes add up to the volume of the
/// union of the labels.
///
/// **Connectivity.** 6 (default) or 18/26 as in cuberille.hpp; with 18/26 a quad that cuberille
/// fans around its centre (joined edges) is fanned in that label's surface only, so the shared
/// triangles are exact only with 6. Use 6 when conformity matters. Even with 6, cuberille adds
/// midpoints on a lattice edge along which a label touches itself when both sheets end at the
/// same two vertices; that label's quads at the edge are then fans in its surface while the
/// complex and the neighbour keep two triangles (same squares: still no gap and no overlap).
///
/// **Passes.** One pass over the label map finds every label-changing face as bits per row
/// (x: neighbouring voxels of a row, y / z: neighbouring rows; SSE2 byte compares for 8-bit
/// labels) and the labels' bounding boxes from the runs of each row. The complex's faces are
/// ordered by row (x-, y-, then z-faces), so the index of any face is its row's offset plus a
/// popcount of the bits before it; a lattice corner is a vertex when one of its 12 faces changes
/// label (word operations), numbered through per-plane id arrays in a parallel write pass. Each
/// label's surface is cuberille's engine on that label's bits over its bounding box, and its
/// "interface" attribute is that O(1) face index.
///
/// **Complexity.** O(N) for the complex (N voxels, word operations per 64 voxels for the faces
/// and corners) plus O(N_L / 64 + F_L) per label L on its bounding box; memory: three bits per
/// voxel and the output. Identical for any thread count.

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

struct MultiLabelOptions {
  /// Connectivity of each label with itself: 6, 18 or 26. Default 6 (see the file comment).
  int connectivity = 6;
  /// Labels to extract surfaces for (empty: every nonzero label present). The complex always
  /// holds every interface.
  std::vector<std::int64_t> labels;
  /// Progress (stage "label surfaces", once per label) and cancellation; null: none.
  Progress* progress = nullptr;
};

struct MultiLabelSurfaces {
  TriMesh complex;                  ///< interface complex, face attribute "labels" (a > b)
  std::vector<std::int64_t> labels; ///< labels of `surfaces`, ascending
  std::vector<TriMesh> surfaces;    ///< closed surface of each label (world mm)
};

/// \throw InputError empty image, 4D image, no nonzero label, or a requested label absent.
/// \throw ParameterError connectivity not 6/18/26.
template <class T>
MultiLabelSurfaces multilabel_surfaces(ImageView<const T> labels,
                                       const MultiLabelOptions& options = {});

} // namespace anatomesh
