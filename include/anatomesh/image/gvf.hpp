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
/// **Solvers.**
/// - `explicit_euler` (the paper's scheme): v ← v + Δt (μ ∇²v − b (v − ∇f)), v⁰ = ∇f, 7-point
///   (5-point in 2D) Laplacian with the spacing (mm) and Neumann (replicate) borders. Stable for
///   Δt ≤ 1 / (2 μ Σ_a 1/h_a²) (= h²/(6μ) isotropic 3D, h²/(4μ) 2D) and Δt·b ≤ 1; the default step
///   is 0.95 × that bound. O(N) per iteration; the capture range grows like sqrt(4 μ t).
/// - `conjugate_gradient`: the steady state (b − μ∇²) v = b ∇f, a symmetric positive
///   (semi)definite system, solved per component by Jacobi-preconditioned CG from v⁰ = ∇f until
///   the relative residual < `tolerance`. Converges in O(n) iterations for an n-wide image where
///   the explicit scheme needs O(n²): use it for large images or a wide capture range.
///
/// **Units.** ∇f is computed by central differences in mm along the index axes (the edge map is
/// first divided by its maximum when `normalize_edge_map`, the usual advice so that μ and Δt are
/// transferable), the diffusion runs in those axes, and the result is rotated into world (LPS)
/// coordinates unless `frame` says otherwise (the PDE is rotation invariant).
///
/// **Parameters.** μ = 0.1–0.3 (larger for noisy images) in mm²-scaled units; explicit iterations
/// ~ (capture range in mm)² / (4 μ Δt).

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/filters.hpp"

namespace anatomesh {

enum class GvfSolver { explicit_euler, conjugate_gradient };

struct GvfOptions {
  /// Regularisation μ (> 0, ≤ 1e6).
  double mu = 0.2;
  /// Explicit iterations (1 … 1e6), or the CG iteration cap.
  int iterations = 100;
  /// Explicit time step; 0 = 0.95 × the stability bound. Rejected above the bound.
  double time_step = 0.0;
  GvfSolver solver = GvfSolver::explicit_euler;
  /// CG: stop when ‖r‖ ≤ tolerance · ‖b ∇f‖ (per component).
  double tolerance = 1e-6;
  /// Divide f by max |f| first (so ∇f is in 1/mm units of a [0,1] map).
  bool normalize_edge_map = true;
  GradientFrame frame = GradientFrame::world;
};

/// The explicit scheme's stable time step bound 1 / (2 μ Σ_a 1/h_a²) over the image's axes.
double gvf_stable_time_step(const ImageGeometry& g, double mu);

/// GVF of the edge map `edge_map`. \throw ParameterError naming `mu`, `iterations`, `time_step` or
/// `tolerance`; InputError for a 4D or empty image or a non-finite edge map.
VectorImage gradient_vector_flow(ImageView<const float> edge_map, const GvfOptions& opt = {},
                                 Progress& progress = Progress::none());

/// GVF from a given initial gradient field `grad` (components along the index axes, in 1/mm): the
/// core iteration, exposed so that tests can feed ITK's GradientVectorFlowImageFilter the same
/// input. The result is along the index axes.
VectorImage gradient_vector_flow_from_gradient(const VectorImage& grad, const GvfOptions& opt = {},
                                               Progress& progress = Progress::none());

} // namespace anatomesh
