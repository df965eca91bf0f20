// Our EM with a gain field against ITK's usual pipeline for the same job, computed in the same
// test: N4BiasFieldCorrectionImageFilter (Tustison et al. 2010) followed by a 3-class
// ScalarImageKmeansImageFilter on the masked voxels. Both are scored by per-class Dice against
// the exact labels of the brain3 phantom made realistic (segment_fixtures.hpp: partial volume
// from a PSF of σ 0.9 mm, ±25 % bias, noise σ 6 — SNR 5 in CSF — on an anisotropic oblique
// grid), so that neither reaches Dice 1.
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/segment/em.hpp"
#include "segment/segment_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkImage.h>
#include <itkN4BiasFieldCorrectionImageFilter.h>
#include <itkScalarImageKmeansImageFilter.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <numeric>
#include <vector>

using namespace anatomesh;
using anatomesh::test::dice;

namespace {

/// N4 (3 fitting levels, few iterations each) then 3-class k-means on the masked voxels (the
/// k-means filter has no mask, so the masked N4 output is packed into an n × 1 × 1 image).
/// Classes are mapped to labels 1..3 by increasing final mean; 0 outside the mask.
Image<std::uint8_t> itk_n4_kmeans(const Image<float>& image, const Image<std::uint8_t>& mask) {
  using FloatImage = itk::Image<float, 3>;
  using MaskImage = itk::Image<std::uint8_t, 3>;
  auto n4 = itk::N4BiasFieldCorrectionImageFilter<FloatImage, MaskImage, FloatImage>::New();
  n4->SetInput(anatomesh::test::to_itk(image));
  n4->SetMaskImage(anatomesh::test::to_itk(mask));
  n4->SetNumberOfFittingLevels(3);
  itk::N4BiasFieldCorrectionImageFilter<FloatImage, MaskImage,
                                        FloatImage>::VariableSizeArrayType iters(3);
  iters[0] = 20;
  iters[1] = 15;
  iters[2] = 10;
  n4->SetMaximumNumberOfIterations(iters);
  n4->Update();
  const Image<float> corrected = anatomesh::test::from_itk<float, 3>(n4->GetOutput());

  std::vector<std::int64_t> idx;
  for (std::int64_t i = 0; i < mask.count(); ++i)
    if (mask[i]) idx.push_back(i);
  auto packed = FloatImage::New();
  FloatImage::RegionType region;
  region.SetSize(0, idx.size());
  region.SetSize(1, 1);
  region.SetSize(2, 1);
  packed->SetRegions(region);
  packed->Allocate();
  std::vector<float> values(idx.size());
  for (std::size_t k = 0; k < idx.size(); ++k)
    values[k] = packed->GetBufferPointer()[k] = corrected[idx[k]];

  // Initial means: the 1/6, 1/2 and 5/6 quantiles of the corrected masked intensities.
  std::sort(values.begin(), values.end());
  auto km = itk::ScalarImageKmeansImageFilter<FloatImage, MaskImage>::New();
  km->SetInput(packed);
  for (double q : {1.0 / 6, 0.5, 5.0 / 6})
    km->AddClassWithInitialMean(values[static_cast<std::size_t>(q * (values.size() - 1))]);
  km->Update();
  const auto means = km->GetFinalMeans();
  std::array<int, 3> order{0, 1, 2};
  std::sort(order.begin(), order.end(), [&](int a, int b) { return means[a] < means[b]; });
  std::array<std::uint8_t, 3> label_of{};
  for (int r = 0; r < 3; ++r) label_of[static_cast<std::size_t>(order[r])] = static_cast<std::uint8_t>(r + 1);

  Image<std::uint8_t> out(mask.geometry(), 0);
  const std::uint8_t* kl = km->GetOutput()->GetBufferPointer();
  for (std::size_t k = 0; k < idx.size(); ++k) out[idx[k]] = label_of[kl[k]];
  return out;
}

} // namespace

TEST(EmVsN4Kmeans, Brain3WithBiasAndPartialVolume) {
  const Phantom ph = anatomesh::test::em_test_brain3();
  Image<std::uint8_t> mask(ph.labels.geometry(), 0);
  for (std::int64_t i = 0; i < mask.count(); ++i) mask[i] = ph.labels[i] > 0;

  const EmResult ours = em_segment(ph.image, &mask,
                                   {.classes = 3, .max_iterations = 40, .bias_smoothness_mm = 6});
  const Image<std::uint8_t> ref = itk_n4_kmeans(ph.image, mask);

  double mean_ours = 0, mean_itk = 0;
  for (int c = 1; c <= 3; ++c) {
    const double d_ours = dice(ours.labels, ph.labels, c, c);
    const double d_itk = dice(ref, ph.labels, c, c);
    std::printf("class %d Dice: anatomesh EM %.4f, ITK N4+k-means %.4f\n", c, d_ours, d_itk);
    RecordProperty("dice_em_" + std::to_string(c), std::to_string(d_ours));
    RecordProperty("dice_itk_" + std::to_string(c), std::to_string(d_itk));
    EXPECT_GE(d_ours, 0.95) << "class " << c;
    mean_ours += d_ours / 3;
    mean_itk += d_itk / 3;
  }
  std::printf("mean Dice: anatomesh EM %.4f, ITK N4+k-means %.4f\n", mean_ours, mean_itk);
  RecordProperty("dice_em_mean", std::to_string(mean_ours));
  RecordProperty("dice_itk_mean", std::to_string(mean_itk));
  EXPECT_GE(mean_ours, mean_itk);
  // The phantom must not be trivial (partial volume and noise leave errors for both) ...
  EXPECT_LT(mean_ours, 0.995);
  EXPECT_LT(mean_itk, 0.995);
  // ... and the reference must be a working pipeline, or the comparison means nothing.
  EXPECT_GE(mean_itk, 0.8);
}
