#pragma once
/// \file
/// EM tissue classification with a multiplicative gain (bias) field, after Wells, Grimson,
/// Kikinis & Jolesz, "Adaptive segmentation of MRI data", IEEE TMI 15(4), 1996, with the class
/// parameters re-estimated as in Van Leemput et al. 1999.
///
/// Method. In the log domain Y = log I the bias is additive, Y = X + β, with β smooth. Each class
/// j is Gaussian, N(μ_j, σ_j²), with prior p_j. One iteration (`step()`):
///  1. E-step: posteriors W_ij ∝ p_j G_σj(Y_i − β_i − μ_j), normalised over j;
///  2. classes: μ_j, σ_j², p_j from the W-weighted, bias-corrected samples Y − β;
///  3. bias: mean residual R_i = Σ_j W_ij (Y_i − μ_j)/σ_j² and inverse mean covariance
///     Ψ_i = Σ_j W_ij/σ_j²; β = F[R]/F[Ψ], F a Gaussian low-pass of `bias_smoothness_mm` (mm,
///     honouring anisotropic spacing) applied by normalised convolution inside the mask, so that
///     the filter never mixes in the background;
///  4. gauge: β is shifted to zero mean over the mask (the gain is known up to a constant factor,
///     which the class means absorb).
/// It stops when max|Δβ| < `tolerance` (and the label change fraction < 1e-4) or after
/// `max_iterations`. Initialisation: 1D k-means on Y (centres at quantiles) or multi-Otsu.
///
/// Complexity: O(N·K) per iteration plus the smoothing, which runs on a grid coarsened by blocks
/// of about σ/3 mm (the block average changes the filter by a variance of (σ/3)²/12, < 1%), so
/// it costs O(N) with a small constant whatever σ.
///
/// Degenerate cases: an empty mask (InputError), a constant image or K greater than the number of
/// distinct intensities (ParameterError naming --classes), non-positive intensities inside the
/// mask (clamped to 1e-3 × the mask's median before the log), a class that loses all its voxels
/// (its σ is floored at 1e-3 of the log range; it keeps a tiny prior).
///
/// Advice: K = 3 for brain (CSF, grey, white) inside a brain mask; σ_F ≈ 30 mm for real MR
/// (smaller, ~1/4 of the object size, for small phantoms); 10–30 iterations. Classes are
/// numbered 1..K by increasing mean intensity.

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <vector>

namespace anatomesh {

enum class EmInit { kmeans, otsu };

struct EmOptions {
  int classes = 3;                  ///< K, 2..16
  int max_iterations = 30;          ///< 1..1000
  double tolerance = 1e-3;          ///< stop when max |Δβ| (log units) falls below; > 0
  double bias_smoothness_mm = 30;   ///< σ of the low-pass F in mm; > 0 (0 < σ ≤ 1e4)
  bool estimate_bias = true;        ///< false: plain Gaussian-mixture EM
  EmInit init = EmInit::kmeans;
  bool probabilities = false;       ///< also return per-class posterior maps
};

struct EmClass {
  double mean_log = 0, sigma_log = 0, prior = 0;
  double mean = 0;                  ///< exp(mean_log): the class intensity without bias
};

struct EmResult {
  Image<std::uint8_t> labels;              ///< 0 outside the mask, 1..K by increasing intensity
  std::vector<Image<float>> probabilities; ///< when requested: K maps of W_ij (0 outside)
  Image<float> bias_field;                 ///< estimated gain exp(β) (1 where undefined)
  Image<float> corrected;                  ///< I / gain
  std::vector<EmClass> classes;
  int iterations = 0;
  bool converged = false;
  double last_change = 0;                  ///< max |Δβ| of the last iteration
};

/// Stateful EM segmenter (`step()` one iteration; `run()` until convergence).
class EmSegmenter {
public:
  /// \param mask optional (nullptr: every voxel with a finite value > 0).
  /// \throw InputError empty mask or NaN inside it; ParameterError bad options or K too large.
  EmSegmenter(const Image<float>& image, const Image<std::uint8_t>* mask,
              const EmOptions& options = {});

  /// One EM iteration; returns max |Δβ|.
  double step();
  /// Iterates until convergence or max_iterations, reporting progress.
  EmResult run(Progress& progress = Progress::none());
  /// The current result (labels, fields, classes).
  EmResult result() const;

  const std::vector<EmClass>& classes() const { return classes_; }

private:
  void e_step();
  void update_classes();
  double update_bias();

  ImageGeometry geometry_;
  EmOptions options_;
  std::vector<std::int64_t> index_;   // voxel offsets inside the mask
  std::vector<double> y_;             // log intensity per masked voxel
  std::vector<double> beta_;          // log bias per masked voxel
  std::vector<float> beta_full_;      // log bias on the whole grid (0 where undefined)
  std::vector<float> w_;              // posteriors, K per masked voxel
  std::vector<EmClass> classes_;
  const Image<float>* image_ = nullptr;
  int iterations_ = 0;
  bool converged_ = false;
  double last_change_ = 0;
};

/// Convenience: EmSegmenter(image, mask, options).run(progress).
EmResult em_segment(const Image<float>& image, const Image<std::uint8_t>* mask,
                    const EmOptions& options = {}, Progress& progress = Progress::none());

} // namespace anatomesh
