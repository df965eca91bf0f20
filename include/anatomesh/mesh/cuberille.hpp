#pragma once
/// \file
/// Cuberille ("block form") surfaces of a binary or label mask (Herman & Liu 1979; Udupa's
/// surface tracking for the connectivity rules).
///
/// **Method.** Every voxel is a cube centred on its index, with faces half a voxel from the
/// centre. One square face is emitted for each face-adjacent pair (a foreground, b background;
/// voxels outside the image are background), oriented with its normal from a to b. Its four
/// corners lie on the lattice of voxel corners.
///
/// **Making it a 2-manifold.** Welding all corners on the lattice gives a closed surface that is
/// non-manifold where objects touch along an edge (four faces on one lattice edge) or a corner
/// (two face fans on one lattice vertex). We pair the faces around every lattice edge and then
/// give each lattice corner one vertex per *fan* of paired faces:
/// - `connectivity = 6`: foreground voxels that only share an edge or a corner are separate
///   objects. Around a four-face edge the two faces of the same foreground voxel are paired, so
///   the edge and its end vertices are duplicated (two touching closed sheets).
/// - `connectivity = 18`: edge-adjacent foreground voxels are one object. Around a four-face
///   edge the two faces of the same background voxel are paired (the surface runs through the
///   edge, as the 6-connected background sees it). When both sheets of such an edge end at the
///   same two vertices, each sheet gets its own vertex at the edge midpoint (coincident
///   positions, distinct indices) and the two quads of the sheet are triangulated as a fan around
///   their centre, so every edge of the result still has exactly two triangles. Objects touching
///   only at a corner are split (they are not 18-adjacent).
/// - `connectivity = 26`: as 18, and corner-only contacts are also one object by connectivity;
///   but a single point of contact has no 2-manifold realisation on the lattice without new
///   geometry, so the vertex is still duplicated there. The mesh of 26 equals that of 18; the
///   difference is only in what counts as one object (`cuberille` never merges components).
/// Duplicated vertices sit at the same position (the geometry stays the exact block surface):
/// sheets touch but never cross. Self-intersection tests that ignore touching pairs
/// (`IntersectOptions::ignore_touching`) report none.
///
/// **Output.** Triangles (two a quad, split on the diagonal from the quad's first corner; a fan of
/// four to eight around the quad centre where midpoints were added), with the face attribute "quad"
/// (1 × i32: index of the voxel face each triangle comes from, so writers can rebuild quads).
/// Points are in world mm
/// (origin, spacing, direction applied); with det(direction) < 0 the winding is reversed so that
/// normals still point out of the object.
///
/// **Passes** (flying-edges style, no sorting, no hash map, no union–find):
/// 1. membership bits: every image row becomes 64-voxel words (SSE2 byte compares), padded by an
///    empty voxel on each side, so the faces along x are the set bits of `row ^ (row >> 1)` and
///    those along y and z the set bits of the XOR of neighbouring rows;
/// 2. fans are local: whether two faces at a lattice corner share a vertex depends only on the
///    2×2×2 voxels around the corner (the pairing around each of its six half-edges is decided by
///    the four voxels of that edge), so a 256-entry table per connectivity gives each corner's
///    number of vertices and the vertex of each of its up to 12 faces. The corners visited are the
///    set bits of "the four rows around a corner row are not all equal" (word operations);
/// 3. a count pass per lattice plane (vertices, faces, and the rare four-face edges whose sheets
///    share both end vertices, which get the midpoints and fans described above) fixes every
///    plane's first vertex, face and triangle, so the write pass fills the reserved output
///    directly, in parallel over slabs of planes, with vertex ids from two per-plane arrays.
/// Vertices come in lattice scan order (z, y, x; one per fan), then the midpoints and quad
/// centres; faces per lattice plane (z-faces, then x- and y-faces of the voxel slice above it).
/// The output is identical for any thread count.
///
/// **Complexity.** O(N) byte compares (16 an SSE2 instruction) and O(N / 64) word operations for
/// N voxels, plus O(F) for F faces; memory: one bit
/// per voxel, two planes of corner ids per thread, and the output.
///
/// **Advice.** Use 6 for thin structures you want as separate pieces, 18 or 26 (the usual pair
/// with a 6-connected background) for anatomy where diagonal contacts are one structure.

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>

namespace anatomesh {

struct CuberilleOptions {
  /// Foreground connectivity: 6, 18 or 26 (see the file comment). Default 6.
  int connectivity = 6;
  /// Foreground label: voxels equal to `label` are inside. 0 (default): every nonzero voxel.
  int label = 0;
};

/// Block-form surface of the foreground of `mask`, always a closed oriented 2-manifold (possibly
/// several components; coincident vertices where objects touch).
/// \throw ParameterError connectivity not 6/18/26 or label outside [0, 255].
/// \throw InputError the mask is empty, not 3D/2D, or has no foreground voxel.
TriMesh cuberille(ImageView<const std::uint8_t> mask, const CuberilleOptions& options = {});

/// Number of (foreground, background) face-adjacent voxel pairs (the quads `cuberille` emits).
std::int64_t cuberille_face_count(ImageView<const std::uint8_t> mask, int label = 0);

} // namespace anatomesh
