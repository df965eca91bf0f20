#pragma once
/// \file
/// Block → beveled ("dual", surface-nets) surface of a binary or label mask (Gibson 1998,
/// constrained elastic surface nets; the block/beveled duality of Kalvin's survey).
///
/// **Method.** The dual lattice has a grid point at every voxel centre; a *boundary cell* is a
/// cube of 2×2×2 voxel centres whose voxels are not all inside or all outside. Each cuberille
/// face (between an inside and an outside voxel) is dual to one lattice edge of that grid, and the
/// four cells around the edge give one quad. Each cell is one vertex (per surface sheet through
/// the cell): we build exactly the connectivity of `cuberille` with the same `connectivity`
/// rule, so the dual mesh inherits its guarantees (closed, oriented 2-manifold; vertices split
/// where objects touch, see cuberille.hpp), then
/// 1. place every vertex at its cell centre (a voxel corner of the block form),
/// 2. relax: `iterations` Jacobi steps p ← p + λ (mean of the edge neighbours − p), computed in
///    index space and each time clamped to the vertex's cell (±0.5 voxel on every axis around its
///    start). A vertex therefore never leaves its cell, and never lies more than
///    ½·|spacing| (half the voxel diagonal) from the block surface;
/// 3. restore the volume (`preserve_volume`, default): the relaxation is a Laplacian smoothing
///    and shrinks convex parts (a sphere of radius 5 voxels loses 14 % of its volume after 10
///    steps, one of radius 3 voxels 39 %); each connected component is moved back to the volume
///    of its block form (its voxel count × the voxel volume) by Newton steps along the volume
///    gradient (the smallest least-squares move for a volume change), every vertex still clamped
///    to its cell. A component that touches itself or another one along a voxel edge or at a
///    corner (where cuberille split a vertex) keeps its relaxed volume: pushed out, the touching
///    sheets would cross (on random 16³ masks they did in 79 of 100);
/// 4. split each quad into two triangles along its shorter diagonal (measured in world mm; with
///    `preserve_volume` the split and the volume step are done twice, so the volume is the
///    block's to within the change of a diagonal).
/// Quads that `cuberille` fanned around a centre (18/26 joined edges) keep their fans.
///
/// **Volume bias** (phantom spheres, exact labels, against the analytic volume 4/3 π r³): with
/// `preserve_volume` the bias is that of the voxel count, within 0.05 % of it (r = 3.15 voxels:
/// −6 %, r = 5.25: +2.1 %, r = 10.5: −1.5 %, r ≥ 14: < 0.6 %); without it, after 10 steps,
/// −39 %, −14 %, −6 %, −2.2 %, and −0.4 % at r = 30. Marching cubes of the same masks at 0.5:
/// −11.5 %, +0.2 %, −2.0 %, and < 0.5 % for r ≥ 14.
///
/// **Output.** World mm (origin, spacing, direction; winding reversed when det < 0 so normals
/// point out), face attribute "quad" (1 × i32) as in cuberille.
///
/// **Passes.** The block form comes from cuberille's engine in index space (same vertex order as
/// `cuberille`). The neighbours of each vertex are a CSR array built from the directed edges of
/// the quads (each undirected edge of a closed oriented manifold is walked once in each
/// direction, so no de-duplication is needed); the Jacobi steps run on flat float triples in
/// parallel (identical for any thread count: every step reads only the previous one).
///
/// **Complexity.** cuberille's O(N / 64 + F) plus O(iterations · V).
///
/// **Advice.** 10–20 iterations with λ = 0.5 give a smooth surface; 0 iterations returns the
/// block form itself (vertices at the voxel corners). Thin one-voxel structures shrink towards
/// their skeleton but stay within their cells.

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>

namespace anatomesh {

struct DualOptions {
  /// Foreground connectivity 6, 18 or 26 (as CuberilleOptions). Default 6.
  int connectivity = 6;
  /// Foreground label (0 = every nonzero voxel). Range [0, 255].
  int label = 0;
  /// Relaxation steps, range [0, 1000], default 10.
  int iterations = 10;
  /// Step λ of each relaxation, range (0, 1], default 0.5.
  double relaxation = 0.5;
  /// Move each component back to its block form's volume after the relaxation (see step 3).
  bool preserve_volume = true;
};

/// Surface-nets surface of the foreground of `mask`: closed oriented 2-manifold.
/// \throw ParameterError an option outside its range.
/// \throw InputError empty mask, 4D mask or no foreground voxel.
TriMesh dual_surface(ImageView<const std::uint8_t> mask, const DualOptions& options = {});

} // namespace anatomesh
