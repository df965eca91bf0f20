#include "anatomesh/mesh/intersect.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <limits>
#include <random>

namespace anatomesh {
namespace {

TriMesh soup(const std::vector<std::array<Vec3d, 3>>& tris) {
  TriMesh m;
  for (const auto& t : tris) {
    const auto b = static_cast<std::int32_t>(m.points.size());
    for (const auto& p : t) m.points.push_back(p);
    m.triangles.push_back({b, b + 1, b + 2});
  }
  return m;
}

TEST(Intersect, ConstructedPairs) {
  const Vec3d a0(0, 0, 0), a1(2, 0, 0), a2(0, 2, 0);
  // Crossing: a vertical triangle piercing the first one.
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {0.5, 0.5, -1}, {0.5, 0.5, 1}, {1.5, 0.2, 0}));
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {0.5, 0.5, -1}, {0.5, 0.5, 1}, {1.5, 0.2, 0}, true));
  // Separated: above the plane.
  EXPECT_FALSE(triangles_intersect(a0, a1, a2, {0, 0, 0.1}, {1, 0, 0.5}, {0, 1, 0.3}));
  // Separated: in the plane's line of intersection but outside.
  EXPECT_FALSE(triangles_intersect(a0, a1, a2, {3, 3, -1}, {3, 3, 1}, {4, 3, 0}));
  // Touching at a point (vertex on the other's interior): counts, but not when strict.
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {0.5, 0.5, 0}, {0.5, 0.5, 1}, {1, 0.5, 1}));
  EXPECT_FALSE(triangles_intersect(a0, a1, a2, {0.5, 0.5, 0}, {0.5, 0.5, 1}, {1, 0.5, 1}, true));
  // Coplanar overlap and coplanar disjoint.
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {0.2, 0.2, 0}, {3, 0.2, 0}, {0.2, 3, 0}));
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {0.2, 0.2, 0}, {3, 0.2, 0}, {0.2, 3, 0}, true));
  EXPECT_FALSE(triangles_intersect(a0, a1, a2, {3, 3, 0}, {4, 3, 0}, {3, 4, 0}));
  // Coplanar containment.
  EXPECT_TRUE(triangles_intersect(a0, a1, a2, {0.1, 0.1, 0}, {0.5, 0.1, 0}, {0.1, 0.5, 0}, true));
}

TEST(Intersect, NeighboursSharingVerticesAreJudgedBeyondTheSharedPart) {
  TriMesh m;
  m.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {0.5, 0.2, 0}, {0.3, 0.3, -1},
              {0.3, 0.3, 1}};
  // Proper neighbours across edge (1, 2): no intersection.
  m.triangles = {{0, 1, 2}, {1, 3, 2}};
  EXPECT_EQ(self_intersections(m).count, 0);
  // Folded onto each other across edge (0, 1): third vertices on the same side.
  m.triangles = {{0, 1, 2}, {1, 0, 4}};
  EXPECT_EQ(self_intersections(m).count, 1);
  // Sharing vertex 0, the second one's opposite edge pierces the first.
  m.triangles = {{0, 1, 2}, {0, 5, 6}};
  EXPECT_EQ(self_intersections(m).count, 1);
  EXPECT_EQ(self_intersections(m, {.ignore_touching = true}).count, 1);
  // Sharing vertex 0, leaning away: no intersection.
  m.points.push_back({-1, -1, 1});
  m.triangles = {{0, 1, 2}, {0, 6, 7}};
  EXPECT_EQ(self_intersections(m).count, 0);
}

TEST(Intersect, FlatFanInRoundedObliqueGeometryHasNone) {
  // A flat fan of 8 triangles around one vertex in the plane x = x0 of index space (as marching
  // tetrahedra makes next to a constant border), mapped to world mm by an anisotropic oblique
  // transform: the world points are rounded off the plane, so near-coplanar neighbours that share
  // one vertex or one edge must be told apart by exact orientation signs, not by a double
  // evaluation of the determinants (which reported such pairs as crossing).
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0), r(0.02, 0.6);
  int meshes = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const Mat3d rot = (Eigen::AngleAxisd(3 * u(rng), Vec3d::UnitZ()) *
                       Eigen::AngleAxisd(3 * u(rng), Vec3d::UnitY()) *
                       Eigen::AngleAxisd(3 * u(rng), Vec3d::UnitX()))
                          .toRotationMatrix();
    const Vec3d spacing(0.7 + 0.3 * u(rng), 1.1 + 0.3 * u(rng), 1.9 + 0.3 * u(rng));
    const Vec3d origin(10 * u(rng), 10 * u(rng), 10 * u(rng));
    const Vec3d v(0.5 + 0.5 * u(rng), 8, 6);
    TriMesh m;
    auto world = [&](const Vec3d& p) { return Vec3d(origin + rot * p.cwiseProduct(spacing)); };
    m.points.push_back(world(v));
    // 8 spokes at the axis directions and diagonals of the plane, random lengths
    const double dir[8][2] = {{1, 0}, {1, 1}, {0, 1}, {-1, 1}, {-1, 0}, {-1, -1}, {0, -1}, {1, -1}};
    for (const auto& d : dir) m.points.push_back(world(v + Vec3d(0, d[0] * r(rng), d[1] * r(rng))));
    for (std::int32_t k = 0; k < 8; ++k) m.triangles.push_back({0, 1 + k, 1 + (k + 1) % 8});
    EXPECT_EQ(self_intersections(m).count, 0) << "trial " << trial;
    EXPECT_EQ(self_intersections(m, {.ignore_touching = true}).count, 0) << "trial " << trial;
    ++meshes;
  }
  EXPECT_EQ(meshes, 500);
  // The same fan folded: one spoke pushed through the plane far enough to cross a neighbour.
  TriMesh m;
  m.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0.2, 0.2, 1e-9}, {0.3, 0.1, -1e-9}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}, {0, 4, 5}};
  EXPECT_GE(self_intersections(m).count, 1);
}

TEST(Intersect, ClosedShapesHaveNone) {
  EXPECT_EQ(self_intersections(make_icosphere({1, 2, 3}, 4.0, 3)).count, 0);
  EXPECT_EQ(self_intersections(make_torus(10, 3, 30, 14)).count, 0);
}

TEST(Intersect, TreeSearchMatchesAllPairsOnRandomSoup) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0, 10), s(-1, 1);
  std::vector<std::array<Vec3d, 3>> tris;
  for (int i = 0; i < 400; ++i) {
    const Vec3d c(u(rng), u(rng), u(rng));
    tris.push_back({c + Vec3d(s(rng), s(rng), s(rng)), c + Vec3d(s(rng), s(rng), s(rng)),
                    c + Vec3d(s(rng), s(rng), s(rng))});
  }
  const TriMesh m = soup(tris);
  std::int64_t brute = 0;
  for (std::size_t i = 0; i < tris.size(); ++i)
    for (std::size_t j = i + 1; j < tris.size(); ++j)
      brute += triangles_intersect(tris[i][0], tris[i][1], tris[i][2], tris[j][0], tris[j][1],
                                   tris[j][2]);
  const auto r = self_intersections(m, {.max_listed = 5});
  EXPECT_GT(brute, 0);
  EXPECT_EQ(r.count, brute);
  EXPECT_EQ(r.pairs.size(), 5u);
}

TEST(Intersect, TwoInterpenetratingSpheres) {
  TriMesh a = make_icosphere({0, 0, 0}, 5.0, 2);
  const TriMesh b = make_icosphere({3, 0, 0}, 5.0, 2);
  const auto off = static_cast<std::int32_t>(a.points.size());
  const auto first_b = static_cast<std::int32_t>(a.triangles.size());
  a.points.insert(a.points.end(), b.points.begin(), b.points.end());
  for (auto t : b.triangles) a.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
  const auto r = self_intersections(a);
  EXPECT_GT(r.count, 10);
  for (const auto& p : r.pairs) EXPECT_TRUE((p[0] < first_b) != (p[1] < first_b)); // one from each
}

TEST(Intersect, CuberilleSheetsTouchButNeverCross) {
  ImageGeometry g;
  g.size = {4, 4, 4, 1};
  auto img = test::make_mask(g, [](auto i, auto j, auto k) {
    return k == 1 && ((i == 1 && j == 1) || (i == 2 && j == 2));
  });
  for (int conn : {6, 18}) {
    const TriMesh m = cuberille(img.cview(), {.connectivity = conn});
    EXPECT_GT(self_intersections(m).count, 0) << conn;  // touching along the shared edge
    EXPECT_EQ(self_intersections(m, {.ignore_touching = true}).count, 0) << conn;
  }
}

TEST(Intersect, BadInput) {
  TriMesh m = make_icosahedron();
  EXPECT_THROW(self_intersections(m, {.max_listed = -1}), ParameterError);
  m.points[3][0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(self_intersections(m), InputError);
  m.points[3][0] = 0;
  m.triangles[0][1] = 99;
  EXPECT_THROW(self_intersections(m), InputError);
}

} // namespace
} // namespace anatomesh
