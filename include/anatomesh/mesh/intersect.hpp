#pragma once
/// \file
/// Self-intersecting triangle pairs of a mesh.
///
/// **Method.** Candidate pairs are the pairs whose bounding boxes overlap, found with a
/// hierarchical uniform grid of the triangle boxes (docs/algorithms/mesh-checks.md): level 0 has
/// cells of 1.5 × the mean largest box extent, so iso-surface triangles of one voxel fall into a
/// few cells; triangles covering more than 64 cells move to coarser levels; each pair is tested
/// once, in the cell holding the lower corner of the two boxes' overlap. Each candidate gets an
/// exact-predicate triangle–triangle test: two triangles meet iff an edge of one meets the other
/// (segment–triangle test from the signs of orientation determinants; coplanar pairs are resolved
/// in the plane). No tolerance is used and the signs are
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
/// **Kinds.** Each pair is classified: `fold` (sharing an edge, coplanar, the third vertices on
/// the same side), `via_vertex` (sharing one vertex), `coplanar` (no shared vertex, all six
/// points in one plane, overlapping; also a repeated triangle) or `crossing` (no shared vertex,
/// not coplanar: one pierces or touches the other).
///
/// **Degenerate triangles.** A triangle that repeats a vertex index is skipped (it has no
/// interior and no well-defined neighbours); a triangle of three distinct but collinear points
/// is tested as the segment it is. CGAL's `self_intersections` reports collinear faces as (f, f)
/// instead and never tests them; `check_mesh` (mesh_check.hpp) lists them as degenerate.
///
/// **Complexity.** O(n log n + k) for n triangles of similar size and k candidate pairs (plus
/// O(n) per big triangle); parallel over grid cells, the pairs sorted at the end (deterministic).

#include "anatomesh/mesh/trimesh.hpp"

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

namespace anatomesh {

/// Shewchuk's orient3d, exact for any finite doubles: the sign of det[a − d; b − d; c − d],
/// +1 when d lies below the plane of a, b, c (a, b, c counter-clockwise seen from above), −1
/// above, 0 coplanar. CGAL's `orientation(a, b, c, d)` has the opposite sign.
int orient3d(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d);

/// Exact: do a, b, c lie on one line (coincident points included)?
bool collinear(const Vec3d& a, const Vec3d& b, const Vec3d& c);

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

/// How two triangles of a mesh meet (see the file comment).
enum class IntersectionKind : std::uint8_t { crossing = 0, coplanar = 1, fold = 2, via_vertex = 3 };
/// "crossing", "coplanar_overlap", "fold", "via_vertex".
const char* intersection_kind_name(IntersectionKind kind);

struct SelfIntersections {
  std::int64_t count = 0;                          ///< number of intersecting pairs
  std::int64_t faces = 0;                          ///< distinct triangles in those pairs
  std::array<std::int64_t, 4> by_kind{};           ///< count per IntersectionKind
  std::vector<std::array<std::int32_t, 2>> pairs;  ///< first `max_listed` pairs (i < j), sorted
  std::vector<IntersectionKind> kinds;             ///< the kind of each listed pair
};

/// All intersecting triangle pairs of `mesh`.
/// \throw InputError for an invalid mesh (index out of range, non-finite point).
/// \throw ParameterError max_listed < 0.
SelfIntersections self_intersections(const TriMesh& mesh, const IntersectOptions& options = {});

/// The intersecting pairs of `mesh` with at least one triangle in `subset` (indices, any
/// order, duplicates ignored): the same pairs, kinds and order as `self_intersections` keeps of
/// them. O(|subset| · n) box tests (no broad phase): for a few triangles that moved.
/// \throw as self_intersections; InputError for a subset index out of range.
SelfIntersections self_intersections_of(const TriMesh& mesh, std::span<const std::int32_t> subset,
                                        const IntersectOptions& options = {});

/// The broad phase of self_intersections alone: all pairs (i < j) of closed boxes (two corners
/// each, any order, mm) that overlap, sorted. \throw InputError for a non-finite box.
std::vector<std::array<std::int32_t, 2>>
overlapping_boxes(std::span<const std::array<Vec3d, 2>> boxes);

/// The exact pair test of self_intersections for triangles i and j of `mesh` (neighbour rules by
/// vertex index; a triangle repeating an index, or i == j, meets nothing): the kind, or none.
/// Indices are checked; points are not (call on a mesh self_intersections accepts).
std::optional<IntersectionKind> intersect_pair(const TriMesh& mesh, std::int32_t i, std::int32_t j,
                                               bool strict = false);

} // namespace anatomesh
