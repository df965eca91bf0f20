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
/// four to six around the quad centre where midpoints were added), with the face attribute "quad"
/// (1 × i32: index of the voxel face each triangle comes from, so writers can rebuild quads).
/// Points are in world mm
/// (origin, spacing, direction applied); with det(direction) < 0 the winding is reversed so that
/// normals still point out of the object.
///
/// **Complexity.** O(N) in the number of voxels plus O(F log F) for pairing F faces; memory a
/// few dozen bytes per face.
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
