// EM with a gain field (Wells et al. 1996): brain3 with ±25 % bias and noise on an anisotropic,
// oblique grid (Dice per class, gain RMS), the ALGORITHMS.md §14 piecewise-constant case, thread
// independence, bad input.
#include "anatomesh/segment/em.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/phantom.hpp"
#include "segment/segment_fixtures.hpp"

#include <gtest/gtest.h>

#include <cmath>

using namespace anatomesh;
using anatomesh::test::dice;

namespace {

Image<std::uint8_t> brain_mask(const Phantom& ph) {
  Image<std::uint8_t> m(ph.labels.geometry(), 0);
  for (std::int64_t i = 0; i < m.count(); ++i) m[i] = ph.labels[i] > 0;
  return m;
}

/// RMS of est/true − 1 inside the mask after removing the unidentifiable constant factor
/// (geometric-mean normalisation of both fields).
double gain_rms(const Image<float>& est, const Image<float>& truth, const Image<std::uint8_t>& m) {
  double le = 0, lt = 0, n = 0;
  for (std::int64_t i = 0; i < m.count(); ++i)
    if (m[i]) {
      le += std::log(est[i]);
      lt += std::log(truth[i]);
      n += 1;
    }
  const double ce = std::exp(le / n), ct = std::exp(lt / n);
  double s = 0;
  for (std::int64_t i = 0; i < m.count(); ++i)
    if (m[i]) {
      const double r = (est[i] / ce) / (truth[i] / ct) - 1;
      s += r * r;
    }
  return std::sqrt(s / n);
}

Phantom brain(double bias, double noise, std::uint64_t seed = 4) {
  return make_phantom(PhantomKind::brain3,
                      {.size = 64, .spacing = {1.5, 1.3, 1.8}, .origin = {-40, 10, 3},
                       .direction = anatomesh::test::oblique_direction(),
                       .noise_sigma = noise, .bias = bias, .seed = seed});
}

} // namespace

TEST(Em, Brain3WithBiasAndPartialVolumeRecoversClassesAndGain) {
  // The realistic phantom of em_n4_test (partial volume, ±25 % bias, noise σ 6).
  const Phantom ph = anatomesh::test::em_test_brain3();
  const auto mask = brain_mask(ph);
  const EmResult r = em_segment(ph.image, &mask,
                                {.classes = 3, .max_iterations = 40, .bias_smoothness_mm = 6,
                                 .probabilities = true});
  ASSERT_EQ(r.classes.size(), 3u);
  for (int c = 1; c <= 3; ++c) {
    const double d = dice(r.labels, ph.labels, c, c);
    EXPECT_GE(d, 0.95) << "class " << c;
    RecordProperty("dice_" + std::to_string(c), std::to_string(d));
  }
  const double rms = gain_rms(r.bias_field, ph.bias_field, mask);
  EXPECT_LT(rms, 0.05);
  RecordProperty("gain_rms", std::to_string(rms));
  // Class intensities in order and near 30 / 70 / 100 up to the common factor.
  const double f = r.classes[1].mean / 70.0;
  EXPECT_NEAR(r.classes[0].mean / f, 30, 3);
  EXPECT_NEAR(r.classes[2].mean / f, 100, 5);
  // Probabilities sum to one inside the mask; labels are their argmax.
  ASSERT_EQ(r.probabilities.size(), 3u);
  for (std::int64_t i = 0; i < mask.count(); i += 97)
    if (mask[i]) {
      const double s = r.probabilities[0][i] + r.probabilities[1][i] + r.probabilities[2][i];
      EXPECT_NEAR(s, 1.0, 1e-4);
    }
  // Corrected image = image / gain.
  for (std::int64_t i = 0; i < mask.count(); i += 131)
    EXPECT_NEAR(r.corrected[i] * r.bias_field[i], ph.image[i], 1e-3 * (1 + std::abs(ph.image[i])));
  EXPECT_TRUE(r.labels.geometry().same_grid(ph.image.geometry()));
}

TEST(Em, BiasCorrectionBeatsPlainMixture) {
  const Phantom ph = anatomesh::test::em_test_brain3();
  const auto mask = brain_mask(ph);
  const EmResult plain =
      em_segment(ph.image, &mask, {.classes = 3, .max_iterations = 40, .estimate_bias = false});
  const EmResult biased =
      em_segment(ph.image, &mask, {.classes = 3, .max_iterations = 40, .bias_smoothness_mm = 6});
  double dp = 0, db = 0;
  for (int c = 1; c <= 3; ++c) {
    dp += dice(plain.labels, ph.labels, c, c) / 3;
    db += dice(biased.labels, ph.labels, c, c) / 3;
  }
  EXPECT_GT(db, dp + 0.03) << "plain " << dp << " with gain " << db;
}

TEST(Em, LowSnrDarkClassIsNotSplit) {
  // Noise σ 8 (SNR 3.75 in CSF): in the log domain CSF becomes wide and skewed and a log-domain
  // mixture splits it in two while merging grey and white (Dice ≈ 0.3 / 0.0 / 0.63 before the
  // classes were modelled on the corrected linear intensity).
  const Phantom ph = brain(0.25, 8.0);
  const auto mask = brain_mask(ph);
  const EmResult r = em_segment(ph.image, &mask,
                                {.classes = 3, .max_iterations = 40, .bias_smoothness_mm = 6});
  for (int c = 1; c <= 3; ++c) EXPECT_GE(dice(r.labels, ph.labels, c, c), 0.95) << "class " << c;
  EXPECT_LT(gain_rms(r.bias_field, ph.bias_field, mask), 0.05);
}

TEST(Em, NoBiasGivesFlatGainAndOtsuInitWorks) {
  const Phantom ph = brain(0.0, 3.0, 9);
  const auto mask = brain_mask(ph);
  const EmResult r = em_segment(ph.image, &mask,
                                {.classes = 3, .bias_smoothness_mm = 6, .init = EmInit::otsu});
  double mx = 0;
  for (std::int64_t i = 0; i < mask.count(); ++i)
    if (mask[i]) mx = std::max(mx, std::abs(double(r.bias_field[i]) - 1));
  EXPECT_LT(mx, 0.03);
  for (int c = 1; c <= 3; ++c) EXPECT_GE(dice(r.labels, ph.labels, c, c), 0.97);
}

TEST(Em, PiecewiseConstantLogBiasFromAlgorithmsNotes) {
  // ALGORITHMS.md §14 test 3: beta_true = 0.3 x/W − 0.2 (y/H)², log-domain noise σ = 0.03.
  ImageGeometry g;
  g.size = {60, 50, 12, 1};
  g.spacing = {1.0, 1.2, 2.0};
  g.direction = anatomesh::test::oblique_direction(0.8);
  Image<float> img(g);
  Image<std::uint8_t> truth(g), mask(g, 1);
  Image<float> gain(g);
  std::uint64_t state = 12345;
  auto normal = [&] {
    auto u = [&] {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      return (double(state >> 11) + 0.5) * 0x1.0p-53;
    };
    return std::sqrt(-2 * std::log(u())) * std::cos(2 * 3.141592653589793 * u());
  };
  const double mu[3] = {std::log(40.0), std::log(80.0), std::log(120.0)};
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const int c = (i / 10 + j / 10 + k / 4) % 3; // blocks of the three classes
        const double x = double(i) / 60, y = double(j) / 50;
        const double beta = 0.3 * x - 0.2 * y * y;
        truth(i, j, k) = static_cast<std::uint8_t>(c + 1);
        gain(i, j, k) = static_cast<float>(std::exp(beta));
        img(i, j, k) = static_cast<float>(std::exp(mu[c] + beta + 0.03 * normal()));
      }
  const EmResult r = em_segment(img, &mask, {.classes = 3, .max_iterations = 40,
                                             .bias_smoothness_mm = 6});
  std::int64_t ok = 0;
  for (std::int64_t i = 0; i < truth.count(); ++i) ok += r.labels[i] == truth[i];
  EXPECT_GT(double(ok), 0.99 * double(truth.count()));
  EXPECT_LT(gain_rms(r.bias_field, gain, mask), 0.02);
}

TEST(Em, ResultDoesNotDependOnThreadCount) {
  const Phantom ph = make_phantom(PhantomKind::brain3, {.size = 32, .noise_sigma = 3, .bias = 0.2});
  const auto mask = brain_mask(ph);
  set_threads(1);
  const EmResult a = em_segment(ph.image, &mask, {.classes = 3, .max_iterations = 8,
                                                  .bias_smoothness_mm = 10});
  set_threads(2);
  const EmResult b = em_segment(ph.image, &mask, {.classes = 3, .max_iterations = 8,
                                                  .bias_smoothness_mm = 10});
  set_threads(0);
  EXPECT_EQ(a.labels.buffer(), b.labels.buffer());
  EXPECT_EQ(a.bias_field.buffer(), b.bias_field.buffer());
}

TEST(Em, BadInput) {
  ImageGeometry g;
  g.size = {10, 10, 10, 1};
  Image<float> img(g, 50.0f);
  Image<std::uint8_t> empty(g, 0), all(g, 1);
  try {
    (void)em_segment(img, &empty);
    ADD_FAILURE() << "empty mask accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("empty"), std::string::npos);
  }
  try {
    (void)em_segment(img, &all);
    ADD_FAILURE() << "constant image accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("constant"), std::string::npos);
  }
  img[5] = 60;
  try {
    (void)em_segment(img, &all, {.classes = 3});
    ADD_FAILURE() << "K > distinct accepted";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("--classes"), std::string::npos);
  }
  img[6] = NAN;
  EXPECT_THROW(em_segment(img, &all, {.classes = 2}), InputError);
  img[6] = 70;
  EXPECT_THROW(em_segment(img, &all, {.classes = 1}), ParameterError);
  EXPECT_THROW(em_segment(img, &all, {.classes = 2, .max_iterations = 0}), ParameterError);
  EXPECT_THROW(em_segment(img, &all, {.classes = 2, .bias_smoothness_mm = 0}), ParameterError);
  EXPECT_THROW(em_segment(img, &all, {.classes = 2, .bias_smoothness_mm = NAN}), ParameterError);
  EXPECT_THROW(em_segment(img, &all, {.classes = 2, .tied_variance_iterations = -1}),
               ParameterError);
  Image<std::uint8_t> small(ImageGeometry{}, 1);
  EXPECT_THROW(em_segment(img, &small, {.classes = 2}), InputError);
}
