#pragma once
/// \file
/// Newtonian evolution of a 2-simplex mesh under internal, external and global forces
/// (Delingette 1999; Montagnat & Delingette 1997; ALGORITHMS.md §4, §7).
///
/// Schemes (one `damping` c ∈ [0, 1] for all, mapped as ALGORITHMS §4 explains):
/// - explicit:          p⁺ = p + (1 − c)(p − p⁻) + α f_int + β f_ext        (stable for α < 2 − c)
/// - implicit_damping:  p⁺ = ((3 − γ)p − p⁻ + α f_int + β f_ext)/(2 − γ), γ = 1 − c
/// - semi_implicit:     [(1 + α)I − αW] p⁺ = p + (1 − c)(p − p⁻) + α L(r, d, φ*) n + β f_ext,
///   W the ε̃-averaging matrix (uniform: symmetric, solved by conjugate gradients, warm start).
/// Updates are synchronous (Jacobi): the result does not depend on the vertex order.
/// Globally constrained deformation: each iteration fits T ∈ {rigid, similarity, affine} to the
/// pairs (p_i, p_i + f_ext,i) of vertices that found a boundary and blends
/// λ(α f_int + β f_ext) + (1 − λ)(T(p_i) − p_i). The default schedule runs
/// rigid → similarity → affine → local (λ = 0, 0, 0, then 0.3, 0.6, 1), each stage until the
/// fit residual changes by less than 0.1% or `stage_iterations` pass.
/// The per-iteration displacement is clamped to `max_step_mm` (no proof of stability exists for
/// the nonlinear normal terms). Stops when the largest displacement stays below `tolerance_mm` for
/// 3 iterations in the final stage, or — when `mean_tolerance_mm` > 0 — when the mean displacement
/// does. The second rule is for noisy images: a nearest-first line search on a discrete sample
/// grid lets a few isolated vertices cycle between two neighbouring samples forever (measured on
/// the 256³ noisy ellipsoid of bench/deform_bench: mean 0.01 mm, max 0.23 mm per iteration from
/// iteration 70 to 400, Dice unchanged), so the max rule never fires there.
///
/// Cost per iteration: O(V·(1 + |Q_s|)) for geometry and internal forces plus the external force
/// (a line scan: O(V·range/step) trilinear samples at most, fewer where the gradient search's
/// masks prune lines far from any edge). An explicit or implicit-damping step with a per-vertex
/// force (the gradient search) is two passes over fixed chunks of 128 vertices: geometry and
/// external force, chunk by chunk; then one pass that computes the internal force of a chunk and
/// at once its update into a second position buffer (swapped in at the end, so every vertex
/// still sees its neighbours' old positions: synchronous). Outside global stages both passes run
/// in one parallel region (parallel_phases: one fork and join per step, a barrier between the
/// passes, each thread on the same chunks in both); a global stage fits its transform between
/// them, serially. bench/deform_bench BM_Phases gives the split on the 256³ ellipsoid; at 9.68k
/// vertices, one thread, about half of a step is the search (memory-bound: its trilinear reads
/// of the 200 MB gradient field), a quarter the geometry, an eighth the internal forces. The
/// sums of the trace are reduced in chunk order, so the result is bit-identical for any thread
/// count.
///
/// Vertex numbering: the deformer works on a copy of the mesh whose vertices are sorted along
/// the slowest memory axis of the force's image grid (ExternalForce::grid(); without one, the
/// longest axis of the mesh's bounding box). Consecutive vertices then read nearby voxels, and
/// the chunks a thread runs form a slab of the surface: its border with the other threads'
/// slabs, where one core reads what another wrote, is a short ring instead of a scatter over the
/// whole surface. bench/deform_bench BM_ThreadSpeedup measures the effect (2k vertices, two
/// threads). mesh() gives the result in the caller's numbering. The order depends only on the
/// initial mesh and the grid, never on the thread count. A vertex's update reads only its
/// neighbours, so the positions do not depend on the numbering (explicit and implicit-damping:
/// bit for bit; semi-implicit: to the solver's tolerance); the trace's sums are added in another
/// order, so their last bits may differ.

#include "anatomesh/core/parallel.hpp"
#include "anatomesh/core/progress.hpp"
#include "anatomesh/deform/simplex_forces.hpp"
#include "anatomesh/register/transforms.hpp"

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace anatomesh {

enum class Scheme { explicit_euler, implicit_damping, semi_implicit };
Scheme parse_scheme(std::string_view name); ///< "explicit", "implicit-damping", "semi-implicit"

/// One stage of the local-to-global schedule: transform class (none = purely local) and λ.
struct DeformStage {
  std::optional<TransformClass> transform;
  double locality = 1.0; ///< λ ∈ [0, 1]
};
/// Parses "rigid,similarity,affine,local" (local expands to affine λ 0.3, affine λ 0.6, local λ 1).
std::vector<DeformStage> parse_schedule(std::string_view text);

struct SimplexDeformOptions {
  Scheme scheme = Scheme::explicit_euler;
  double alpha = 0.3;   ///< internal force weight, > 0 (explicit: < 2 − damping)
  double beta = 0.5;    ///< external force weight, (0, 1]
  double damping = 0.35; ///< c ∈ [0, 1]
  InternalForceOptions internal{};
  int rigidity = 1;     ///< neighbourhood size s ≥ 1 for C2/G2
  int iterations = 300; ///< maximum iterations of the final (local) stage, ≥ 1
  int stage_iterations = 20; ///< maximum iterations of each global stage
  double tolerance_mm = 1e-3; ///< stop when the max displacement (mm) stays below this, ≥ 0
  /// Also stop when the mean displacement (mm) stays below this for 3 iterations; 0 = off.
  double mean_tolerance_mm = 0.0;
  double max_step_mm = 1.0;
  /// Prevent self-intersections of the surface (to_triangles) by step halving after every step
  /// (simplex_collision.hpp); the initial mesh must be free of them.
  bool prevent_self_intersection = false;
  int collision_halvings = 5; ///< halvings of a colliding vertex's move before it is frozen, [0, 30]
  std::vector<DeformStage> schedule{{std::nullopt, 1.0}}; ///< default: local only
};

struct DeformIteration {
  int iteration = 0, stage = 0;
  double mean_displacement_mm = 0, max_displacement_mm = 0;
  double external_energy = 0;   ///< mean |f_ext|² over vertices that found a boundary (mm²)
  double found_fraction = 0;
  Mat4d transform = Mat4d::Identity(); ///< the global fit of this iteration (identity if none)
  std::int64_t collisions_halved = 0; ///< moves halved by self-intersection prevention
  std::int64_t collisions_frozen = 0; ///< vertices it kept in place
};

class SimplexDeformer {
public:
  /// `force` may be null (internal forces only); it must outlive the deformer. Throws
  /// ParameterError for bad options.
  SimplexDeformer(SimplexMesh mesh, const ExternalForce* force, SimplexDeformOptions opt);

  /// Sets the reference shape for shape memory / the shape prior (default: the initial mesh),
  /// one entry per vertex in the numbering of the mesh given to the constructor.
  void set_reference(const SimplexReference& ref);

  /// One iteration of the current stage. Returns its trace record.
  DeformIteration step();
  /// Runs the whole schedule; returns true when the final stage converged.
  bool run(Progress& progress = Progress::none());

  /// The current mesh, numbered as the mesh given to the constructor (its positions are copied
  /// from the working copy on the first call after a step; not to be called while step() runs).
  const SimplexMesh& mesh() const;
  const std::vector<DeformIteration>& trace() const { return trace_; }
  int iterations_done() const { return static_cast<int>(trace_.size()); }
  bool converged() const { return converged_; }

private:
  /// Solves [(1 + a)I − aW] x = rhs per coordinate, warm-started from and written to `out`.
  void solve_semi_implicit(const std::vector<Vec3d>& rhs, double alpha_eff, std::vector<Vec3d>& out);

  /// The working copy, numbered for locality: its vertex j is vertex order_[j] of the input.
  SimplexMesh mesh_;
  std::vector<std::int32_t> order_;
  /// The input mesh, whose positions mesh() refreshes from mesh_ when a step has moved them.
  mutable SimplexMesh out_;
  mutable bool out_stale_ = false;
  const ExternalForce* search_;
  SimplexDeformOptions opt_;
  Neighborhoods nbh_;
  SimplexReference reference_;
  std::vector<Vec3d> prev_;
  SimplexGeometry geom_;
  std::vector<Vec3d> f_int_, f_ext_;
  std::vector<Vec3d> next_, rhs_, from_, to_; ///< per-iteration buffers, allocated once
  std::vector<std::uint8_t> found_;
  /// The passes of a step run the same chunks of vertices on the same threads, step after step
  /// (scheduling only).
  std::unique_ptr<ParallelAffinity> affinity_ = std::make_unique<ParallelAffinity>();
  std::vector<DeformIteration> trace_;
  std::size_t stage_ = 0;
  int stage_iter_ = 0, quiet_iters_ = 0;
  double last_residual_ = -1;
  bool converged_ = false;
};

} // namespace anatomesh
