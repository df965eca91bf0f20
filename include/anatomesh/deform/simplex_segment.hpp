#pragma once
/// \file
/// Model-based segmentation with a 2-simplex mesh, coarse-to-fine (ALGORITHMS.md §8), with
/// optional adaptive refinement and decimation of the mesh during the deformation.
///
/// **Levels** l = L−1 … 0: the gradient field is computed at σ_l = σ·2^l, the search range is
/// D_l = D·2^l, the step clamp 2^l·max_step and the rigidity s_l = s + l. The global-to-local
/// schedule runs on the coarsest level only; finer levels deform locally.
///
/// **Mesh levels.** Two ways, which may be combined:
/// - global refinement (dual → 1-to-4 subdivision → dual, ×4 vertices) between levels while the
///   mesh has at most half of `target_vertices`;
/// - adaptation to a target edge length e_l = `adapt.target_edge_mm`·2^l at the start of every
///   level (`adapt.at_levels`): the coarse level gets a coarse mesh (a quarter of the vertices
///   per level up), and the spacing follows the surface as it grows or shrinks.
///
/// **Adaptation during the deformation** (`adapt.every` = K > 0): after every K iterations of
/// the final (local) stage, at most `adapt.rounds` times per level, the mesh is adapted
/// (adapt_simplex_mesh with adapt_options_for_edge(e_l, curvature, elongation): TO1 splits of
/// faces above 2× and TO1⁻¹ merges below 0.5× the hexagon area of side e_l, splits of elongated
/// faces and of faces large relative to the curvature radius, TO2 degree balancing). When the
/// deformation converges before its rounds are used, it is adapted once more and continues if
/// the topology changed, so the result has always been deformed after its last change. After a
/// change the deformer is rebuilt on the new mesh (neighbourhoods, geometry and buffers):
/// - velocities restart at zero for every vertex (the deformer keeps p⁻ private; the external
///   force re-establishes the motion within a few iterations);
/// - the reference shape of shape memory / the shape prior follows: the reference positions
///   (the mesh at the start of the level) are carried through the same operations (new vertices
///   at edge midpoints) and ε⁰, φ⁰ recomputed on the new topology;
/// - the remaining iteration budget of the local stage carries over, and trace records keep
///   counting iterations and the original stage index.
/// Each change is recorded as a `SimplexTopologyEvent` (where in the trace it happened, the
/// vertex counts and operation counts); per level a `SimplexLevelSummary` gives the vertices at
/// its start and end, its iterations and its adaptation totals.
///
/// Cost: one adaptation is O(V) (a few passes); rebuilding the deformer is O(V·|Q_s|), about
/// one iteration's cost, so adapting every 10–30 iterations adds a few percent.
///
/// Parameter advice: target_edge ≈ 1–2 voxels for detail, 3–5 for speed; every 15–40; rounds
/// 2–4; curvature angle 0.4–0.6 rad refines faces that are large relative to the curvature
/// radius (it never refines below half the target face area; uniform metric control spreads the
/// new vertices out again, combine with curvature_gain to keep them at tips); elongation 3.
/// The rigidity counts vertex rings, so a mesh that adaptation makes finer is less stiff in mm:
/// on the T1 brain (tests/deform/simplex_real_test.cpp) 5120 → 6440 vertices lowered the Dice
/// from 0.920 to 0.910, and a plain 20480-vertex sphere reaches only 0.83 with the same
/// rigidity. Pick the target edge near the spacing the rigidity was tuned for, or raise the
/// rigidity with it. Measured gains are on shapes the initial mesh cannot follow: a 3:1 prolate
/// ellipsoid from a sphere, Dice 0.893 → 0.944 (tests/deform/simplex_adapt_segment_test.cpp).

#include "anatomesh/core/progress.hpp"
#include "anatomesh/deform/simplex_deformer.hpp"
#include "anatomesh/deform/simplex_topology.hpp"

#include <functional>

namespace anatomesh {

/// Adaptive refinement / decimation during simplex segmentation (see the file comment).
struct SimplexSegmentAdapt {
  /// Wanted edge length at the finest level, mm; 0 = no adaptation; else > 0. Level l uses
  /// target·2^l.
  double target_edge_mm = 0.0;
  int every = 0;       ///< adapt after every K local-stage iterations, K in [0, 100000]; 0 = never
  int rounds = 3;      ///< at most this many adaptations per level during the deformation, [0, 1000]
  bool at_levels = true; ///< adapt at the start of every level (mesh levels)
  double curvature_angle = 0.0; ///< split faces with √area·max|H| above this, rad; 0 = off; [0, π]
  double max_elongation = 3.0;  ///< split faces more elongated; 0 = off, else > 1
  int passes = 8;               ///< split/merge passes per adaptation, [1, 1000]
};

/// One topology change (an adaptation that changed the mesh).
struct SimplexTopologyEvent {
  int level = 0;
  std::size_t trace_index = 0;   ///< number of trace records before the change
  bool level_start = false;      ///< made at the start of the level (mesh levels)
  bool global_refinement = false; ///< a global refinement (dual → 1-to-4 → dual), not an adaptation
  std::size_t vertices_before = 0, vertices_after = 0;
  SimplexAdaptResult ops{};      ///< splits, merges, exchanges, passes (zero for a global refinement)
  double target_edge_mm = 0;     ///< e_l of the level (0 for a global refinement)
  EdgeLengthStats edges{};       ///< edge lengths right after the change
};

struct SimplexSegmentOptions {
  int levels = 1;             ///< 1..4
  double sigma_mm = 1.0;      ///< gradient scale at the finest level, > 0
  GradientSearchOptions search{};  ///< range etc. at the finest level
  ExternalForceKind force = ExternalForceKind::gradient; ///< built per level (make_external_force)
  RegionForceOptions region{};     ///< for ExternalForceKind::region
  DistanceForceOptions distance{}; ///< for ExternalForceKind::distance
  SimplexDeformOptions deform{};   ///< schedule, forces, iterations per level
  std::size_t target_vertices = 0; ///< globally refine between levels up to about this many (0 = never)
  SimplexSegmentAdapt adapt{};     ///< adaptive refinement (off by default)
  /// Check the surface (to_triangles, simplex_collision.hpp) for self-intersections, exactly,
  /// at the start of every level, every `intersection_check_every` iterations and at the end;
  /// the segmentation stops at the first check that finds one (`self_intersection` says where).
  /// Default off (the CLI turns it on).
  bool check_self_intersection = false;
  /// Iterations between checks, [0, 1000000]; 0 = at level starts and ends only. Default 50.
  int intersection_check_every = 50;
  /// Observer called after every topology change (adaptation or global refinement) with the new
  /// mesh, before the deformation goes on; empty = none. For tests and displays.
  std::function<void(const SimplexMesh&, const SimplexTopologyEvent&)> on_topology;
};

/// Per level (coarsest first).
struct SimplexLevelSummary {
  int level = 0;
  std::size_t vertices_start = 0, vertices_end = 0; ///< after the level-start changes / at the end
  int iterations = 0;
  int adaptations = 0; ///< adaptations that changed the mesh (level start included)
  int splits = 0, merges = 0, exchanges = 0;
  bool converged = false;
  EdgeLengthStats edges{}; ///< at the end of the level
};

/// Where a self-intersection of the surface was first found (SimplexSegmentOptions::
/// intersection_check_every).
struct SimplexIntersectionFound {
  bool found = false;
  bool initial = false;          ///< the initial mesh already intersects itself
  int level = 0;
  std::size_t iteration = 0;     ///< iterations done (all levels) at the check that found it
  std::size_t last_clean = 0;    ///< iterations done at the last check that found none
  std::int64_t pairs = 0;        ///< intersecting triangle pairs then
  std::int64_t triangles = 0;    ///< triangles involved
};

struct SimplexSegmentResult {
  SimplexMesh mesh;
  std::vector<DeformIteration> trace; ///< all levels; `level` below gives the level of each
  std::vector<int> trace_level;
  std::vector<SimplexTopologyEvent> topology; ///< in order
  std::vector<SimplexLevelSummary> levels;    ///< coarsest first
  int iterations = 0;
  bool converged = false;
  double deform_seconds = 0; ///< the deformation loops and adaptations (no gradient computation)
  /// Set when a check found a self-intersection; the deformation stopped there and `mesh` is
  /// the mesh of that check.
  SimplexIntersectionFound self_intersection;
  std::int64_t collisions_frozen = 0; ///< sum of DeformIteration::collisions_frozen
};

/// Segments `image` (3D) starting from `initial`. Throws ParameterError for bad options
/// (naming the CLI option: --levels, --sigma, --target-edge, --adapt-every, --adapt-rounds,
/// --adapt-curvature, --adapt-elongation, --check-every).
SimplexSegmentResult simplex_segment(const Image<float>& image, SimplexMesh initial,
                                     const SimplexSegmentOptions& options,
                                     Progress& progress = Progress::none());

} // namespace anatomesh
