#pragma once
/// \file
/// Measures of triangle meshes that every later step needs: area, signed enclosed volume
/// (divergence theorem), topology (components, boundary and non-manifold edges, Euler
/// characteristic, genus, orientation), bounds. All lengths in mm.

#include "anatomesh/mesh/trimesh.hpp"

#include <cstdint>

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

MeshTopology mesh_topology(const TriMesh& mesh);

double mesh_area(const TriMesh& mesh);
/// Signed volume Σ v0·(v1×v2)/6: positive for closed outward-oriented meshes.
double mesh_volume(const TriMesh& mesh);

struct Bounds {
  Vec3d min{0, 0, 0}, max{0, 0, 0};
  bool empty = true;
};
Bounds mesh_bounds(const TriMesh& mesh);

/// Per-component labels (0..components−1, ordered by first triangle) for each triangle.
std::vector<std::int32_t> triangle_components(const TriMesh& mesh);

} // namespace anatomesh
