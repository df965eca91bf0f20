#pragma once
/// \file
/// Self-intersecting triangle pairs of a mesh.
///
/// **Method.** Candidate pairs are the pairs whose bounding boxes overlap, found with a uniform
/// grid hash of the triangle boxes (cell edge 1.5 × the mean largest box extent, so iso-surface
/// triangles of one voxel fall into a few cells; each pair is tested once, in the cell holding
/// the lower corner of the two boxes' overlap; triangles covering more than 64 cells are tested
/// against all others); each candidate gets an exact-predicate triangle–triangle test: two triangles
/// meet iff an edge of one meets the other (segment–triangle test from the signs of orientation
/// determinants; coplanar pairs are resolved in the plane). No tolerance is used and the signs are
/// exact for any double input: each 3D/2D orientation determinant is evaluated in doubles and
/// trusted when it exceeds Shewchuk's forward error bound, otherwise it is recomputed exactly with
/// expansion arithmetic (two-sum / FMA two-product). This matters for meshes in oblique world
/// geometry, where rounding moves coplanar neighbours (a flat fan around a vertex) a few ulps
/// apart and a plain double evaluation reports them as crossing.
///
/// **Neighbours.** Pairs that share vertices (by index) are judged only on what goes beyond the
/// shared part: sharing an edge, they intersect only when they are coplanar and fold onto each
/// other; sharing one vertex, only when the rest of one meets the other (an opposite edge
/// pierces the other triangle, or an edge from the shared vertex runs into it).
///
/// **Touching.** By default every contact counts (two sheets that touch along a coincident edge
/// or at a coincident vertex with different indices intersect). With `ignore_touching` only
/// proper intersections count: an edge of one triangle strictly crosses the interior of the other,
/// or coplanar triangles overlap in area. Block surfaces from `cuberille` with split vertices
/// touch but never properly intersect.
///
/// **Complexity.** O(n log n + k) for n triangles of similar size and k candidate pairs (plus
/// O(n) per big triangle); parallel over grid cells, the pairs sorted at the end (deterministic).

#include "anatomesh/mesh/trimesh.hpp"

#include <array>
#include <cstdint>
#include <vector>

namespace anatomesh {

/// Exact test: do closed triangles (a0, a1, a2) and (b0, b1, b2) share a point?
/// With `strict`, only a proper crossing or coplanar overlap in area counts.
bool triangles_intersect(const Vec3d& a0, const Vec3d& a1, const Vec3d& a2, const Vec3d& b0,
                         const Vec3d& b1, const Vec3d& b2, bool strict = false);

struct IntersectOptions {
  /// Count only proper intersections (see the file comment). Default false.
  bool ignore_touching = false;
  /// Keep at most this many pairs in `SelfIntersections::pairs` (the count is always complete).
  /// Range ≥ 0, default 1000.
  std::int64_t max_listed = 1000;
};

struct SelfIntersections {
  std::int64_t count = 0;                          ///< number of intersecting pairs
  std::vector<std::array<std::int32_t, 2>> pairs;  ///< first `max_listed` pairs (i < j), sorted
};

/// All intersecting triangle pairs of `mesh`.
/// \throw InputError for an invalid mesh (index out of range, non-finite point).
/// \throw ParameterError max_listed < 0.
SelfIntersections self_intersections(const TriMesh& mesh, const IntersectOptions& options = {});

} // namespace anatomesh
