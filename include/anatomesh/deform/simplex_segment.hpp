#pragma once
/// \file
/// Model-based segmentation with a 2-simplex mesh, coarse-to-fine (ALGORITHMS.md §8).
///
/// Levels l = L−1 … 0: the gradient field is computed at σ_l = σ·2^l, the search range is
/// D_l = D·2^l and the rigidity s_l = s + l; the mesh starts at the resolution it is given and is
/// globally refined (dual → 1-to-4 subdivision → dual, about ×4 vertices) between levels until it
/// reaches `target_vertices`. The global-to-local schedule runs on the coarsest level only; finer
/// levels deform locally. Robust to distant initialisations that a single level misses.

#include "anatomesh/core/progress.hpp"
#include "anatomesh/deform/simplex_deformer.hpp"

namespace anatomesh {

struct SimplexSegmentOptions {
  int levels = 1;             ///< 1..4
  double sigma_mm = 1.0;      ///< gradient scale at the finest level, > 0
  GradientSearchOptions search{};  ///< range etc. at the finest level
  ExternalForceKind force = ExternalForceKind::gradient; ///< built per level (make_external_force)
  RegionForceOptions region{};     ///< for ExternalForceKind::region
  DistanceForceOptions distance{}; ///< for ExternalForceKind::distance
  SimplexDeformOptions deform{};   ///< schedule, forces, iterations per level
  std::size_t target_vertices = 0; ///< refine between levels up to about this many (0 = never)
};

struct SimplexSegmentResult {
  SimplexMesh mesh;
  std::vector<DeformIteration> trace; ///< all levels; `level` below gives the level of each
  std::vector<int> trace_level;
  int iterations = 0;
  bool converged = false;
  double deform_seconds = 0; ///< the deformation loops alone (no gradient computation)
};

/// Segments `image` (3D) starting from `initial`. Throws ParameterError for bad options.
SimplexSegmentResult simplex_segment(const Image<float>& image, SimplexMesh initial,
                                     const SimplexSegmentOptions& options,
                                     Progress& progress = Progress::none());

} // namespace anatomesh
