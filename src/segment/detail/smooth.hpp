#pragma once
// Normalised Gaussian low-pass on a block-coarsened grid (for smooth fields such as a bias).
#include "anatomesh/image/geometry.hpp"

#include <array>
#include <cstdint>
#include <vector>

namespace anatomesh::detail {

/// F[num] and F[den] on a grid coarsened by blocks of ~σ/3 mm per axis, F a Gaussian of σ mm
/// (per-axis spacing honoured, zero padding). Sampled back by trilinear interpolation.
struct CoarseLowpass {
  std::array<std::int64_t, 3> block{1, 1, 1}, cells{1, 1, 1};
  std::vector<double> num, den;
  double den_max = 0;
  bool empty() const { return num.empty(); }
};

/// Builds the coarse filtered grids from samples at sorted voxel offsets `index` (first frame of
/// `g`) with values num[n], den[n]. Deterministic for any thread count.
CoarseLowpass coarse_lowpass(const ImageGeometry& g, const std::vector<std::int64_t>& index,
                             const std::vector<double>& num, const std::vector<double>& den,
                             double sigma_mm);

/// F[num]/F[den] at the voxels `index` (0 where F[den] ≤ 1e-9·max F[den]).
void sample_lowpass(const CoarseLowpass& f, const ImageGeometry& g,
                    const std::vector<std::int64_t>& index, std::vector<double>& out);

/// F[num]/F[den] on the whole first frame of `g`, minus `offset`, as float (0 where undefined).
std::vector<float> sample_lowpass_full(const CoarseLowpass& f, const ImageGeometry& g,
                                       double offset);

} // namespace anatomesh::detail
