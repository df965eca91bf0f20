#pragma once
/// \file
/// Measures of triangle meshes that every later step needs: area, signed enclosed volume
/// (divergence theorem), topology (components, boundary and non-manifold edges, Euler
/// characteristic, genus, orientation), bounds. All lengths in mm.
///
/// Method. `mesh_topology` makes three half-edges per triangle, keyed by the sorted vertex pair
/// (min << 32 | max), and groups them so that the half-edges of one undirected edge are adjacent
/// (counting sort by the smaller vertex, then a stable sort by the larger one inside each vertex's
/// bucket: O(n) for bounded vertex degree, O(n log n) at worst), and classifies each edge by its number of triangles: 1 =
/// boundary, 2 = interior (oriented when the two triangles traverse it in opposite directions),
/// 3+ = non-manifold. Components are found by union-find over vertices joined by triangles;
/// fans around a vertex by union-find over triangle corners joined across interior edges.
/// Everything else is linear. Memory: about 16 bytes per half-edge plus a few ints per vertex.
///
/// What is counted, exactly:
/// - only vertices referenced by a triangle count towards `vertices`, `euler` and components;
///   unreferenced points are reported separately and never form a component;
/// - a non-manifold vertex is a referenced vertex that lies on a non-manifold edge, or whose
///   incident triangles fall into more than one fan (two cones touching at a tip, two boundary
///   loops touching at a vertex);
/// - `boundary_loops` is the cycle rank E_b − V_b + C_b of the graph of boundary edges: the
///   number of boundary cycles of a manifold, and still a defined count when loops touch;
/// - `genus` is Σ_c g_c with χ_c = 2 − 2 g_c − b_c per component c; it is −1 when the mesh has a
///   non-manifold edge or vertex, or when a component is non-orientable (2 − b_c − χ_c odd);
/// - `oriented` is true when the mesh has triangles, no non-manifold edge, and every interior
///   edge is used once in each direction (a single flipped triangle makes it false);
/// - `unreferenced_vertices` are points no triangle uses (they do not make a vertex non-manifold);
/// - duplicate triangles (same three vertices) make their edges non-manifold or disoriented.
///
/// Triangle indices out of range throw TopologyError; degenerate (zero-area) triangles are
/// counted like any other.

#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>
#include <span>

namespace anatomesh {

struct MeshTopology {
  std::int64_t vertices = 0;        ///< referenced by at least one triangle
  std::int64_t unreferenced_vertices = 0;
  std::int64_t edges = 0;           ///< undirected
  std::int64_t triangles = 0;
  std::int64_t components = 0;      ///< connected through shared vertices
  std::int64_t boundary_edges = 0;  ///< edges with exactly one triangle
  std::int64_t boundary_loops = 0;  ///< cycles of boundary edges
  std::int64_t nonmanifold_edges = 0; ///< edges with three or more triangles
  std::int64_t nonmanifold_vertices = 0; ///< vertices whose triangle fan is not one disc/half-disc
  std::int64_t euler = 0;           ///< V − E + F (referenced vertices)
  /// Genus from χ = Σ (2 − 2g_c − b_c) over components; −1 when not a manifold.
  std::int64_t genus = 0;
  bool closed = false;              ///< no boundary edges, no non-manifold edges
  bool oriented = false;            ///< every interior edge used once in each direction
};

/// \throw TopologyError when a triangle index is out of range.
MeshTopology mesh_topology(const TriMesh& mesh);

/// Surface area Σ |(v1−v0)×(v2−v0)|/2 in mm² (deterministic for any thread count).
double mesh_area(const TriMesh& mesh);
/// Signed volume Σ v0·(v1×v2)/6 in mm³: positive for closed outward-oriented meshes (independent
/// of the origin only when the mesh is closed).
double mesh_volume(const TriMesh& mesh);

struct Bounds {
  Vec3d min{0, 0, 0}, max{0, 0, 0};
  bool empty = true;
};
/// Axis-aligned bounds of the finite points, mm; `empty` when there is none.
Bounds point_bounds(std::span<const Vec3d> points);
/// Axis-aligned bounds of all finite points (referenced or not), mm; `empty` when there is none.
Bounds mesh_bounds(const TriMesh& mesh);

/// Per-component labels (0..components−1, ordered by first triangle) for each triangle.
std::vector<std::int32_t> triangle_components(const TriMesh& mesh);

} // namespace anatomesh
