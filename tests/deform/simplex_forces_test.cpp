#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/deform/simplex_deformer.hpp"
#include "anatomesh/deform/simplex_forces.hpp"
#include "anatomesh/deform/simplex_segment.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "anatomesh/mesh/voxelize.hpp"
#include "deform_fixtures.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <numbers>
#include <string>

using namespace anatomesh;
using namespace anatomesh::deform_test;

namespace {

PhantomOptions grid_options(bool oblique, std::int64_t size, double noise) {
  PhantomOptions po;
  po.size = size;
  po.noise_sigma = noise;
  po.seed = 7;
  if (oblique) {
    po.spacing = Vec3d(1.0, 1.25, 0.8);
    // Left-handed oblique direction: a rotation times a reflection of the y axis.
    po.direction = Eigen::AngleAxisd(0.6, Vec3d(1, -2, 3).normalized()).toRotationMatrix() *
                   Vec3d(1, -1, 1).asDiagonal();
    po.origin = Vec3d(-12.0, 30.0, 5.0);
  }
  return po;
}

ImageGeometry test_grid(bool oblique, std::int64_t size) {
  ImageGeometry g;
  g.size = {size, size, size, 1};
  if (oblique) {
    const PhantomOptions po = grid_options(true, size, 0.0);
    g.spacing = po.spacing;
    g.direction = po.direction;
    g.origin = po.origin;
  }
  return g;
}

/// Concentric balls blurred analytically: I(x) = Σ_k jump_k Φ((R_k − |x − c|)/w), so each edge
/// lies exactly at R_k whatever the grid (Φ the normal CDF, w in mm).
Image<float> blurred_balls(const ImageGeometry& G, const Vec3d& c,
                           const std::vector<std::pair<double, double>>& shells, double w) {
  Image<float> img(G, 0.0f);
  for (std::int64_t k = 0; k < G.size[2]; ++k)
    for (std::int64_t j = 0; j < G.size[1]; ++j)
      for (std::int64_t i = 0; i < G.size[0]; ++i) {
        const double r = (G.index_to_world(Vec3d(i, j, k)) - c).norm();
        double v = 0;
        for (const auto& [R, jump] : shells) v += jump * 0.5 * std::erfc((r - R) / (w * std::sqrt(2.0)));
        img(i, j, k) = static_cast<float>(v);
      }
  return img;
}

double sphere_radius(const Phantom& ph) {
  return std::cbrt(3.0 * ph.objects.at(0).volume_mm3 / (4.0 * std::numbers::pi));
}

const char* name(ExternalForceKind k) {
  return k == ExternalForceKind::gradient ? "gradient"
                                          : (k == ExternalForceKind::region ? "region" : "distance");
}

} // namespace

TEST(ExternalForces, PointToTheSphereSurfaceFromBothSides) {
  // A ball of radius R0 = 12 mm (100 inside, 0 outside, edge blurred analytically by 0.5 mm):
  // for a mesh sphere of radius R1 with the same centre every force must find the true surface
  // along the normal, f·n = R0 − R1, from inside and from outside, on an axis-aligned and on an
  // anisotropic, oblique, left-handed grid. Tolerance: the smoothing (σ = 1 mm) moves the
  // gradient maximum of a curved edge inward by about σ²/R0 (~0.1–0.2 mm), and trilinear sampling
  // of 0.8–1.25 mm voxels adds more: worst error below 0.4 and mean below 0.2 of the largest
  // voxel side.
  for (bool oblique : {false, true}) {
    const ImageGeometry G = test_grid(oblique, 40);
    const Vec3d c = fov_centre(G) + Vec3d(0.3, -0.2, 0.1);
    const double R0 = 12.0;
    const Image<float> img = blurred_balls(G, c, {{R0, 100.0}}, 0.5);
    for (auto kind : {ExternalForceKind::gradient, ExternalForceKind::region,
                      ExternalForceKind::distance}) {
      for (double dr : {-3.0, 2.5}) {
        const SimplexMesh m = sphere_mesh(c, R0 + dr, 3);
        const auto g = compute_geometry(m);
        ExternalForceOptions eo{.kind = kind, .sigma_mm = 1.0};
        eo.search.range_mm = 5.0;
        eo.region.inside = IntensityModel{100.0, 10.0};
        eo.region.outside = IntensityModel{0.0, 10.0};
        const auto force = make_external_force(img, m, eo);
        std::vector<Vec3d> f;
        std::vector<std::uint8_t> found;
        force->compute(m, g, f, found);
        double worst = 0, mean = 0;
        for (std::size_t i = 0; i < m.vertex_count(); ++i) {
          ASSERT_TRUE(found[i]) << name(kind) << " vertex " << i;
          const double fn = f[i].dot(g.normal[i]);
          EXPECT_LT((f[i] - fn * g.normal[i]).norm(), 1e-9) << "force not along the normal";
          worst = std::max(worst, std::abs(fn - (-dr)));
          mean += std::abs(fn - (-dr)) / static_cast<double>(m.vertex_count());
        }
        const double h = G.spacing.maxCoeff();
        EXPECT_LT(worst, 0.4 * h) << name(kind) << (oblique ? " oblique" : " axis") << " dr " << dr;
        EXPECT_LT(mean, 0.2 * h) << name(kind) << (oblique ? " oblique" : " axis") << " dr " << dr;
      }
    }
  }
}

TEST(ExternalForces, RegionModelsAreEstimatedFromTheMeshBands) {
  const Phantom ph = make_phantom(PhantomKind::sphere, grid_options(true, 40, 5.0));
  const double R0 = sphere_radius(ph);
  const Vec3d c = fov_centre(ph.image.geometry());
  // A mesh just inside the surface: the inner band is object, the outer band mostly background.
  const auto [in, out] = estimate_region_models(ph.image, sphere_mesh(c, R0 - 2.0, 3), 4.0);
  EXPECT_NEAR(in.mean, 100.0, 1.5);
  EXPECT_NEAR(in.sigma, 5.0, 1.0);
  // The outer band mixes a shell of object with background: the mixture fit separates them.
  EXPECT_NEAR(out.mean, 0.0, 5.0);
  EXPECT_LT(out.sigma, 10.0);
  // Exactly on the surface both bands are pure (up to the voxel shell).
  const auto [in2, out2] = estimate_region_models(ph.image, sphere_mesh(c, R0, 3), 4.0);
  EXPECT_NEAR(in2.mean, 100.0, 6.0);
  EXPECT_NEAR(out2.mean, 0.0, 6.0);
}

TEST(ExternalForces, GradientWindowSelectsTheEdgeOfTheRightRegion) {
  // Two nested bright edges: 200 inside radius Ra, 100 in the shell Ra..Rb, 0 outside. A mesh
  // 1.5 mm outside Ra finds Ra (nearest) without a window, and Rb with the window [80, 120] on
  // the inner side (the shell's intensity).
  const ImageGeometry G = test_grid(true, 44);
  const Vec3d c = fov_centre(G);
  const double Ra = 10.0, Rb = 15.0;
  const Image<float> img = blurred_balls(G, c, {{Ra, 100.0}, {Rb, 100.0}}, 0.5);
  const SimplexMesh m = sphere_mesh(c, Ra + 1.5, 3);
  const auto g = compute_geometry(m);
  for (bool window : {false, true}) {
    ExternalForceOptions eo{.kind = ExternalForceKind::gradient, .sigma_mm = 1.0};
    eo.search.range_mm = 6.0;
    if (window) {
      eo.search.window_low = 80.0;
      eo.search.window_high = 120.0;
    }
    const auto force = make_external_force(img, m, eo);
    std::vector<Vec3d> f;
    std::vector<std::uint8_t> found;
    force->compute(m, g, f, found);
    const double expect = window ? Rb - Ra - 1.5 : -1.5;
    for (std::size_t i = 0; i < m.vertex_count(); ++i) {
      ASSERT_TRUE(found[i]);
      EXPECT_NEAR(f[i].dot(g.normal[i]), expect, 0.4) << (window ? "window" : "no window");
    }
  }
}

TEST(ExternalForces, DistanceForceWithAGivenEdgeMaskAndPolarity) {
  const Phantom ph = make_phantom(PhantomKind::sphere, grid_options(true, 40, 0.0));
  const auto& G = ph.image.geometry();
  const double R0 = sphere_radius(ph);
  const Vec3d c = fov_centre(G);
  // Edge mask: object voxels with a background 6-neighbour (the digital surface, ≤ 1 voxel in).
  Image<std::uint8_t> edges(G, 0);
  for (std::int64_t k = 1; k + 1 < G.size[2]; ++k)
    for (std::int64_t j = 1; j + 1 < G.size[1]; ++j)
      for (std::int64_t i = 1; i + 1 < G.size[0]; ++i)
        if (ph.labels(i, j, k) &&
            (!ph.labels(i - 1, j, k) || !ph.labels(i + 1, j, k) || !ph.labels(i, j - 1, k) ||
             !ph.labels(i, j + 1, k) || !ph.labels(i, j, k - 1) || !ph.labels(i, j, k + 1)))
          edges(i, j, k) = 1;
  for (double dr : {-3.0, 3.0}) {
    const SimplexMesh m = sphere_mesh(c, R0 + dr, 3);
    const auto g = compute_geometry(m);
    ExternalForceOptions eo{.kind = ExternalForceKind::distance, .sigma_mm = 1.0};
    eo.search.range_mm = 5.0;
    eo.distance.edges = &edges;
    const auto force = make_external_force(ph.image, m, eo);
    std::vector<Vec3d> f;
    std::vector<std::uint8_t> found;
    force->compute(m, g, f, found);
    for (std::size_t i = 0; i < m.vertex_count(); ++i) {
      ASSERT_TRUE(found[i]);
      // The digital surface lies inside the true one by less than the largest voxel side h
      // (an object voxel with a background 6-neighbour): signed error in [−h − 0.15, 0.15].
      const double err = f[i].dot(g.normal[i]) - (-dr);
      EXPECT_GT(err, -G.spacing.maxCoeff() - 0.15) << "dr " << dr;
      EXPECT_LT(err, 0.15) << "dr " << dr;
    }
  }
  // Detected edges with reversed polarity (dark object expected): nothing is accepted, and the
  // out-of-range case (range smaller than the distance) finds nothing either.
  const SimplexMesh m = sphere_mesh(c, R0 - 3.0, 3);
  const auto g = compute_geometry(m);
  for (int variant = 0; variant < 2; ++variant) {
    ExternalForceOptions eo{.kind = ExternalForceKind::distance, .sigma_mm = 1.0};
    eo.search.range_mm = variant == 0 ? 5.0 : 1.0;
    eo.search.polarity = variant == 0 ? Polarity::dark : Polarity::bright;
    const auto force = make_external_force(ph.image, m, eo);
    std::vector<Vec3d> f;
    std::vector<std::uint8_t> found;
    force->compute(m, g, f, found);
    for (std::size_t i = 0; i < m.vertex_count(); ++i) {
      EXPECT_FALSE(found[i]) << "variant " << variant;
      EXPECT_EQ(f[i], Vec3d::Zero());
    }
  }
}

TEST(ExternalForces, SegmentANoisyEllipsoidWithEachForce) {
  for (bool oblique : {false, true}) {
    const Phantom ph = make_phantom(PhantomKind::ellipsoid, grid_options(oblique, 44, 8.0));
    const auto& G = ph.image.geometry();
    for (auto kind : {ExternalForceKind::gradient, ExternalForceKind::region,
                      ExternalForceKind::distance}) {
      SimplexSegmentOptions so;
      so.levels = 2;
      so.sigma_mm = 1.0;
      so.force = kind;
      so.search = {.range_mm = 3.0, .polarity = Polarity::bright};
      so.deform.internal.regularity = Regularity::c2;
      so.deform.schedule = parse_schedule("rigid,similarity,affine,local");
      so.deform.iterations = 120;
      so.target_vertices = 2000;
      const auto res = simplex_segment(ph.image, sphere_mesh(fov_centre(G), 7.0, 2), so);
      const double d = dice(voxelize(res.mesh.to_triangles(), G), ph.labels);
      RecordProperty(std::string("dice_") + name(kind) + (oblique ? "_oblique" : "_axis"),
                     std::to_string(d));
      EXPECT_GE(d, 0.97) << name(kind) << (oblique ? " oblique" : " axis-aligned");
    }
  }
}

TEST(ExternalForces, BadOptionsAreRejected) {
  EXPECT_THROW(parse_external_force("balloon"), ParameterError);
  EXPECT_EQ(parse_external_force("region"), ExternalForceKind::region);
  const Phantom ph = make_phantom(PhantomKind::sphere, grid_options(false, 24, 0.0));
  const SimplexMesh m = sphere_mesh(fov_centre(ph.image.geometry()), 5.0, 2);
  ExternalForceOptions eo;
  eo.sigma_mm = 0.0;
  EXPECT_THROW(make_external_force(ph.image, m, eo), ParameterError);
  eo = {};
  eo.search.window_low = 10;
  eo.search.window_high = 5;
  EXPECT_THROW(make_external_force(ph.image, m, eo), ParameterError);
  eo = {.kind = ExternalForceKind::region};
  eo.region.inside = IntensityModel{100, 0.0};
  EXPECT_THROW(make_external_force(ph.image, m, eo), ParameterError);
  eo.region.inside = IntensityModel{50, 5.0};
  eo.region.outside = IntensityModel{50, 5.0};
  EXPECT_THROW(make_external_force(ph.image, m, eo), InputError);
  // A mesh outside the image has no interior voxels to estimate from.
  eo.region = {};
  const SimplexMesh far = sphere_mesh(Vec3d(500, 500, 500), 3.0, 1);
  EXPECT_THROW(make_external_force(ph.image, far, eo), InputError);
  // A constant image has no edge for the distance force.
  eo = {.kind = ExternalForceKind::distance};
  const Image<float> flat(ph.image.geometry(), 7.0f);
  EXPECT_THROW(make_external_force(flat, m, eo), InputError);
  Image<std::uint8_t> wrong_grid(make_phantom(PhantomKind::sphere, grid_options(false, 20, 0)).labels);
  eo.distance.edges = &wrong_grid;
  EXPECT_THROW(make_external_force(ph.image, m, eo), ParameterError);
}

TEST(InternalForces, CurvatureAdaptiveMetricConcentratesVerticesAtHighCurvature) {
  // Tangential (C0) relaxation of vertices on a prolate ellipsoid (semi-axes 24, 8, 8 mm; |H| at
  // the tips ~9× that at the equator), projected back onto the surface after every step. The
  // uniform metric spreads the vertices evenly; the curvature-adaptive metric keeps more of them
  // near the tips, and the per-vertex spacing correlates negatively with |H|.
  const Vec3d axes(24.0, 8.0, 8.0);
  auto project = [&](Vec3d p) {
    const double q = p.cwiseQuotient(axes).squaredNorm();
    return Vec3d(p / std::sqrt(q));
  };
  SimplexMesh start = sphere_mesh(Vec3d::Zero(), 1.0, 3);
  for (auto& p : start.points) p = project(p.cwiseProduct(axes));
  auto relax = [&](double gain) {
    SimplexMesh m = start;
    const Neighborhoods nbh = Neighborhoods::build(m, 1);
    std::vector<Vec3d> f;
    SimplexGeometry g;
    for (int it = 0; it < 300; ++it) {
      compute_geometry(m, g);
      internal_forces(m, g, nbh, {.regularity = Regularity::c0, .curvature_gain = gain}, nullptr, f);
      for (std::size_t i = 0; i < m.vertex_count(); ++i) m.points[i] = project(m.points[i] + 0.3 * f[i]);
    }
    return m;
  };
  auto tip_fraction = [&](const SimplexMesh& m) {
    int c = 0;
    for (const auto& p : m.points) c += std::abs(p.x()) > 0.75 * axes.x();
    return static_cast<double>(c) / static_cast<double>(m.vertex_count());
  };
  const SimplexMesh uniform = relax(0.0), adaptive = relax(0.1);
  const double fu = tip_fraction(uniform), fa = tip_fraction(adaptive);
  EXPECT_GT(fa, 1.5 * fu) << "tip fraction uniform " << fu << " adaptive " << fa;
  // Spacing vs curvature: Pearson correlation of the mean neighbour distance with |H|.
  auto spacing_curvature_correlation = [](const SimplexMesh& m) {
    const auto g = compute_geometry(m);
    const double n = static_cast<double>(m.vertex_count());
    std::vector<double> a, b;
    double ma = 0, mb = 0;
    for (std::size_t i = 0; i < m.vertex_count(); ++i) {
      double d = 0;
      for (auto j : m.neighbors[i]) d += (m.points[static_cast<std::size_t>(j)] - m.points[i]).norm() / 3.0;
      a.push_back(d);
      b.push_back(std::abs(g.H[i]));
      ma += d / n;
      mb += std::abs(g.H[i]) / n;
    }
    double sab = 0, saa = 0, sbb = 0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      sab += (a[i] - ma) * (b[i] - mb);
      saa += (a[i] - ma) * (a[i] - ma);
      sbb += (b[i] - mb) * (b[i] - mb);
    }
    return sab / std::sqrt(saa * sbb);
  };
  const double cu = spacing_curvature_correlation(uniform);
  const double ca = spacing_curvature_correlation(adaptive);
  EXPECT_LT(ca, -0.3);
  EXPECT_LT(ca, cu - 0.2) << "uniform " << cu << " adaptive " << ca;
  EXPECT_THROW(internal_forces(start, compute_geometry(start), Neighborhoods::build(start, 1),
                               {.curvature_gain = 1.5}, nullptr, std::vector<Vec3d>{} = {}),
               ParameterError);
}

TEST(InternalForces, CheckerboardStabilityBoundIsMeasured) {
  // The C1 force with uniform ε̃ is exactly the linear (W − I)p, whose most negative eigenvalue
  // −2 belongs to the checkerboard mode of a bipartite mesh. The dual of a regular torus grid is
  // bipartite (hexagonal). Scan α with the explicit scheme: the high-frequency content decays
  // below the bound and grows above it; the measured bound must equal 2 − c (ALGORITHMS §4).
  const SimplexMesh torus = SimplexMesh::dual_of(make_torus(8.0, 3.0, 24, 12));
  const std::size_t n = torus.vertex_count();
  std::vector<int> colour(n, -1);
  colour[0] = 0;
  std::vector<std::int32_t> stack{0};
  bool bipartite = true;
  while (!stack.empty()) {
    const auto v = static_cast<std::size_t>(stack.back());
    stack.pop_back();
    for (auto w : torus.neighbors[v]) {
      auto& cw = colour[static_cast<std::size_t>(w)];
      if (cw < 0) {
        cw = 1 - colour[v];
        stack.push_back(w);
      } else if (cw == colour[v]) {
        bipartite = false;
      }
    }
  }
  ASSERT_TRUE(bipartite);
  const auto g0 = compute_geometry(torus);
  SimplexMesh start = torus;
  for (std::size_t i = 0; i < n; ++i) start.points[i] += (colour[i] ? 0.05 : -0.05) * g0.normal[i];
  auto roughness = [&](const SimplexMesh& m) { // RMS of p − mean of the neighbours
    double s = 0;
    for (std::size_t i = 0; i < n; ++i) {
      Vec3d avg = Vec3d::Zero();
      for (auto j : m.neighbors[i]) avg += m.points[static_cast<std::size_t>(j)] / 3.0;
      s += (m.points[i] - avg).squaredNorm();
    }
    return std::sqrt(s / static_cast<double>(n));
  };
  const double r0 = roughness(start);
  for (double c : {0.3, 0.7}) {
    double last_stable = 0, first_unstable = 0;
    // α on a 0.04 grid that avoids the marginal values 1.3 and 1.7 themselves.
    for (double alpha = 1.01; alpha < 1.99; alpha += 0.04) {
      SimplexDeformOptions opt;
      opt.scheme = Scheme::explicit_euler;
      opt.internal.regularity = Regularity::c1;
      opt.alpha = alpha;
      opt.damping = c;
      opt.iterations = 150;
      opt.tolerance_mm = 0;
      opt.max_step_mm = 1e9;
      SimplexDeformer d(start, nullptr, opt);
      d.run();
      const double r = roughness(d.mesh());
      if (std::isfinite(r) && r < r0) {
        EXPECT_EQ(first_unstable, 0.0) << "decay again above an unstable alpha, c " << c;
        last_stable = alpha;
      } else if (first_unstable == 0) {
        EXPECT_GT(r, 10 * r0) << "neither decaying nor clearly growing at alpha " << alpha;
        first_unstable = alpha;
      }
    }
    ASSERT_GT(first_unstable, 0.0) << "no instability found for c " << c;
    const double measured = 0.5 * (last_stable + first_unstable);
    RecordProperty("measured_bound_damping_" + std::to_string(c), std::to_string(measured));
    EXPECT_NEAR(measured, 2.0 - c, 0.04) << "damping " << c << ": stable up to " << last_stable
                                         << ", unstable from " << first_unstable;
  }
}

TEST(ExternalForces, TorusInitialisedAsTorusKeepsGenusOne) {
  // Torus phantom (major radius 0.25 L, minor 0.10 L about world z) on an anisotropic grid; the
  // model starts as a thinner torus (minor radius 0.6×) and must reach the surface with genus 1.
  PhantomOptions po;
  po.size = 52;
  po.spacing = Vec3d(1.0, 1.1, 0.9);
  po.noise_sigma = 5.0;
  const Phantom ph = make_phantom(PhantomKind::torus, po);
  const auto& G = ph.image.geometry();
  const double L = 52.0 * 0.9;
  SimplexMesh init = SimplexMesh::dual_of(make_torus(0.25 * L, 0.06 * L, 40, 14));
  const Vec3d c = fov_centre(G);
  for (auto& p : init.points) p += c;
  ASSERT_EQ(init.genus(), 1);
  for (auto kind : {ExternalForceKind::gradient, ExternalForceKind::region,
                    ExternalForceKind::distance}) {
    SimplexSegmentOptions so;
    so.sigma_mm = 1.0;
    so.force = kind;
    so.search = {.range_mm = 3.0, .polarity = Polarity::bright};
    so.deform.internal.regularity = Regularity::c2;
    so.deform.schedule = parse_schedule("local");
    so.deform.iterations = 150;
    const auto res = simplex_segment(ph.image, init, so);
    const TriMesh out = res.mesh.to_triangles();
    EXPECT_EQ(mesh_topology(out).genus, 1) << name(kind);
    EXPECT_EQ(res.mesh.genus(), 1) << name(kind);
    const double d = dice(voxelize(out, G), ph.labels);
    RecordProperty(std::string("torus_dice_") + name(kind), std::to_string(d));
    EXPECT_GE(d, 0.93) << name(kind);
  }
}

TEST(ExternalForces, ResultsDoNotDependOnTheThreadCount) {
  const Phantom ph = make_phantom(PhantomKind::ellipsoid, grid_options(true, 40, 6.0));
  const SimplexMesh m = sphere_mesh(fov_centre(ph.image.geometry()), 9.0, 4); // 5120 vertices
  const auto g = compute_geometry(m);
  const int before = thread_count();
  for (auto kind : {ExternalForceKind::gradient, ExternalForceKind::region,
                    ExternalForceKind::distance}) {
    std::vector<Vec3d> f[2];
    std::vector<std::uint8_t> found[2];
    for (int t = 0; t < 2; ++t) {
      set_threads(t == 0 ? 0 : 2);
      ExternalForceOptions eo{.kind = kind, .sigma_mm = 1.0};
      eo.search.range_mm = 6.0;
      make_external_force(ph.image, m, eo)->compute(m, g, f[t], found[t]);
    }
    EXPECT_EQ(f[0], f[1]) << name(kind);
    EXPECT_EQ(found[0], found[1]) << name(kind);
  }
  set_threads(before);
}

TEST(ExternalForces, RegionForcePushesTowardTheBoundaryBeyondTheRange) {
  // No sign change within ±range: a vertex inside the object moves out by the whole range, one
  // outside moves in; the gradient force finds nothing there (no balloon) and gives zero.
  const ImageGeometry G = test_grid(true, 40);
  const Vec3d c = fov_centre(G);
  const Image<float> img = blurred_balls(G, c, {{12.0, 100.0}}, 0.5);
  for (double R1 : {4.0, 15.5}) { // both inside the field of view
    const SimplexMesh m = sphere_mesh(c, R1, 2);
    const auto g = compute_geometry(m);
    for (auto kind : {ExternalForceKind::region, ExternalForceKind::gradient}) {
      ExternalForceOptions eo{.kind = kind, .sigma_mm = 1.0};
      eo.search.range_mm = 2.5; // the scan reaches ceil(range/step)·step = 2.8 mm < 3.5 mm
      eo.region.inside = IntensityModel{100.0, 10.0};
      eo.region.outside = IntensityModel{0.0, 10.0};
      std::vector<Vec3d> f;
      std::vector<std::uint8_t> found;
      make_external_force(img, m, eo)->compute(m, g, f, found);
      for (std::size_t i = 0; i < m.vertex_count(); ++i) {
        if (kind == ExternalForceKind::region) {
          EXPECT_NEAR(f[i].dot(g.normal[i]), R1 < 12.0 ? 2.5 : -2.5, 1e-12);
        } else {
          EXPECT_FALSE(found[i]);
          EXPECT_EQ(f[i], Vec3d::Zero());
        }
      }
    }
  }
}
