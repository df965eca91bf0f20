// Region growing against ITK's ConnectedThreshold and ConfidenceConnected in the same test, on
// the ITK Software Guide's BrainProtonDensitySlice.png (and its oblique, bordered copy) with the
// guide's seeds and ranges; neighbourhoods 6/18/26 on a 3D phantom; bad input.
#include "anatomesh/segment/region_grow.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/phantom.hpp"
#include "segment/segment_fixtures.hpp"
#include "support/itk_bridge.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <itkConfidenceConnectedImageFilter.h>
#include <itkConnectedThresholdImageFilter.h>
#include <itkImageFileReader.h>
#include <itkMetaImageIOFactory.h>
#include <itkPNGImageIOFactory.h>

#include <filesystem>

using namespace anatomesh;
using anatomesh::test::dice;

namespace {

using I2 = itk::Image<float, 2>;
using M2 = itk::Image<std::uint8_t, 2>;

/// Reads a 2D file with ITK's own reader as float (the reference path, independent of our io).
I2::Pointer read_itk_2d(const std::filesystem::path& p) {
  static const bool registered = [] {
    itk::PNGImageIOFactory::RegisterOneFactory();
    itk::MetaImageIOFactory::RegisterOneFactory();
    return true;
  }();
  (void)registered;
  auto r = itk::ImageFileReader<I2>::New();
  r->SetFileName(p.string());
  r->Update();
  return r->GetOutput();
}

struct GuideCase {
  const char* tissue;
  Index3 seed;
  double lower, upper;
};
// ../shared/data/README.md: the ITK Software Guide's ConnectedThreshold parameters.
const GuideCase guide[] = {{"white matter", {60, 116, 0}, 150, 180},
                           {"ventricle", {81, 112, 0}, 210, 250},
                           {"grey matter", {107, 69, 0}, 180, 210}};

std::int64_t count(const Image<std::uint8_t>& m) {
  std::int64_t n = 0;
  for (auto v : m.buffer()) n += v != 0;
  return n;
}

} // namespace

TEST(RegionGrow, ConnectedThresholdIdenticalToItkOnBrainSlice) {
  const auto dir = anatomesh::test::itk_examples_dir();
  for (const char* file : {"BrainProtonDensitySlice.png",
                           "BrainProtonDensitySliceBorder20DirectionPlus30.mhd"}) {
    const auto path = dir / file;
    if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " missing (insighttoolkit5-examples)";
    const bool bordered = std::string(file).find("Border20") != std::string::npos;
    auto itk_img = read_itk_2d(path);
    const Image<float> img = anatomesh::test::from_itk<float, 2>(itk_img);
    if (bordered) {
      EXPECT_GT(std::abs(img.geometry().direction(0, 1)), 0.4); // really oblique
    }
    for (const auto& c : guide) {
      for (bool full : {false, true}) {
        SCOPED_TRACE(std::string(file) + " " + c.tissue + (full ? " full" : " face"));
        Index3 seed = c.seed;
        if (bordered) seed = {seed[0] + 20, seed[1] + 20, 0};
        auto f = itk::ConnectedThresholdImageFilter<I2, M2>::New();
        f->SetInput(itk_img);
        f->SetLower(static_cast<float>(c.lower));
        f->SetUpper(static_cast<float>(c.upper));
        f->SetReplaceValue(1);
        f->SetConnectivity(full ? itk::ConnectedThresholdImageFilter<I2, M2>::FullConnectivity
                                : itk::ConnectedThresholdImageFilter<I2, M2>::FaceConnectivity);
        I2::IndexType s{{seed[0], seed[1]}};
        f->AddSeed(s);
        f->Update();
        const auto ref = anatomesh::test::from_itk<std::uint8_t, 2>(f->GetOutput());
        const auto ours = connected_threshold(img.cview(), {seed},
                                              {.lower = c.lower, .upper = c.upper,
                                               .connectivity = full ? 26 : 6});
        ASSERT_EQ(ours.count(), ref.count());
        EXPECT_GT(count(ref), 100);
        EXPECT_EQ(ours.buffer(), ref.buffer());
        EXPECT_TRUE(ours.geometry().same_grid(img.geometry()));
      }
    }
  }
}

TEST(RegionGrow, ConfidenceConnectedMatchesItkOnBrainSlice) {
  const auto path = anatomesh::test::itk_examples_dir() / "BrainProtonDensitySlice.png";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " missing (insighttoolkit5-examples)";
  auto itk_img = read_itk_2d(path);
  const Image<float> img = anatomesh::test::from_itk<float, 2>(itk_img);
  for (const auto& c : guide) {
    for (int iterations : {0, 3}) {
      SCOPED_TRACE(std::string(c.tissue) + " iterations " + std::to_string(iterations));
      auto f = itk::ConfidenceConnectedImageFilter<I2, M2>::New();
      f->SetInput(itk_img);
      f->SetMultiplier(2.5);
      f->SetNumberOfIterations(static_cast<unsigned>(iterations));
      f->SetInitialNeighborhoodRadius(2);
      f->SetReplaceValue(1);
      I2::IndexType s{{c.seed[0], c.seed[1]}};
      f->AddSeed(s);
      f->Update();
      const auto ref = anatomesh::test::from_itk<std::uint8_t, 2>(f->GetOutput());
      const auto ours = confidence_connected(
          img.cview(), {c.seed}, {.multiplier = 2.5, .iterations = iterations, .initial_radius = 2});
      EXPECT_GT(count(ref), 20);
      EXPECT_GE(dice(ours.mask, ref), 0.99);
      EXPECT_NEAR(ours.mean, f->GetMean(), 1e-6 * std::abs(f->GetMean()));
      EXPECT_NEAR(ours.variance, f->GetVariance(), 1e-6 * f->GetVariance() + 1e-9);
    }
  }
}

TEST(RegionGrow, Connectivity6And18And26On3D) {
  // Three voxels: (1,1,1), its edge neighbour (2,2,1) and the corner neighbour (3,3,2) of that.
  ImageGeometry g;
  g.size = {6, 6, 5, 1};
  g.spacing = {0.5, 1.5, 2.5};
  g.direction = anatomesh::test::oblique_direction();
  Image<float> img(g, 0.0f);
  img(1, 1, 1) = img(2, 2, 1) = img(3, 3, 2) = 10;
  auto grow = [&](int c) {
    return count(connected_threshold(img.cview(), {{1, 1, 1}},
                                     {.lower = 5, .upper = 15, .connectivity = c}));
  };
  EXPECT_EQ(grow(6), 1);
  EXPECT_EQ(grow(18), 2);
  EXPECT_EQ(grow(26), 3);
  // A seed outside the band starts nothing; several seeds union.
  EXPECT_EQ(count(connected_threshold(img.cview(), {{0, 0, 0}}, {.lower = 5, .upper = 15})), 0);
  EXPECT_EQ(count(connected_threshold(img.cview(), {{1, 1, 1}, {3, 3, 2}},
                                      {.lower = 5, .upper = 15, .connectivity = 6})),
            2);
}

TEST(RegionGrow, GrowsTheSpherePhantomExactlyOnAnObliqueGrid) {
  const Phantom ph = make_phantom(PhantomKind::sphere,
                                  {.size = 32, .spacing = {0.8, 1.1, 1.7},
                                   .direction = anatomesh::test::oblique_direction(),
                                   .noise_sigma = 5, .seed = 3});
  const Vec3d ci = ph.image.geometry().world_to_index(ph.centre_mm);
  const Index3 seed{std::llround(ci.x()), std::llround(ci.y()), std::llround(ci.z())};
  const auto m = connected_threshold(ph.image.cview(), {seed}, {.lower = 50, .upper = 1e9});
  EXPECT_GE(dice(m, ph.labels), 0.999);
  const auto cc = confidence_connected(ph.image.cview(), {seed},
                                       {.multiplier = 3, .iterations = 3, .initial_radius = 2});
  EXPECT_GE(dice(cc.mask, ph.labels), 0.99);
  EXPECT_NEAR(cc.mean, 100, 1.0);
  EXPECT_NEAR(std::sqrt(cc.variance), 5, 0.5);
}

TEST(RegionGrow, BadInput) {
  ImageGeometry g;
  g.size = {8, 8, 8, 1};
  Image<float> img(g, 1.0f);
  try {
    (void)connected_threshold(img.cview(), {{8, 0, 0}}, {.lower = 0, .upper = 2});
    ADD_FAILURE() << "seed outside accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("--seed"), std::string::npos) << e.what();
  }
  EXPECT_THROW(connected_threshold(img.cview(), {{-1, 0, 0}}, {.lower = 0, .upper = 2}), InputError);
  EXPECT_THROW(connected_threshold(img.cview(), {}, {.lower = 0, .upper = 2}), InputError);
  EXPECT_THROW(connected_threshold(img.cview(), {{0, 0, 0}}, {.lower = 3, .upper = 2}),
               ParameterError);
  EXPECT_THROW(connected_threshold(img.cview(), {{0, 0, 0}},
                                   {.lower = 0, .upper = 2, .connectivity = 7}),
               ParameterError);
  EXPECT_THROW(confidence_connected(img.cview(), {{0, 0, 9}}), InputError);
  EXPECT_THROW(confidence_connected(img.cview(), {{0, 0, 0}}, {.multiplier = 0}), ParameterError);
  EXPECT_THROW(confidence_connected(img.cview(), {{0, 0, 0}}, {.iterations = -1}), ParameterError);
  EXPECT_THROW(confidence_connected(img.cview(), {{0, 0, 0}}, {.initial_radius = 50}),
               ParameterError);
  // A constant image: σ = 0, the region is every voxel of the seed's intensity (no crash).
  const auto r = confidence_connected(img.cview(), {{1, 1, 1}});
  EXPECT_EQ(count(r.mask), 512);
}
