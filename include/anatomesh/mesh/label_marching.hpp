#pragma once
/// \file
/// Marching cubes (MC33) of one label of a label map, without a float copy of the image.
///
/// **Method.** The result is that of `marching_cubes` on the 0/1 indicator of the label at iso ½
/// with `cap = true`, but the indicator is never materialised as a whole: the label's bounding
/// box (plus one voxel) is cut into slabs of `slab_slices` cell layers; each slab's indicator,
/// padded by one empty voxel on the image border (an empty voxel puts the crossing half a voxel
/// outside, as `cap` does), is written into a small per-task float buffer, `marching_cubes` runs
/// on it in index space, and the slabs are joined in order: a vertex on the slice shared by two
/// slabs (a crossing on an x- or y-edge of that slice) is the same edge crossing in both, with
/// the same exact index coordinates (multiples of ½), and is welded to one vertex. MC33 decides
/// every cell from that cell's eight samples alone, so the triangles are exactly those of the whole
/// image. Points are then mapped to world mm (spacing, origin, direction; winding reversed when
/// det(direction) < 0 so that normals point out of the label).
///
/// **Why.** For a 256³ map the float indicator is 64 MB that must be allocated, zeroed and
/// written before marching cubes reads it once; the page faults and the two passes over it cost
/// several times the extraction itself. The slab buffers are reused (a few MB).
///
/// **Complexity.** O(N) for N voxels of the bounding box (one byte → float conversion per voxel,
/// plus marching cubes' sign-bit pass), O(S) for the S output triangles; memory: output + one slab
/// buffer per thread. The output does not depend on the thread count or on `slab_slices`.
///
/// **Degenerate cases.** A label absent from the image is an InputError. No vertex normals are
/// computed (use a mesh normal filter when needed).

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>

namespace anatomesh {

struct LabelMarchingOptions {
  /// The label: voxels equal to `label` are inside; 0 (default): every nonzero voxel. [0, 255].
  int label = 0;
  /// Cell layers per slab (≥ 1, default 16). The result does not depend on it.
  int slab_slices = 16;
};

/// MC33 surface of the label (closed: objects touching the image border are capped).
/// \throw ParameterError label outside [0, 255] or slab_slices < 1.
/// \throw InputError empty or 4D mask, or no voxel with the label.
TriMesh label_marching_cubes(ImageView<const std::uint8_t> labels,
                             const LabelMarchingOptions& options = {});

} // namespace anatomesh
