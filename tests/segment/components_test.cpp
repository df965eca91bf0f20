// Connected components against ITK's ConnectedComponentImageFilter + RelabelComponentImageFilter
// in the same test (face and full connectivity, anisotropic oblique 3D); the 18-neighbourhood,
// the table, hole filling and the largest component on phantoms.
#include "anatomesh/segment/components.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/segment/connectivity.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/segment/threshold.hpp"
#include "segment/segment_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkConnectedComponentImageFilter.h>
#include <itkRelabelComponentImageFilter.h>

#include <map>
#include <queue>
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

/// Reference labelling by breadth-first flood fill over the voxel neighbourhood (independent of
/// the run-based algorithm): labels in raster order of each component's first voxel.
Image<std::int32_t> flood_fill_labels(const Image<std::uint8_t>& m, int connectivity) {
  const auto& g = m.geometry();
  const auto offs = neighbour_offsets(connectivity, g.size[2] == 1);
  Image<std::int32_t> lab(g, 0);
  std::int32_t next = 0;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        if (!m(i, j, k) || lab(i, j, k)) continue;
        ++next;
        std::queue<Index3> q;
        q.push({i, j, k});
        lab(i, j, k) = next;
        while (!q.empty()) {
          const Index3 p = q.front();
          q.pop();
          for (const auto& d : offs) {
            const std::int64_t a = p[0] + d[0], b = p[1] + d[1], c = p[2] + d[2];
            if (!g.contains(a, b, c) || !m(a, b, c) || lab(a, b, c)) continue;
            lab(a, b, c) = next;
            q.push({a, b, c});
          }
        }
      }
  return lab;
}

/// Random mask of isolated voxels and short runs (many components, many seams between slabs).
Image<std::uint8_t> speckle_mask(std::int64_t nx, std::int64_t ny, std::int64_t nz,
                                 std::uint64_t seed, double fill) {
  ImageGeometry g;
  g.dimension = nz == 1 ? 2 : 3;
  g.size = {nx, ny, nz, 1};
  g.spacing = {0.8, 1.1, 1.7};
  g.direction = anatomesh::test::oblique_direction(0.3);
  Image<std::uint8_t> m(g, 0);
  std::mt19937_64 rng(seed);
  std::bernoulli_distribution b(fill);
  for (auto& v : m.buffer()) v = b(rng) ? 1 : 0;
  return m;
}

} // namespace

TEST(Components, MatchFloodFillForEveryConnectivityIn2DAnd3D) {
  // Random speckle near the percolation threshold: thousands of components, long thin ones that
  // cross the 8-slice slab seams, every diagonal case of the run overlap test.
  struct Case {
    std::int64_t nx, ny, nz;
    double fill;
  };
  for (const Case& cs : {Case{23, 17, 41, 0.22}, Case{37, 29, 1, 0.45}, Case{1, 9, 70, 0.5},
                         Case{64, 3, 19, 0.3}}) {
    const auto m = speckle_mask(cs.nx, cs.ny, cs.nz, 11, cs.fill);
    for (int c : {6, 18, 26}) {
      SCOPED_TRACE(std::to_string(cs.nx) + "x" + std::to_string(cs.ny) + "x" +
                   std::to_string(cs.nz) + " c" + std::to_string(c));
      const auto ref = flood_fill_labels(m, c);
      const Components ours = connected_components(m.cview(), c);
      std::int32_t nref = 0;
      for (auto v : ref.buffer()) nref = std::max(nref, v);
      ASSERT_EQ(static_cast<std::int32_t>(ours.table.size()), nref);
      std::map<std::int32_t, std::int32_t> fwd, bwd;
      std::map<std::int32_t, std::int64_t> size;
      std::map<std::int32_t, Index3> lo, hi;
      for (std::int64_t k = 0; k < cs.nz; ++k)
        for (std::int64_t j = 0; j < cs.ny; ++j)
          for (std::int64_t i = 0; i < cs.nx; ++i) {
            const std::int32_t a = ours.labels(i, j, k), b = ref(i, j, k);
            ASSERT_EQ(a == 0, b == 0);
            if (!a) continue;
            ASSERT_EQ(fwd.emplace(a, b).first->second, b);
            ASSERT_EQ(bwd.emplace(b, a).first->second, a);
            ++size[a];
            auto [l, fresh] = lo.emplace(a, Index3{i, j, k});
            auto [h, fresh2] = hi.emplace(a, Index3{i, j, k});
            for (int d = 0; d < 3; ++d) {
              const std::int64_t x = d == 0 ? i : d == 1 ? j : k;
              l->second[static_cast<std::size_t>(d)] = std::min(l->second[static_cast<std::size_t>(d)], x);
              h->second[static_cast<std::size_t>(d)] = std::max(h->second[static_cast<std::size_t>(d)], x);
            }
          }
      // Sizes descending, ties in order of first voxel (= the flood fill's label order).
      for (std::size_t l = 0; l < ours.table.size(); ++l) {
        const auto& t = ours.table[l];
        EXPECT_EQ(t.voxels, size[t.label]);
        EXPECT_EQ(t.bbox_min, lo[t.label]);
        EXPECT_EQ(t.bbox_max, hi[t.label]);
        if (l) {
          const auto& p = ours.table[l - 1];
          ASSERT_GE(p.voxels, t.voxels);
          if (p.voxels == t.voxels) {
            EXPECT_LT(fwd[p.label], fwd[t.label]);
          }
        }
      }
    }
  }
}

TEST(Components, IdenticalForAnyThreadCount) {
  const auto m = speckle_mask(48, 40, 60, 5, 0.3);
  set_threads(1);
  const Components a = connected_components(m.cview(), 26);
  const auto fa = fill_holes(m.cview(), 6);
  const auto la = largest_component(m.cview(), 18);
  set_threads(2);
  const Components b = connected_components(m.cview(), 26);
  const auto fb = fill_holes(m.cview(), 6);
  const auto lb = largest_component(m.cview(), 18);
  set_threads(0);
  EXPECT_EQ(a.labels.buffer(), b.labels.buffer());
  ASSERT_EQ(a.table.size(), b.table.size());
  for (std::size_t l = 0; l < a.table.size(); ++l) {
    EXPECT_EQ(a.table[l].voxels, b.table[l].voxels);
    EXPECT_EQ(a.table[l].centroid_mm, b.table[l].centroid_mm);
  }
  EXPECT_EQ(fa.buffer(), fb.buffer());
  EXPECT_EQ(la.buffer(), lb.buffer());
}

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
  EXPECT_THROW(largest_component(empty.cview(), 5), ParameterError);
  g.dimension = 4;
  g.size = {4, 4, 4, 3};
  Image<std::uint8_t> frames(g, 1);
  try {
    (void)connected_components(frames.cview());
    ADD_FAILURE() << "4D mask accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("frame"), std::string::npos);
  }
}
