#include "anatomesh/mesh/face_merge.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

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

} // namespace
} // namespace anatomesh
