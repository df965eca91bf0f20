#pragma once
// Elementary functions for the per-vertex passes of the simplex deformer, where the simplex angle
// is small almost everywhere (|φ| ≈ edge length / curvature radius: 0.02–0.1 rad on the meshes of
// bench/deform_bench). On a small argument a truncated Taylor series is exact to the last bits of
// a double and costs a handful of multiply-adds, where the general libm routines (atan2, sincos)
// cost 40–80 cycles each; larger arguments fall back to libm. Both paths are deterministic, so
// results stay identical for any thread count. The series' coefficients are multiplied, never
// divided by (z · (1/3) instead of z / 3, within an ulp of each other): a division costs 4–5
// cycles of the divider's throughput where a multiplication costs one, and these passes are
// bound by the divider.

#include <cmath>

namespace anatomesh::detail {

/// atan2(y, x). For x > 0 and |y| ≤ x/8, the series t − t³/3 + … − t¹⁷/17 of atan(t), t = y/x;
/// the first omitted term t¹⁹/19 is below 1e-18 |t|, i.e. under a tenth of an ulp.
inline double simplex_atan2(double y, double x) {
  if (x > 0 && std::abs(y) <= 0.125 * x) {
    const double t = y / x, z = t * t, z2 = z * z, z4 = z2 * z2;
    // Estrin's scheme over z: p = Σ_k (−1)^k z^k / (2k + 1), k = 0..8.
    const double p01 = 1.0 - z * (1.0 / 3.0), p23 = 1.0 / 5.0 - z * (1.0 / 7.0);
    const double p45 = 1.0 / 9.0 - z * (1.0 / 11.0), p67 = 1.0 / 13.0 - z * (1.0 / 15.0);
    const double p = (p01 + z2 * p23) + z4 * ((p45 + z2 * p67) + z4 * (1.0 / 17.0));
    return t * p;
  }
  return std::atan2(y, x);
}

/// sin φ and cos φ. For |φ| ≤ 1/2, the series to φ¹⁵ and φ¹⁶ (first omitted terms below 1e-20).
inline void simplex_sincos(double phi, double& s, double& c) {
  if (std::abs(phi) <= 0.5) {
    const double z = phi * phi, z2 = z * z, z4 = z2 * z2;
    // sin: φ Σ_k (−1)^k z^k / (2k + 1)!, k = 0..7; cos: Σ_k (−1)^k z^k / (2k)!, k = 0..8.
    const double s01 = 1.0 - z * (1.0 / 6.0), s23 = 1.0 / 120.0 - z * (1.0 / 5040.0);
    const double s45 = 1.0 / 362880.0 - z * (1.0 / 39916800.0);
    const double s67 = 1.0 / 6227020800.0 - z * (1.0 / 1307674368000.0);
    s = phi * ((s01 + z2 * s23) + z4 * (s45 + z2 * s67));
    const double c01 = 1.0 - z * 0.5, c23 = 1.0 / 24.0 - z * (1.0 / 720.0);
    const double c45 = 1.0 / 40320.0 - z * (1.0 / 3628800.0);
    const double c67 = 1.0 / 479001600.0 - z * (1.0 / 87178291200.0);
    c = (c01 + z2 * c23) + z4 * ((c45 + z2 * c67) + z4 * (1.0 / 20922789888000.0));
    return;
  }
  s = std::sin(phi);
  c = std::cos(phi);
}

/// The signed height L(r, d, φ) from sin φ and cos φ (see simplex_height in simplex_mesh.hpp).
inline double simplex_height_sc(double r, double d, double s, double c) {
  double k = r * r - d * d;
  double arg = r * r * c * c + k * s * s;
  if (arg < 0) { // only possible when d > r: clamp d to 0.999 r (ALGORITHMS §5 pitfall)
    d = 0.999 * r;
    k = r * r - d * d;
    arg = r * r * c * c + k * s * s;
  }
  const double den = std::sqrt(arg) + r * c;
  if (!(std::abs(den) > 1e-300)) return 0.0;
  return k * s / den;
}

} // namespace anatomesh::detail
