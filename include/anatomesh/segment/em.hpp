#pragma once
/// \file
/// EM tissue classification with a multiplicative gain (bias) field, after Wells, Grimson,
/// Kikinis & Jolesz, "Adaptive segmentation of MRI data", IEEE TMI 15(4), 1996, with the class
/// parameters re-estimated as in Van Leemput et al. 1999.
///
/// Method. In the log domain Y = log I the bias is additive, Y = X + β, with β smooth. Each class
/// j has mean m_j, standard deviation s_j and prior p_j. One iteration (`step()`):
///  1. E-step: posteriors W_ij ∝ p_j G_sj(x_i − m_j) on the bias-corrected intensity
///     x_i = exp(Y_i − β_i), normalised over j;
///  2. classes: m_j, s_j², p_j from the W-weighted corrected samples x; during the first
///     `tied_variance_iterations` all classes share the pooled σ (a soft k-means warm-up);
///  3. bias (Wells' estimator, log domain): mean residual R_i = Σ_j W_ij (Y_i − log m_j)/σ_j² and
///     inverse mean covariance Ψ_i = Σ_j W_ij/σ_j² with the log-domain class σ_j = s_j/m_j (delta
///     method); β = F[R]/F[Ψ], F a Gaussian low-pass of `bias_smoothness_mm` (mm, honouring
///     anisotropic spacing) applied by normalised convolution inside the mask, so that the filter
///     never mixes in the background;
///  4. gauge: β is shifted to zero mean over the mask (the gain is known up to a constant factor,
///     which the class means absorb).
/// Departure from Wells: the class likelihoods are Gaussian in the corrected *linear* intensity,
/// not in log intensity. MR noise is additive in intensity, so in the log domain a dark class
/// (CSF) becomes wide and left-skewed; at SNR ≲ 5 a log-domain mixture prefers to split CSF in
/// two and merge grey with white (measured on 64³ brain3, noise σ 6: Dice 0.29 / 0.00 / 0.63,
/// against 1.00 / 0.995 / 0.995 with linear classes). The bias stays multiplicative and is estimated in the
/// log domain as in Wells.
/// It stops when max|Δβ| and max|Δ log m_j| fall below `tolerance` (after the warm-up) or after
/// `max_iterations`.
///
/// Final labels (`result()`), two departures from argmax W, both measured on the brain3 phantom
/// with partial volume (the exact labels are those of the voxel centres before the blur):
///  - Rule: by default (`EmLabelRule::nearest_mean`) the data term uses the pooled σ and equal
///    priors, so without the spatial prior a voxel goes to the nearest corrected class mean. A
///    voxel centre at signed distance d from a boundary between classes a and b has, under a
///    symmetric PSF, the intensity m_a + (m_b − m_a)·Φ(d/σ_psf): the label changes exactly at
///    the midpoint of the two means. The fitted per-class σ_j and p_j (widened by partial
///    volume and, for the outer class, by the mix with the background) shift that boundary;
///    the Gaussian class model does not describe partial-volume voxels. Mean Dice without the
///    spatial prior, nearest mean against posterior: 0.9771 / 0.9753 (64³ test phantom),
///    0.9853 / 0.9848 (256³ bench phantom).
///  - Spatial prior: a Potts model in the mean-field approximation (Van Leemput et al., IEEE
///    TMI 18(10), 1999; Zhang 1992): q_ij ∝ exp(D_ij + λ Σ_n c_n q_nj) over the 6-neighbours
///    n inside the mask, `mrf_iterations` Jacobi sweeps (each reads only the previous sweep,
///    so the result does not depend on the thread count); labels are argmax q. It removes the
///    noise errors in pure tissue and smooths the ragged partial-volume band: with λ = 1 the
///    mean Dice goes 0.9771 → 0.9867 (64³) and 0.9853 → 0.9922 (256³, gain σ 12 mm). Only the
///    final labels see it: the fit (classes, gain) and the probability maps stay those of the
///    independent mixture. A large λ smooths away thin structures (it shortens boundaries);
///    λ ≲ 1 is a light prior (on the real T1 of the ITK examples 84 % of the voxels agree
///    with ITK's k-means classes).
/// Tried and not kept: down-weighting partial-volume voxels (by (Σ_j W_ij²)^γ) in the gain
/// estimate made the gain worse (64³: RMS 3.11 % → 3.18 / 3.26 / 3.35 % for γ = 1, 2, 4) and
/// the Dice lower. Initialisation: 1D k-means on the intensities (centres evenly spread over
/// the 0.5–99.5 % range) or multi-Otsu.
///
/// Complexity: O(M·K) per iteration for M masked voxels (the final labels add O(6·M·K) per
/// mean-field sweep and a grid-sized int32 slot map) (nothing per iteration touches the rest
/// of the grid) plus the smoothing, which runs on a grid coarsened by blocks of about σ/3 mm
/// (the block average changes the filter by a variance of (σ/3)²/12, < 1%), so it costs O(M)
/// with a small constant whatever σ; the whole-grid gain is interpolated once, in `result()`.
///
/// Degenerate cases: an empty mask (InputError), a constant image or K greater than the number of
/// distinct intensities (ParameterError naming --classes), non-positive intensities inside the
/// mask (clamped to 1e-3 × the mask's median before the log), a class that loses all its voxels
/// (its σ is floored at 1e-3 of the intensity range; it keeps a tiny prior).
///
/// Advice: K = 3 for brain (CSF, grey, white) inside a brain mask; σ_F ≈ 30 mm for real MR
/// (smaller, ~1/4 of the object size, for small phantoms; at 256³ brain3 12 mm recovers the gain
/// to 1.4 % RMS against 3.1 % at 20 mm); 10–30 iterations; λ 0.5–1 with 3 sweeps, 0 to get
/// the voxelwise labels. Classes are
/// numbered 1..K by increasing mean intensity.

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <memory>
#include <vector>

namespace anatomesh {

namespace detail {
struct CoarseLowpass;
}

enum class EmInit { kmeans, otsu };

/// How the final hard labels are read from the fitted model.
enum class EmLabelRule {
  /// argmax of the EM posteriors W (per-class σ_j and priors p_j).
  posterior,
  /// Equal variance (the pooled σ) and equal priors: without the spatial prior this is the
  /// nearest bias-corrected class mean, i.e. boundaries at the midpoints between adjacent means,
  /// the Bayes boundary for partial-volume voxels under a symmetric blur.
  nearest_mean,
};

struct EmOptions {
  int classes = 3;                  ///< K, 2..16
  int max_iterations = 30;          ///< 1..1000
  double tolerance = 1e-3;          ///< stop when max |Δβ| (log units) falls below; > 0
  double bias_smoothness_mm = 30;   ///< σ of the low-pass F in mm; > 0 (0 < σ ≤ 1e4)
  bool estimate_bias = true;        ///< false: plain Gaussian-mixture EM
  EmInit init = EmInit::kmeans;
  /// Warm-up: for the first iterations all classes share one pooled σ (soft k-means with a gain
  /// field), so that a wide class (CSF in the log domain) cannot swallow a neighbour while the
  /// gain is still wrong; 0..1000.
  int tied_variance_iterations = 5;
  bool probabilities = false;       ///< also return per-class posterior maps
  /// Data term of the final labels (see EmLabelRule).
  EmLabelRule label_rule = EmLabelRule::nearest_mean;
  /// λ, the strength of the Potts prior on the final labels (mean field, Van Leemput et al.
  /// 1999): log-prior of class j at a voxel = λ × Σ_n c_n q_nj over its 6-neighbours n inside
  /// the mask, c_n ∝ 1/spacing along n's axis, normalised to mean 1 over the axes the image
  /// has. 0 turns it off; 0..10 (dimensionless).
  double mrf_strength = 1.0;
  int mrf_iterations = 3;           ///< mean-field sweeps of the final labels; 0..100
};

struct EmClass {
  double mean = 0;                  ///< class intensity without bias (linear)
  double sigma = 0;                 ///< class standard deviation (linear intensity units)
  double prior = 0;
  double mean_log = 0;              ///< log(mean), used by the gain estimate
  double sigma_log = 0;             ///< sigma / mean: the class σ in the log domain (delta method)
};

struct EmResult {
  /// 0 outside the mask, 1..K by increasing intensity (label rule + Potts prior)
  Image<std::uint8_t> labels;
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

  /// Hard labels (1..K by increasing mean, 0 outside the mask) of the current fit read with
  /// another label rule and Potts strength (no refit; `result().labels` uses the options').
  /// \throw ParameterError mrf_strength outside 0..10 or mrf_iterations outside 0..100.
  Image<std::uint8_t> labels(EmLabelRule rule, double mrf_strength, int mrf_iterations) const;

private:
  void e_step();
  void update_classes();
  double update_bias();
  /// Final hard label (internal class index) per masked voxel: the label rule's data term plus
  /// the mean-field Potts prior.
  std::vector<std::uint8_t> hard_labels(EmLabelRule rule, double lambda, int sweeps) const;
  std::vector<std::uint8_t> rank() const; // internal class index → label 1..K

  ImageGeometry geometry_;
  EmOptions options_;
  std::vector<std::int64_t> index_;   // voxel offsets inside the mask
  std::vector<double> y_;             // log intensity per masked voxel
  std::vector<double> beta_;          // log bias per masked voxel
  std::shared_ptr<const detail::CoarseLowpass> lowpass_; // last filtered residuals (coarse grid)
  double bias_offset_ = 0;            // gauge: mean of the filtered field over the mask
  std::vector<float> w_;              // posteriors, K per masked voxel
  std::vector<double> x_;             // bias-corrected intensity exp(y − β) per masked voxel
  double sigma_floor_ = 0;            // smallest class σ (1e-3 of the intensity range)
  std::vector<EmClass> classes_;
  const Image<float>* image_ = nullptr;
  int iterations_ = 0;
  bool converged_ = false;
  double last_change_ = 0;
};

/// Convenience: EmSegmenter(image, mask, options).run(progress).
/// \throw as EmSegmenter's constructor; ParameterError mrf_strength outside 0..10 (named --mrf) or
/// mrf_iterations outside 0..100.
EmResult em_segment(const Image<float>& image, const Image<std::uint8_t>* mask,
                    const EmOptions& options = {}, Progress& progress = Progress::none());

} // namespace anatomesh
