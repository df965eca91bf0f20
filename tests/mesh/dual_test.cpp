#include "anatomesh/mesh/dual.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/distance.hpp"
#include "anatomesh/mesh/intersect.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace anatomesh {
namespace {

Image<std::uint8_t> ball(const ImageGeometry& g, double r) {
  const Vec3d c(double(g.size[0] - 1) / 2, double(g.size[1] - 1) / 2, double(g.size[2] - 1) / 2);
  return test::make_mask(g, [&](auto i, auto j, auto k) {
    return (Vec3d(double(i), double(j), double(k)) - c).norm() <= r;
  });
}

TEST(Dual, ZeroIterationsIsTheBlockForm) {
  const auto g = test::oblique_geometry(9, 9, 9, true);
  const auto img = ball(g, 3.2);
  const TriMesh d = dual_surface(img.cview(), {.iterations = 0});
  const TriMesh c = cuberille(img.cview());
  ASSERT_EQ(d.vertex_count(), c.vertex_count());
  for (std::size_t v = 0; v < d.vertex_count(); ++v)
    EXPECT_LT((d.points[v] - c.points[v]).norm(), 1e-9);
  EXPECT_NEAR(test::signed_volume(d), test::signed_volume(c), 1e-9);
}

TEST(Dual, BallIsASmoothSphereCloserToTheTrueAreaThanTheBlocks) {
  ImageGeometry g;
  g.size = {25, 25, 25, 1};
  const double r = 9.5;
  const auto img = ball(g, r);
  const TriMesh d = dual_surface(img.cview());
  const auto t = test::check_topology(d);
  EXPECT_TRUE(t.manifold());
  EXPECT_EQ(t.euler(), 2);
  const double area = 4 * std::numbers::pi * r * r;
  const double vol = 4.0 / 3.0 * std::numbers::pi * r * r * r;
  EXPECT_LT(std::abs(test::surface_area(d) - area) / area, 0.06);
  EXPECT_GT(std::abs(test::surface_area(cuberille(img.cview())) - area) / area, 0.3);
  EXPECT_LT(std::abs(test::signed_volume(d) - vol) / vol, 0.06);
}

TEST(Dual, VerticesStayWithinTheirCellsOnObliqueAnisotropicGrids) {
  const auto g = test::oblique_geometry(12, 11, 10, true);
  const auto img = ball(g, 4.1);
  const TriMesh d = dual_surface(img.cview(), {.iterations = 50, .relaxation = 1.0});
  EXPECT_GT(test::signed_volume(d), 0.0); // outward despite det < 0
  const TriMesh block = cuberille(img.cview());
  ASSERT_EQ(block.vertex_count(), d.vertex_count());
  for (std::size_t v = 0; v < d.vertex_count(); ++v) {
    const Vec3d step = g.world_to_index(d.points[v]) - g.world_to_index(block.points[v]);
    EXPECT_LE(step.cwiseAbs().maxCoeff(), 0.5 + 1e-9);
  }
  // Never more than half a voxel diagonal from the block surface.
  const double half_diag = 0.5 * g.spacing.norm();
  EXPECT_LE(mesh_label_distance(d, img.cview()).a_to_b.max, half_diag);
}

TEST(Dual, QuadsAreSplitAlongTheShorterDiagonal) {
  const auto g = test::oblique_geometry(10, 10, 10, false);
  const auto img = ball(g, 3.7);
  const TriMesh d = dual_surface(img.cview());
  const auto& quad = d.face_attributes.get<std::int32_t>("quad");
  int checked = 0;
  for (std::size_t t = 0; t + 1 < d.triangle_count(); ++t) {
    if (quad[t] != quad[t + 1] || (t + 2 < quad.size() && quad[t + 2] == quad[t])) continue;
    const Tri a = d.triangles[t], b = d.triangles[t + 1];
    // The shared edge of the two triangles is the diagonal used.
    std::vector<std::int32_t> shared, other;
    for (auto v : a) (std::find(b.begin(), b.end(), v) != b.end() ? shared : other).push_back(v);
    for (auto v : b) if (std::find(a.begin(), a.end(), v) == a.end()) other.push_back(v);
    ASSERT_EQ(shared.size(), 2u);
    ASSERT_EQ(other.size(), 2u);
    const double used = (d.points[std::size_t(shared[0])] - d.points[std::size_t(shared[1])]).norm();
    const double alt = (d.points[std::size_t(other[0])] - d.points[std::size_t(other[1])]).norm();
    EXPECT_LE(used, alt + 1e-12);
    ++checked;
    ++t;
  }
  EXPECT_GT(checked, 50);
}

TEST(Dual, RandomFieldsAreClosedOrientedManifoldsWithoutSelfIntersections) {
  for (std::uint32_t seed = 0; seed < 1000; ++seed) {
    const auto img = test::random_field(16, seed + 5000, seed % 3 == 0 ? 0.3 : 0.6);
    const int conn = seed % 2 ? 6 : 18;
    const TriMesh m = dual_surface(img.cview(), {.connectivity = conn});
    const auto t = test::check_topology(m);
    ASSERT_TRUE(t.manifold()) << "seed " << seed << " connectivity " << conn;
    ASSERT_GT(test::signed_volume(m), 0.0) << "seed " << seed;
    if (seed % 10 == 0) {
      ASSERT_EQ(self_intersections(m, {.ignore_touching = true}).count, 0) << "seed " << seed;
    }
  }
}

TEST(Dual, ResultDoesNotDependOnTheThreadCount) {
  const auto g = test::oblique_geometry(70, 17, 23, true);
  std::uint32_t state = 12345;
  const auto img = test::make_mask(g, [&](auto, auto, auto) {
    state = state * 1664525u + 1013904223u;
    return (state >> 16) % 100 < 55;
  });
  for (int conn : {6, 18}) {
    const int before = thread_count();
    set_threads(0);
    const TriMesh serial = dual_surface(img.cview(), {.connectivity = conn});
    set_threads(2);
    const TriMesh two = dual_surface(img.cview(), {.connectivity = conn});
    set_threads(before);
    EXPECT_EQ(serial.points, two.points) << conn;
    EXPECT_EQ(serial.triangles, two.triangles) << conn;
    EXPECT_TRUE(test::check_topology(serial).manifold()) << conn;
  }
}

TEST(Dual, BadParameters) {
  ImageGeometry g;
  g.size = {3, 3, 3, 1};
  Image<std::uint8_t> img(g, 0);
  EXPECT_THROW(dual_surface(img.cview()), InputError);
  img(1, 1, 1) = 1;
  EXPECT_THROW(dual_surface(img.cview(), {.iterations = -1}), ParameterError);
  EXPECT_THROW(dual_surface(img.cview(), {.relaxation = 0.0}), ParameterError);
  EXPECT_THROW(dual_surface(img.cview(), {.relaxation = std::nan("")}), ParameterError);
  EXPECT_THROW(dual_surface(img.cview(), {.connectivity = 4}), ParameterError);
}

} // namespace
} // namespace anatomesh
