#pragma once
/// \file
/// Smoothing and differential filters on float images: Gaussian, gradient (magnitude and vector),
/// edge potential, and Perona–Malik / curvature anisotropic diffusion. All lengths are in mm:
/// the physical spacing of each axis is honoured, so an anisotropic image is filtered as the
/// continuous object it samples. 2D images (size[2] == 1) are filtered along x and y only; 4D
/// images are rejected (filter one frame at a time with `Image::frame`).
///
/// **Gaussian (recursive).** Each axis is filtered with Deriche's fourth-order recursive
/// approximation of the Gaussian and of its first derivative (Deriche 1993, INRIA RR-1893; the
/// coefficient set and normalisation of ITK's RecursiveGaussianImageFilter), a causal and an
/// anti-causal pass of 8 multiply-adds each per sample, so the cost is O(N) per axis whatever σ.
/// The coefficients are computed from σ/spacing of that axis; the gain is normalised so that a
/// constant has unit response (zeroth order) and a unit ramp has unit slope (first order).
/// **Boundary condition:** the signal is assumed constant beyond each border (it equals the
/// border sample to infinity) and the recursions are started in that steady state, exactly as ITK
/// does, so results agree with ITK's SmoothingRecursiveGaussianImageFilter to float rounding at
/// the borders too. Axes shorter than 4 samples are padded with their border value.
/// Accuracy: the recursive kernel differs from the sampled Gaussian by < 1% of the peak; for
/// σ below about 0.7 voxel the approximation degrades (as in ITK): prefer σ ≥ one voxel.
///
/// **Gradient.** With σ > 0 each component is the first-order recursive Gaussian derivative along
/// its axis (smoothed along the others), divided by the spacing: d/du_a in mm along index axis a.
/// With σ = 0, central differences (one-sided at borders, as ITK's GradientImageFilter with its
/// zero-flux boundary: (f[1]−f[0])/(2h) at the first sample). The vector field is returned in
/// **world (LPS) coordinates**, g_world = D · g_axes, as ITK's UseImageDirection default (true);
/// `GradientFrame::axes` gives the components along the index axes instead. The magnitude is
/// frame-independent because D is orthonormal.
///
/// **Anisotropic diffusion.** Explicit Perona–Malik (gradient) or curvature-driven (Whitaker &
/// Xue 2001) diffusion with the discretisation of ITK's GradientNDAnisotropicDiffusionFunction /
/// CurvatureNDAnisotropicDiffusionFunction: conductance c = exp(−|∇u|²/(2 K² ⟨|∇u|²⟩)) where
/// ⟨|∇u|²⟩ is the image mean of the squared gradient, recomputed every iteration, and K is the
/// (dimensionless) `conductance`. As in ITK, differences are divided by the spacing once, so the
/// time step is in ITK's units and is stable for Δt ≤ h_min / 2^(d+1) (d = 2 or 3); the default
/// time step is that bound. Cost: O(N) per iteration.

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/image.hpp"

#include <array>

namespace anatomesh {

/// Three float component images on one grid: a vector field (gradient, GVF).
struct VectorImage {
  /// Component images, all with the same geometry. For 2D images component 2 is zero unless the
  /// field was rotated into world coordinates by an oblique direction.
  std::array<Image<float>, 3> c;
  const ImageGeometry& geometry() const { return c[0].geometry(); }
  /// Euclidean norm of the vectors (same grid).
  Image<float> magnitude() const;
};

/// Frame in which vector components are expressed.
enum class GradientFrame {
  world, ///< LPS world axes (g = D · g_axes); ITK's UseImageDirection = true (default)
  axes,  ///< along the image's index axes i, j, k (mm)
};

struct GaussianOptions {
  /// Standard deviation in mm, the same along every axis; > 0 and finite.
  double sigma_mm = 1.0;
};

/// Gaussian smoothing (recursive, O(N) whatever σ). \throw ParameterError when σ ≤ 0 or not
/// finite (names `sigma`); InputError for an empty or 4D image.
Image<float> gaussian(ImageView<const float> in, const GaussianOptions& opt = {});

struct GradientOptions {
  /// Gaussian scale in mm; 0 = plain central differences; ≥ 0 and finite.
  double sigma_mm = 0.0;
  /// Frame of the vector components (magnitude does not depend on it).
  GradientFrame frame = GradientFrame::world;
};

/// Gradient vector field in intensity units per mm. \throw ParameterError on a bad σ.
VectorImage gradient(ImageView<const float> in, const GradientOptions& opt = {});
/// |∇(G_σ * I)| in intensity units per mm (as ITK's GradientMagnitudeRecursiveGaussian for σ > 0).
Image<float> gradient_magnitude(ImageView<const float> in, const GradientOptions& opt = {});

struct EdgePotentialOptions {
  /// Gaussian scale in mm; > 0.
  double sigma_mm = 1.0;
  /// When true, |∇(G_σ*I)| is first divided by its maximum, so P ∈ [0.5, 1] whatever the
  /// intensity units (ALGORITHMS §11 advice); when false P = 1/(1+|∇(G_σ*I)|) in raw units.
  bool normalize = false;
};

/// Edge potential P = 1/(1 + |∇(G_σ * I)|): ≈ 1 in flat regions, small on strong edges.
Image<float> edge_potential(ImageView<const float> in, const EdgePotentialOptions& opt = {});

enum class DiffusionKind {
  gradient,  ///< Perona–Malik (ITK GradientAnisotropicDiffusionImageFilter)
  curvature, ///< modified curvature diffusion (ITK CurvatureAnisotropicDiffusionImageFilter)
};

struct DiffusionOptions {
  DiffusionKind kind = DiffusionKind::gradient;
  /// Number of explicit iterations, 1 … 10000.
  int iterations = 5;
  /// Conductance K (dimensionless, relative to the mean gradient), > 0; 1 … 3 typical: lower
  /// values keep more edges.
  double conductance = 1.0;
  /// Time step in ITK units; 0 = the stable bound h_min / 2^(d+1). Must not exceed that bound.
  double time_step = 0.0;
};

/// Anisotropic diffusion. \throw ParameterError naming `iterations`, `conductance` or `time_step`.
Image<float> anisotropic_diffusion(ImageView<const float> in, const DiffusionOptions& opt = {},
                                   Progress& progress = Progress::none());

/// The largest stable time step of `anisotropic_diffusion` for this grid: h_min / 2^(d+1).
double diffusion_stable_time_step(const ImageGeometry& g);

} // namespace anatomesh
