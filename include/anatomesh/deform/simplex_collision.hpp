#pragma once
/// \file
/// Self-intersection of deforming 2-simplex meshes: exact detection and prevention by step
/// halving (the move rejection of FreeSurfer's mrisurf, as step halving: Teschner et al. 2003
/// for the spatial hashing idea; docs/algorithms/mesh-checks.md).
///
/// **Surface.** A simplex mesh's faces are non-planar polygons; the surface that is written,
/// measured and voxelised is `SimplexMesh::to_triangles()` (each face fanned around its
/// centroid). Its self-intersections are those of intersect.hpp (exact orientation predicates,
/// CGAL's neighbour rules: every contact between triangles that share nothing counts).
///
/// **Step halving** (`limit_self_intersections`). Given the positions before a step (free of
/// self-intersections) and the candidate positions after it, every triangle pair that
/// intersects after the step marks the vertices of the two simplex faces it belongs to (a face's
/// centroid moves with all of them); each marked vertex's move is halved, and the check repeated,
/// at most `halvings` times; vertices still marked then keep their old position, and the check
/// is repeated until no pair is left. Each round either ends clean or resets more vertices to
/// their old positions, and the old surface is clean, so the loop ends with a surface free of
/// self-intersections (at worst the old one). Vertices may freeze where two parts of the
/// surface meet; the forces act again on the next step.
///
/// **Cost.** Candidate pairs are found once per step (the grid broad phase of intersect.hpp,
/// O(F log F)) from boxes spanning each triangle at its old and its candidate position, which
/// hold it at every position a halving gives; the first round tests all candidates exactly, later
/// rounds only those of the triangles whose fans changed. A step without contact costs about one
/// exact check of the surface.

#include "anatomesh/deform/simplex_mesh.hpp"
#include "anatomesh/mesh/intersect.hpp"

#include <span>
#include <vector>

namespace anatomesh {

/// Self-intersecting triangle pairs of `mesh.to_triangles()` (see the file comment).
SelfIntersections simplex_self_intersections(const SimplexMesh& mesh, std::int64_t max_listed = 20);

struct CollisionLimit {
  int rounds = 0;            ///< exact checks made
  std::int64_t halved = 0;   ///< vertex moves halved (a vertex counts once per halving)
  std::int64_t frozen = 0;   ///< vertices reset to their old position
};

/// Step halving (see the file comment): `mesh.points` holds the candidate positions and is
/// changed in place; `old_points` are the positions before the step (one per vertex, their
/// surface free of self-intersections). `halvings` in [0, 30].
/// \throw ParameterError for a size mismatch or `halvings` out of range.
CollisionLimit limit_self_intersections(SimplexMesh& mesh, std::span<const Vec3d> old_points,
                                        int halvings = 5);

} // namespace anatomesh
