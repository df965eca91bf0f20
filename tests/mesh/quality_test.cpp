#include "anatomesh/mesh/quality.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace anatomesh {
namespace {

TriMesh one(const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  TriMesh m;
  m.points = {a, b, c};
  m.triangles = {{0, 1, 2}};
  return m;
}

TEST(Quality, AnalyticTriangles) {
  const TriMesh eq = one({0, 0, 0}, {1, 0, 0}, {0.5, std::sqrt(3.0) / 2, 0});
  EXPECT_NEAR(triangle_min_angles(eq)[0], 60.0, 1e-9);
  EXPECT_NEAR(triangle_aspect_ratios(eq)[0], 1.0, 1e-12);
  const TriMesh right = one({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
  EXPECT_NEAR(triangle_min_angles(right)[0], 45.0, 1e-9);
  EXPECT_NEAR(triangle_aspect_ratios(right)[0], (std::sqrt(2.0) + 1) / std::sqrt(3.0), 1e-12);
  // 30-60-90 triangle.
  const TriMesh t306090 = one({0, 0, 0}, {std::sqrt(3.0), 0, 0}, {0, 1, 0});
  EXPECT_NEAR(triangle_min_angles(t306090)[0], 30.0, 1e-9);
  const TriMesh flat = one({0, 0, 0}, {1, 0, 0}, {2, 0, 0});
  EXPECT_EQ(triangle_min_angles(flat)[0], 0.0);
  EXPECT_TRUE(std::isinf(triangle_aspect_ratios(flat)[0]));
}

TEST(Quality, InvariantUnderRigidMotionAndScale) {
  TriMesh m = make_torus(10, 3, 20, 9);
  const auto q0 = triangle_quality(m);
  const Mat3d r = test::oblique_geometry(1, 1, 1, false).direction;
  for (auto& p : m.points) p = 3.5 * (r * p) + Vec3d(5, -2, 9);
  const auto q1 = triangle_quality(m);
  EXPECT_NEAR(q0.min_angle_min, q1.min_angle_min, 1e-9);
  EXPECT_NEAR(q0.min_angle_mean, q1.min_angle_mean, 1e-9);
  EXPECT_NEAR(q0.aspect_ratio_max, q1.aspect_ratio_max, 1e-9);
  EXPECT_EQ(q1.triangles, 20 * 9 * 2);
  EXPECT_EQ(q1.degenerate, 0);
}

TEST(Quality, StatisticsOverAMesh) {
  const TriMesh ico = make_icosahedron({0, 0, 0}, 2.0);
  const auto q = triangle_quality(ico);
  EXPECT_EQ(q.triangles, 20);
  EXPECT_NEAR(q.min_angle_min, 60.0, 1e-9);
  EXPECT_NEAR(q.aspect_ratio_mean, 1.0, 1e-9);
  TriMesh two = ico;
  two.points.push_back({5, 0, 0});
  two.points.push_back({6, 0, 0});
  two.points.push_back({7, 0, 0});
  const auto n = static_cast<std::int32_t>(two.points.size());
  two.triangles.push_back({n - 3, n - 2, n - 1});
  const auto q2 = triangle_quality(two);
  EXPECT_EQ(q2.degenerate, 1);
  EXPECT_EQ(q2.below_20_degrees, 1);
  EXPECT_EQ(q2.min_angle_min, 0.0);
  EXPECT_NEAR(q2.aspect_ratio_mean, 1.0, 1e-9);
}

TEST(Quality, BadInput) {
  TriMesh m = one({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
  m.points[1][2] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(triangle_quality(m), InputError);
  m.points[1][2] = 0;
  m.triangles[0][2] = 7;
  EXPECT_THROW(triangle_quality(m), TopologyError);
}

} // namespace
} // namespace anatomesh
