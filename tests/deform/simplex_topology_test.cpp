#include "anatomesh/core/error.hpp"
#include "anatomesh/deform/simplex_topology.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

using namespace anatomesh;

namespace {

SimplexMesh sphere_mesh(double R, int level) {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, level));
  for (auto& p : s.points) p = R * p.normalized();
  return s;
}

/// Every directed edge u→v appears exactly once in the face cycles (consistent orientation).
bool directed_edges_once(const SimplexMesh& m) {
  std::vector<std::pair<std::int32_t, std::int32_t>> e;
  for (std::size_t f = 0; f < m.face_count(); ++f) {
    const auto c = m.face(f);
    for (std::size_t k = 0; k < c.size(); ++k) e.emplace_back(c[k], c[(k + 1) % c.size()]);
  }
  std::sort(e.begin(), e.end());
  if (std::adjacent_find(e.begin(), e.end()) != e.end()) return false;
  return e.size() == 2 * m.edge_count();
}

double area_cv(const SimplexMesh& m) {
  double s = 0, s2 = 0;
  const auto n = static_cast<double>(m.face_count());
  for (std::size_t f = 0; f < m.face_count(); ++f) {
    const double a = face_area(m, f);
    s += a;
    s2 += a * a;
  }
  const double mean = s / n;
  return std::sqrt(std::max(0.0, s2 / n - mean * mean)) / mean;
}

void check_invariants(const SimplexMesh& m, std::int64_t chi, const char* what) {
  ASSERT_NO_THROW(m.validate()) << what;
  EXPECT_EQ(m.euler(), chi) << what;
  EXPECT_EQ(2 * m.edge_count(), 3 * m.vertex_count()) << what;
  EXPECT_TRUE(directed_edges_once(m)) << what;
  for (std::size_t f = 0; f < m.face_count(); ++f) ASSERT_GE(m.face(f).size(), 3u) << what;
  // The triangulation through the vertices is closed, manifold and of the same genus.
  const auto topo = mesh_topology(m.to_triangles());
  EXPECT_TRUE(topo.closed) << what;
  EXPECT_EQ(topo.genus, (2 - chi) / 2) << what;
}

} // namespace

TEST(SimplexTopology, RebuildFacesReproducesTheDualFaces) {
  SimplexMesh s = sphere_mesh(1.0, 1);
  const auto faces = s.face_count();
  rebuild_faces(s);
  EXPECT_EQ(s.face_count(), faces);
  EXPECT_NO_THROW(s.validate());
  SimplexMesh bad = s;
  bad.neighbors[0][0] = bad.neighbors[0][1];
  EXPECT_THROW(rebuild_faces(bad), TopologyError);
}

TEST(SimplexTopology, EachOperatorChangesCountsAsEuler) {
  // Dual of an icosahedron: 20 vertices, 30 edges, 12 pentagons.
  SimplexMesh s = sphere_mesh(1.0, 0);
  ASSERT_EQ(s.vertex_count(), 20u);
  ASSERT_EQ(s.face_count(), 12u);
  ASSERT_TRUE(split_face(s, 0, 0, 2)); // TO1: ΔV = +2, ΔE = +3, ΔF = +1
  EXPECT_EQ(s.vertex_count(), 22u);
  EXPECT_EQ(s.edge_count(), 33u);
  EXPECT_EQ(s.face_count(), 13u);
  check_invariants(s, 2, "TO1");
  // TO1⁻¹ of the new edge (vertices 20, 21) restores the counts.
  ASSERT_TRUE(merge_faces(s, 20, 21));
  EXPECT_EQ(s.vertex_count(), 20u);
  EXPECT_EQ(s.face_count(), 12u);
  check_invariants(s, 2, "TO1^-1");
  for (std::size_t f = 0; f < s.face_count(); ++f) EXPECT_EQ(s.face(f).size(), 5u);
  // TO2 on the dual of an icosahedron: two pentagons become quadrilaterals, two become hexagons.
  const auto u = 0, v = s.neighbors[0][0];
  ASSERT_TRUE(exchange_edge(s, u, v));
  EXPECT_EQ(s.vertex_count(), 20u);
  check_invariants(s, 2, "TO2");
  std::vector<std::size_t> deg;
  for (std::size_t f = 0; f < s.face_count(); ++f) deg.push_back(s.face(f).size());
  EXPECT_EQ(std::count(deg.begin(), deg.end(), 4u), 2);
  EXPECT_EQ(std::count(deg.begin(), deg.end(), 6u), 2);
  // Illegal operations leave the mesh unchanged: merging across a face that would become a
  // 2-gon, a split with equal edges, an exchange of non-neighbours.
  const SimplexMesh before = s;
  EXPECT_FALSE(split_face(s, 0, 1, 1));
  EXPECT_FALSE(exchange_edge(s, 0, 0));
  std::int32_t far = 0;
  while (far == 0 || std::find(s.neighbors[0].begin(), s.neighbors[0].end(), far) != s.neighbors[0].end()) ++far;
  EXPECT_FALSE(exchange_edge(s, 0, far));
  EXPECT_FALSE(merge_faces(s, 0, far));
  EXPECT_EQ(s.points, before.points);
  EXPECT_EQ(s.neighbors, before.neighbors);
}

TEST(SimplexTopology, RandomOperatorSequencesKeepEulerAndDegreeOnSphereAndTorus) {
  for (int shape = 0; shape < 2; ++shape) {
    SimplexMesh s = shape == 0 ? sphere_mesh(5.0, 2)
                               : SimplexMesh::dual_of(make_torus(4.0, 1.5, 16, 8));
    const std::int64_t chi = s.euler();
    ASSERT_EQ(chi, shape == 0 ? 2 : 0);
    std::mt19937 rng(11 + shape);
    int done[3] = {0, 0, 0};
    for (int step = 0; step < 300; ++step) {
      const int op = static_cast<int>(rng() % 3);
      const auto n = static_cast<std::uint32_t>(s.vertex_count());
      bool ok = false;
      if (op == 0) {
        const auto f = static_cast<std::int32_t>(rng() % s.face_count());
        const int deg = static_cast<int>(s.face(static_cast<std::size_t>(f)).size());
        const int a = static_cast<int>(rng() % static_cast<unsigned>(deg));
        const int b = (a + 1 + static_cast<int>(rng() % static_cast<unsigned>(deg - 1))) % deg;
        ok = split_face(s, f, a, b);
      } else {
        const auto u = static_cast<std::int32_t>(rng() % n);
        const auto v = s.neighbors[static_cast<std::size_t>(u)][rng() % 3];
        ok = op == 1 ? merge_faces(s, u, v) : exchange_edge(s, u, v);
      }
      done[op] += ok;
      ASSERT_EQ(s.euler(), chi) << "step " << step << " op " << op;
      if (step % 25 == 0) check_invariants(s, chi, "random sequence");
    }
    check_invariants(s, chi, "random sequence end");
    EXPECT_GT(done[0], 20);
    EXPECT_GT(done[1], 20);
    EXPECT_GT(done[2], 20);
  }
}

TEST(SimplexTopology, AreaDrivenAdaptationMakesFacesMoreUniform) {
  // Vertices of a regular sphere mesh pulled toward one pole: faces near it shrink, faces near
  // the other pole grow (area ratio ~ 50).
  SimplexMesh s = sphere_mesh(10.0, 3);
  for (auto& p : s.points) {
    const Vec3d u = p.normalized();
    const double z = u.z(), t = std::acos(std::clamp(z, -1.0, 1.0));
    const double t2 = std::numbers::pi * std::pow(t / std::numbers::pi, 2.0);
    const Vec3d e = Vec3d(u.x(), u.y(), 0).normalized();
    p = 10.0 * Vec3d(std::sin(t2) * e.x(), std::sin(t2) * e.y(), std::cos(t2));
  }
  double total = 0;
  for (std::size_t f = 0; f < s.face_count(); ++f) total += face_area(s, f);
  const double mean = total / static_cast<double>(s.face_count());
  const double cv0 = area_cv(s);
  const std::int64_t chi = s.euler();
  const auto res = adapt_simplex_mesh(s, {.max_area_mm2 = 2.0 * mean, .min_area_mm2 = 0.4 * mean});
  check_invariants(s, chi, "adapt");
  EXPECT_GT(res.splits, 0);
  EXPECT_GT(res.merges, 0);
  const double cv1 = area_cv(s);
  EXPECT_LT(cv1, 0.7 * cv0) << "cv " << cv0 << " -> " << cv1;
  for (std::size_t f = 0; f < s.face_count(); ++f) EXPECT_LE(s.face(f).size(), 9u);
}

TEST(SimplexTopology, CurvatureDrivenRefinementAddsVerticesWhereCurvatureIsHigh) {
  // A prolate ellipsoid (semi-axes 30, 6, 6 mm): |H| is ~25× larger at the tips than at the
  // equator while faces there are smaller, so area refinement would act at the equator; the
  // curvature criterion must act at the tips.
  SimplexMesh s = sphere_mesh(1.0, 3);
  for (auto& p : s.points) p = Vec3d(30.0 * p.x(), 6.0 * p.y(), 6.0 * p.z());
  auto count = [&](double lo, double hi) {
    int c = 0;
    for (const auto& p : s.points) c += std::abs(p.x()) >= lo && std::abs(p.x()) < hi;
    return c;
  };
  const int tips0 = count(25.0, 31.0), mid0 = count(0.0, 10.0);
  const std::int64_t chi = s.euler();
  const auto res = adapt_simplex_mesh(s, {.max_curvature_angle = 0.25, .passes = 3});
  check_invariants(s, chi, "curvature adapt");
  EXPECT_GT(res.splits, 0);
  const int tips1 = count(25.0, 31.0), mid1 = count(0.0, 10.0);
  EXPECT_GT(tips1, tips0 + 10);
  EXPECT_LE(mid1, mid0 + 2) << "the flat-ish equator should hardly be refined";
}

TEST(SimplexTopology, AdaptOptionsAreValidated) {
  SimplexMesh s = sphere_mesh(1.0, 1);
  EXPECT_THROW(adapt_simplex_mesh(s, {.max_area_mm2 = 1.0, .min_area_mm2 = 2.0}), ParameterError);
  EXPECT_THROW(adapt_simplex_mesh(s, {.max_elongation = 0.5}), ParameterError);
  EXPECT_THROW(adapt_simplex_mesh(s, {.max_face_degree = 4}), ParameterError);
  EXPECT_THROW(adapt_simplex_mesh(s, {.passes = 0}), ParameterError);
  EXPECT_THROW(adapt_simplex_mesh(s, {.max_area_mm2 = -1.0}), ParameterError);
}

TEST(SimplexTopology, ElongationDrivenRefinementRoundsFaces) {
  // A sphere mesh stretched 4× along x: faces near the equator are ~4:1. Splitting them across
  // their shortest chord must reduce the share of faces above the elongation limit.
  SimplexMesh s = sphere_mesh(1.0, 2);
  for (auto& p : s.points) p = Vec3d(40.0 * p.x(), 10.0 * p.y(), 10.0 * p.z());
  auto share_above = [&](double e) {
    int c = 0;
    for (std::size_t f = 0; f < s.face_count(); ++f) c += face_elongation(s, f) > e;
    return static_cast<double>(c) / static_cast<double>(s.face_count());
  };
  const double before = share_above(2.5);
  ASSERT_GT(before, 0.3);
  const std::int64_t chi = s.euler();
  const auto res = adapt_simplex_mesh(s, {.max_elongation = 2.5, .passes = 4});
  check_invariants(s, chi, "elongation adapt");
  EXPECT_GT(res.splits, 0);
  const double after = share_above(2.5);
  EXPECT_LT(after, 0.5 * before) << before << " -> " << after;
}

TEST(SimplexTopology, CarriedAttributesFollowEveryOperation) {
  // An attribute that is an affine image of the positions stays that image through splits
  // (midpoints), merges (renumbering) and exchanges (centroids); a wrong size is refused.
  SimplexMesh s = sphere_mesh(10.0, 2);
  for (auto& p : s.points) p = Vec3d(3.0 * p.x(), p.y(), 0.5 * p.z()); // elongated faces
  const std::int64_t chi = s.euler();
  const Mat3d A = (Mat3d() << 2, 0.5, 0, 0, 1, -1, 0.3, 0, 3).finished();
  const Vec3d t(5, -2, 1);
  std::vector<Vec3d> same = s.points, affine;
  for (const auto& p : s.points) affine.push_back(A * p + t);
  double mean = 0;
  for (std::size_t f = 0; f < s.face_count(); ++f) mean += face_area(s, f);
  mean /= static_cast<double>(s.face_count());
  std::vector<Vec3d>* carried[2] = {&same, &affine};
  const auto res = adapt_simplex_mesh(
      s, {.max_area_mm2 = 1.2 * mean, .min_area_mm2 = 0.25 * mean, .max_elongation = 2.5}, carried);
  check_invariants(s, chi, "adapt with carried attributes");
  EXPECT_GT(res.splits, 0);
  EXPECT_GT(res.merges + res.exchanges, 0);
  ASSERT_EQ(same.size(), s.vertex_count());
  ASSERT_EQ(affine.size(), s.vertex_count());
  for (std::size_t i = 0; i < s.vertex_count(); ++i) {
    EXPECT_NEAR((same[i] - s.points[i]).norm(), 0.0, 1e-12);
    EXPECT_NEAR((affine[i] - (A * s.points[i] + t)).norm(), 0.0, 1e-9);
  }
  std::vector<Vec3d> short_one(3);
  std::vector<Vec3d>* bad[1] = {&short_one};
  EXPECT_THROW(adapt_simplex_mesh(s, {.max_area_mm2 = mean}, bad), ParameterError);
}

TEST(SimplexTopology, EdgeLengthStatisticsOnTheDualIcosahedron) {
  // The dual of an icosahedron is a regular dodecahedron: 30 equal edges.
  SimplexMesh s = sphere_mesh(1.0, 0);
  const auto e = edge_lengths(s);
  ASSERT_EQ(e.size(), 30u);
  const double edge = 4.0 / (std::sqrt(3.0) * (1.0 + std::sqrt(5.0))); // circumradius 1
  const auto st = edge_length_stats(s);
  EXPECT_NEAR(st.min, edge, 1e-12);
  EXPECT_NEAR(st.max, edge, 1e-12);
  EXPECT_NEAR(st.mean, edge, 1e-12);
  EXPECT_NEAR(st.median, edge, 1e-12);
  // adapt_options_for_edge: max/min areas are 2× and 0.5× the regular hexagon's.
  const auto o = adapt_options_for_edge(2.0, 0.4);
  EXPECT_NEAR(o.max_area_mm2, 2 * 1.5 * std::sqrt(3.0) * 4.0, 1e-12);
  EXPECT_NEAR(o.min_area_mm2, 0.5 * 1.5 * std::sqrt(3.0) * 4.0, 1e-12);
  EXPECT_EQ(o.max_curvature_angle, 0.4);
}
