// EM with a gain field (Wells et al. 1996): brain3 with ±25 % bias and noise on an anisotropic,
// oblique grid (Dice per class, gain RMS), the ALGORITHMS.md §14 piecewise-constant case, thread
// independence, bad input.
#include "anatomesh/segment/em.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/phantom.hpp"
#include "segment/segment_fixtures.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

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
  // Probabilities sum to one inside the mask.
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

/// Mean Dice over the three brain3 classes.
double mean_dice(const Image<std::uint8_t>& l, const Image<std::uint8_t>& truth) {
  double d = 0;
  for (int c = 1; c <= 3; ++c) d += dice(l, truth, c, c) / 3;
  return d;
}

TEST(Em, FinalLabelsBeatNearestMeanKmeansWithTheTrueGain) {
  // The partial-volume phantom (PSF σ 0.9 mm: most boundary voxels mix two classes). Reference:
  // the TRUE gain divided out, then 1D k-means (Lloyd) and nearest-mean labels — what N4 +
  // k-means would reach with a perfect bias estimate.
  const Phantom ph = anatomesh::test::em_test_brain3();
  const auto mask = brain_mask(ph);
  std::vector<double> v;
  for (std::int64_t i = 0; i < mask.count(); ++i)
    if (mask[i]) v.push_back(ph.image[i] / ph.bias_field[i]);
  std::vector<double> sorted = v;
  std::sort(sorted.begin(), sorted.end());
  double c[3];
  for (int j = 0; j < 3; ++j)
    c[j] = sorted[static_cast<std::size_t>((j + 0.5) / 3 * double(sorted.size() - 1))];
  const auto nearest = [&](double x) {
    int b = 0;
    for (int j = 1; j < 3; ++j)
      if (std::abs(x - c[j]) < std::abs(x - c[b])) b = j;
    return b;
  };
  for (int it = 0; it < 200; ++it) {
    double s[3] = {0, 0, 0}, n[3] = {0, 0, 0};
    for (double x : v) {
      const int b = nearest(x);
      s[b] += x;
      n[b] += 1;
    }
    for (int j = 0; j < 3; ++j) c[j] = s[j] / n[j];
  }
  Image<std::uint8_t> km(mask.geometry(), 0);
  for (std::int64_t i = 0, k = 0; i < mask.count(); ++i)
    if (mask[i]) km[i] = static_cast<std::uint8_t>(nearest(v[static_cast<std::size_t>(k++)]) + 1);
  const double d_km = mean_dice(km, ph.labels);

  // One fit, read with each label rule, with and without the spatial prior.
  const EmOptions o{.classes = 3, .max_iterations = 40, .bias_smoothness_mm = 6};
  EmSegmenter em(ph.image, &mask, o);
  const EmResult r = em.run();
  const double d_default = mean_dice(r.labels, ph.labels);
  const auto d = [&](EmLabelRule rule, double beta) {
    return mean_dice(em.labels(rule, beta, o.mrf_iterations), ph.labels);
  };
  EXPECT_EQ(d(o.label_rule, o.mrf_strength), d_default);
  const double d_plain = d(EmLabelRule::nearest_mean, 0);
  const double d_post = d(EmLabelRule::posterior, o.mrf_strength);
  const double d_post_plain = d(EmLabelRule::posterior, 0);
  std::printf("mean Dice: default %.4f, no MRF %.4f, posterior rule %.4f, posterior no MRF %.4f; "
              "true gain + k-means %.4f\n",
              d_default, d_plain, d_post, d_post_plain, d_km);
  RecordProperty("dice_default", std::to_string(d_default));
  RecordProperty("dice_true_gain_kmeans", std::to_string(d_km));
  // Our own gain, with the default rule, beats k-means given the true gain ...
  EXPECT_GE(d_default, d_km + 0.003);
  // ... the midpoint (nearest-mean) rule beats the per-class posterior on partial volume, with
  // and without the spatial prior ...
  EXPECT_GT(d_plain, d_post_plain);
  EXPECT_GT(d_default, d_post);
  // ... and the Potts prior removes most isolated noise errors.
  EXPECT_GT(d_default, d_plain + 0.005);
}

TEST(Em, SpatialPriorOn2dAnisotropicImage) {
  // Two half-planes (40 | 100) with noise σ 15 (2 σ to the midpoint: ~2.3 % voxelwise errors),
  // a 2D image with anisotropic oblique geometry: the MRF must use only the in-plane neighbours
  // and remove most errors.
  constexpr int nx = 120, ny = 90;
  std::vector<float> rows(static_cast<std::size_t>(nx * ny));
  std::uint64_t state = 99;
  auto normal = [&] {
    auto u = [&] {
      state = state * 6364136223846793005ull + 1442695040888963407ull;
      return (double(state >> 11) + 0.5) * 0x1.0p-53;
    };
    return std::sqrt(-2 * std::log(u())) * std::cos(2 * 3.141592653589793 * u());
  };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i)
      rows[static_cast<std::size_t>(j * nx + i)] =
          static_cast<float>((i < nx / 2 ? 40 : 100) + 15 * normal());
  const Image<float> img = anatomesh::test::image_2d(nx, ny, rows);
  const Image<std::uint8_t> all(img.geometry(), 1);
  const auto errors = [&](double beta) {
    const EmResult r = em_segment(img, &all, {.classes = 2, .estimate_bias = false,
                                              .mrf_strength = beta});
    int e = 0;
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i) e += r.labels(i, j) != (i < nx / 2 ? 1 : 2);
    return e;
  };
  const int plain = errors(0), mrf = errors(1.0);
  EXPECT_GT(plain, 100); // the noise makes errors without the prior ...
  EXPECT_LT(mrf, plain / 5) << "no MRF " << plain << ", MRF " << mrf; // ... which it removes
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
  // Several chunks of masked voxels (the MRF sweeps read neighbours across chunk borders).
  const Phantom big = anatomesh::test::em_test_brain3();
  const auto big_mask = brain_mask(big);
  const EmOptions o{.classes = 3, .max_iterations = 3, .bias_smoothness_mm = 6};
  set_threads(1);
  const EmResult c = em_segment(big.image, &big_mask, o);
  set_threads(2);
  const EmResult d = em_segment(big.image, &big_mask, o);
  set_threads(0);
  EXPECT_EQ(c.labels.buffer(), d.labels.buffer());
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
  for (double beta : {-0.5, 10.5, double(NAN)}) {
    try {
      (void)em_segment(img, &all, {.classes = 2, .mrf_strength = beta});
      ADD_FAILURE() << "mrf_strength " << beta << " accepted";
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find("--mrf"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(em_segment(img, &all, {.classes = 2, .mrf_iterations = -1}), ParameterError);
  EXPECT_THROW(em_segment(img, &all, {.classes = 2, .mrf_iterations = 101}), ParameterError);
  Image<std::uint8_t> small(ImageGeometry{}, 1);
  EXPECT_THROW(em_segment(img, &small, {.classes = 2}), InputError);
}
