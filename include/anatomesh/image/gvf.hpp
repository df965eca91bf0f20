#pragma once
/// \file
/// Gradient vector flow (Xu & Prince 1997, "Gradient vector flow: a new external force for
/// snakes", CVPR; 1998 IEEE TIP 7(3)), 2D and 3D, on anisotropic grids.
///
/// **Field.** Given an edge map f (large on edges), GVF v minimises
/// ∫ μ |∇v|² + |∇f|² |v − ∇f|², i.e. solves  μ ∇²v − b (v − ∇f) = 0  with b = |∇f|².
/// Near edges v ≈ ∇f; far from edges v is the smooth (harmonic) extension of ∇f, so it points
/// toward the edges from far away and reaches into concavities, where ∇f itself is zero.
///
/// **Solvers.** All but the explicit one solve the steady state (b − μ∇²) v = b ∇f per component,
/// a symmetric positive (semi)definite system (the explicit scheme's fixed point), from v⁰ = ∇f
/// until ‖b∇f − (b − μ∇²)v‖ ≤ `tolerance` · ‖b∇f‖; `GvfStats` reports iterations and residuals.
/// - `explicit_euler` (the paper's scheme): v ← v + Δt (μ ∇²v − b (v − ∇f)), v⁰ = ∇f, 7-point
///   (5-point in 2D) Laplacian with the spacing (mm) and Neumann (replicate) borders. Stable for
///   Δt ≤ 1 / (2 μ Σ_a 1/h_a²) (= h²/(6μ) isotropic 3D, h²/(4μ) 2D) and Δt·b ≤ 1; the default step
///   is 0.95 × that bound. O(N) per iteration, but O(n²) iterations to the steady state of an
///   n-wide image (the capture range grows like sqrt(4 μ t)).
/// - `conjugate_gradient`: Jacobi-preconditioned CG; O(n) iterations (at most `iterations`).
/// - `multigrid`: geometric multigrid W(2,2)-cycles (V where a level halves only one axis; at most
///   `cycles`): red–black Gauss–Seidel, cell-centred full-weighting restriction and trilinear
///   prolongation, coarse operators rediscretised with the restricted |∇f|², semi-coarsening of
///   the finer axes of an anisotropic grid (1 × 1 × 2.5 mm coarsens x, y first), a dense direct
///   solve on the coarsest (≤ 512 cells) grid; any size (odd, non-power-of-two). The residual
///   falls by a size-independent factor per cycle (≈ 0.25 on shell-like edge maps, ≈ 0.07 where
///   |∇f|² is smooth), so the work to a tolerance is O(N) (see src/image/detail/multigrid.hpp).
///   V-cycles were measured too: their factor grew with the grid (0.35 at 32³, 0.57 at 128³)
///   because the rediscretised coarse operators of a sharply varying |∇f|² are only close to
///   Galerkin ones; the second coarse correction of the W-cycle removes that dependence.
/// - `multigrid_cg`: CG preconditioned by one such cycle (symmetric: red–black before, black–red
///   after, R = Pᵀ), at most `cycles` iterations: ≈ 0.05 per iteration, about 30% more work per
///   iteration than a cycle. On the test grids (≈ 25k cells) tolerance 1e-9 takes 13–17 cycles,
///   8–9 MG-CG iterations and 123–139 Jacobi-CG iterations.
/// Measured (bench/filter_bench, one thread, process CPU seconds for 3 components on a shared
/// 2-core machine): 128³ at 1 × 1 × 2.5 mm, μ 0.2: 500 explicit iterations 12.9 s reach relative
/// residual 6.9e-3; to that residual multigrid takes 1.43 s (3 cycles), MG-CG 1.89 s (3
/// iterations), Jacobi-CG 6.4 s (89 iterations); to 1e-6 multigrid 2.94 s (8 cycles), MG-CG
/// 3.07 s (6 iterations). Against ITK's GradientVectorFlowImageFilter (unit grid 128³, 20
/// iterations, 12.8 s, residual 0.054) MG-CG reaches a lower residual (0.012) in 0.91 s: 14×.
/// 256³ (1 × 1 × 2.5 mm): 200 explicit iterations 47.7 s, residual 1.4e-2; to that residual
/// multigrid 9.3 s (2 cycles), MG-CG 15.4 s (2), Jacobi-CG 44.2 s (64); to 1e-6 multigrid
/// 23.1 s (8 cycles), MG-CG 20.8 s (6). ITK, unit grid 256³, 20 iterations: 92.7 s for residual
/// 0.054, MG-CG 12.4 s for 0.013 (7.5×).
///
/// **Units.** ∇f is computed by central differences in mm along the index axes (the edge map is
/// first divided by its maximum when `normalize_edge_map`, the usual advice so that μ and Δt are
/// transferable), the diffusion runs in those axes, and the result is rotated into world (LPS)
/// coordinates unless `frame` says otherwise (the PDE is rotation invariant).
///
/// **Parameters.** μ = 0.1–0.3 (larger for noisy images) in mm²-scaled units; explicit iterations
/// ~ (capture range in mm)² / (4 μ Δt); for the steady state use `multigrid` or `multigrid_cg`
/// (tolerance 1e-4 to 1e-6 is ample: the field is a force, not a measurement). Memory: multigrid
/// ≈ 4 doubles per voxel (+1/7 for the coarse levels), MG-CG and CG ≈ 6–7.

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/filters.hpp"

#include <array>

namespace anatomesh {

enum class GvfSolver { explicit_euler, conjugate_gradient, multigrid, multigrid_cg };

struct GvfOptions {
  /// Regularisation μ (> 0, ≤ 1e6).
  double mu = 0.2;
  /// Explicit iterations (1 … 1e6), or the CG iteration cap.
  int iterations = 100;
  /// Explicit time step; 0 = 0.95 × the stability bound. Rejected above the bound.
  double time_step = 0.0;
  GvfSolver solver = GvfSolver::explicit_euler;
  /// CG / multigrid: stop when ‖r‖ ≤ tolerance · ‖b ∇f‖ (per component), in (0, 1).
  double tolerance = 1e-6;
  /// multigrid: V-cycle cap; multigrid_cg: iteration cap (1 … 10000).
  int cycles = 100;
  /// Divide f by max |f| first (so ∇f is in 1/mm units of a [0,1] map).
  bool normalize_edge_map = true;
  GradientFrame frame = GradientFrame::world;
};

/// What a solve did, per component (index axes; unused components 0).
struct GvfStats {
  /// Explicit or CG iterations, or V-cycles, per component.
  std::array<int, 3> iterations{0, 0, 0};
  /// Final ‖b∇f − (b − μ∇²)v‖ / ‖b∇f‖ per component, of the solver's double-precision iterate
  /// (CG: its recursive residual); the returned float field adds its rounding, ≈ 1e-7 relative
  /// (see gvf_relative_residual). Explicit: of the returned field.
  std::array<double, 3> relative_residual{0, 0, 0};
  /// Multigrid levels (1 for the other solvers).
  int levels = 1;
  /// All components reached `tolerance` (always false for the explicit scheme, which has none).
  bool converged = false;
};

/// The explicit scheme's stable time step bound 1 / (2 μ Σ_a 1/h_a²) over the image's axes.
double gvf_stable_time_step(const ImageGeometry& g, double mu);

/// GVF of the edge map `edge_map`. \throw ParameterError naming `mu`, `iterations`, `time_step`,
/// `tolerance` or `cycles`; InputError for a 4D or empty image or a non-finite edge map.
VectorImage gradient_vector_flow(ImageView<const float> edge_map, const GvfOptions& opt = {},
                                 Progress& progress = Progress::none());

/// GVF from a given initial gradient field `grad` (components along the index axes, in 1/mm): the
/// core iteration, exposed so that tests can feed ITK's GradientVectorFlowImageFilter the same
/// input. The result is along the index axes.
VectorImage gradient_vector_flow_from_gradient(const VectorImage& grad, const GvfOptions& opt = {},
                                               Progress& progress = Progress::none());
/// The same, filling `stats`.
VectorImage gradient_vector_flow_from_gradient(const VectorImage& grad, const GvfOptions& opt,
                                               GvfStats& stats,
                                               Progress& progress = Progress::none());
/// `gradient_vector_flow`, filling `stats`.
VectorImage gradient_vector_flow(ImageView<const float> edge_map, const GvfOptions& opt,
                                 GvfStats& stats, Progress& progress = Progress::none());

/// Steady-state residual of a field `v` (index axes, as returned by
/// gradient_vector_flow_from_gradient) for the gradient `grad`: the largest over components of
/// ‖b∇f − (b − μ∇²)v‖₂ / ‖b∇f‖₂, b = |∇f|² (0 for a component with b∇f = 0 and v = 0).
/// \throw ParameterError for μ; InputError when the geometries differ.
double gvf_relative_residual(const VectorImage& grad, const VectorImage& v, double mu);

} // namespace anatomesh
