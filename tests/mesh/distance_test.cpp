#include "anatomesh/mesh/distance.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

namespace anatomesh {
namespace {

// Independent reference: projection onto the plane when it falls inside, otherwise the best of
// the three clamped segment projections.
Vec3d brute_closest(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  const Vec3d n = (b - a).cross(c - a);
  auto seg = [&](const Vec3d& u, const Vec3d& v) {
    const double t = std::clamp((p - u).dot(v - u) / (v - u).squaredNorm(), 0.0, 1.0);
    return Vec3d(u + t * (v - u));
  };
  const Vec3d q = p - n * (p - a).dot(n) / n.squaredNorm();
  const bool in = n.dot((b - a).cross(q - a)) >= 0 && n.dot((c - b).cross(q - b)) >= 0 &&
                  n.dot((a - c).cross(q - c)) >= 0;
  if (in) return q;
  Vec3d best = seg(a, b);
  for (const Vec3d& s : {seg(b, c), seg(c, a)})
    if ((s - p).norm() < (best - p).norm()) best = s;
  return best;
}

TEST(Distance, PointTriangleMatchesBruteForce) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-2, 2);
  auto r = [&] { return Vec3d(u(rng), u(rng), u(rng)); };
  for (int n = 0; n < 20000; ++n) {
    const Vec3d a = r(), b = r(), c = r(), p = 2.0 * r();
    const Vec3d q = closest_point_on_triangle(p, a, b, c);
    const Vec3d ref = brute_closest(p, a, b, c);
    ASSERT_NEAR((q - p).norm(), (ref - p).norm(), 1e-9) << n;
  }
  // Degenerate triangle (collinear) falls back to segments.
  const Vec3d q = closest_point_on_triangle({0, 1, 0}, {0, 0, 0}, {1, 0, 0}, {2, 0, 0});
  EXPECT_NEAR((q - Vec3d(0, 0, 0)).norm(), 0.0, 1e-12);
}

TEST(Distance, TreeClosestMatchesExhaustiveSearch) {
  const TriMesh m = make_icosphere({1, 2, 3}, 5.0, 3);
  const TriangleTree tree(m);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-9, 9);
  for (int n = 0; n < 300; ++n) {
    const Vec3d p(u(rng), u(rng), u(rng));
    double best = std::numeric_limits<double>::infinity();
    for (const auto& t : m.triangles)
      best = std::min(best, (brute_closest(p, m.points[std::size_t(t[0])], m.points[std::size_t(t[1])],
                                           m.points[std::size_t(t[2])]) - p).norm());
    ASSERT_NEAR(tree.closest(p).distance, best, 1e-9);
  }
}

TEST(Distance, ConcentricSpheresHausdorffIsTheRadiusDifference) {
  // A rigid, oblique placement must not change anything.
  Mat3d rot = test::oblique_geometry(1, 1, 1, false).direction;
  const Vec3d shift(-30, 12, 7);
  for (bool moved : {false, true}) {
    TriMesh inner = make_icosphere({0, 0, 0}, 10.0, 4), outer = make_icosphere({0, 0, 0}, 12.0, 4);
    if (moved)
      for (auto* m : {&inner, &outer})
        for (auto& p : m->points) p = rot * p + shift;
    const SurfaceDistance d = surface_distance(inner, outer);
    // Chords of the outer sphere's triangles lie inside it by at most the sagitta (~0.01 mm).
    EXPECT_NEAR(d.hausdorff, 2.0, 0.02);
    EXPECT_NEAR(d.a_to_b.mean, 2.0, 0.02);
    EXPECT_NEAR(d.b_to_a.mean, 2.0, 0.02);
    EXPECT_LE(d.a_to_b.p95, d.a_to_b.max);
    EXPECT_GT(d.a_to_b.samples, static_cast<std::int64_t>(inner.vertex_count()));
  }
}

TEST(Distance, IdenticalMeshesAreAtZero) {
  const TriMesh m = make_torus(10, 3, 24, 12);
  const SurfaceDistance d = surface_distance(m, m, {.triangle_subdivision = 3});
  EXPECT_NEAR(d.hausdorff, 0.0, 1e-9);
}

TEST(Distance, MeshToLabelBoundaryOfAShiftedBox) {
  ImageGeometry g;
  g.size = {8, 8, 8, 1};
  auto img = test::make_mask(g, [](auto i, auto j, auto k) {
    return i >= 2 && i <= 5 && j >= 2 && j <= 5 && k >= 2 && k <= 5;
  });
  // The block spans [1.5, 5.5]^3 in world mm.
  const TriMesh exact = make_box({1.5, 1.5, 1.5}, {5.5, 5.5, 5.5});
  EXPECT_NEAR(mesh_label_distance(exact, img.cview()).hausdorff, 0.0, 1e-9);
  const TriMesh shifted = make_box({1.8, 1.5, 1.5}, {5.8, 5.5, 5.5});
  const SurfaceDistance d = mesh_label_distance(shifted, img.cview());
  EXPECT_NEAR(d.hausdorff, 0.3, 1e-9);
  EXPECT_NEAR(d.a_to_b.max, 0.3, 1e-9);
}

TEST(Distance, MeshToLabelBoundaryHonoursObliqueGeometry) {
  const auto g = test::oblique_geometry(9, 9, 9, true);
  auto img = test::make_mask(g, [](auto i, auto j, auto k) {
    return i >= 2 && i <= 6 && j >= 3 && j <= 5 && k >= 2 && k <= 4;
  });
  const TriMesh block = cuberille(img.cview());
  EXPECT_NEAR(mesh_label_distance(block, img.cview()).hausdorff, 0.0, 1e-9);
  TriMesh moved = block;
  const Vec3d n = g.direction.col(2) * 0.25; // 0.25 mm along the k axis
  for (auto& p : moved.points) p += n;
  EXPECT_NEAR(mesh_label_distance(moved, img.cview()).hausdorff, 0.25, 1e-9);
}

TEST(Distance, DiceJaccardAndBoundaryDistancesOfShiftedBoxes) {
  const auto g = test::oblique_geometry(10, 10, 10, true); // spacing (0.7, 1.3, 2.1)
  Image<std::uint8_t> a(g, 0), b(g, 0);
  for (std::int64_t k = 2; k <= 5; ++k)
    for (std::int64_t j = 2; j <= 5; ++j)
      for (std::int64_t i = 2; i <= 5; ++i) {
        a(i, j, k) = 1;
        b(i + 1, j, k) = 1;
      }
  a(8, 8, 8) = 3; // label 3 only in A
  const auto r = compare_labels(a.cview(), b.cview());
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].label, 1);
  EXPECT_EQ(r[0].voxels_a, 64);
  EXPECT_EQ(r[0].voxels_b, 64);
  EXPECT_EQ(r[0].intersection, 48);
  EXPECT_DOUBLE_EQ(r[0].dice, 0.75);
  EXPECT_DOUBLE_EQ(r[0].jaccard, 0.6);
  EXPECT_NEAR(r[0].volume_difference_mm3, 0.0, 1e-12);
  EXPECT_NEAR(r[0].volume_a_mm3, 64 * 0.7 * 1.3 * 2.1, 1e-9);
  EXPECT_NEAR(r[0].hausdorff_mm, 0.7, 1e-9); // one voxel along x
  EXPECT_LE(r[0].hd95_mm, 0.7 + 1e-9);
  EXPECT_GT(r[0].mean_surface_mm, 0.0);
  EXPECT_EQ(r[1].label, 3);
  EXPECT_EQ(r[1].dice, 0.0);
  EXPECT_TRUE(std::isinf(r[1].hausdorff_mm));
  EXPECT_NEAR(r[1].volume_difference_mm3, -0.7 * 1.3 * 2.1, 1e-9);
}

TEST(Distance, BadInputIsRejected) {
  TriMesh empty;
  const TriMesh m = make_icosahedron();
  EXPECT_THROW(surface_distance(empty, m), InputError);
  EXPECT_THROW(surface_distance(m, m, {.triangle_subdivision = 17}), ParameterError);
  TriMesh nan = m;
  nan.points[0][1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(surface_distance(nan, m), InputError);
  ImageGeometry g1, g2;
  g1.size = g2.size = {4, 4, 4, 1};
  g2.spacing = {1, 1, 2};
  Image<std::uint8_t> a(g1, 1), b(g2, 1), z(g1, 0);
  EXPECT_THROW(compare_labels(a.cview(), b.cview()), InputError);
  EXPECT_THROW(compare_labels(z.cview(), z.cview()), InputError);
  EXPECT_THROW(mesh_label_distance(m, z.cview()), InputError);
}

} // namespace
} // namespace anatomesh
