// Gradient vector flow: against ITK's GradientVectorFlowImageFilter, on edge maps with known
// answers (ring, U-shaped concavity, sphere) for every solver, the CG solver against the converged
// explicit one, and multigrid against CG (odd, anisotropic, oblique grids, 2D and 3D), with the
// explicit iteration converging towards the multigrid steady state.
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/gvf.hpp"

#include "image/detail/multigrid.hpp"
#include "image/filter_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkGradientVectorFlowImageFilter.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <random>
#include <utility>
#include <vector>

using namespace anatomesh;
using namespace anatomesh::test;

namespace {

// Edge map of a ring of radius R (mm) around the centre of a 2D grid, in index-axis mm coordinates.
Image<float> ring_edge_map(const ImageGeometry& g, double R, Vec3d* centre) {
  Image<float> f(g);
  const Vec3d c(0.5 * (g.size[0] - 1) * g.spacing[0], 0.5 * (g.size[1] - 1) * g.spacing[1], 0);
  *centre = c;
  for (std::int64_t j = 0; j < g.size[1]; ++j)
    for (std::int64_t i = 0; i < g.size[0]; ++i) {
      const double r = (Vec3d(i * g.spacing[0], j * g.spacing[1], 0) - c).norm();
      f(i, j) = static_cast<float>(std::exp(-(r - R) * (r - R) / 2.0));
    }
  return f;
}

} // namespace

TEST(Gvf, ExplicitMatchesItkGradientVectorFlowImageFilter) {
  // ITK's filter ignores the spacing (its internal component images carry unit spacing, and its
  // step is 1/(2^d μ)), so the comparison runs on a unit grid (oblique, left-handed) with ITK's
  // step; anisotropic grids are tested below against analytic answers.
  const ImageGeometry g = make_geometry(26, 22, 18, Vec3d(1.0, 1.0, 1.0), true, true);
  Image<float> f = make_test_image(g, 21, 0.5);
  float mx = 0;
  for (auto v : f.buffer())
    mx = std::max(mx, std::abs(v));
  for (auto& v : f.buffer())
    v /= mx;
  const VectorImage grad = gradient(f.cview(), {.frame = GradientFrame::axes});
  const double mu = 0.2;
  const int iters = 15;
  using V = itk::CovariantVector<float, 3>;
  using VI = itk::Image<V, 3>;
  auto in = VI::New();
  {
    auto tmp = to_itk(f);
    in->CopyInformation(tmp);
    in->SetRegions(tmp->GetLargestPossibleRegion());
    in->Allocate();
    V* p = in->GetBufferPointer();
    for (std::int64_t n = 0; n < f.count(); ++n)
      for (int c = 0; c < 3; ++c)
        p[n][c] = grad.c[static_cast<std::size_t>(c)][n];
  }
  auto itk_gvf = itk::GradientVectorFlowImageFilter<VI, VI, float>::New();
  itk_gvf->SetInput(in);
  itk_gvf->SetNoiseLevel(mu);
  itk_gvf->SetIterationNum(iters);
  itk_gvf->Update();
  const V* ref = itk_gvf->GetOutput()->GetBufferPointer();
  const VectorImage ours = gradient_vector_flow_from_gradient(
      grad, {.mu = mu, .iterations = iters, .time_step = 1.0 / (8 * mu)});
  double worst = 0, vmax = 0, change = 0;
  for (std::int64_t n = 0; n < f.count(); ++n)
    for (int c = 0; c < 3; ++c) {
      const double o = ours.c[static_cast<std::size_t>(c)][n];
      worst = std::max(worst, std::abs(o - ref[n][c]));
      vmax = std::max(vmax, std::abs(double(ref[n][c])));
      change = std::max(change, std::abs(o - grad.c[static_cast<std::size_t>(c)][n]));
    }
  EXPECT_LT(worst, 1e-4 * vmax);
  EXPECT_GT(change, 1e-2 * vmax); // the iteration did something
}

TEST(Gvf, RingFieldPointsToTheRingFromBothSides) {
  for (auto solver : {GvfSolver::explicit_euler, GvfSolver::conjugate_gradient,
                      GvfSolver::multigrid, GvfSolver::multigrid_cg}) {
    SCOPED_TRACE(static_cast<int>(solver));
    const ImageGeometry g = make_geometry(61, 45, 1, Vec3d(0.8, 1.1, 1.0), true, true);
    Vec3d c;
    const double R = 12.0;
    const Image<float> f = ring_edge_map(g, R, &c);
    const VectorImage v = gradient_vector_flow(
        f.cview(), {.mu = 0.2,
                    .iterations = solver == GvfSolver::explicit_euler ? 3000 : 2000,
                    .solver = solver,
                    .tolerance = 1e-7,
                    .frame = GradientFrame::axes});
    const VectorImage w = gradient_vector_flow(
        f.cview(), {.mu = 0.2,
                    .iterations = solver == GvfSolver::explicit_euler ? 3000 : 2000,
                    .solver = solver,
                    .tolerance = 1e-7});
    int checked = 0;
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3d p(i * g.spacing[0], j * g.spacing[1], 0);
        const Vec3d d = p - c;
        const double r = d.norm();
        const std::int64_t o = g.offset(i, j, 0);
        const Vec3d vv(v.c[0][o], v.c[1][o], v.c[2][o]);
        // world frame = direction · axes frame
        const Vec3d ww(w.c[0][o], w.c[1][o], w.c[2][o]);
        ASSERT_LT((g.direction * vv - ww).norm(), 1e-5 + 1e-4 * vv.norm());
        if (r < 2.5 || std::abs(r - R) < 2.5 || r > R + 8) continue;
        const double radial = vv.dot(d / r);
        if (r < R) {
          ASSERT_GT(radial, 0) << "inside at r=" << r;
        } else {
          ASSERT_LT(radial, 0) << "outside at r=" << r;
        }
        // mostly radial
        ASSERT_GT(std::abs(radial), 0.9 * vv.norm()) << r;
        ++checked;
      }
    EXPECT_GT(checked, 300);
    // zero at the centre (by symmetry; sampled within half a voxel of it)
    const std::int64_t o = g.offset(30, 22, 0);
    EXPECT_LT(std::hypot(v.c[0][o], v.c[1][o]), 0.05 * 0.5);
  }
}

TEST(Gvf, ReachesIntoAUShapedConcavityWhereTheGradientIsZero) {
  // A U: two arms x ∈ [8, 14] ∪ [34, 40] mm, y ∈ [10, 50], joined by a base y ∈ [44, 50] (index
  // space, 1 × 1.25 mm). The edge map is a thin band around the U's outline; deep in the gap
  // (x = 24, y = 22) ∇f = 0, but GVF points down to the base (+y) and is not small.
  const ImageGeometry g = make_geometry(48, 48, 1, Vec3d(1.0, 1.25, 1.0));
  Image<float> shape(g, 0.0f);
  for (std::int64_t j = 0; j < 48; ++j)
    for (std::int64_t i = 0; i < 48; ++i) {
      const double x = i * 1.0, y = j * 1.25;
      const bool arm = (x >= 8 && x <= 14) || (x >= 34 && x <= 40);
      const bool in = (arm && y >= 10 && y <= 50) || (x >= 8 && x <= 40 && y >= 44 && y <= 50);
      shape(i, j) = in ? 1.0f : 0.0f;
    }
  const Image<float> edge = gradient_magnitude(shape.cview(), {.sigma_mm = 1.0});
  const VectorImage grad = gradient(edge.cview(), {.frame = GradientFrame::axes});
  for (auto solver : {GvfSolver::conjugate_gradient, GvfSolver::multigrid}) {
    const VectorImage v = gradient_vector_flow(edge.cview(), {.mu = 0.2,
                                                              .iterations = 3000,
                                                              .solver = solver,
                                                              .tolerance = 1e-8,
                                                              .frame = GradientFrame::axes});
    const std::int64_t o = g.offset(24, 17, 0); // x = 24, y = 21.25 mm
    const double gmax = 1.0;                    // normalised edge map: |∇f| ≲ 1/mm
    const double plain = std::hypot(grad.c[0][o], grad.c[1][o]);
    EXPECT_LT(plain, 1e-4 * gmax);
    EXPECT_GT(v.c[1][o], 1e-3);                      // points down into the U, toward the base
    EXPECT_LT(std::abs(v.c[0][o]), 0.2 * v.c[1][o]); // and along the symmetry axis
    EXPECT_GT(v.c[1][o], 50 * plain);
  }
}

TEST(Gvf, ConjugateGradientMatchesTheConvergedExplicitScheme) {
  const ImageGeometry g = make_geometry(40, 32, 1, Vec3d(1.0, 1.2, 1.0));
  Vec3d c;
  const Image<float> f = ring_edge_map(g, 9.0, &c);
  const VectorImage a = gradient_vector_flow(
      f.cview(), {.mu = 0.25, .iterations = 8000, .frame = GradientFrame::axes});
  const VectorImage b = gradient_vector_flow(f.cview(), {.mu = 0.25,
                                                         .iterations = 5000,
                                                         .solver = GvfSolver::conjugate_gradient,
                                                         .tolerance = 1e-9,
                                                         .frame = GradientFrame::axes});
  double worst = 0, vmax = 0;
  for (std::int64_t n = 0; n < f.count(); ++n)
    for (int k = 0; k < 2; ++k) {
      worst = std::max(worst, std::abs(double(a.c[static_cast<std::size_t>(k)][n]) -
                                       b.c[static_cast<std::size_t>(k)][n]));
      vmax = std::max(vmax, std::abs(double(b.c[static_cast<std::size_t>(k)][n])));
    }
  EXPECT_LT(worst, 2e-3 * vmax);
}

TEST(Gvf, ThreeDimensionalSphere) {
  const ImageGeometry g = make_geometry(28, 24, 20, Vec3d(0.9, 1.0, 1.3));
  Image<float> f(g);
  const Vec3d c(13.5 * 0.9, 11.5 * 1.0, 9.5 * 1.3);
  for (std::int64_t k = 0; k < 20; ++k)
    for (std::int64_t j = 0; j < 24; ++j)
      for (std::int64_t i = 0; i < 28; ++i) {
        const double r = (Vec3d(i * 0.9, j * 1.0, k * 1.3) - c).norm();
        f(i, j, k) = static_cast<float>(std::exp(-(r - 7) * (r - 7) / 2.0));
      }
  for (auto solver : {GvfSolver::conjugate_gradient, GvfSolver::multigrid}) {
    const VectorImage v = gradient_vector_flow(f.cview(), {.mu = 0.2,
                                                           .iterations = 1000,
                                                           .solver = solver,
                                                           .tolerance = 1e-7,
                                                           .frame = GradientFrame::axes});
    int checked = 0;
    for (std::int64_t k = 2; k < 18; ++k)
      for (std::int64_t j = 2; j < 22; ++j)
        for (std::int64_t i = 2; i < 26; ++i) {
          const Vec3d d = Vec3d(i * 0.9, j * 1.0, k * 1.3) - c;
          const double r = d.norm();
          if (r < 2 || std::abs(r - 7) < 2.5 || r > 10) continue;
          const std::int64_t o = g.offset(i, j, k);
          const double radial = Vec3d(v.c[0][o], v.c[1][o], v.c[2][o]).dot(d / r);
          if (r < 7) {
            ASSERT_GT(radial, 0);
          } else {
            ASSERT_LT(radial, 0);
          }
          ++checked;
        }
    EXPECT_GT(checked, 200);
  }
}

TEST(Gvf, BadInput) {
  const ImageGeometry g = make_geometry(10, 10, 10, Vec3d(1, 1, 1));
  const Image<float> f(g, 0.5f);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(gradient_vector_flow(f.cview(), {.mu = 0}), ParameterError);
  EXPECT_THROW(gradient_vector_flow(f.cview(), {.mu = nan}), ParameterError);
  EXPECT_THROW(gradient_vector_flow(f.cview(), {.iterations = 0}), ParameterError);
  EXPECT_THROW(gradient_vector_flow(f.cview(), {.iterations = 2000000000}), ParameterError);
  EXPECT_THROW(gradient_vector_flow(f.cview(), {.mu = 0.2, .time_step = 10.0}), ParameterError);
  EXPECT_THROW(gradient_vector_flow(f.cview(), {.time_step = nan}), ParameterError);
  EXPECT_THROW(gradient_vector_flow(f.cview(), {.tolerance = 0}), ParameterError);
  try {
    gradient_vector_flow(f.cview(), {.mu = -1});
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("mu"), std::string::npos) << e.what();
  }
  Image<float> fn(g, 0.5f);
  fn[17] = static_cast<float>(nan);
  EXPECT_THROW(gradient_vector_flow(fn.cview()), InputError);
  ImageGeometry g4 = g;
  g4.dimension = 4;
  g4.size[3] = 2;
  const Image<float> f4(g4, 0.0f);
  EXPECT_THROW(gradient_vector_flow(f4.cview()), InputError);
  EXPECT_NEAR(gvf_stable_time_step(g, 0.2), 1.0 / (6 * 0.2), 1e-12);
  const ImageGeometry g2 = make_geometry(10, 10, 1, Vec3d(0.5, 0.5, 1));
  EXPECT_NEAR(gvf_stable_time_step(g2, 0.2), 0.25 / (4 * 0.2), 1e-12);
}

// ---- multigrid ------------------------------------------------------------------------------

namespace {

// Sphere edge map of radius R (mm) around the grid's centre, in index-axis mm coordinates.
Image<float> sphere_edge_map(const ImageGeometry& g, double R) {
  Image<float> f(g);
  const Vec3d c(0.5 * (g.size[0] - 1) * g.spacing[0], 0.5 * (g.size[1] - 1) * g.spacing[1],
                0.5 * (g.size[2] - 1) * g.spacing[2]);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double r = (Vec3d(i * g.spacing[0], j * g.spacing[1], k * g.spacing[2]) - c).norm();
        f(i, j, k) = static_cast<float>(std::exp(-(r - R) * (r - R) / 2.0));
      }
  return f;
}

// max_c,n |a − b| and max_c,n |∇f| over the spatial components.
std::pair<double, double> field_diff(const VectorImage& a, const VectorImage& b,
                                     const VectorImage& grad) {
  double worst = 0, gmax = 0;
  for (std::int64_t n = 0; n < a.c[0].count(); ++n) {
    double g2 = 0;
    for (std::size_t c = 0; c < 3; ++c) {
      worst = std::max(worst, std::abs(double(a.c[c][n]) - b.c[c][n]));
      g2 += double(grad.c[c][n]) * grad.c[c][n];
    }
    gmax = std::max(gmax, std::sqrt(g2));
  }
  return {worst, gmax};
}

} // namespace

TEST(GvfMultigrid, AgreesWithConjugateGradientOnOddAnisotropicObliqueGrids) {
  struct Case {
    std::int64_t nx, ny, nz;
    Vec3d sp;
  };
  for (const Case& k :
       {Case{37, 29, 23, Vec3d(1.0, 1.0, 2.5)}, Case{33, 40, 17, Vec3d(0.8, 1.1, 1.7)},
        Case{61, 47, 1, Vec3d(0.7, 1.3, 1.0)}}) {
    const ImageGeometry g = make_geometry(k.nx, k.ny, k.nz, k.sp, true, true);
    const double R = 0.3 * std::min(k.nx * k.sp[0], k.ny * k.sp[1]);
    const Image<float> f = sphere_edge_map(g, R);
    const VectorImage grad = gradient(f.cview(), {.frame = GradientFrame::axes});
    GvfStats sc, sm, sk;
    const VectorImage cg = gradient_vector_flow_from_gradient(
        grad,
        {.mu = 0.2, .iterations = 5000, .solver = GvfSolver::conjugate_gradient, .tolerance = 1e-9},
        sc);
    const VectorImage mg = gradient_vector_flow_from_gradient(
        grad, {.mu = 0.2, .solver = GvfSolver::multigrid, .tolerance = 1e-9, .cycles = 40}, sm);
    const VectorImage mk = gradient_vector_flow_from_gradient(
        grad, {.mu = 0.2, .solver = GvfSolver::multigrid_cg, .tolerance = 1e-9, .cycles = 40}, sk);
    EXPECT_TRUE(sc.converged && sm.converged && sk.converged)
        << sc.iterations[0] << " " << sm.iterations[0] << " " << sk.iterations[0];
    // multigrid's rate does not depend on the grid: ≤ 20 cycles (≤ 12 preconditioned CG
    // iterations) for 9 decades, where CG needs O(n) iterations
    for (int c = 0; c < (k.nz > 1 ? 3 : 2); ++c) {
      EXPECT_LE(sm.iterations[static_cast<std::size_t>(c)], 20);
      EXPECT_LE(sk.iterations[static_cast<std::size_t>(c)], 12);
      EXPECT_LT(sk.iterations[static_cast<std::size_t>(c)],
                sc.iterations[static_cast<std::size_t>(c)]);
    }
    EXPECT_GE(sm.levels, 3);
    // the returned (float) fields satisfy the steady state to float rounding
    EXPECT_LT(gvf_relative_residual(grad, mg, 0.2), 1e-6);
    const auto [d1, gmax] = field_diff(mg, cg, grad);
    const auto [d2, gmax2] = field_diff(mk, cg, grad);
    (void)gmax2;
    EXPECT_LT(d1, 1e-4 * gmax) << k.nx << "x" << k.ny << "x" << k.nz;
    EXPECT_LT(d2, 1e-4 * gmax);
    std::printf("%lldx%lldx%lld levels %d: CG %d, MG %d, MG-CG %d iterations; residuals %.2g %.2g "
                "%.2g; max diff/max|grad f| %.2g %.2g\n",
                (long long)k.nx, (long long)k.ny, (long long)k.nz, sm.levels, sc.iterations[0],
                sm.iterations[0], sk.iterations[0], sc.relative_residual[0],
                sm.relative_residual[0], sk.relative_residual[0], d1 / gmax, d2 / gmax);
  }
}

TEST(GvfMultigrid, ExplicitIterationConvergesTowardsTheMultigridSteadyState) {
  const ImageGeometry g = make_geometry(41, 33, 1, Vec3d(1.0, 1.2, 1.0));
  const Image<float> f = sphere_edge_map(g, 9.0);
  const VectorImage grad = gradient(f.cview(), {.frame = GradientFrame::axes});
  const VectorImage steady = gradient_vector_flow_from_gradient(
      grad, {.mu = 0.25, .solver = GvfSolver::multigrid, .tolerance = 1e-9});
  double prev_d = std::numeric_limits<double>::infinity(), prev_r = prev_d, gmax = 0;
  for (int iters : {100, 400, 1600, 6400}) {
    GvfStats st;
    const VectorImage e =
        gradient_vector_flow_from_gradient(grad, {.mu = 0.25, .iterations = iters}, st);
    const auto [d, gm] = field_diff(e, steady, grad);
    gmax = gm;
    const double r = gvf_relative_residual(grad, e, 0.25);
    EXPECT_NEAR(r, std::max(st.relative_residual[0], st.relative_residual[1]), 1e-6 + 1e-3 * r);
    EXPECT_FALSE(st.converged);
    EXPECT_LT(d, 0.7 * prev_d) << iters;
    EXPECT_LT(r, 0.7 * prev_r) << iters;
    std::printf("explicit %d iterations: max |v - v_mg| / max|grad f| %.3g, residual %.3g\n", iters,
                d / gm, r);
    prev_d = d, prev_r = r;
  }
  EXPECT_LT(prev_d, 1e-3 * gmax);
}

TEST(GvfMultigrid, ResultsDoNotDependOnTheThreadCount) {
  const ImageGeometry g = make_geometry(45, 40, 31, Vec3d(1.0, 1.0, 2.5), true, true);
  const Image<float> f = sphere_edge_map(g, 12.0);
  const int before = thread_count();
  for (auto solver : {GvfSolver::multigrid, GvfSolver::multigrid_cg}) {
    set_threads(1);
    GvfStats s1, s2;
    const VectorImage a =
        gradient_vector_flow(f.cview(), {.solver = solver, .tolerance = 1e-6}, s1);
    set_threads(2);
    const VectorImage b =
        gradient_vector_flow(f.cview(), {.solver = solver, .tolerance = 1e-6}, s2);
    set_threads(before);
    EXPECT_TRUE(s1.converged);
    for (std::size_t c = 0; c < 3; ++c) {
      EXPECT_EQ(s1.iterations[c], s2.iterations[c]);
      EXPECT_EQ(s1.relative_residual[c], s2.relative_residual[c]);
      for (std::int64_t n = 0; n < a.c[c].count(); ++n)
        ASSERT_EQ(a.c[c][n], b.c[c][n]) << "component " << c << " voxel " << n;
    }
  }
}

TEST(GvfMultigrid, BadParametersNameTheParameter) {
  const ImageGeometry g = make_geometry(9, 8, 7, Vec3d(1, 1, 2));
  const Image<float> f = sphere_edge_map(g, 2.0);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto message = [&](const GvfOptions& o) -> std::string {
    try {
      gradient_vector_flow(f.cview(), o);
    } catch (const ParameterError& e) {
      return e.what();
    }
    return "no error";
  };
  for (double tol : {0.0, -1e-3, 1.0, nan})
    EXPECT_NE(message({.solver = GvfSolver::multigrid, .tolerance = tol}).find("tolerance"),
              std::string::npos)
        << tol;
  for (int cycles : {0, -2, 10001}) {
    const std::string m = message({.solver = GvfSolver::multigrid, .cycles = cycles});
    EXPECT_NE(m.find("cycles"), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
  }
  EXPECT_NE(message({.solver = static_cast<GvfSolver>(7)}).find("solver"), std::string::npos);
  // residual of fields of another size
  const VectorImage grad = gradient(f.cview(), {.frame = GradientFrame::axes});
  const Image<float> small(make_geometry(4, 4, 4, Vec3d(1, 1, 1)), 0.0f);
  const VectorImage other = gradient(small.cview(), {.frame = GradientFrame::axes});
  EXPECT_THROW(gvf_relative_residual(grad, other, 0.2), InputError);
  EXPECT_THROW(gvf_relative_residual(grad, grad, 0.0), ParameterError);
  // a flat edge map (no edges): the field is zero and every solver says so at once
  const Image<float> flat(g, 3.0f);
  for (auto solver : {GvfSolver::multigrid, GvfSolver::multigrid_cg}) {
    GvfStats st;
    const VectorImage v = gradient_vector_flow(flat.cview(), {.solver = solver}, st);
    EXPECT_TRUE(st.converged);
    EXPECT_EQ(st.iterations[0], 0);
    for (std::size_t c = 0; c < 3; ++c)
      for (float x : v.c[c].buffer())
        ASSERT_EQ(x, 0.0f);
  }
}

TEST(GvfMultigrid, TinyAndOneDimensionalGrids) {
  // Grids at or below the direct-solve size, and a line of cells, against CG.
  for (const auto& sz :
       {std::array<std::int64_t, 3>{5, 4, 3}, std::array<std::int64_t, 3>{700, 1, 1},
        std::array<std::int64_t, 3>{3, 257, 1}}) {
    const ImageGeometry g = make_geometry(sz[0], sz[1], sz[2], Vec3d(0.6, 1.4, 2.0), false);
    Image<float> f(g);
    for (std::int64_t n = 0; n < f.count(); ++n)
      f[n] = static_cast<float>(std::sin(0.37 * double(n)) + std::cos(0.05 * double(n)));
    const VectorImage grad = gradient(f.cview(), {.frame = GradientFrame::axes});
    const VectorImage cg = gradient_vector_flow_from_gradient(
        grad, {.iterations = 20000, .solver = GvfSolver::conjugate_gradient, .tolerance = 1e-10});
    GvfStats st;
    const VectorImage mg = gradient_vector_flow_from_gradient(
        grad, {.solver = GvfSolver::multigrid, .tolerance = 1e-10}, st);
    EXPECT_TRUE(st.converged) << sz[0] << "x" << sz[1];
    const auto [d, gmax] = field_diff(mg, cg, grad);
    EXPECT_LT(d, 1e-4 * gmax) << sz[0] << "x" << sz[1];
  }
}

TEST(GvfMultigrid, SemiCoarsensAndItsCycleIsASymmetricPreconditioner) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  struct Case {
    std::array<std::int64_t, 3> n;
    std::array<double, 3> h;
    std::vector<std::array<std::int64_t, 3>> expect; // level sizes
  };
  const Case cases[] = {
      {{64, 64, 32}, {1.0, 1.0, 2.5}, {{64, 64, 32}, {32, 32, 32}, {16, 16, 16}, {8, 8, 8}}},
      {{37, 29, 23}, {1.0, 1.0, 2.5}, {{37, 29, 23}, {19, 15, 23}, {10, 8, 12}, {5, 4, 6}}},
      {{61, 47, 1}, {0.7, 1.3, 1.0}, {{61, 47, 1}, {31, 47, 1}, {16, 24, 1}}},
  };
  for (const Case& k : cases) {
    const std::int64_t n = k.n[0] * k.n[1] * k.n[2];
    std::vector<float> c(static_cast<std::size_t>(n));
    for (auto& x : c)
      x = U(rng) < 0.2 ? static_cast<float>(U(rng)) : 0.0f; // sparse edges
    detail::GvfMultigrid mg(k.n, k.h, c.data(), 0.2, 2);
    ASSERT_EQ(mg.levels(), static_cast<int>(k.expect.size()));
    for (int l = 0; l < mg.levels(); ++l)
      EXPECT_EQ(mg.level_size(l), k.expect[l]) << l;
    // <r2, M r1> = <r1, M r2> for the cycle from zero, M ≈ A⁻¹ (what MG-CG relies on)
    std::vector<double> r1(static_cast<std::size_t>(n)), r2(r1.size()), z1(r1.size(), 0.0),
        z2(r1.size(), 0.0), az(r1.size());
    for (auto& x : r1)
      x = U(rng) - 0.5;
    for (auto& x : r2)
      x = U(rng) - 0.5;
    mg.cycle(r1.data(), z1.data());
    mg.cycle(r2.data(), z2.data());
    double a = 0, b = 0, scale = 0, zr = 0;
    for (std::size_t i = 0; i < r1.size(); ++i)
      a += r2[i] * z1[i], b += r1[i] * z2[i], scale += std::abs(r2[i] * z1[i]), zr += r1[i] * z1[i];
    EXPECT_LT(std::abs(a - b), 1e-10 * scale);
    EXPECT_GT(zr, 0); // positive definite
    // one cycle is a good approximate inverse: ‖r1 − A z1‖ < 0.5 ‖r1‖
    const double rn = std::sqrt(std::inner_product(r1.begin(), r1.end(), r1.begin(), 0.0));
    EXPECT_LT(mg.residual_norm(r1.data(), z1.data()), 0.5 * rn);
  }
  // at or below the direct-solve size a cycle solves exactly
  const std::array<std::int64_t, 3> n{7, 6, 5};
  std::vector<float> c(210);
  for (auto& x : c)
    x = static_cast<float>(U(rng));
  detail::GvfMultigrid mg(n, {0.5, 1.0, 3.0}, c.data(), 0.3, 2);
  EXPECT_EQ(mg.levels(), 1);
  std::vector<double> r(210), z(210, 0.0);
  for (auto& x : r)
    x = U(rng);
  mg.cycle(r.data(), z.data());
  EXPECT_LT(mg.residual_norm(r.data(), z.data()), 1e-12 * std::sqrt(210.0));
}
