#pragma once
/// \file
/// 2-simplex meshes (Delingette 1999): closed surface meshes in which every vertex has exactly
/// three neighbours. They are the topological duals of triangulations (V_s = T_t, E_s = E_t,
/// F_s = V_t), so 2E = 3V and F = V/2 + 2(1 − g).
///
/// The local shape at a vertex P with neighbours (a, b, c) — in an order that makes
/// n = (b − a)×(c − a) the outward normal — is described by three metric parameters ε (the
/// barycentric coordinates of the foot F, the projection of P on the neighbours' plane) and the
/// simplex angle φ ∈ (−π, π] of the circumsphere through P, a, b, c. The fundamental relation
///     P = ε1 a + ε2 b + ε3 c + L(r, d, φ) n
/// rebuilds P from (ε, φ) and its neighbours; r is the radius of the neighbours' circumcircle
/// (centre C), d = |F − C| and L the signed height. The mean-curvature estimate is
/// H = sin φ / r = sgn(h) / R with R the circumsphere radius: exact for points on a sphere.
/// The formulas are those of Delingette 1999 (§3 there: metric parameters, simplex angle).
///
/// Layout (DESIGN.md §3): positions and neighbours in flat arrays indexed by vertex; faces as
/// vertex cycles in CSR form; `face_of[i][k]` is the face between neighbours k and k+1 of i.

#include "anatomesh/mesh/trimesh.hpp"

#include <array>
#include <span>
#include <cstdint>
#include <vector>

namespace anatomesh {

class SimplexMesh {
public:
  /// The dual of a closed, oriented, manifold triangle mesh: one vertex per triangle (at its
  /// centroid; neighbours across edges ab, bc, ca in that order), one face per triangle vertex
  /// (its CCW ring of triangles). Throws TopologyError naming the problem (boundary edges,
  /// non-manifold edges or vertices, inconsistent orientation, empty mesh).
  static SimplexMesh dual_of(const TriMesh& triangles);

  std::size_t vertex_count() const { return points.size(); }
  std::size_t face_count() const { return face_offsets.empty() ? 0 : face_offsets.size() - 1; }
  std::size_t edge_count() const { return points.size() * 3 / 2; }
  /// V − E + F.
  std::int64_t euler() const {
    return static_cast<std::int64_t>(vertex_count()) - static_cast<std::int64_t>(edge_count()) +
           static_cast<std::int64_t>(face_count());
  }
  std::int64_t genus() const { return (2 - euler()) / 2; }

  /// Vertices of face f, in cyclic order (CCW seen from outside).
  std::span<const std::int32_t> face(std::size_t f) const {
    return {face_vertices.data() + face_offsets[f],
            static_cast<std::size_t>(face_offsets[f + 1] - face_offsets[f])};
  }

  /// A closed triangulation through the simplex vertices: each face is fanned around an added
  /// vertex at its centroid (faces are rarely planar). Orientation outward.
  TriMesh to_triangles() const;
  /// The dual triangulation: one vertex per face (centroid), one triangle per simplex vertex.
  TriMesh dual_triangles() const;

  /// Global refinement for multi-resolution (ALGORITHMS §3): dual triangulation → 1-to-4
  /// midpoint subdivision → dual; about 4× the vertices, same genus.
  SimplexMesh refined() const;

  /// Throws TopologyError unless every vertex has three distinct neighbours that list it back,
  /// every face cycle is consistent with the neighbour order, and 2E = 3V.
  void validate() const;

  /// The same mesh with its vertices renumbered: vertex j of the result is vertex order[j] of
  /// this one (neighbour order, faces and face numbers kept). Throws ParameterError unless
  /// `order` is a permutation of 0..V−1.
  SimplexMesh permuted(std::span<const std::int32_t> order) const;

  std::vector<Vec3d> points;
  std::vector<std::array<std::int32_t, 3>> neighbors;
  std::vector<std::array<std::int32_t, 3>> face_of;
  std::vector<std::int32_t> face_offsets;  ///< size F + 1
  std::vector<std::int32_t> face_vertices; ///< concatenated cycles
};

/// The vertices sorted by their position along `axis` (p · axis, ties in vertex order), for
/// SimplexMesh::permuted(): vertices close in number are then close in space, and a range of
/// them is a slab of the surface, whose border with the next range is short.
std::vector<std::int32_t> order_along(const SimplexMesh& mesh, const Vec3d& axis);

/// Per-vertex geometry of a simplex mesh, recomputed from positions (structure of arrays).
struct SimplexGeometry {
  std::vector<Vec3d> normal;  ///< unit, (b − a)×(c − a) normalised
  std::vector<Vec3d> eps;     ///< metric parameters, sum 1
  std::vector<Vec3d> center;  ///< circumcentre C of the three neighbours
  std::vector<Vec3d> foot;    ///< F = P − h n
  std::vector<double> r;      ///< circumradius of the neighbours
  std::vector<double> h;      ///< signed height (P − a)·n
  std::vector<double> d;      ///< |F − C|
  std::vector<double> phi;    ///< simplex angle in (−π, π]
  std::vector<double> H;      ///< mean curvature sin φ / r (signed, positive where convex)

  void resize(std::size_t n);
};

/// Computes the geometry of every vertex (in parallel, deterministic). Degenerate neighbour
/// triangles (collinear neighbours) give r = 0, φ = 0, H = 0 and a zero normal.
void compute_geometry(const SimplexMesh& mesh, SimplexGeometry& geometry);
SimplexGeometry compute_geometry(const SimplexMesh& mesh);

/// The signed height L(r, d, φ) of the fundamental relation, in its robust form
/// (r² − d²) sin φ / (√(r² cos² φ + (r² − d²) sin² φ) + r cos φ). The foot may lie outside the
/// circumcircle (d > r); d is clamped to 0.999 r only where the square root's argument would be
/// negative.
double simplex_height(double r, double d, double phi);

/// Rebuilds a vertex from its neighbours, metric parameters and simplex angle
/// (the fundamental relation).
Vec3d simplex_reconstruct(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& eps,
                          double phi);

} // namespace anatomesh
