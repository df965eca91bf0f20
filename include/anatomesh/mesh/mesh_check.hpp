#pragma once
/// \file
/// One report that tells the truth about a triangle mesh: what would make its measures
/// (area, enclosed volume, genus) misleading or a later step (voxelisation, tetrahedralisation,
/// FE export) fail.
///
/// **What is checked.**
/// - self-intersecting triangle pairs (intersect.hpp: exact orientation predicates, CGAL's
///   neighbour rules, every contact counts): count, distinct faces involved, count per kind
///   (crossing, coplanar overlap, fold, via vertex) and the first `max_listed` pairs (i < j)
///   sorted lexicographically, each with its kind;
/// - degenerate triangles: a repeated vertex index, or three points on one line (exact: the
///   three 2D orientation determinants of the cross product's components are all zero), so
///   zero area without any tolerance; the first `max_listed` listed;
/// - duplicate vertices: points with the same coordinates as a point of lower index
///   (each extra copy counts once; -0 equals +0);
/// - duplicate triangles: triangles with the same three vertices (after welding duplicate
///   vertices, in any order) as an earlier triangle;
/// - the topology of measures.hpp: boundary and non-manifold edges, non-manifold vertices
///   (several fans at one vertex, or on a non-manifold edge), components, Euler characteristic,
///   genus, closed, oriented.
///
/// **Welding.** Adjacency is by vertex index, so a soup whose neighbours have their own copies
/// of each shared point (an unwelded STL) would report every pair of neighbours as touching.
/// The intersection search therefore runs on a copy whose duplicate vertices are merged into the
/// lowest index (`weld`, default on); the topology is that of the mesh as given (such a soup is
/// reported open, with its duplicate vertices counted).
///
/// **Volume.** `volume_defined()` is true only for a closed, oriented mesh without
/// self-intersections: the divergence theorem's sum means "enclosed volume" only then.
///
/// **Cost.** O(n log n): two sorts (points, triangles), one pass over the triangles, the
/// topology and the intersection search (grid broad phase, O(n) entries, radix-sorted; parallel,
/// deterministic). See docs/algorithms/mesh-checks.md for measured times.
///
/// Deterministic for any thread count.

#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

struct MeshCheckOptions {
  /// Search self-intersections (the most expensive part). Default true.
  bool intersections = true;
  /// Merge duplicate vertices before the intersection search (see the file comment).
  bool weld = true;
  /// Pairs and degenerate triangles listed, ≥ 0. Default 20.
  std::int64_t max_listed = 20;
};

struct MeshCheck {
  MeshTopology topology;          ///< measures.hpp
  bool intersections_checked = false;
  SelfIntersections intersections; ///< intersecting pairs (intersect.hpp), after `weld`
  std::int64_t degenerate_triangles = 0;
  std::vector<std::int32_t> degenerate;  ///< first `max_listed`, ascending
  std::int64_t duplicate_vertices = 0;
  std::int64_t duplicate_triangles = 0;

  bool self_intersecting() const { return intersections.count > 0; }
  bool manifold() const {
    return topology.nonmanifold_edges == 0 && topology.nonmanifold_vertices == 0;
  }
  /// Closed, oriented, and (when checked) free of self-intersections.
  bool volume_defined() const {
    return topology.closed && topology.oriented && !self_intersecting();
  }
  /// Nothing to report: closed manifold, oriented, no intersection, degenerate or duplicate.
  bool clean() const {
    return volume_defined() && manifold() && degenerate_triangles == 0 &&
           duplicate_vertices == 0 && duplicate_triangles == 0;
  }
};

/// Checks `mesh` (see the file comment).
/// \throw TopologyError for a triangle index out of range; InputError for a non-finite point.
/// \throw ParameterError max_listed < 0.
MeshCheck check_mesh(const TriMesh& mesh, const MeshCheckOptions& options = {});

/// Index of the first point with the same coordinates, for every point (itself when none).
std::vector<std::int32_t> weld_map(const TriMesh& mesh);

} // namespace anatomesh
