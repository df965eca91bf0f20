#include "anatomesh/mesh/face_merge.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>
#include <set>

namespace anatomesh {
namespace {

TEST(FaceMerge, BoxBecomesSixFacesWithExactVolumeAndArea) {
  for (bool oblique : {false, true}) {
    ImageGeometry g;
    g.size = {14, 13, 12, 1};
    if (oblique) g = test::oblique_geometry(14, 13, 12, true);
    auto img = test::make_mask(g, [](auto i, auto j, auto k) {
      return i >= 2 && i < 12 && j >= 1 && j < 11 && k >= 1 && k < 11;
    });
    const MergedSurface r = merged_block_surface(img.cview());
    EXPECT_EQ(r.faces_before, 600);
    EXPECT_EQ(r.polygons, 6);
    EXPECT_EQ(r.triangles_after, 12);
    EXPECT_EQ(r.mesh.vertex_count(), 8u);
    const TriMesh block = cuberille(img.cview());
    EXPECT_NEAR(test::signed_volume(r.mesh), test::signed_volume(block), 1e-6);
    EXPECT_NEAR(test::signed_volume(r.mesh), 1000 * g.voxel_volume(), 1e-6);
    EXPECT_NEAR(test::surface_area(r.mesh), test::surface_area(block), 1e-6);
    EXPECT_TRUE(test::check_topology(r.mesh).manifold());
  }
}

TEST(FaceMerge, PlateWithAHoleKeepsItsTopology) {
  ImageGeometry g;
  g.size = {12, 12, 5, 1};
  auto img = test::make_mask(g, [](auto i, auto j, auto k) {
    const bool plate = i >= 1 && i <= 10 && j >= 1 && j <= 10 && k >= 1 && k <= 2;
    const bool hole = i >= 4 && i <= 6 && j >= 5 && j <= 7;
    return plate && !hole;
  });
  const MergedSurface r = merged_block_surface(img.cview());
  const auto t = test::check_topology(r.mesh);
  EXPECT_TRUE(t.manifold());
  EXPECT_EQ(t.euler(), 0); // a torus
  EXPECT_EQ(r.polygons, 10); // top, bottom (with holes), 4 outer and 4 hole walls
  EXPECT_LT(r.triangles_after, r.triangles_before / 4);
  EXPECT_NEAR(test::signed_volume(r.mesh), test::signed_volume(cuberille(img.cview())), 1e-9);
}

TEST(FaceMerge, BallAndRandomFieldsStayExactClosedManifolds) {
  ImageGeometry g;
  g.size = {21, 21, 21, 1};
  auto ball = test::make_mask(g, [](auto i, auto j, auto k) {
    const double x = double(i) - 10, y = double(j) - 10, z = double(k) - 10;
    return x * x + y * y + z * z <= 64;
  });
  const MergedSurface r = merged_block_surface(ball.cview());
  EXPECT_TRUE(test::check_topology(r.mesh).manifold());
  EXPECT_EQ(test::check_topology(r.mesh).euler(), 2);
  EXPECT_LT(r.polygons, r.faces_before / 2);
  EXPECT_NEAR(test::signed_volume(r.mesh), test::signed_volume(cuberille(ball.cview())), 1e-9);
  EXPECT_NEAR(test::surface_area(r.mesh), test::surface_area(cuberille(ball.cview())), 1e-9);
  for (std::uint32_t seed = 0; seed < 200; ++seed) {
    const auto img = test::random_field(12, seed + 9000, seed % 2 ? 0.5 : 0.8);
    const int conn = seed % 3 == 0 ? 18 : 6;
    const MergedSurface m = merged_block_surface(img.cview(), {.connectivity = conn});
    const TriMesh block = cuberille(img.cview(), {.connectivity = conn});
    const auto t = test::check_topology(m.mesh);
    ASSERT_TRUE(t.manifold()) << "seed " << seed;
    ASSERT_EQ(t.euler(), test::check_topology(block).euler()) << "seed " << seed;
    ASSERT_NEAR(test::signed_volume(m.mesh), test::signed_volume(block), 1e-9) << "seed " << seed;
    ASSERT_NEAR(test::surface_area(m.mesh), test::surface_area(block), 1e-9) << "seed " << seed;
    ASSERT_LE(m.polygons, m.faces_before);
  }
}

TEST(FaceMerge, BadInput) {
  ImageGeometry g;
  g.size = {3, 3, 3, 1};
  Image<std::uint8_t> img(g, 0);
  EXPECT_THROW(merged_block_surface(img.cview()), InputError);
  img(1, 1, 1) = 1;
  EXPECT_THROW(merged_block_surface(img.cview(), {.connectivity = 3}), ParameterError);
}

// ---- Multi-label -----------------------------------------------------------------------------

using TriKey = std::array<std::array<std::int64_t, 3>, 3>;
TriKey tri_key(const TriMesh& m, std::size_t t, bool reversed) {
  TriKey k;
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t d = 0; d < 3; ++d)
      k[c][d] = std::llround(m.points[static_cast<std::size_t>(m.triangles[t][c])][int(d)] * 1e6);
  if (reversed) std::swap(k[1], k[2]);
  std::rotate(k.begin(), std::min_element(k.begin(), k.end()), k.end());
  return k;
}

/// Checks a merged multi-label result against the label image: each label's surface is a closed
/// oriented manifold with the label's voxel volume and the block area, made of complex triangles
/// (oriented out of the label) with the right pair; returns the number of complex triangles.
template <class T>
std::size_t check_merged(const Image<T>& img, const MergedMultiLabel& r, const std::string& what) {
  const ImageGeometry& g = img.geometry();
  std::map<TriKey, std::pair<int, int>> cx;
  const auto& cl = r.surfaces.complex.face_attributes.get<std::int32_t>("labels");
  for (std::size_t t = 0; t < r.surfaces.complex.triangle_count(); ++t)
    EXPECT_TRUE(cx.emplace(tri_key(r.surfaces.complex, t, false), std::pair{cl[2 * t], cl[2 * t + 1]})
                    .second)
        << what;
  const MultiLabelSurfaces plain = multilabel_surfaces(img.cview());
  // Quads that cuberille fans (midpoints where a label touches itself along an edge) are the
  // one place where a label's triangles are not the complex's, merged or not: the merged
  // surfaces may miss the complex exactly where the plain ones do.
  std::set<TriKey> plain_cx, plain_miss;
  for (std::size_t t = 0; t < plain.complex.triangle_count(); ++t)
    plain_cx.insert(tri_key(plain.complex, t, false));
  for (std::size_t s = 0; s < plain.surfaces.size(); ++s) {
    const auto& lab = plain.surfaces[s].face_attributes.get<std::int32_t>("labels");
    for (std::size_t f = 0; f < plain.surfaces[s].triangle_count(); ++f) {
      const TriKey k = tri_key(plain.surfaces[s], f, lab[2 * f] < lab[2 * f + 1]);
      if (!plain_cx.count(k)) plain_miss.insert(k);
    }
  }
  std::size_t miss = 0;
  double sum = 0;
  for (std::size_t s = 0; s < r.surfaces.surfaces.size(); ++s) {
    const TriMesh& m = r.surfaces.surfaces[s];
    const auto L = static_cast<int>(r.surfaces.labels[s]);
    const auto t = test::check_topology(m);
    EXPECT_TRUE(t.manifold()) << what << " label " << L;
    EXPECT_EQ(t.euler(), test::check_topology(plain.surfaces[s]).euler()) << what << " label " << L;
    std::int64_t voxels = 0;
    for (auto v : img.buffer()) voxels += int(v) == L;
    EXPECT_NEAR(test::signed_volume(m), double(voxels) * g.voxel_volume(), 1e-6) << what;
    EXPECT_NEAR(test::surface_area(m), test::surface_area(plain.surfaces[s]), 1e-6) << what;
    sum += test::signed_volume(m);
    const auto& lab = m.face_attributes.get<std::int32_t>("labels");
    for (std::size_t f = 0; f < m.triangle_count(); ++f) {
      const int nb = lab[2 * f + 1];
      const TriKey k = tri_key(m, f, L < nb);
      const auto it = cx.find(k);
      if (it == cx.end() && plain_miss.count(k)) {
        ++miss;
        continue;
      }
      EXPECT_TRUE(it != cx.end() && it->second == (std::pair{std::max(L, nb), std::min(L, nb)}))
          << what << " label " << L << " triangle " << f;
    }
  }
  auto fg = test::make_mask(g, [&](auto i, auto j, auto k) { return img(i, j, k) != 0; });
  EXPECT_NEAR(sum, test::signed_volume(cuberille(fg.cview())), 1e-6) << what;
  EXPECT_EQ(miss, plain_miss.size()) << what;
  EXPECT_EQ(r.triangles_before, static_cast<std::int64_t>(plain.complex.triangle_count()));
  EXPECT_EQ(r.triangles_after, static_cast<std::int64_t>(r.surfaces.complex.triangle_count()));
  return r.surfaces.complex.triangle_count();
}

TEST(FaceMergeMultiLabel, BoxesShareMergedInterfacesOnObliqueGeometry) {
  for (bool oblique : {false, true}) {
    ImageGeometry g;
    g.size = {16, 14, 12, 1};
    if (oblique) g = test::oblique_geometry(16, 14, 12, true);
    Image<std::uint8_t> img(g, 0);
    for (std::int64_t k = 2; k < 10; ++k)
      for (std::int64_t j = 2; j < 12; ++j)
        for (std::int64_t i = 2; i < 14; ++i) img(i, j, k) = i < 8 ? 1 : 2;
    for (std::int64_t k = 6; k < 10; ++k)
      for (std::int64_t j = 7; j < 12; ++j)
        for (std::int64_t i = 2; i < 14; ++i) img(i, j, k) = 3; // a bar on both boxes
    const MergedMultiLabel r = merged_multilabel_surfaces(img.cview());
    check_merged(img, r, oblique ? "oblique" : "axis-aligned");
    // Every interface of one plane and pair is one rectangle or a few: far fewer triangles.
    EXPECT_LT(r.triangles_after * 4, r.triangles_before);
    EXPECT_LT(r.polygons, 40);
  }
}

TEST(FaceMergeMultiLabel, RandomLabelMapsStayExactAndConforming) {
  for (std::uint32_t seed = 0; seed < 60; ++seed) {
    ImageGeometry g;
    g.size = {10, 9, 8, 1};
    g.spacing = Vec3d(1.0, 0.7, 1.3);
    Image<std::int16_t> img(g, 0);
    std::mt19937 rng(seed + 100);
    // 2×2×2 blocks of random labels 0..3 (flat regions to merge), then single-voxel noise
    // (self-touching edges and corners).
    std::uniform_int_distribution<int> lab(0, 3), pos(0, 9);
    for (std::int64_t k = 0; k < 8; k += 2)
      for (std::int64_t j = 0; j < 9; j += 2)
        for (std::int64_t i = 0; i < 10; i += 2) {
          const auto l = static_cast<std::int16_t>(lab(rng));
          for (std::int64_t c = 0; c < 8; ++c)
            if (g.contains(i + (c & 1), j + (c >> 1 & 1), k + (c >> 2)))
              img(i + (c & 1), j + (c >> 1 & 1), k + (c >> 2)) = l;
        }
    for (int n = 0; n < 12; ++n)
      img(pos(rng), pos(rng) % 9, pos(rng) % 8) = static_cast<std::int16_t>(lab(rng));
    bool any = false;
    for (auto v : img.buffer()) any = any || v != 0;
    if (!any) continue;
    const MergedMultiLabel r = merged_multilabel_surfaces(img.cview());
    check_merged(img, r, "seed " + std::to_string(seed));
    EXPECT_LT(r.triangles_after, r.triangles_before) << seed;
    if (::testing::Test::HasFailure()) break;
  }
}

TEST(FaceMergeMultiLabel, BadInput) {
  ImageGeometry g;
  g.size = {4, 4, 4, 1};
  Image<std::uint8_t> img(g, 0);
  EXPECT_THROW(merged_multilabel_surfaces(img.cview()), InputError);
  img(1, 1, 1) = 2;
  EXPECT_THROW(merged_multilabel_surfaces(img.cview(), {.connectivity = 18}), ParameterError);
  EXPECT_THROW(merged_multilabel_surfaces(img.cview(), {.labels = {1}}), InputError);
}

} // namespace
} // namespace anatomesh
