#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/deform/simplex_deformer.hpp"
#include "anatomesh/deform/simplex_segment.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "anatomesh/mesh/voxelize.hpp"
#include "deform_fixtures.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

using namespace anatomesh;
using namespace anatomesh::deform_test;

TEST(SimplexForces, ZeroForcesKeepTheMeshStill) {
  // Shape prior at its own reference: f_int = 0 exactly; no external force, no initial velocity.
  SimplexDeformOptions opt;
  opt.internal.regularity = Regularity::shape;
  opt.iterations = 20;
  SimplexDeformer d(sphere_mesh(Vec3d(1, 2, 3), 10.0, 2), nullptr, opt);
  const auto before = d.mesh().points;
  d.run();
  for (std::size_t i = 0; i < before.size(); ++i)
    EXPECT_LT((d.mesh().points[i] - before[i]).norm(), 1e-9);
}

TEST(SimplexForces, G2IsZeroOnSphereAndC2OnRegularSphere) {
  // Jittered vertices on a sphere: every H_j = 1/R, so G2's target angle is the current one.
  SimplexMesh s = sphere_mesh(Vec3d::Zero(), 5.0, 3);
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0.0, 0.005);
  for (auto& p : s.points) p = 5.0 * (p / 5.0 + Vec3d(n(rng), n(rng), n(rng))).normalized();
  auto g = compute_geometry(s);
  const auto ref = SimplexReference::of(g); // ε̃ = ε: no tangential force
  std::vector<Vec3d> f;
  internal_forces(s, g, Neighborhoods::build(s, 1), {.regularity = Regularity::g2, .shape_memory = true},
                  &ref, f);
  for (std::size_t i = 0; i < f.size(); ++i)
    if (g.d[i] < g.r[i]) {
      EXPECT_LT(f[i].norm(), 1e-9) << i;
    }
  // Dodecahedron (dual of the icosahedron): all vertices alike, so C2's mean angle equals φ_i.
  SimplexMesh dodeca = sphere_mesh(Vec3d::Zero(), 3.0, 0);
  g = compute_geometry(dodeca);
  const auto ref2 = SimplexReference::of(g);
  internal_forces(dodeca, g, Neighborhoods::build(dodeca, 2), {.regularity = Regularity::c2, .shape_memory = true},
                  &ref2, f);
  for (const auto& v : f) EXPECT_LT(v.norm(), 1e-12);
  // C1 flattens: the force on a convex vertex points inwards.
  internal_forces(dodeca, g, Neighborhoods::build(dodeca, 1), {.regularity = Regularity::c1}, nullptr, f);
  for (std::size_t i = 0; i < f.size(); ++i) EXPECT_LT(f[i].dot(g.normal[i]), 0.0);
}

TEST(SimplexForces, ShapePriorRestoresReferenceUpToSimilarity) {
  SimplexMesh ref_mesh = SimplexMesh::dual_of(make_torus(6.0, 2.5, 30, 14));
  const auto ref = SimplexReference::of(compute_geometry(ref_mesh));
  SimplexMesh m = ref_mesh;
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 0.15);
  const Mat3d R = Eigen::AngleAxisd(0.4, Vec3d(0, 1, 1).normalized()).toRotationMatrix();
  for (auto& p : m.points) p = 1.3 * (R * p) + Vec3d(5, 0, -2) + Vec3d(n(rng), n(rng), n(rng));
  SimplexDeformOptions opt;
  opt.internal.regularity = Regularity::shape;
  opt.alpha = 0.5;
  opt.iterations = 400;
  opt.tolerance_mm = 1e-6;
  SimplexDeformer d(m, nullptr, opt);
  d.set_reference(ref);
  // Procrustes residual (similarity) to the reference, before and after.
  auto residual = [&](const std::vector<Vec3d>& pts) {
    const Mat4d T = fit_transform(TransformClass::similarity, pts, ref_mesh.points);
    double s = 0;
    for (std::size_t i = 0; i < pts.size(); ++i)
      s += (apply_transform(T, pts[i]) - ref_mesh.points[i]).squaredNorm();
    return std::sqrt(s / static_cast<double>(pts.size()));
  };
  const double before = residual(m.points);
  d.run();
  const double after = residual(d.mesh().points);
  EXPECT_GT(before, 0.1);
  // Known limit (see the issue note): on this torus a slow mode grows again after ~1000
  // iterations of the exact shape-prior force; within 400 iterations the residual falls by >20×.
  EXPECT_LT(after, 0.05 * before);
}

TEST(SimplexForces, ExplicitStabilityBoundOnCheckerboard) {
  // C1 internal force on a sphere with a high-frequency normal perturbation: it decays for small α
  // and the explicit scheme refuses α ≥ 2 (the bound of ALGORITHMS §4 for damping 0 < c ≤ 1).
  SimplexMesh base = sphere_mesh(Vec3d::Zero(), 10.0, 3);
  SimplexMesh m = base;
  // Two-colouring along the neighbour graph is impossible on a dual of an icosphere (pentagons);
  // a random ±0.3 mm normal perturbation has most energy in the high-frequency modes.
  std::mt19937 rng(1);
  std::uniform_int_distribution<int> coin(0, 1);
  for (auto& p : m.points) p += (coin(rng) ? 0.3 : -0.3) * p.normalized();
  auto roughness = [&](const SimplexMesh& s) {
    const auto g = compute_geometry(s);
    double sum = 0;
    for (double h : g.h) sum += h * h;
    return std::sqrt(sum / static_cast<double>(g.h.size()));
  };
  const double r0 = roughness(m);
  SimplexDeformOptions opt;
  opt.internal.regularity = Regularity::c2;
  opt.alpha = 0.4;
  opt.iterations = 30;
  opt.tolerance_mm = 0;
  SimplexDeformer d(m, nullptr, opt);
  d.run();
  EXPECT_LT(roughness(d.mesh()), 0.7 * r0);
  opt.alpha = 2.5;
  EXPECT_THROW(SimplexDeformer(m, nullptr, opt), ParameterError);
}

namespace {
struct PhantomCase {
  ImageGeometry grid;
  Phantom ph;
};
PhantomCase ellipsoid_phantom(bool oblique) {
  PhantomOptions po;
  po.size = 48;
  po.spacing = oblique ? Vec3d(1.0, 1.25, 1.5) : Vec3d(1.0, 1.0, 1.0);
  if (oblique)
    po.direction = Eigen::AngleAxisd(0.5, Vec3d(1, 2, 3).normalized()).toRotationMatrix();
  po.noise_sigma = 5.0;
  po.seed = 3;
  PhantomCase pc{{}, make_phantom(PhantomKind::ellipsoid, po)};
  pc.grid = pc.ph.image.geometry();
  return pc;
}
SimplexMesh segment(const PhantomCase& pc, const SimplexDeformOptions& opt, double r0,
                    Vec3d offset = Vec3d::Zero(), int* iterations = nullptr) {
  const VectorImage grad = gradient(pc.ph.image.cview(), {.sigma_mm = 1.5});
  GradientSearch search(grad.c[0], grad.c[1], grad.c[2],
                        {.range_mm = 6.0, .polarity = Polarity::bright, .balloon_mm = 0.0});
  SimplexDeformer d(sphere_mesh(fov_centre(pc.grid) + offset, r0, 3), &search, opt);
  d.run();
  if (iterations) *iterations = d.iterations_done();
  return d.mesh();
}
} // namespace

TEST(SimplexDeformer, SphereToNoisyEllipsoidPhantom) {
  for (bool oblique : {false, true}) {
    const auto pc = ellipsoid_phantom(oblique);
    const double L = 48.0 * (oblique ? 1.0 : 1.0);
    SimplexDeformOptions opt;
    opt.internal.regularity = Regularity::c2;
    opt.schedule = parse_schedule("rigid,similarity,affine,local");
    opt.iterations = 150;
    int its = 0;
    const SimplexMesh out = segment(pc, opt, 0.25 * L, Vec3d::Zero(), &its);
    const auto labels = voxelize(out.to_triangles(), pc.grid);
    const double dsc = dice(labels, pc.ph.labels);
    EXPECT_GE(dsc, 0.97) << (oblique ? "oblique" : "axis-aligned") << " after " << its << " its";
    EXPECT_TRUE(mesh_topology(out.to_triangles()).closed);
  }
}

TEST(SimplexDeformer, OptionsAreValidated) {
  SimplexMesh m = sphere_mesh(Vec3d::Zero(), 1.0, 1);
  SimplexDeformOptions opt;
  opt.beta = 1.5;
  EXPECT_THROW(SimplexDeformer(m, nullptr, opt), ParameterError);
  opt = {};
  opt.damping = -0.1;
  EXPECT_THROW(SimplexDeformer(m, nullptr, opt), ParameterError);
  opt = {};
  opt.rigidity = 0;
  EXPECT_THROW(SimplexDeformer(m, nullptr, opt), ParameterError);
  EXPECT_THROW(parse_schedule("rigid,bspline"), ParameterError);
  EXPECT_THROW(parse_scheme("rk4"), ParameterError);
  EXPECT_THROW(parse_regularity("c3"), ParameterError);
}

TEST(SimplexDeformer, SchemesShareFixedPoints) {
  // Internal forces only, shape prior from a reference: every scheme converges to the reference.
  SimplexMesh ref_mesh = sphere_mesh(Vec3d::Zero(), 8.0, 2);
  for (auto& p : ref_mesh.points) p = Vec3d(1.5 * p.x(), p.y(), 0.8 * p.z());
  const auto ref = SimplexReference::of(compute_geometry(ref_mesh));
  SimplexMesh start = ref_mesh;
  std::mt19937 rng(4);
  std::normal_distribution<double> n(0.0, 0.2);
  for (auto& p : start.points) p += Vec3d(n(rng), n(rng), n(rng));
  for (auto scheme : {Scheme::explicit_euler, Scheme::implicit_damping, Scheme::semi_implicit}) {
    SimplexDeformOptions opt;
    opt.scheme = scheme;
    opt.internal.regularity = Regularity::shape;
    opt.alpha = scheme == Scheme::semi_implicit ? 5.0 : 0.5;
    opt.iterations = 600;
    opt.tolerance_mm = 1e-7;
    SimplexDeformer d(start, nullptr, opt);
    d.set_reference(ref);
    d.run();
    const Mat4d T = fit_transform(TransformClass::similarity, d.mesh().points, ref_mesh.points);
    double s = 0;
    for (std::size_t i = 0; i < ref_mesh.points.size(); ++i)
      s += (apply_transform(T, d.mesh().points[i]) - ref_mesh.points[i]).squaredNorm();
    EXPECT_LT(std::sqrt(s / static_cast<double>(ref_mesh.points.size())), 1e-3)
        << static_cast<int>(scheme);
  }
}

TEST(SimplexMesh, GlobalRefinementQuadruplesVerticesKeepsGenus) {
  const SimplexMesh s = SimplexMesh::dual_of(make_torus(4.0, 1.5, 16, 8));
  const SimplexMesh r = s.refined();
  EXPECT_NO_THROW(r.validate());
  EXPECT_EQ(r.vertex_count(), 4 * s.vertex_count());
  EXPECT_EQ(r.genus(), 1);
}

TEST(SimplexSegment, CoarseToFineRecoversDistantInitialisation) {
  // A sphere phantom and an initial sphere offset by more than the fine search range: one level
  // locks onto nothing useful, three levels (ranges ×4, ×2, ×1) reach the boundary.
  PhantomOptions po;
  po.size = 48;
  po.spacing = Vec3d(1.0, 1.0, 1.25);
  po.noise_sigma = 3.0;
  const Phantom ph = make_phantom(PhantomKind::sphere, po);
  const auto& grid = ph.image.geometry();
  const double r0 = 16.0; // the object's radius is 16.8 mm
  const Vec3d c = fov_centre(grid) + Vec3d(5.0, 5.0, 0.0); // 7.1 mm off, fine range 2 mm
  SimplexSegmentOptions so;
  so.sigma_mm = 1.0;
  so.search = {.range_mm = 2.0, .polarity = Polarity::bright};
  so.deform.internal.regularity = Regularity::c2;
  so.deform.schedule = parse_schedule("local");
  so.deform.iterations = 150;
  so.target_vertices = 1280;
  double dsc[2];
  for (int levels : {1, 3}) {
    so.levels = levels;
    const int level = levels == 1 ? 3 : 2; // start coarser when refining
    const auto res = simplex_segment(ph.image, sphere_mesh(c, r0, level), so);
    dsc[levels == 1 ? 0 : 1] = dice(voxelize(res.mesh.to_triangles(), grid), ph.labels);
  }
  EXPECT_LT(dsc[0], 0.9) << "single level unexpectedly succeeded";
  EXPECT_GE(dsc[1], 0.97) << "coarse-to-fine failed";
}

TEST(SimplexDeformer, ResultDoesNotDependOnThreadCount) {
  // 5120 vertices: several chunks in every parallel pass (geometry, forces, search, update,
  // reductions), global stages included, for each scheme (the explicit and implicit-damping
  // schemes run a step as two chunked passes, the semi-implicit one as separate loops around a
  // sparse solve). Positions and trace must be bit-identical on 1, 2 and 3 threads.
  const auto pc = ellipsoid_phantom(true);
  const VectorImage grad = gradient(pc.ph.image.cview(), {.sigma_mm = 1.5});
  GradientSearch search(grad.c[0], grad.c[1], grad.c[2],
                        {.range_mm = 4.0, .polarity = Polarity::bright, .balloon_mm = 0.3});
  const int before = thread_count();
  for (const Scheme scheme :
       {Scheme::explicit_euler, Scheme::implicit_damping, Scheme::semi_implicit}) {
    SimplexDeformOptions opt;
    opt.schedule = parse_schedule("rigid,affine,local");
    opt.stage_iterations = 5;
    opt.iterations = 15;
    opt.scheme = scheme;
    std::vector<SimplexMesh> out;
    std::vector<std::vector<DeformIteration>> traces;
    for (int t : {1, 2, 3}) {
      set_threads(t);
      SimplexDeformer d(sphere_mesh(fov_centre(pc.grid), 10.0, 4), &search, opt);
      d.run();
      out.push_back(d.mesh());
      traces.push_back(d.trace());
    }
    const auto name = static_cast<int>(scheme);
    for (std::size_t t = 1; t < out.size(); ++t) {
      ASSERT_EQ(out[0].vertex_count(), out[t].vertex_count());
      for (std::size_t i = 0; i < out[0].vertex_count(); ++i)
        ASSERT_EQ(out[0].points[i], out[t].points[i]) << "scheme " << name << ", vertex " << i;
      ASSERT_EQ(traces[0].size(), traces[t].size()) << "scheme " << name;
      for (std::size_t k = 0; k < traces[0].size(); ++k) {
        EXPECT_EQ(traces[0][k].mean_displacement_mm, traces[t][k].mean_displacement_mm);
        EXPECT_EQ(traces[0][k].max_displacement_mm, traces[t][k].max_displacement_mm);
        EXPECT_EQ(traces[0][k].external_energy, traces[t][k].external_energy);
        EXPECT_EQ(traces[0][k].found_fraction, traces[t][k].found_fraction);
      }
    }
    // the local stage ran, and the search found the boundary
    EXPECT_GT(traces[0].size(), 10u) << "scheme " << name;
    EXPECT_GT(traces[0].back().found_fraction, 0.2) << "scheme " << name;
  }
  set_threads(before);
}

/// The same search seen through the whole-mesh interface only (per_vertex() false), so that the
/// deformer takes its two-pass path: geometry of every vertex, then the force of every vertex.
class WholeMeshOnly final : public ExternalForce {
public:
  explicit WholeMeshOnly(const ExternalForce& f) : f_(f) {}
  void compute(const SimplexMesh& m, const SimplexGeometry& g, std::vector<Vec3d>& fe,
               std::vector<std::uint8_t>& found) const override {
    f_.compute(m, g, fe, found);
  }
  // the same grid, so that both deformers number their vertices alike (the trace's sums are
  // then added in the same order)
  const ImageGeometry* grid() const override { return f_.grid(); }

private:
  const ExternalForce& f_;
};

TEST(SimplexDeformer, FusedGeometryAndSearchPassEqualsTwoPasses) {
  // GradientSearch is per vertex, so the deformer runs geometry and search chunk by chunk in one
  // pass; through WholeMeshOnly it runs them as two passes. Positions and trace must be
  // bit-identical, on 1 and 2 threads, global stages included.
  const auto pc = ellipsoid_phantom(true);
  const VectorImage grad = gradient(pc.ph.image.cview(), {.sigma_mm = 1.5});
  GradientSearch search(grad.c[0], grad.c[1], grad.c[2],
                        {.range_mm = 4.0, .polarity = Polarity::bright, .balloon_mm = 0.3});
  ASSERT_TRUE(search.per_vertex());
  const WholeMeshOnly two_pass(search);
  ASSERT_FALSE(two_pass.per_vertex());
  SimplexMesh m;
  SimplexGeometry g;
  std::vector<Vec3d> f(3);
  std::vector<std::uint8_t> found(3);
  EXPECT_THROW(two_pass.compute_range(m, g, 0, 0, f.data(), found.data()), std::logic_error);
  SimplexDeformOptions opt;
  opt.schedule = parse_schedule("rigid,local");
  opt.stage_iterations = 5;
  opt.iterations = 20;
  const int before = thread_count();
  for (int t : {1, 2}) {
    set_threads(t);
    SimplexDeformer fused(sphere_mesh(fov_centre(pc.grid), 10.0, 4), &search, opt);
    SimplexDeformer split(sphere_mesh(fov_centre(pc.grid), 10.0, 4), &two_pass, opt);
    fused.run();
    split.run();
    ASSERT_EQ(fused.iterations_done(), split.iterations_done()) << t << " threads";
    for (std::size_t i = 0; i < fused.mesh().vertex_count(); ++i)
      ASSERT_EQ(fused.mesh().points[i], split.mesh().points[i]) << "vertex " << i << ", " << t << " threads";
    for (std::size_t k = 0; k < fused.trace().size(); ++k) {
      EXPECT_EQ(fused.trace()[k].found_fraction, split.trace()[k].found_fraction);
      EXPECT_EQ(fused.trace()[k].external_energy, split.trace()[k].external_energy);
    }
    // the search must have done something: some vertices found the boundary
    EXPECT_GT(fused.trace().back().found_fraction, 0.2);
  }
  set_threads(before);
}

/// A random renumbering of the vertices of `m`: vertex j of m.permuted(order) is vertex order[j].
std::vector<std::int32_t> shuffled_order(const SimplexMesh& m, unsigned seed) {
  std::vector<std::int32_t> order(m.vertex_count());
  for (std::size_t i = 0; i < order.size(); ++i)
    order[i] = static_cast<std::int32_t>(i);
  std::mt19937 rng(seed);
  std::shuffle(order.begin(), order.end(), rng);
  return order;
}

TEST(SimplexDeformer, ResultIsInTheCallersNumberingAndDoesNotDependOnIt) {
  // The deformer renumbers the vertices internally (along the image's slowest axis). Whatever
  // numbering the caller gives, mesh() answers in that numbering, and each vertex ends where it
  // ends in any other numbering: a vertex's update reads only its ordered neighbours, so in a
  // local stage the positions are bit-identical.
  const auto pc = ellipsoid_phantom(true);
  const VectorImage grad = gradient(pc.ph.image.cview(), {.sigma_mm = 1.5});
  GradientSearch search(grad.c[0], grad.c[1], grad.c[2],
                        {.range_mm = 4.0, .polarity = Polarity::bright, .balloon_mm = 0.3});
  ASSERT_NE(search.grid(), nullptr);
  const SimplexMesh m = sphere_mesh(fov_centre(pc.grid), 10.0, 4);
  const auto order = shuffled_order(m, 11);
  const SimplexMesh p = m.permuted(order);
  SimplexDeformOptions opt;
  opt.iterations = 25;
  opt.tolerance_mm = 0; // no early stop: both run all 25 steps
  const int before = thread_count();
  for (int t : {1, 2}) {
    set_threads(t);
    SimplexDeformer a(m, &search, opt), b(p, &search, opt);
    // before any step, mesh() is the input itself
    for (std::size_t i = 0; i < m.vertex_count(); ++i)
      ASSERT_EQ(a.mesh().points[i], m.points[i]);
    for (std::size_t j = 0; j < p.vertex_count(); ++j)
      ASSERT_EQ(b.mesh().points[j], p.points[j]);
    a.run();
    b.run();
    ASSERT_EQ(a.iterations_done(), 25);
    ASSERT_EQ(b.iterations_done(), 25);
    double moved = 0;
    for (std::size_t j = 0; j < p.vertex_count(); ++j) {
      const auto o = static_cast<std::size_t>(order[j]);
      ASSERT_EQ(b.mesh().points[j], a.mesh().points[o])
          << "vertex " << j << ", " << t << " threads";
      // each vertex is still near where it started (at most max_step per step): the numbering
      // of the result is the input's, not the internal one
      ASSERT_LE((a.mesh().points[o] - m.points[o]).norm(), 25 * opt.max_step_mm + 1e-9);
      moved = std::max(moved, (a.mesh().points[o] - m.points[o]).norm());
    }
    EXPECT_GT(moved, 1.0) << "the model must have deformed";
    // the trace's sums are added in another order: equal to rounding
    for (std::size_t k = 0; k < a.trace().size(); ++k) {
      EXPECT_EQ(a.trace()[k].found_fraction, b.trace()[k].found_fraction);
      EXPECT_NEAR(a.trace()[k].mean_displacement_mm, b.trace()[k].mean_displacement_mm, 1e-12);
      EXPECT_NEAR(a.trace()[k].external_energy, b.trace()[k].external_energy, 1e-12);
    }
    // the result is the same surface: the same enclosed volume
    EXPECT_NEAR(mesh_volume(a.mesh().to_triangles()), mesh_volume(b.mesh().to_triangles()), 1e-6);
  }
  set_threads(before);
}

TEST(SimplexDeformer, ReferenceIsReadInTheCallersNumbering) {
  // Shape prior of a torus, no image (the deformer numbers along the bounding box's longest
  // side): the reference given in the caller's numbering must reach the same vertices whatever
  // numbering the caller uses.
  const SimplexMesh ref_mesh = SimplexMesh::dual_of(make_torus(6.0, 2.5, 30, 14));
  const auto ref = SimplexReference::of(compute_geometry(ref_mesh));
  SimplexMesh start = ref_mesh;
  std::mt19937 rng(9);
  std::normal_distribution<double> n(0.0, 0.2);
  for (auto& q : start.points)
    q += Vec3d(n(rng), n(rng), n(rng));
  const auto order = shuffled_order(start, 5);
  SimplexReference pref;
  for (const auto o : order) {
    pref.eps.push_back(ref.eps[static_cast<std::size_t>(o)]);
    pref.phi.push_back(ref.phi[static_cast<std::size_t>(o)]);
  }
  SimplexDeformOptions opt;
  opt.internal.regularity = Regularity::shape;
  opt.alpha = 0.5;
  opt.iterations = 60;
  opt.tolerance_mm = 0;
  SimplexDeformer a(start, nullptr, opt), b(start.permuted(order), nullptr, opt);
  a.set_reference(ref);
  b.set_reference(pref);
  a.run();
  b.run();
  for (std::size_t j = 0; j < order.size(); ++j)
    ASSERT_EQ(b.mesh().points[j], a.mesh().points[static_cast<std::size_t>(order[j])]) << j;
  // and the prior works: the jitter is gone (residual to the reference up to a similarity)
  const Mat4d T = fit_transform(TransformClass::similarity, a.mesh().points, ref_mesh.points);
  double r = 0;
  for (std::size_t i = 0; i < ref_mesh.points.size(); ++i)
    r += (apply_transform(T, a.mesh().points[i]) - ref_mesh.points[i]).squaredNorm();
  EXPECT_LT(std::sqrt(r / static_cast<double>(ref_mesh.points.size())), 0.1);
  // a reference of the wrong size is refused at the first step, as before
  SimplexDeformer c(start, nullptr, opt);
  SimplexReference shortref = ref;
  shortref.eps.pop_back();
  c.set_reference(shortref);
  EXPECT_THROW(c.step(), ParameterError);
}

TEST(SimplexDeformer, MeanToleranceRule) {
  // Internal forces only from a jittered sphere: with the max rule off (tolerance 0) the model
  // runs to the iteration limit; the mean rule stops it once the mean displacement is small.
  SimplexMesh s = sphere_mesh(Vec3d::Zero(), 10.0, 3);
  std::mt19937 rng(5);
  std::normal_distribution<double> nd(0.0, 0.2);
  for (auto& p : s.points) p += Vec3d(nd(rng), nd(rng), nd(rng));
  SimplexDeformOptions opt;
  opt.iterations = 300;
  opt.tolerance_mm = 0;
  SimplexDeformer strict(s, nullptr, opt);
  strict.run();
  opt.mean_tolerance_mm = 1e-3;
  SimplexDeformer loose(s, nullptr, opt);
  loose.run();
  EXPECT_FALSE(strict.converged());
  EXPECT_EQ(strict.iterations_done(), 300);
  EXPECT_TRUE(loose.converged());
  EXPECT_LT(loose.iterations_done(), 300);
  EXPECT_LT(loose.trace().back().mean_displacement_mm, 1e-3);
  opt.mean_tolerance_mm = -1;
  EXPECT_THROW(SimplexDeformer(s, nullptr, opt), ParameterError);
}
