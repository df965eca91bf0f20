// Self-intersection of deforming simplex meshes (simplex_collision.hpp, ALGORITHMS-3 §C2):
// surfaces pushed into each other, checked after every iteration with the exact search of
// intersect.hpp; prevention must keep them apart, detection must name where contact began.
#include "anatomesh/core/error.hpp"
#include "anatomesh/deform/simplex_collision.hpp"
#include "anatomesh/deform/simplex_deformer.hpp"
#include "anatomesh/deform/simplex_segment.hpp"
#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include <gtest/gtest.h>

using namespace anatomesh;

namespace {

/// Two simplex spheres (duals of icospheres) of radius `r`, centres `gap` + 2r apart along x.
SimplexMesh two_spheres(double r, double gap, int level) {
  TriMesh a = make_icosphere({-(r + gap / 2), 0, 0}, r, level);
  const TriMesh b = make_icosphere({r + gap / 2, 0, 0}, r, level);
  const auto off = static_cast<std::int32_t>(a.points.size());
  a.points.insert(a.points.end(), b.points.begin(), b.points.end());
  for (auto t : b.triangles) a.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
  SimplexMesh s = SimplexMesh::dual_of(a);
  // the dual's vertices are the triangle centroids: put them back on the spheres
  for (auto& p : s.points) {
    const Vec3d c(p.x() < 0 ? -(r + gap / 2) : r + gap / 2, 0, 0);
    p = c + r * (p - c).normalized();
  }
  return s;
}

/// Inflation: a constant push along the outward normal (a balloon force without an image).
class Balloon final : public ExternalForce {
public:
  explicit Balloon(double mm) : mm_(mm) {}
  void compute(const SimplexMesh& mesh, const SimplexGeometry& g, std::vector<Vec3d>& f_ext,
               std::vector<std::uint8_t>& found) const override {
    f_ext.resize(mesh.vertex_count());
    found.assign(mesh.vertex_count(), 0);
    for (std::size_t i = 0; i < f_ext.size(); ++i) f_ext[i] = mm_ * g.normal[i];
  }

private:
  double mm_;
};

} // namespace

TEST(SimplexCollision, PushedTogetherNeverIntersect) {
  // Tests C2: two surfaces 2 mm apart pushed towards each other 0.5 mm per iteration.
  SimplexMesh m = two_spheres(5.0, 2.0, 2);
  ASSERT_EQ(simplex_self_intersections(m).count, 0);
  const double gap0 = 2.0;
  std::int64_t frozen = 0;
  for (int it = 0; it < 12; ++it) {
    const std::vector<Vec3d> old = m.points;
    for (auto& p : m.points) p.x() += p.x() < 0 ? 0.5 : -0.5;
    const CollisionLimit cl = limit_self_intersections(m, old, 5);
    frozen += cl.frozen;
    ASSERT_EQ(simplex_self_intersections(m).count, 0) << "iteration " << it;
  }
  EXPECT_GT(frozen, 0); // contact happened: some moves were cancelled
  // The parts away from the contact went on moving: the far poles moved 12 × 0.5 mm.
  double left = 1e9, right = -1e9, inner_left = -1e9, inner_right = 1e9;
  for (const auto& p : m.points) {
    left = std::min(left, p.x());
    right = std::max(right, p.x());
    if (p.x() < 0) inner_left = std::max(inner_left, p.x());
    else inner_right = std::min(inner_right, p.x());
  }
  EXPECT_NEAR(left, -(10 + gap0 / 2) + 6.0, 0.2);
  EXPECT_NEAR(right, 10 + gap0 / 2 - 6.0, 0.2);
  EXPECT_LT(inner_left, inner_right + 1e-12); // still apart (or touching nowhere)
  // Without the limiter the same pushes make the spheres cross.
  SimplexMesh free = two_spheres(5.0, 2.0, 2);
  for (int it = 0; it < 12; ++it)
    for (auto& p : free.points) p.x() += p.x() < 0 ? 0.5 : -0.5;
  EXPECT_GT(simplex_self_intersections(free).count, 0);
}

TEST(SimplexCollision, InflatingDeformerStopsAtContact) {
  const Balloon balloon(0.5);
  SimplexDeformOptions opt;
  opt.iterations = 30;
  opt.tolerance_mm = 0;
  opt.prevent_self_intersection = true;
  SimplexDeformer d(two_spheres(4.0, 1.5, 2), &balloon, opt);
  std::int64_t frozen = 0;
  for (int it = 0; it < 30; ++it) {
    frozen += d.step().collisions_frozen;
    ASSERT_EQ(simplex_self_intersections(d.mesh()).count, 0) << "iteration " << it;
  }
  EXPECT_GT(frozen, 0);
  // the same run without prevention intersects
  opt.prevent_self_intersection = false;
  SimplexDeformer free(two_spheres(4.0, 1.5, 2), &balloon, opt);
  int first = -1;
  for (int it = 0; it < 30 && first < 0; ++it) {
    free.step();
    if (simplex_self_intersections(free.mesh()).count > 0) first = it;
  }
  EXPECT_GE(first, 0);
}

TEST(SimplexCollision, LimiterRefusesBadArguments) {
  SimplexMesh m = two_spheres(5.0, 2.0, 1);
  const std::vector<Vec3d> few(3);
  EXPECT_THROW(limit_self_intersections(m, few), ParameterError);
  EXPECT_THROW(limit_self_intersections(m, m.points, 31), ParameterError);
  SimplexDeformOptions opt;
  opt.collision_halvings = -1;
  EXPECT_THROW(SimplexDeformer(m, nullptr, opt), ParameterError);
}
