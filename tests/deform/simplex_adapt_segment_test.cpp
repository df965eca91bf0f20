// Adaptive refinement / decimation inside simplex segmentation (issue 5: "refinement and
// decimation driven by face area, face elongation and curvature", "mesh levels" in
// coarse-to-fine). Phantoms with exact labels: a 3:1 prolate ellipsoid (high-curvature tips) on an
// anisotropic, oblique grid; Dice against the analytic labels, edge lengths against the target,
// χ / degree 3 / validate() after every topology change.
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/deform/simplex_segment.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/voxelize.hpp"
#include "deform_fixtures.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

using namespace anatomesh;
using deform_test::dice;
using deform_test::sphere_mesh;

namespace {

/// A prolate ellipsoid with semi-axes (a, b, b) mm along the world direction `axis` through the
/// grid centre: intensity 100 inside, 0 outside, plus Gaussian noise; labels per voxel centre.
struct Prolate {
  Image<float> image;
  Image<std::uint8_t> labels;
  Vec3d centre, axis;
  double a = 0, b = 0;
};

Prolate prolate(double a, double b, double noise) {
  ImageGeometry g;
  g.size = {44, 36, 44, 1};
  g.spacing = Vec3d(0.9, 1.1, 0.8);
  g.origin = Vec3d(-12, 30, 7);
  g.direction = Eigen::AngleAxisd(0.5, Vec3d(1, 2, -1).normalized()).toRotationMatrix();
  Prolate p;
  p.a = a;
  p.b = b;
  p.centre = deform_test::fov_centre(g);
  p.axis = Vec3d(1, 0.3, 0.2).normalized();
  p.image = Image<float>(g, 0.0f);
  p.labels = Image<std::uint8_t>(g, 0);
  std::mt19937 rng(5);
  std::normal_distribution<double> nd(0.0, noise);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3d x = g.index_to_world(Vec3d(double(i), double(j), double(k))) - p.centre;
        const double t = x.dot(p.axis);
        const double rr = (x - t * p.axis).squaredNorm();
        const bool in = t * t / (a * a) + rr / (b * b) <= 1.0;
        p.labels(i, j, k) = in ? 1 : 0;
        p.image(i, j, k) = static_cast<float>((in ? 100.0 : 0.0) + nd(rng));
      }
  return p;
}

SimplexSegmentOptions base_options() {
  SimplexSegmentOptions so;
  so.sigma_mm = 1.0;
  so.search = {.range_mm = 3.0, .polarity = Polarity::bright, .balloon_mm = 0.4};
  so.deform.internal.regularity = Regularity::c2;
  so.deform.schedule = parse_schedule("local");
  so.deform.iterations = 250;
  so.deform.mean_tolerance_mm = 2e-3;
  return so;
}

/// Checks χ, degree 3 (2E = 3V), face sizes and validate() after a topology change.
void expect_valid(const SimplexMesh& m, std::int64_t chi, const char* what) {
  EXPECT_NO_THROW(m.validate()) << what;
  EXPECT_EQ(m.euler(), chi) << what;
  EXPECT_EQ(2 * m.edge_count(), 3 * m.vertex_count()) << what;
  for (std::size_t f = 0; f < m.face_count(); ++f) EXPECT_GE(m.face(f).size(), 3u) << what;
}

} // namespace

TEST(SimplexAdaptSegment, ProlateEllipsoidWithAdaptationMatchesTargetSpacing) {
  const Prolate ph = prolate(15.0, 5.0, 8.0);
  const auto& g = ph.image.geometry();
  const double target = 1.2;
  // Without adaptation: the initial 320-vertex sphere (r 4 mm) is stretched along the axis.
  SimplexSegmentOptions so = base_options();
  const SimplexMesh init = sphere_mesh(ph.centre, 4.0, 2);
  const auto plain = simplex_segment(ph.image, init, so);
  const double d_plain = dice(voxelize(plain.mesh.to_triangles(), g), ph.labels);
  // With adaptation every 20 iterations (4 rounds) to a 1.2 mm edge.
  so.adapt = {.target_edge_mm = target, .every = 20, .rounds = 4};
  int changes = 0;
  so.on_topology = [&](const SimplexMesh& m, const SimplexTopologyEvent& e) {
    ++changes;
    expect_valid(m, 2, "after an adaptation");
    EXPECT_EQ(e.vertices_after, m.vertex_count());
  };
  const auto ad = simplex_segment(ph.image, init, so);
  const double d_adapt = dice(voxelize(ad.mesh.to_triangles(), g), ph.labels);
  const auto ep = edge_length_stats(plain.mesh), ea = edge_length_stats(ad.mesh);
  std::printf("prolate 3:1: Dice plain %.4f (%zu vertices, %d it, edges p05 %.2f median %.2f p95 %.2f max %.2f)\n"
              "             Dice adapt %.4f (%zu vertices, %d it, %d changes, edges p05 %.2f median %.2f p95 %.2f max %.2f)\n",
              d_plain, plain.mesh.vertex_count(), plain.iterations, ep.p05, ep.median, ep.p95, ep.max,
              d_adapt, ad.mesh.vertex_count(), ad.iterations, changes, ea.p05, ea.median, ea.p95, ea.max);
  for (const auto& e : ad.topology)
    std::printf("  event level %d at %zu: %zu -> %zu (s %d m %d x %d)\n", e.level, e.trace_index,
                e.vertices_before, e.vertices_after, e.ops.splits, e.ops.merges, e.ops.exchanges);
  EXPECT_GT(changes, 0);
  EXPECT_EQ(static_cast<std::size_t>(changes), ad.topology.size());
  expect_valid(ad.mesh, 2, "final");
  // Measured: plain 0.893 (the tips are cut off by the stretched faces), adapted 0.944.
  EXPECT_GE(d_adapt, d_plain);
  EXPECT_GE(d_adapt, 0.93);
  // Edge lengths of the result around the target (measured p05 0.78, median 1.04, p95 1.28,
  // max 1.5 × target); the plain mesh's tips stretch its p95 to 1.7 × and its max to 2.8 ×.
  EXPECT_GE(ea.p05, 0.6 * target);
  EXPECT_LE(ea.p95, 1.6 * target);
  EXPECT_LE(ea.max, 2.5 * target);
  EXPECT_NEAR(ea.median, target, 0.3 * target);
  // The trace counts on through the rebuilds of the deformer, and the level summary adds up.
  ASSERT_EQ(ad.levels.size(), 1u);
  EXPECT_EQ(ad.levels[0].iterations, ad.iterations);
  EXPECT_EQ(ad.levels[0].adaptations, changes);
  EXPECT_EQ(ad.levels[0].vertices_end, ad.mesh.vertex_count());
  for (std::size_t k = 0; k < ad.trace.size(); ++k) EXPECT_EQ(ad.trace[k].iteration, int(k));
}

TEST(SimplexAdaptSegment, CurvatureCriterionRefinesCurvedFaces) {
  // The same ellipsoid with the curvature criterion on: faces are also split where √area·max|H|
  // exceeds 0.6 rad (never below half the target face area). The face size relative to the
  // curvature radius drops (its 90th percentile over the faces, measured on the result), the
  // mesh gains vertices and the Dice does not fall. (Where the extra vertices end up is set by
  // the metric control: uniform ε = 1/3 spreads them out again; see curvature_gain.)
  const Prolate ph = prolate(15.0, 5.0, 8.0);
  const auto& g = ph.image.geometry();
  auto curved_size_p90 = [](const SimplexMesh& m) {
    const SimplexGeometry geo = compute_geometry(m);
    std::vector<double> s;
    for (std::size_t f = 0; f < m.face_count(); ++f) {
      double h = 0;
      for (auto v : m.face(f)) h = std::max(h, std::abs(geo.H[static_cast<std::size_t>(v)]));
      s.push_back(std::sqrt(face_area(m, f)) * h);
    }
    std::sort(s.begin(), s.end());
    return s[s.size() * 9 / 10];
  };
  SimplexSegmentOptions so = base_options();
  so.adapt = {.target_edge_mm = 1.6, .every = 20, .rounds = 4};
  const SimplexMesh init = sphere_mesh(ph.centre, 4.0, 2);
  const auto flat = simplex_segment(ph.image, init, so);
  so.adapt.curvature_angle = 0.6;
  so.on_topology = [&](const SimplexMesh& m, const SimplexTopologyEvent&) {
    expect_valid(m, 2, "after a curvature adaptation");
  };
  const auto curved = simplex_segment(ph.image, init, so);
  const double d_flat = dice(voxelize(flat.mesh.to_triangles(), g), ph.labels);
  const double d_curved = dice(voxelize(curved.mesh.to_triangles(), g), ph.labels);
  const double c_flat = curved_size_p90(flat.mesh), c_curved = curved_size_p90(curved.mesh);
  std::printf("curvature criterion: area only %zu vertices, Dice %.4f, p90 sqrt(A)|H| %.3f; "
              "with curvature %zu vertices, Dice %.4f, p90 %.3f\n",
              flat.mesh.vertex_count(), d_flat, c_flat, curved.mesh.vertex_count(), d_curved,
              c_curved);
  EXPECT_GT(curved.mesh.vertex_count(), flat.mesh.vertex_count() * 5 / 4);
  EXPECT_LT(c_curved, c_flat);
  EXPECT_GE(d_curved, d_flat);
}

TEST(SimplexAdaptSegment, MeshLevelsStartCoarseAndEndNearTheTarget) {
  // Two levels: the coarse level (σ 2 mm, range 6 mm) runs on the 320-vertex input adapted to
  // 2 × the target edge, the fine level adapts it to the target: fewer vertices first, the
  // target spacing at the end, and a Dice as good as the global-refinement route (320 → 1280).
  const Prolate ph = prolate(15.0, 5.0, 8.0);
  const auto& g = ph.image.geometry();
  const double target = 1.0;
  const SimplexMesh init = sphere_mesh(ph.centre, 4.0, 2);
  SimplexSegmentOptions so = base_options();
  so.levels = 2;
  so.target_vertices = 1280;
  const auto global = simplex_segment(ph.image, init, so);
  const double d_global = dice(voxelize(global.mesh.to_triangles(), g), ph.labels);
  so.target_vertices = 0;
  so.adapt = {.target_edge_mm = target, .every = 25, .rounds = 2};
  int changes = 0;
  so.on_topology = [&](const SimplexMesh& m, const SimplexTopologyEvent&) {
    ++changes;
    expect_valid(m, 2, "after a level adaptation");
  };
  const auto res = simplex_segment(ph.image, init, so);
  ASSERT_EQ(res.levels.size(), 2u);
  const auto& coarse = res.levels[0];
  const auto& fine = res.levels[1];
  const double dsc = dice(voxelize(res.mesh.to_triangles(), g), ph.labels);
  std::printf("mesh levels: coarse %zu -> %zu vertices (edge median %.2f), fine %zu -> %zu "
              "(edge median %.2f, p05 %.2f, p95 %.2f), %d changes, Dice %.4f; global refinement "
              "%zu -> %zu vertices, Dice %.4f\n",
              coarse.vertices_start, coarse.vertices_end, coarse.edges.median,
              fine.vertices_start, fine.vertices_end, fine.edges.median, fine.edges.p05,
              fine.edges.p95, changes, dsc, global.levels[0].vertices_start,
              global.mesh.vertex_count(), d_global);
  EXPECT_EQ(coarse.level, 1);
  EXPECT_EQ(fine.level, 0);
  EXPECT_LT(2 * coarse.vertices_start, init.vertex_count()); // measured 56 of 320
  EXPECT_LT(3 * coarse.vertices_end, fine.vertices_end);     // measured 82 and 468
  EXPECT_NEAR(coarse.edges.median, 2 * target, 0.35 * 2 * target);
  EXPECT_NEAR(fine.edges.median, target, 0.3 * target);
  EXPECT_EQ(fine.vertices_end, res.mesh.vertex_count());
  // One level-start adaptation per level, recorded in order.
  int starts = 0;
  for (const auto& t : res.topology) starts += t.level_start;
  EXPECT_EQ(starts, 2);
  EXPECT_EQ(static_cast<std::size_t>(changes), res.topology.size());
  EXPECT_GE(dsc, 0.93);
  EXPECT_GE(dsc, d_global - 0.005);
}

TEST(SimplexAdaptSegment, BadAdaptOptionsNameTheOption) {
  const Prolate ph = prolate(15.0, 5.0, 0.0);
  const SimplexMesh init = sphere_mesh(ph.centre, 4.0, 1);
  auto message = [&](SimplexSegmentAdapt a) -> std::string {
    SimplexSegmentOptions so = base_options();
    so.adapt = a;
    try {
      simplex_segment(ph.image, init, so);
    } catch (const ParameterError& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(message({.target_edge_mm = -1}).find("--target-edge"), std::string::npos);
  EXPECT_NE(message({.target_edge_mm = std::nan("")}).find("--target-edge"), std::string::npos);
  EXPECT_NE(message({.target_edge_mm = 1, .every = -2}).find("--adapt-every"), std::string::npos);
  EXPECT_NE(message({.target_edge_mm = 1, .rounds = -1}).find("--adapt-rounds"), std::string::npos);
  EXPECT_NE(message({.target_edge_mm = 1, .curvature_angle = 4}).find("--adapt-curvature"),
            std::string::npos);
  EXPECT_NE(message({.target_edge_mm = 1, .max_elongation = 0.5}).find("--adapt-elongation"),
            std::string::npos);
  EXPECT_THROW(adapt_options_for_edge(0.0), ParameterError);
}

TEST(SimplexAdaptSegment, ResultDoesNotDependOnThreadCount) {
  // Adaptation is serial and the deformer deterministic: 1 and 2 threads give the same mesh
  // (0.5 mm edges: about 3000 vertices, several chunks in every parallel pass).
  const Prolate ph = prolate(15.0, 5.0, 8.0);
  SimplexSegmentOptions so = base_options();
  so.deform.iterations = 40;
  so.adapt = {.target_edge_mm = 0.5, .every = 10, .rounds = 3};
  const int before = thread_count();
  std::vector<SimplexMesh> out;
  for (int t : {1, 2}) {
    set_threads(t);
    out.push_back(simplex_segment(ph.image, sphere_mesh(ph.centre, 4.0, 3), so).mesh);
  }
  set_threads(before);
  EXPECT_GT(out[0].vertex_count(), 2048u);
  ASSERT_EQ(out[0].vertex_count(), out[1].vertex_count());
  EXPECT_EQ(out[0].neighbors, out[1].neighbors);
  for (std::size_t i = 0; i < out[0].vertex_count(); ++i)
    ASSERT_EQ(out[0].points[i], out[1].points[i]) << i;
}
