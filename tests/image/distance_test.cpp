// Exact EDT against brute force and against ITK's SignedMaurerDistanceMapImageFilter.
#include "anatomesh/image/distance.hpp"
#include "anatomesh/core/parallel.hpp"
#include "image/filter_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkSignedMaurerDistanceMapImageFilter.h>

#include <algorithm>
#include <cmath>
#include <limits>

using namespace anatomesh;
using namespace anatomesh::test;

namespace {

double brute_distance(const Image<std::uint8_t>& sites, std::int64_t i, std::int64_t j,
                      std::int64_t k) {
  const ImageGeometry& g = sites.geometry();
  double best = std::numeric_limits<double>::infinity();
  for (std::int64_t c = 0; c < g.size[2]; ++c)
    for (std::int64_t b = 0; b < g.size[1]; ++b)
      for (std::int64_t a = 0; a < g.size[0]; ++a)
        if (sites(a, b, c)) {
          const double dx = (a - i) * g.spacing[0], dy = (b - j) * g.spacing[1],
                       dz = (c - k) * g.spacing[2];
          best = std::min(best, dx * dx + dy * dy + dz * dz);
        }
  return std::sqrt(best);
}

double offset_distance(const ImageGeometry& g, std::int64_t o1, std::int64_t o2) {
  const std::int64_t nx = g.size[0], ny = g.size[1];
  const double dx = double(o1 % nx - o2 % nx) * g.spacing[0];
  const double dy = double((o1 / nx) % ny - (o2 / nx) % ny) * g.spacing[1];
  const double dz = double(o1 / (nx * ny) - o2 / (nx * ny)) * g.spacing[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

} // namespace

TEST(Distance, UnsignedIsExactAgainstBruteForceOnRandomAnisotropicMasks) {
  struct Case {
    ImageGeometry g;
    double p;
  };
  const Case cases[] = {{make_geometry(13, 11, 9, Vec3d(0.7, 1.3, 2.1)), 0.03},
                        {make_geometry(17, 9, 7, Vec3d(1.9, 0.4, 1.0), true, true), 0.01},
                        {make_geometry(23, 19, 1, Vec3d(0.5, 1.7, 1.0)), 0.02},
                        {make_geometry(12, 12, 12, Vec3d(1.0, 1.0, 1.0)), 0.2}};
  unsigned seed = 1;
  for (const auto& c : cases) {
    Image<std::uint8_t> m = random_mask(c.g, c.p, seed++);
    m[0] = 1; // never empty
    const DistanceResult r = distance_transform(m.cview(), {.feature_transform = true});
    ASSERT_EQ(r.feature.size(), static_cast<std::size_t>(m.count()));
    for (std::int64_t k = 0; k < c.g.size[2]; ++k)
      for (std::int64_t j = 0; j < c.g.size[1]; ++j)
        for (std::int64_t i = 0; i < c.g.size[0]; ++i) {
          const std::int64_t o = c.g.offset(i, j, k);
          const double expect = brute_distance(m, i, j, k);
          ASSERT_NEAR(r.distance[o], expect, 1e-5 * (1 + expect)) << i << "," << j << "," << k;
          // the feature is a foreground voxel at exactly that distance
          const std::int64_t f = r.feature[static_cast<std::size_t>(o)];
          ASSERT_GE(f, 0);
          ASSERT_TRUE(m[f]);
          ASSERT_NEAR(offset_distance(c.g, o, f), expect, 1e-5 * (1 + expect));
        }
  }
}

TEST(Distance, SignedMatchesItkSignedMaurerDistanceMap) {
  const ImageGeometry grids[] = {make_geometry(31, 27, 19, Vec3d(0.8, 1.3, 2.1)),
                                 make_geometry(22, 25, 17, Vec3d(1.6, 0.7, 1.0), true, true)};
  unsigned seed = 7;
  for (const auto& g : grids) {
    // a blob plus random speckle: contours of several shapes, thin parts, holes
    Image<std::uint8_t> m = random_mask(g, 0.02, seed++);
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j)
        for (std::int64_t i = 0; i < g.size[0]; ++i) {
          const double x = (i - 14) * g.spacing[0], y = (j - 12) * g.spacing[1],
                       z = (k - 8) * g.spacing[2];
          if (x * x / 64 + y * y / 49 + z * z / 100 < 1) m(i, j, k) = 1;
        }
    using I = itk::Image<std::uint8_t, 3>;
    using O = itk::Image<float, 3>;
    auto f = itk::SignedMaurerDistanceMapImageFilter<I, O>::New();
    f->SetInput(to_itk(m));
    f->SetUseImageSpacing(true);
    f->SetSquaredDistance(false);
    f->SetInsideIsPositive(false);
    f->Update();
    const Image<float> ref = from_itk(f->GetOutput());
    const DistanceResult ours =
        distance_transform(m.cview(), {.signed_distance = true, .feature_transform = true});
    EXPECT_LT(max_abs_diff(ours.distance, ref, m.count()), 1e-4);
    std::int64_t inside_neg = 0;
    for (std::int64_t n = 0; n < m.count(); ++n) {
      if (m[n] && ours.distance[n] < 0) ++inside_neg;
      if (!m[n]) {
        ASSERT_GT(ours.distance[n], 0);
      }
      // the feature of every voxel is a contour voxel (distance 0)
      ASSERT_EQ(ours.distance[ours.feature[static_cast<std::size_t>(n)]], 0.0f);
    }
    EXPECT_GT(inside_neg, 100);
  }
}

TEST(Distance, UnsignedOutsideEqualsSignedOutside) {
  const ImageGeometry g = make_geometry(20, 16, 12, Vec3d(0.9, 1.2, 1.5));
  Image<std::uint8_t> m = random_mask(g, 0.05, 3);
  const DistanceResult u = distance_transform(m.cview());
  const DistanceResult s = distance_transform(m.cview(), {.signed_distance = true});
  for (std::int64_t n = 0; n < m.count(); ++n) {
    if (m[n]) {
      ASSERT_EQ(u.distance[n], 0.0f);
      ASSERT_LE(s.distance[n], 0.0f);
    } else {
      ASSERT_FLOAT_EQ(u.distance[n], s.distance[n]);
    }
  }
}

TEST(Distance, BadInput) {
  const ImageGeometry g = make_geometry(8, 8, 8, Vec3d(1, 2, 3));
  const Image<std::uint8_t> empty(g, 0);
  EXPECT_THROW(distance_transform(empty.cview()), InputError);
  try {
    distance_transform(empty.cview());
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("empty"), std::string::npos) << e.what();
  }
  const Image<std::uint8_t> full(g, 1);
  EXPECT_THROW(distance_transform(full.cview(), {.signed_distance = true}), InputError);
  const DistanceResult z = distance_transform(full.cview());
  for (auto v : z.distance.buffer()) ASSERT_EQ(v, 0.0f);
  ImageGeometry g4 = g;
  g4.dimension = 4;
  g4.size[3] = 2;
  const Image<std::uint8_t> m4(g4, 1);
  EXPECT_THROW(distance_transform(m4.cview()), InputError);
}

TEST(Distance, IdenticalForAnyThreadCountAndLineBatching) {
  // 37 × 29 × 23: line counts that are not multiples of the 8-line batches, batches cut at the
  // slice ends of the y pass; signed, with the feature transform.
  ImageGeometry g;
  g.size = {37, 29, 23, 1};
  g.spacing = {0.7, 1.1, 1.9};
  Image<std::uint8_t> m(g, 0);
  std::uint64_t state = 99;
  for (auto& v : m.buffer()) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    v = (state >> 60) == 0 ? 1 : 0; // about 1/16 of the voxels
  }
  anatomesh::set_threads(1);
  const DistanceResult a =
      distance_transform(m.cview(), {.signed_distance = true, .feature_transform = true});
  anatomesh::set_threads(2);
  const DistanceResult b =
      distance_transform(m.cview(), {.signed_distance = true, .feature_transform = true});
  anatomesh::set_threads(0);
  EXPECT_EQ(a.distance.buffer(), b.distance.buffer());
  EXPECT_EQ(a.feature, b.feature);
  // Spot checks against brute force (outside voxels: distance to the nearest foreground voxel's
  // contour equals the distance to the nearest foreground voxel).
  for (std::int64_t o = 0; o < m.count(); o += 211) {
    if (m[o]) continue;
    const std::int64_t i = o % 37, j = (o / 37) % 29, k = o / (37 * 29);
    double best = 1e300;
    for (std::int64_t q = 0; q < m.count(); ++q)
      if (m[q]) {
        const double dx = double(q % 37 - i) * 0.7, dy = double((q / 37) % 29 - j) * 1.1,
                     dz = double(q / (37 * 29) - k) * 1.9;
        best = std::min(best, dx * dx + dy * dy + dz * dz);
      }
    EXPECT_NEAR(a.distance[o], std::sqrt(best), 1e-4);
  }
}
