#pragma once
// Geometric multigrid for the cell-centred reaction–diffusion operator of the GVF steady state,
//   A u = c u − μ ∇²_h u   (Neumann borders, 7-point / 5-point Laplacian with the spacing),
// on tensor grids of any size (odd, non-power-of-two) and any spacing.
//
// Each level is written in finite-volume ("integrated") form, in units of the finest cell volume:
//   (A u)_p = c_p u_p + Σ_faces T_f (u_p − u_q),   T_f = μ · area_f / (dist_f · vol_0),
// so that level 0 is exactly c − μ∇²_h with c = |∇f|² (the operator of the explicit scheme and of
// CG). A coarse cell merges two cells along each coarsened axis (the last one of an odd axis keeps
// one); its width is the sum of its children's, its centre the middle of its extent.
// - Coarsening: an axis is halved only when its spacing is within √2 of the finest spacing among
//   the axes still longer than one cell (semi-coarsening), so that 1 × 1 × 2.5 mm coarsens x and y
//   first, until the grid is near isotropic, and point smoothing stays effective.
// - Prolongation P: linear interpolation between coarse cell centres along each axis (weights
//   3/4, 1/4 for a full pair; constant beyond the first and last centres: Neumann), tensor product
//   (trilinear). Restriction R = Pᵀ (the cell-centred full weighting, not normalised: the coarse
//   equations are integrated ones).
// - Coarse operator: rediscretisation of the diffusion on the coarse cells with the restricted
//   (lumped Galerkin) reaction coefficient c_c = Pᵀ c, so that Pᵀ A P and A_c agree on constants.
//   Every level is symmetric, R = Pᵀ, and the smoother is symmetric (red–black before, black–red
//   after), so one cycle from zero is a symmetric positive definite preconditioner for CG.
// - Cycle: W (two coarse corrections) where the coarse level has ≤ 1/4 of the cells, V where
//   only one axis was halved (so the work stays O(N)). With V-cycles the factor per cycle grew
//   with the depth on shell-like |∇f|² (0.35 at 32³, 0.47 at 64³, 0.57 at 128³): the lumped,
//   rediscretised coarse operators are not exactly Galerkin. W-cycles: ≈ 0.25 at 64³ and 128³.
// - Smoother: red–black Gauss–Seidel by parity of i + j + k; each colour is a parallel_for over
//   rows, whose updates are independent, so the result does not depend on the thread count.
// - Coarsest level (≤ 512 cells, or nothing left to coarsen): dense LDLᵀ factorisation.
// Cost: O(N) per cycle (≈ 8 passes over the fine grid, 4/3 of that for a 3D W-cycle); the
// residual falls by ≈ 0.25 per cycle (≈ 0.07 for smooth |∇f|²) independent of N, about 10 cycles
// for tolerance 1e-6; as a CG preconditioner ≈ 0.05 per iteration.
// Degenerate case: c ≡ 0 (no edges) makes A singular (pure Neumann); callers handle it (the
// solution is then u = 0 because the right-hand side c ∇f is 0).
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

namespace anatomesh::detail {

class GvfMultigrid {
public:
  /// Builds the hierarchy. `size` and `spacing` (mm) of the fine grid (size[2] = 1 for 2D), `c`
  /// the fine reaction coefficient (|∇f|², kept by pointer: it must outlive this object), μ > 0.
  GvfMultigrid(const std::array<std::int64_t, 3>& size, const std::array<double, 3>& spacing,
               const float* c, double mu, int smoothing_steps);
  ~GvfMultigrid();
  GvfMultigrid(const GvfMultigrid&) = delete;
  GvfMultigrid& operator=(const GvfMultigrid&) = delete;

  /// One multigrid cycle (W where the coarse grid has ≤ 1/4 of the cells, else V) on A u = rhs at
  /// the fine level, improving `u` in place (fine-grid arrays). Symmetric in its action on rhs.
  void cycle(const double* rhs, double* u);
  /// ‖rhs − A u‖₂ on the fine level (deterministic reduction; uses an internal scratch array).
  double residual_norm(const double* rhs, const double* u);
  /// out = A u on the fine level.
  void apply(const double* u, double* out) const;
  /// Number of levels, and the size of level `l`.
  int levels() const;
  std::array<std::int64_t, 3> level_size(int l) const;

  struct Level;

private:
  std::vector<std::unique_ptr<Level>> levels_;
  const float* c0_;
  int nu_;
  void level_cycle(int l, const double* rhs, double* u);
};

} // namespace anatomesh::detail
