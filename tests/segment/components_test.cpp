// Connected components against ITK's ConnectedComponentImageFilter + RelabelComponentImageFilter
// in the same test (face and full connectivity, anisotropic oblique 3D); the 18-neighbourhood,
// the table, hole filling and the largest component on phantoms.
#include "anatomesh/segment/components.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/segment/threshold.hpp"
#include "segment/segment_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkConnectedComponentImageFilter.h>
#include <itkRelabelComponentImageFilter.h>

#include <map>
#include <random>

using namespace anatomesh;

namespace {

/// A random blobby mask: smoothed (box-averaged) uniform noise, thresholded.
Image<std::uint8_t> random_mask(std::uint64_t seed, double fill) {
  ImageGeometry g;
  g.size = {30, 26, 22, 1};
  g.spacing = {0.7, 1.2, 2.0};
  g.origin = {-10, 4, 7};
  g.direction = anatomesh::test::oblique_direction(1.1);
  Image<float> noise(g);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  for (auto& v : noise.buffer()) v = u(rng);
  Image<float> s(g, 0.0f);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        float acc = 0;
        int n = 0;
        for (int d = -1; d <= 1; ++d)
          for (int e = -1; e <= 1; ++e) {
            if (!g.contains(i + d, j + e, k)) continue;
            acc += noise(i + d, j + e, k);
            ++n;
          }
        s(i, j, k) = acc / float(n);
      }
  std::vector<float> sorted = s.buffer();
  std::sort(sorted.begin(), sorted.end());
  const float t = sorted[static_cast<std::size_t>((1 - fill) * double(sorted.size()))];
  return binary_threshold(s.cview(), t, 1e9);
}

} // namespace

TEST(Components, MatchItkConnectedComponentsUpToLabelPermutation) {
  for (std::uint64_t seed : {1u, 2u}) {
    const auto mask = random_mask(seed, 0.3);
    for (bool full : {false, true}) {
      SCOPED_TRACE(std::to_string(seed) + (full ? " full" : " face"));
      using M = itk::Image<std::uint8_t, 3>;
      using L = itk::Image<std::int32_t, 3>;
      auto cc = itk::ConnectedComponentImageFilter<M, L>::New();
      cc->SetInput(anatomesh::test::to_itk(mask));
      cc->SetFullyConnected(full);
      auto rl = itk::RelabelComponentImageFilter<L, L>::New();
      rl->SetInput(cc->GetOutput());
      rl->Update();
      const auto ref = anatomesh::test::from_itk(rl->GetOutput());
      const Components ours = connected_components(mask.cview(), full ? 26 : 6);
      ASSERT_EQ(ours.table.size(), rl->GetNumberOfObjects());
      EXPECT_GT(ours.table.size(), 5u);
      // A bijection between our labels and ITK's.
      std::map<std::int32_t, std::int32_t> fwd, bwd;
      bool bijective = true;
      for (std::int64_t i = 0; i < ref.count(); ++i) {
        const std::int32_t a = ours.labels[i], b = ref[i];
        if ((a == 0) != (b == 0)) bijective = false;
        if (!a) continue;
        auto [it, fresh] = fwd.emplace(a, b);
        auto [jt, fresh2] = bwd.emplace(b, a);
        if (it->second != b || jt->second != a) bijective = false;
      }
      EXPECT_TRUE(bijective);
      // Sizes: ours sorted descending and equal to ITK's per matched label.
      const auto& sizes = rl->GetSizeOfObjectsInPixels();
      for (std::size_t l = 0; l < ours.table.size(); ++l) {
        const auto& c = ours.table[l];
        EXPECT_EQ(c.label, static_cast<std::int32_t>(l + 1));
        if (l) {
          EXPECT_LE(c.voxels, ours.table[l - 1].voxels);
        }
        EXPECT_EQ(static_cast<std::uint64_t>(c.voxels),
                  sizes[static_cast<std::size_t>(fwd[c.label] - 1)]);
        EXPECT_NEAR(c.volume_mm3, double(c.voxels) * 0.7 * 1.2 * 2.0, 1e-9);
      }
    }
  }
}

TEST(Components, EighteenNeighbourhoodSitsBetweenSixAndTwentySix) {
  const auto mask = random_mask(7, 0.35);
  const auto n6 = connected_components(mask.cview(), 6).table.size();
  const auto n18 = connected_components(mask.cview(), 18).table.size();
  const auto n26 = connected_components(mask.cview(), 26).table.size();
  EXPECT_GE(n6, n18);
  EXPECT_GE(n18, n26);
  // Hand-made: an edge pair and a corner pair.
  ImageGeometry g;
  g.size = {5, 5, 5, 1};
  Image<std::uint8_t> m(g, 0);
  m(0, 0, 0) = m(1, 1, 0) = 1;  // edge neighbours
  m(3, 3, 3) = m(4, 4, 4) = 1;  // corner neighbours
  EXPECT_EQ(connected_components(m.cview(), 6).table.size(), 4u);
  EXPECT_EQ(connected_components(m.cview(), 18).table.size(), 3u);
  EXPECT_EQ(connected_components(m.cview(), 26).table.size(), 2u);
}

TEST(Components, TableCentroidsAndLargestOnTwoSpheres) {
  PhantomOptions o{.size = 40, .spacing = {0.9, 1.2, 1.0},
                   .direction = anatomesh::test::oblique_direction()};
  const Phantom ph = make_phantom(PhantomKind::two_spheres, o);
  // Keep sphere 1 whole and sphere 2 minus a slab far from the tangent point, so sizes differ,
  // then separate them by clearing the voxels near the tangent point.
  Image<std::uint8_t> m(ph.labels.geometry(), 0);
  const auto& g = m.geometry();
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3d p = g.index_to_world(Vec3d(double(i), double(j), double(k))) - ph.centre_mm;
        const int l = ph.labels(i, j, k);
        if (!l || std::abs(p.x()) < 2.0) continue;
        if (l == 2 && p.x() > 12) continue;
        m(i, j, k) = 1;
      }
  const Components c = connected_components(m.cview(), 26);
  ASSERT_EQ(c.table.size(), 2u);
  EXPECT_GT(c.table[0].voxels, c.table[1].voxels);
  // Label 1 is the left (−x) sphere; its centroid lies on the −x side, in world mm.
  EXPECT_LT(c.table[0].centroid_mm.x() - ph.centre_mm.x(), -5);
  EXPECT_GT(c.table[1].centroid_mm.x() - ph.centre_mm.x(), 2);
  // Centroid against a direct computation.
  Vec3d sum = Vec3d::Zero();
  std::int64_t n = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (c.labels(i, j, k) == 2) {
          sum += g.index_to_world(Vec3d(double(i), double(j), double(k)));
          ++n;
        }
  EXPECT_EQ(n, c.table[1].voxels);
  EXPECT_LT((sum / double(n) - c.table[1].centroid_mm).norm(), 1e-9);
  const auto largest = largest_component(m.cview());
  for (std::int64_t i = 0; i < m.count(); ++i) ASSERT_EQ(largest[i], c.labels[i] == 1);
}

TEST(Components, FillHolesFillsAnEnclosedCavityOnly) {
  PhantomOptions o{.size = 36, .spacing = {1.0, 0.8, 1.3},
                   .direction = anatomesh::test::oblique_direction()};
  const Phantom outer = make_phantom(PhantomKind::sphere, o);
  // Hollow ball: the sphere minus a concentric ball of half its radius.
  Image<std::uint8_t> shell = outer.labels;
  const auto& g = shell.geometry();
  const double r = 0.35 * 36 * 0.8 * 0.5;
  std::int64_t cavity = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if ((g.index_to_world(Vec3d(double(i), double(j), double(k))) - outer.centre_mm).norm() <
            r) {
          shell(i, j, k) = 0;
          ++cavity;
        }
  ASSERT_GT(cavity, 100);
  const auto filled = fill_holes(shell.cview(), 26);
  EXPECT_EQ(filled.buffer(), outer.labels.buffer());
  // Opening the cavity to the outside (a tunnel along +i) keeps it unfilled.
  Image<std::uint8_t> open = shell;
  const Vec3d ci = g.world_to_index(outer.centre_mm);
  for (std::int64_t i = std::llround(ci.x()); i < g.size[0]; ++i)
    open(i, std::llround(ci.y()), std::llround(ci.z())) = 0;
  const auto f2 = fill_holes(open.cview(), 26);
  EXPECT_EQ(f2.buffer(), open.buffer());
}

TEST(Components, BadInput) {
  ImageGeometry g;
  g.size = {4, 4, 4, 1};
  Image<std::uint8_t> empty(g, 0);
  EXPECT_TRUE(connected_components(empty.cview()).table.empty());
  try {
    (void)largest_component(empty.cview());
    ADD_FAILURE() << "empty mask accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("empty"), std::string::npos);
  }
  EXPECT_THROW(connected_components(empty.cview(), 10), ParameterError);
  EXPECT_THROW(fill_holes(empty.cview(), 0), ParameterError);
}
