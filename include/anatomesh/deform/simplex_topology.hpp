#pragma once
/// \file
/// Eulerian topological operators on 2-simplex meshes and adaptive refinement / decimation
/// (Delingette 1999 §3; ALGORITHMS.md §3 "Topological operators").
///
/// **Operators.** All three keep exactly three neighbours per vertex, a consistent orientation
/// (every directed edge used once by the face cycles) and the Euler characteristic:
/// - TO1, `split_face`: a new vertex on each of two edges of one face, joined by a new edge; the
///   face splits in two (ΔV = +2, ΔE = +3, ΔF = +1). It is the dual of a triangle edge split.
/// - TO1⁻¹, `merge_faces`: deletes an edge u–v and its two end vertices, joining the remaining
///   neighbours pairwise (ΔV = −2, ΔE = −3, ΔF = −1). Legal only when no face drops below three
///   vertices and no double edge appears.
/// - TO2, `exchange_edge`: the dual of a triangle edge flip (ΔV = ΔE = ΔF = 0); the edge u–v
///   separated faces F1, F2 and afterwards separates the two faces at its ends, which gain one
///   vertex each while F1 and F2 lose one.
/// An operator that would break these rules returns false and leaves the mesh unchanged. Each
/// call rebuilds the face cycles from the neighbour relation (O(V)); `adapt_simplex_mesh` batches
/// non-overlapping operations per pass so a pass costs O(V) plus O(1) per operation.
///
/// **Neighbour order.** Faces are traced from the neighbours alone: in the face between the
/// neighbours k and k+1 of vertex i, the cycle runs nb[k+1] → i → nb[k]. Operators only edit
/// `neighbors` and `points`; `rebuild_faces` recomputes `face_of` and the CSR cycles.
///
/// **Adaptation.** A face is split (TO1 across its shortest chord between opposite edges, so the
/// halves are rounder) when its area exceeds `max_area_mm2`, its elongation (longest over
/// shortest distance between opposite vertices) exceeds `max_elongation`, or its size relative to
/// the curvature radius, √area · max |H| over its vertices, exceeds `max_curvature_angle`. Two
/// adjacent faces are merged (TO1⁻¹ on the edge between them) when both are below
/// `min_area_mm2`. Face degrees stay in [3, `max_face_degree`]; after each pass TO2 exchanges
/// reduce the degree spread (an exchange is kept when it lowers Σ(deg − 6)² of the four faces).
/// New vertices are placed at edge midpoints, so run a few internal-force iterations afterwards
/// to relax. Degenerate cases: faces whose vertices coincide have zero area and are never split
/// by area; a mesh too small for any legal operation is returned unchanged.
///
/// A split is only made when the face's area is at least 2 × `min_area_mm2` (so that neither
/// half is merged again in the next pass): the merge limit is also the floor of curvature- and
/// elongation-driven refinement.
///
/// **Carried attributes.** The overload with `carried` edits per-vertex Vec3d arrays (previous
/// positions, the reference shape of shape memory, …) exactly like the positions: new vertices
/// get the mean of the two edge ends, exchanged vertices the same centroids, and merges remove
/// and renumber the same entries, so an attribute stays one value per vertex of the new mesh.
///
/// **Target edge length.** For a mesh of regular hexagons of side e a face has the area
/// 3√3/2 · e²; `adapt_options_for_edge` sets max_area and min_area to 2 × and 0.5 × that, so
/// after relaxation the edges lie around [0.7, 1.4] e (measured in
/// tests/deform/simplex_adapt_segment_test.cpp).
///
/// Parameter advice: take max_area ≈ 2 × and min_area ≈ 0.5 × the wanted mean face area (a
/// ratio of at least 4 between them avoids split/merge oscillation); max_elongation 2.5–4;
/// max_curvature_angle 0.3–0.6 rad.

#include "anatomesh/deform/simplex_mesh.hpp"

#include <cstdint>
#include <span>
#include <vector>

namespace anatomesh {

/// Recomputes `face_of`, `face_offsets` and `face_vertices` from `neighbors`. Throws
/// TopologyError when the neighbour relation is not a valid oriented 2-simplex mesh.
void rebuild_faces(SimplexMesh& mesh);

/// TO1 on face `face`: inserts a vertex at the midpoint of the cycle edges `edge_a` and
/// `edge_b` (edge k joins cycle positions k and k+1) and joins them. Needs edge_a ≠ edge_b.
/// Returns false (mesh unchanged) when the operation is illegal.
bool split_face(SimplexMesh& mesh, std::int32_t face, int edge_a, int edge_b);

/// TO1⁻¹: deletes the edge u–v with both vertices (merging the two faces it separates). Vertex
/// indices above the deleted ones shift down (the two deleted slots are filled by the last
/// vertices). Returns false (mesh unchanged) when illegal.
bool merge_faces(SimplexMesh& mesh, std::int32_t u, std::int32_t v);

/// TO2 on the edge u–v; u and v move to the centroids of their new neighbourhoods (u, v at the
/// edge midpoint). Returns false (mesh unchanged) when illegal.
bool exchange_edge(SimplexMesh& mesh, std::int32_t u, std::int32_t v);

/// Vector area of face f (mm²): |Σ v_k × v_{k+1}| / 2.
double face_area(const SimplexMesh& mesh, std::size_t f);
/// Longest over shortest distance between opposite vertices of face f (≥ 1; 1 for a regular
/// polygon; +inf when two opposite vertices coincide).
double face_elongation(const SimplexMesh& mesh, std::size_t f);

struct SimplexAdaptOptions {
  double max_area_mm2 = 0.0;        ///< split faces larger than this; 0 = off
  double min_area_mm2 = 0.0;        ///< merge adjacent faces both smaller; 0 = off (< max_area)
  double max_elongation = 0.0;      ///< split faces more elongated; 0 = off, else > 1
  double max_curvature_angle = 0.0; ///< split faces with √area·max|H| above; 0 = off (rad)
  int max_face_degree = 9;          ///< never create faces with more vertices, in [6, 30]
  int passes = 8;                   ///< at most this many split/merge passes, ≥ 1
  bool exchange = true;             ///< TO2 degree balancing after each pass
};

struct SimplexAdaptResult {
  int splits = 0, merges = 0, exchanges = 0, passes = 0;
};

/// Adaptive refinement and decimation (see the file comment). Keeps χ and degree 3.
/// \throw ParameterError for out-of-range options.
SimplexAdaptResult adapt_simplex_mesh(SimplexMesh& mesh, const SimplexAdaptOptions& opt);
/// The same, editing every array of `carried` (one Vec3d per vertex each) like the positions.
/// \throw ParameterError for out-of-range options or an attribute of the wrong size.
SimplexAdaptResult adapt_simplex_mesh(SimplexMesh& mesh, const SimplexAdaptOptions& opt,
                                      std::span<std::vector<Vec3d>* const> carried);

/// Area of a regular hexagon of side `edge` (mm²): 3√3/2 · edge².
inline double regular_hexagon_area(double edge) { return 2.598076211353316 * edge * edge; }

/// Adaptation options for a wanted edge length (mm, > 0): max_area = 2 ×, min_area = 0.5 × the
/// regular hexagon's area, with the given curvature (rad, 0 = off) and elongation (0 = off, > 1)
/// limits. \throw ParameterError naming `--target-edge` when edge_mm is not > 0.
SimplexAdaptOptions adapt_options_for_edge(double edge_mm, double curvature_angle = 0.0,
                                           double max_elongation = 3.0);

/// Lengths of all edges (mm), each edge once.
std::vector<double> edge_lengths(const SimplexMesh& mesh);

/// Distribution of the edge lengths (mm); all zero for an empty mesh.
struct EdgeLengthStats {
  double min = 0, p05 = 0, median = 0, mean = 0, p95 = 0, max = 0;
};
EdgeLengthStats edge_length_stats(const SimplexMesh& mesh);

} // namespace anatomesh
