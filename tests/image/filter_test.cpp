// Gaussian, gradient, edge potential, anisotropic diffusion and resampling against ITK's filters
// computed in the same test, and against analytic answers.
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/resample.hpp"
#include "image/filter_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkCurvatureAnisotropicDiffusionImageFilter.h>
#include <itkGradientAnisotropicDiffusionImageFilter.h>
#include <itkGradientImageFilter.h>
#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkGradientRecursiveGaussianImageFilter.h>
#include <itkLinearInterpolateImageFunction.h>
#include <itkNearestNeighborInterpolateImageFunction.h>
#include <itkResampleImageFilter.h>
#include <itkSmoothingRecursiveGaussianImageFilter.h>

#include <cmath>
#include <limits>

using namespace anatomesh;
using namespace anatomesh::test;

namespace {

double range_of(const Image<float>& img) {
  const auto [lo, hi] = std::minmax_element(img.buffer().begin(), img.buffer().end());
  return double(*hi) - double(*lo);
}

struct GridCase {
  const char* name;
  ImageGeometry g;
};

std::vector<GridCase> grids() {
  return {{"3d_oblique", make_geometry(37, 30, 19, Vec3d(0.8, 1.3, 2.1))},
          {"3d_left_handed", make_geometry(25, 28, 16, Vec3d(1.7, 0.6, 1.1), true, true)},
          {"3d_short_axis", make_geometry(20, 18, 5, Vec3d(0.9, 1.0, 3.0))}};
}

itk::Image<float, 3>::Pointer itk_smooth(const Image<float>& img, double sigma) {
  auto f = itk::SmoothingRecursiveGaussianImageFilter<itk::Image<float, 3>, itk::Image<float, 3>>::New();
  f->SetInput(to_itk(img));
  f->SetSigma(sigma);
  f->Update();
  return f->GetOutput();
}

} // namespace

TEST(Gaussian, MatchesItkSmoothingRecursiveGaussianOnAnisotropicObliqueGrids) {
  for (const auto& gc : grids()) {
    const Image<float> img = make_test_image(gc.g, 3);
    for (double sigma : {0.9, 2.5}) {
      const Image<float> ours = gaussian(img.cview(), {.sigma_mm = sigma});
      const Image<float> ref = from_itk(itk_smooth(img, sigma).GetPointer());
      ASSERT_TRUE(ours.geometry().same_grid(img.geometry()));
      // ITK's recursion runs in float, ours in double: tolerance 1e-5 of the intensity range.
      EXPECT_LT(max_abs_diff(ours, ref, img.count()), 1e-5 * range_of(img))
          << gc.name << " sigma " << sigma;
    }
  }
}

TEST(Gaussian, MatchesItkIn2D) {
  const ImageGeometry g = make_geometry(41, 29, 1, Vec3d(0.7, 1.9, 1.0));
  const Image<float> img = make_test_image(g, 4);
  using I2 = itk::Image<float, 2>;
  auto f = itk::SmoothingRecursiveGaussianImageFilter<I2, I2>::New();
  f->SetInput(to_itk<float, 2>(img));
  f->SetSigma(1.6);
  f->Update();
  const Image<float> ref = from_itk(f->GetOutput());
  const Image<float> ours = gaussian(img.cview(), {.sigma_mm = 1.6});
  EXPECT_LT(max_abs_diff(ours, ref, img.count()), 1e-5 * range_of(img));
}

TEST(Gaussian, ImpulseResponseIsTheSampledGaussianInMillimetres) {
  // A unit impulse in the middle of a 2D anisotropic grid: the response is
  // hx·hy/(2πσ²)·exp(−r²/2σ²) with r in mm (the recursive kernel is accurate to < 1% of the peak).
  const ImageGeometry g = make_geometry(121, 81, 1, Vec3d(0.5, 0.8, 1.0));
  Image<float> img(g, 0.0f);
  img(60, 40) = 1.0f;
  const double sigma = 3.0;
  const Image<float> out = gaussian(img.cview(), {.sigma_mm = sigma});
  const double peak = 0.5 * 0.8 / (2 * M_PI * sigma * sigma);
  double worst = 0, sum = 0;
  for (std::int64_t j = 0; j < 81; ++j)
    for (std::int64_t i = 0; i < 121; ++i) {
      const double x = (i - 60) * 0.5, y = (j - 40) * 0.8;
      const double expect = peak * std::exp(-(x * x + y * y) / (2 * sigma * sigma));
      worst = std::max(worst, std::abs(out(i, j) - expect));
      sum += out(i, j);
    }
  EXPECT_LT(worst, 1e-2 * peak);
  EXPECT_NEAR(sum, 1.0, 1e-4); // mass is kept
}

TEST(Gaussian, ConstantImageIsUnchangedUpToTheBorders) {
  const ImageGeometry g = make_geometry(17, 6, 9, Vec3d(0.3, 2.0, 1.0));
  const Image<float> img(g, 42.0f);
  const Image<float> out = gaussian(img.cview(), {.sigma_mm = 4.0});
  EXPECT_LT(max_abs_diff(out, img, img.count()), 42.0 * 1e-5);
}

TEST(Gaussian, ResultDoesNotDependOnThreadCount) {
  const ImageGeometry g = make_geometry(40, 33, 21, Vec3d(0.8, 1.1, 1.4));
  const Image<float> img = make_test_image(g, 5);
  set_threads(1);
  const Image<float> a = gaussian(img.cview(), {.sigma_mm = 1.5});
  set_threads(2);
  const Image<float> b = gaussian(img.cview(), {.sigma_mm = 1.5});
  set_threads(0);
  EXPECT_EQ(a.buffer(), b.buffer());
}

TEST(Gradient, MagnitudeMatchesItkGradientMagnitudeRecursiveGaussian) {
  for (const auto& gc : grids()) {
    const Image<float> img = make_test_image(gc.g, 6);
    const double sigma = 1.7;
    auto f = itk::GradientMagnitudeRecursiveGaussianImageFilter<itk::Image<float, 3>,
                                                                itk::Image<float, 3>>::New();
    f->SetInput(to_itk(img));
    f->SetSigma(sigma);
    f->Update();
    const Image<float> ref = from_itk(f->GetOutput());
    const Image<float> ours = gradient_magnitude(img.cview(), {.sigma_mm = sigma});
    const double mx = *std::max_element(ref.buffer().begin(), ref.buffer().end());
    EXPECT_LT(max_abs_diff(ours, ref, img.count()), 1e-4 * mx) << gc.name;
  }
}

TEST(Gradient, VectorFieldMatchesItkGradientRecursiveGaussianInWorldFrame) {
  for (const auto& gc : grids()) {
    const Image<float> img = make_test_image(gc.g, 7);
    using V = itk::CovariantVector<float, 3>;
    auto f = itk::GradientRecursiveGaussianImageFilter<itk::Image<float, 3>, itk::Image<V, 3>>::New();
    f->SetInput(to_itk(img));
    f->SetSigma(1.2);
    ASSERT_TRUE(f->GetUseImageDirection()); // ITK's default, which our default follows
    f->Update();
    const V* ref = f->GetOutput()->GetBufferPointer();
    const VectorImage ours = gradient(img.cview(), {.sigma_mm = 1.2});
    const VectorImage axes = gradient(img.cview(), {.sigma_mm = 1.2, .frame = GradientFrame::axes});
    double worst = 0, mx = 0, rot = 0;
    const Mat3d d = gc.g.direction;
    for (std::int64_t n = 0; n < img.count(); ++n) {
      const Vec3d a(axes.c[0][n], axes.c[1][n], axes.c[2][n]);
      const Vec3d w(ours.c[0][n], ours.c[1][n], ours.c[2][n]);
      rot = std::max(rot, (d * a - w).norm());
      for (int c = 0; c < 3; ++c) {
        worst = std::max(worst, std::abs(double(ours.c[static_cast<std::size_t>(c)][n]) - ref[n][c]));
        mx = std::max(mx, std::abs(double(ref[n][c])));
      }
    }
    EXPECT_LT(worst, 1e-4 * mx) << gc.name;
    EXPECT_LT(rot, 1e-4 * mx) << gc.name;
  }
}

TEST(Gradient, CentralDifferencesMatchItkGradientImageFilter) {
  const ImageGeometry g = make_geometry(23, 19, 11, Vec3d(0.7, 1.3, 2.2), true, true);
  const Image<float> img = make_test_image(g, 8);
  using V = itk::CovariantVector<float, 3>;
  auto f = itk::GradientImageFilter<itk::Image<float, 3>, float, float, itk::Image<V, 3>>::New();
  f->SetInput(to_itk(img));
  f->Update();
  const V* ref = f->GetOutput()->GetBufferPointer();
  const VectorImage ours = gradient(img.cview());
  double worst = 0, mx = 0;
  for (std::int64_t n = 0; n < img.count(); ++n)
    for (int c = 0; c < 3; ++c) {
      worst = std::max(worst, std::abs(double(ours.c[static_cast<std::size_t>(c)][n]) - ref[n][c]));
      mx = std::max(mx, std::abs(double(ref[n][c])));
    }
  EXPECT_LT(worst, 1e-5 * mx);
}

TEST(Gradient, LinearRampHasExactSlopeInMillimetres) {
  // f = 3 u + 2 v − w with u, v, w in mm along the index axes: the world gradient is D·(3, 2, −1)
  // away from the borders, whatever the spacing and handedness.
  const ImageGeometry g = make_geometry(30, 26, 24, Vec3d(0.6, 1.4, 0.9), true, true);
  Image<float> img(g);
  for (std::int64_t k = 0; k < 24; ++k)
    for (std::int64_t j = 0; j < 26; ++j)
      for (std::int64_t i = 0; i < 30; ++i)
        img(i, j, k) = static_cast<float>(3 * i * 0.6 + 2 * j * 1.4 - k * 0.9);
  const Vec3d expect = g.direction * Vec3d(3, 2, -1);
  for (double sigma : {0.0, 1.0}) {
    const VectorImage v = gradient(img.cview(), {.sigma_mm = sigma});
    for (std::int64_t k = 8; k < 16; ++k)
      for (std::int64_t j = 8; j < 18; ++j)
        for (std::int64_t i = 8; i < 22; ++i) {
          const std::int64_t o = g.offset(i, j, k);
          const Vec3d got(v.c[0][o], v.c[1][o], v.c[2][o]);
          ASSERT_LT((got - expect).norm(), 2e-3 * expect.norm()) << sigma << " " << i << j << k;
        }
  }
}

TEST(EdgePotential, IsOneOverOnePlusItkGradientMagnitude) {
  const ImageGeometry g = make_geometry(31, 27, 13, Vec3d(1.1, 0.7, 1.9));
  const Image<float> img = make_test_image(g, 9);
  auto f = itk::GradientMagnitudeRecursiveGaussianImageFilter<itk::Image<float, 3>,
                                                              itk::Image<float, 3>>::New();
  f->SetInput(to_itk(img));
  f->SetSigma(2.0);
  f->Update();
  const float* ref = f->GetOutput()->GetBufferPointer();
  const Image<float> p = edge_potential(img.cview(), {.sigma_mm = 2.0});
  double worst = 0;
  for (std::int64_t n = 0; n < img.count(); ++n)
    worst = std::max(worst, std::abs(p[n] - 1.0 / (1.0 + ref[n])));
  EXPECT_LT(worst, 1e-5);
  const Image<float> pn = edge_potential(img.cview(), {.sigma_mm = 2.0, .normalize = true});
  const auto [lo, hi] = std::minmax_element(pn.buffer().begin(), pn.buffer().end());
  EXPECT_NEAR(*lo, 0.5, 1e-6); // at the strongest edge
  EXPECT_LE(*hi, 1.0f);
}

TEST(Diffusion, GradientMatchesItkGradientAnisotropicDiffusion) {
  for (const auto& gc : grids()) {
    const Image<float> img = make_test_image(gc.g, 10, 6.0);
    const double dt = diffusion_stable_time_step(gc.g);
    auto f = itk::GradientAnisotropicDiffusionImageFilter<itk::Image<float, 3>,
                                                          itk::Image<float, 3>>::New();
    f->SetInput(to_itk(img));
    f->SetNumberOfIterations(5);
    f->SetConductanceParameter(1.5);
    f->SetTimeStep(dt);
    f->Update();
    const Image<float> ref = from_itk(f->GetOutput());
    const Image<float> ours = anisotropic_diffusion(
        img.cview(), {.iterations = 5, .conductance = 1.5, .time_step = dt});
    EXPECT_LT(max_abs_diff(ours, ref, img.count()), 1e-4 * range_of(img)) << gc.name;
    // and it did smooth: the noise level went down
    EXPECT_GT(max_abs_diff(ours, img, img.count()), 1.0);
  }
}

TEST(Diffusion, CurvatureMatchesItkCurvatureAnisotropicDiffusion) {
  for (const auto& gc : grids()) {
    const Image<float> img = make_test_image(gc.g, 11, 6.0);
    const double dt = diffusion_stable_time_step(gc.g) * 0.8;
    auto f = itk::CurvatureAnisotropicDiffusionImageFilter<itk::Image<float, 3>,
                                                           itk::Image<float, 3>>::New();
    f->SetInput(to_itk(img));
    f->SetNumberOfIterations(4);
    f->SetConductanceParameter(2.0);
    f->SetTimeStep(dt);
    f->Update();
    const Image<float> ref = from_itk(f->GetOutput());
    const Image<float> ours = anisotropic_diffusion(
        img.cview(), {.kind = DiffusionKind::curvature, .iterations = 4, .conductance = 2.0,
                      .time_step = dt});
    EXPECT_LT(max_abs_diff(ours, ref, img.count()), 1e-4 * range_of(img)) << gc.name;
  }
}

TEST(Diffusion, MatchesItkIn2D) {
  const ImageGeometry g = make_geometry(45, 38, 1, Vec3d(0.6, 1.0, 1.0));
  const Image<float> img = make_test_image(g, 12, 6.0);
  using I2 = itk::Image<float, 2>;
  const double dt = diffusion_stable_time_step(g);
  EXPECT_NEAR(dt, 0.6 / 8, 1e-12);
  auto f = itk::GradientAnisotropicDiffusionImageFilter<I2, I2>::New();
  f->SetInput(to_itk<float, 2>(img));
  f->SetNumberOfIterations(6);
  f->SetConductanceParameter(1.0);
  f->SetTimeStep(dt);
  f->Update();
  const Image<float> ref = from_itk(f->GetOutput());
  const Image<float> ours = anisotropic_diffusion(img.cview(), {.iterations = 6, .conductance = 1.0});
  EXPECT_LT(max_abs_diff(ours, ref, img.count()), 1e-4 * range_of(img));
}

TEST(Resample, LinearAndNearestMatchItkResampleImageFilter) {
  const ImageGeometry g = make_geometry(29, 23, 14, Vec3d(0.9, 1.3, 2.4), true, true);
  const Image<float> img = make_test_image(g, 13);
  const Vec3d sp(0.7, 1.9, 1.1);
  for (auto interp : {Interpolation::linear, Interpolation::nearest}) {
    const Image<float> ours = resample(img, {.spacing = sp, .interpolation = interp});
    const ImageGeometry& go = ours.geometry();
    EXPECT_EQ(go.size[0], std::lround(29 * 0.9 / 0.7));
    EXPECT_EQ(go.size[1], std::lround(23 * 1.3 / 1.9));
    EXPECT_EQ(go.size[2], std::lround(14 * 2.4 / 1.1));
    EXPECT_TRUE(go.origin.isApprox(g.origin));
    using I = itk::Image<float, 3>;
    auto f = itk::ResampleImageFilter<I, I>::New();
    f->SetInput(to_itk(img));
    const Image<float> tmpl(go);
    f->SetOutputParametersFromImage(to_itk(tmpl));
    if (interp == Interpolation::linear)
      f->SetInterpolator(itk::LinearInterpolateImageFunction<I, double>::New());
    else
      f->SetInterpolator(itk::NearestNeighborInterpolateImageFunction<I, double>::New());
    f->SetDefaultPixelValue(std::numeric_limits<float>::quiet_NaN());
    f->Update();
    const Image<float> ref = from_itk(f->GetOutput());
    std::int64_t compared = 0;
    double worst = 0;
    for (std::int64_t n = 0; n < ours.count(); ++n) {
      if (std::isnan(ref[n])) continue; // ITK: outside the input's samples; ours clamps
      worst = std::max(worst, std::abs(double(ours[n]) - ref[n]));
      ++compared;
    }
    EXPECT_GT(compared, ours.count() / 2);
    EXPECT_LT(worst, 1e-4 * range_of(img));
  }
}

TEST(Resample, LabelsKeepTheirValuesWithNearest) {
  const ImageGeometry g = make_geometry(20, 20, 10, Vec3d(1.0, 1.0, 2.0));
  Image<std::uint8_t> lab(g, 0);
  for (std::int64_t n = 0; n < lab.count(); ++n) lab[n] = static_cast<std::uint8_t>((n * 7) % 5 * 3);
  const AnyImage out = resample(AnyImage(lab), {.spacing = Vec3d(0.5, 0.75, 0.8),
                                                .interpolation = Interpolation::nearest});
  const auto& o = std::get<Image<std::uint8_t>>(out);
  for (auto v : o.buffer()) ASSERT_EQ(v % 3, 0);
}

TEST(FilterBadInput, SigmaAndParametersAreChecked) {
  const ImageGeometry g = make_geometry(8, 8, 8, Vec3d(1, 1, 1));
  const Image<float> img(g, 1.0f);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(gaussian(img.cview(), {.sigma_mm = 0.0}), ParameterError);
  EXPECT_THROW(gaussian(img.cview(), {.sigma_mm = -1.0}), ParameterError);
  EXPECT_THROW(gaussian(img.cview(), {.sigma_mm = nan}), ParameterError);
  EXPECT_THROW(gradient(img.cview(), {.sigma_mm = -0.5}), ParameterError);
  EXPECT_THROW(gradient_magnitude(img.cview(), {.sigma_mm = nan}), ParameterError);
  EXPECT_THROW(edge_potential(img.cview(), {.sigma_mm = 0.0}), ParameterError);
  EXPECT_THROW(anisotropic_diffusion(img.cview(), {.iterations = 0}), ParameterError);
  EXPECT_THROW(anisotropic_diffusion(img.cview(), {.iterations = 100000000}), ParameterError);
  EXPECT_THROW(anisotropic_diffusion(img.cview(), {.conductance = 0.0}), ParameterError);
  EXPECT_THROW(anisotropic_diffusion(img.cview(), {.time_step = 1.0}), ParameterError);
  EXPECT_THROW(resample(img, {.spacing = Vec3d(1, 0, 1)}), ParameterError);
  EXPECT_THROW(resample(img, {.spacing = Vec3d(1, nan, 1)}), ParameterError);
  EXPECT_THROW(resample(img, {.spacing = Vec3d(1e-4, 1e-4, 1e-4)}), ParameterError);
  try {
    gaussian(img.cview(), {.sigma_mm = -2.0});
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("sigma"), std::string::npos) << e.what();
  }
  Image<float> nanimg(g, 1.0f);
  nanimg[5] = static_cast<float>(nan);
  EXPECT_THROW(anisotropic_diffusion(nanimg.cview()), InputError);
}

TEST(FilterBadInput, FourDimensionalImagesAreRejected) {
  ImageGeometry g = make_geometry(6, 6, 6, Vec3d(1, 1, 1));
  g.dimension = 4;
  g.size[3] = 3;
  const Image<float> img(g, 1.0f);
  EXPECT_THROW(gaussian(img.cview()), InputError);
  EXPECT_THROW(gradient(img.cview()), InputError);
  EXPECT_THROW(anisotropic_diffusion(img.cview()), InputError);
  try {
    gaussian(img.cview());
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("4D"), std::string::npos) << e.what();
  }
}
