// Thresholds: the slide's 7×7 grid, Otsu on a bimodal mixture, multi-Otsu against ITK's
// OtsuMultipleThresholdsImageFilter in the same test, bad input.
#include "anatomesh/segment/threshold.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/segment/components.hpp"
#include "segment/segment_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkOtsuMultipleThresholdsImageFilter.h>

#include <cmath>
#include <limits>
#include <random>

using namespace anatomesh;
using anatomesh::test::image_2d;

namespace {

// ALGORITHMS.md §14, test 1 (the lecture's 7×7 grid).
const std::vector<float> slide_grid{3, 5, 7,  3,  4,  2,  1, 2, 4, 9,  10, 22, 9,  3, 3, 5, 12,
                                    11, 15, 10, 3, 5, 6, 11, 9, 17, 19, 1, 2, 3,  11, 12, 18,
                                    16, 2,  3,  6, 8, 10, 18, 9, 5, 4, 6,  7,  8, 3,  3,  1};

std::int64_t count(const Image<std::uint8_t>& m) {
  std::int64_t n = 0;
  for (auto v : m.buffer()) n += v != 0;
  return n;
}

Image<std::uint8_t> invert(const Image<std::uint8_t>& m) {
  Image<std::uint8_t> out(m.geometry());
  for (std::int64_t i = 0; i < m.count(); ++i) out[i] = !m[i];
  return out;
}

} // namespace

TEST(Threshold, SlideGridCountsComponentsAndHole) {
  const Image<float> img = image_2d(7, 7, slide_grid);
  const double inf = std::numeric_limits<double>::infinity();
  const auto t9 = binary_threshold(img.cview(), 9, inf);
  EXPECT_EQ(count(t9), 19);
  EXPECT_EQ(connected_components(t9.cview(), 8).table.size(), 1u);
  EXPECT_EQ(connected_components(invert(t9).cview(), 4).table.size(), 1u);
  const auto t10 = binary_threshold(img.cview(), 10, inf);
  EXPECT_EQ(count(t10), 15);
  EXPECT_EQ(t10(3, 3), 0); // the hole: row 4, column 4 (value 9)
  EXPECT_EQ(connected_components(invert(t10).cview(), 4).table.size(), 2u);
  const auto filled = fill_holes(t10.cview(), 8);
  EXPECT_EQ(count(filled), 16);
  EXPECT_EQ(filled(3, 3), 1);
  EXPECT_EQ(count(binary_threshold(img.cview(), 11, inf)), 12);
  // A band.
  EXPECT_EQ(count(binary_threshold(img.cview(), 9, 11)), 10); // values 9, 10 and 11
  EXPECT_TRUE(t9.geometry().same_grid(img.geometry()));
}

TEST(Threshold, OtsuOnBimodalMixtureIsWithinOneBinOfTheOptimum) {
  // Equal mixture of N(60, 20²) and N(140, 20²): by symmetry the optimum is the midpoint, 100.
  ImageGeometry g;
  g.size = {40, 30, 20, 1};
  g.spacing = {0.6, 1.0, 2.2};
  g.direction = anatomesh::test::oblique_direction();
  Image<float> img(g);
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0, 8);
  for (std::int64_t i = 0; i < img.count(); ++i)
    img[i] = static_cast<float>((i % 2 ? 140 : 60) + 2.5 * n(rng)); // σ = 20: overlapping
  const auto st = image_stats(AnyImage(img));
  const double bin = (st.max - st.min) / 128;
  EXPECT_NEAR(otsu_threshold(img.cview()), 100.0, 1.5 * bin);
  const double t = otsu_threshold(img.cview(), {.bins = 1024});
  EXPECT_NEAR(t, 100.0, 1.0);
}

TEST(Threshold, MultiOtsuMatchesItkOnBrain3) {
  const Phantom ph = make_phantom(PhantomKind::brain3,
                                  {.size = 40, .spacing = {1.2, 0.9, 1.6},
                                   .direction = anatomesh::test::oblique_direction(),
                                   .noise_sigma = 4, .bias = 0.1, .seed = 5});
  for (int K : {2, 3, 4}) {
    SCOPED_TRACE(K);
    using I = itk::Image<float, 3>;
    auto f = itk::OtsuMultipleThresholdsImageFilter<I, itk::Image<std::uint8_t, 3>>::New();
    f->SetInput(anatomesh::test::to_itk(ph.image));
    f->SetNumberOfHistogramBins(128);
    f->SetNumberOfThresholds(static_cast<unsigned>(K - 1));
    f->Update();
    const auto ref = f->GetThresholds();
    const auto ours = multi_otsu_thresholds(ph.image.cview(), K, {.bins = 128});
    ASSERT_EQ(ours.size(), ref.size());
    const auto st = image_stats(AnyImage(ph.image));
    const double bin = (st.max - st.min) / 128;
    for (std::size_t i = 0; i < ours.size(); ++i) EXPECT_NEAR(ours[i], ref[i], 1e-3 * bin);
    const auto labels = apply_thresholds(ph.image.cview(), ours);
    const auto itk_labels = anatomesh::test::from_itk(f->GetOutput());
    std::int64_t same = 0;
    for (std::int64_t i = 0; i < labels.count(); ++i) same += labels[i] == itk_labels[i];
    EXPECT_GE(double(same), 0.9999 * double(labels.count()));
  }
}

TEST(Threshold, MaskRestrictsTheHistogram) {
  const Image<float> img = image_2d(7, 7, slide_grid);
  Image<std::uint8_t> mask(img.geometry(), 0);
  for (int i = 0; i < 7; ++i) mask(i, 0) = 1; // first row: 3 5 7 3 4 2 1
  const double t = otsu_threshold(img.cview(), {.bins = 64, .mask = &mask});
  EXPECT_GT(t, 3.0);
  EXPECT_LT(t, 5.0);
  const auto l = apply_thresholds(img.cview(), {t}, &mask);
  EXPECT_EQ(l(0, 1), 0);  // outside the mask
  EXPECT_EQ(l(6, 0), 1);  // value 1: lower class
  EXPECT_EQ(l(2, 0), 2);  // value 7: upper class
}

TEST(Threshold, BadInput) {
  const Image<float> img = image_2d(7, 7, slide_grid);
  EXPECT_THROW(binary_threshold(img.cview(), 5, 3), ParameterError);
  EXPECT_THROW(binary_threshold(img.cview(), NAN, 3), ParameterError);
  Image<float> flat(img.geometry(), 7.0f);
  try {
    (void)otsu_threshold(flat.cview());
    ADD_FAILURE() << "constant image accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("constant"), std::string::npos);
  }
  Image<float> two(img.geometry(), 1.0f);
  two[3] = 5;
  try {
    (void)multi_otsu_thresholds(two.cview(), 3);
    ADD_FAILURE() << "K > distinct values accepted";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("--multi-otsu"), std::string::npos);
  }
  EXPECT_THROW(multi_otsu_thresholds(img.cview(), 1), ParameterError);
  EXPECT_THROW(multi_otsu_thresholds(img.cview(), 40), ParameterError);
  Image<std::uint8_t> empty(img.geometry(), 0);
  EXPECT_THROW(otsu_threshold(img.cview(), {.mask = &empty}), InputError);
  EXPECT_THROW(otsu_threshold(img.cview(), {.bins = 1}), ParameterError);
}
