// Gradient vector flow: explicit Euler (Xu & Prince), Jacobi-preconditioned CG, geometric
// multigrid and multigrid-preconditioned CG.
#include "anatomesh/image/gvf.hpp"

#include "image/detail/filter_util.hpp"
#include "image/detail/multigrid.hpp"

#include <algorithm>
#include <cmath>
#include <memory>
#include <utility>
#include <vector>

namespace anatomesh {
namespace {

struct Grid {
  std::int64_t nx, ny, nz;
  double ix2, iy2, iz2; // 1/h² per axis (0 for an axis of one sample)
  explicit Grid(const ImageGeometry& g)
      : nx(g.size[0]), ny(g.size[1]), nz(g.size[2]),
        ix2(nx > 1 ? 1.0 / (g.spacing[0] * g.spacing[0]) : 0.0),
        iy2(ny > 1 ? 1.0 / (g.spacing[1] * g.spacing[1]) : 0.0),
        iz2(nz > 1 ? 1.0 / (g.spacing[2] * g.spacing[2]) : 0.0) {}
  std::int64_t count() const { return nx * ny * nz; }
};

// out = alpha_u * u + beta * lap(u) + extra(o), row by row; lap with Neumann (replicate) borders.
// `op(o, u_o, lap_o)` returns the new value at offset o.
template <class T, class U, class Op> void sweep(const Grid& G, const T* u, U* out, Op&& op) {
  const std::int64_t nx = G.nx, ny = G.ny, nz = G.nz;
  parallel_for(0, ny * nz, std::max<std::int64_t>(1, 16384 / nx),
               [&](std::int64_t r0, std::int64_t r1) {
                 for (std::int64_t r = r0; r < r1; ++r) {
                   const std::int64_t j = r % ny, k = r / ny;
                   const std::int64_t o = r * nx;
                   const T* c = u + o;
                   const T* ym = u + (j > 0 ? o - nx : o);
                   const T* yp = u + (j + 1 < ny ? o + nx : o);
                   const T* zm = u + (k > 0 ? o - nx * ny : o);
                   const T* zp = u + (k + 1 < nz ? o + nx * ny : o);
                   for (std::int64_t i = 0; i < nx; ++i) {
                     const double xm = i > 0 ? c[i - 1] : c[i];
                     const double xp = i + 1 < nx ? c[i + 1] : c[i];
                     const double ci = c[i];
                     const double lap = (xm + xp - 2 * ci) * G.ix2 +
                                        (double(ym[i]) + yp[i] - 2 * ci) * G.iy2 +
                                        (double(zm[i]) + zp[i] - 2 * ci) * G.iz2;
                     out[o + i] = static_cast<U>(op(o + i, ci, lap));
                   }
                 }
               });
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  return parallel_reduce(
      0, static_cast<std::int64_t>(a.size()), 1 << 15, 0.0,
      [&](std::int64_t s, std::int64_t e) {
        double acc = 0;
        for (std::int64_t i = s; i < e; ++i)
          acc += a[static_cast<std::size_t>(i)] * b[static_cast<std::size_t>(i)];
        return acc;
      },
      [](double x, double y) { return x + y; });
}

void check_gvf_options(const GvfOptions& o) {
  detail::check_finite_positive(o.mu, "mu");
  if (o.iterations < 1 || o.iterations > 1000000)
    throw ParameterError("iterations must be in [1, 1000000], got " + std::to_string(o.iterations));
  if (!std::isfinite(o.time_step) || o.time_step < 0)
    throw ParameterError("time_step must be ≥ 0 (0 = automatic), got " + error_number(o.time_step));
  if (!std::isfinite(o.tolerance) || o.tolerance <= 0 || o.tolerance >= 1)
    throw ParameterError("tolerance must be in (0, 1), got " + error_number(o.tolerance));
  if (o.cycles < 1 || o.cycles > 10000)
    throw ParameterError("cycles must be in [1, 10000], got " + std::to_string(o.cycles));
  if (o.solver != GvfSolver::explicit_euler && o.solver != GvfSolver::conjugate_gradient &&
      o.solver != GvfSolver::multigrid && o.solver != GvfSolver::multigrid_cg)
    throw ParameterError("solver: unknown GvfSolver value " +
                         std::to_string(static_cast<int>(o.solver)));
}

// ‖b g − (b v − μ ∇²v)‖₂ and ‖b g‖₂ for one component.
std::pair<double, double> residual_norms(const Grid& G, const std::vector<float>& b, const float* g,
                                         const float* v, double mu) {
  const std::int64_t n = G.count();
  std::vector<double> r(static_cast<std::size_t>(n)), rhs(static_cast<std::size_t>(n));
  sweep(G, v, r.data(), [&](std::int64_t o, double vi, double lap) {
    const double bo = b[static_cast<std::size_t>(o)];
    rhs[static_cast<std::size_t>(o)] = bo * g[o];
    return bo * g[o] - (bo * vi - mu * lap);
  });
  return {std::sqrt(dot(r, r)), std::sqrt(dot(rhs, rhs))};
}

double relative(std::pair<double, double> rn) {
  return rn.second > 0 ? rn.first / rn.second : rn.first;
}

void explicit_component(const Grid& G, const std::vector<float>& b, const float* fgrad,
                        float* result, double mu, double dt, int iterations, Progress& progress,
                        int comp) {
  const std::int64_t n = G.count();
  std::vector<float> cbuf(static_cast<std::size_t>(n)), u(fgrad, fgrad + n), un(u.size());
  for (std::int64_t i = 0; i < n; ++i)
    cbuf[static_cast<std::size_t>(i)] = b[static_cast<std::size_t>(i)] * fgrad[i];
  const float* bb = b.data();
  const float* cc = cbuf.data();
  for (int it = 0; it < iterations; ++it) {
    sweep(G, u.data(), un.data(), [&](std::int64_t o, double ui, double lap) {
      return ui + dt * (mu * lap - bb[o] * ui + cc[o]);
    });
    u.swap(un);
    if ((it & 15) == 0)
      progress.report((comp + static_cast<double>(it) / iterations) / 3.0, "gradient vector flow");
  }
  std::copy(u.begin(), u.end(), result);
}

int cg_component(const Grid& G, const std::vector<float>& b, const float* fgrad, float* result,
                 double mu, double tol, int max_iter, Progress& progress, int comp, double* rel) {
  const std::int64_t n = G.count();
  const auto N = static_cast<std::size_t>(n);
  std::vector<double> x(fgrad, fgrad + n), r(N), z(N), p(N), q(N), diag(N), rhs(N);
  for (std::int64_t o = 0; o < n; ++o) {
    const std::int64_t i = o % G.nx, j = (o / G.nx) % G.ny, k = o / (G.nx * G.ny);
    const auto cnt = [](std::int64_t a, std::int64_t m) {
      return static_cast<double>((a > 0 ? 1 : 0) + (a + 1 < m ? 1 : 0));
    };
    const auto s = static_cast<std::size_t>(o);
    diag[s] = b[s] + mu * (cnt(i, G.nx) * G.ix2 + cnt(j, G.ny) * G.iy2 + cnt(k, G.nz) * G.iz2);
    if (diag[s] <= 0) diag[s] = 1.0;
    rhs[s] = static_cast<double>(b[s]) * fgrad[o];
  }
  auto apply = [&](const std::vector<double>& v, std::vector<double>& out) {
    sweep(G, v.data(), out.data(), [&](std::int64_t o, double vi, double lap) {
      return static_cast<double>(b[static_cast<std::size_t>(o)]) * vi - mu * lap;
    });
  };
  apply(x, q);
  for (std::size_t i = 0; i < N; ++i)
    r[i] = rhs[i] - q[i];
  const double bnorm = std::sqrt(dot(rhs, rhs));
  const double stop = tol * (bnorm > 0 ? bnorm : 1.0);
  for (std::size_t i = 0; i < N; ++i)
    z[i] = r[i] / diag[i];
  p = z;
  double rz = dot(r, z);
  int it = 0;
  double res = std::sqrt(dot(r, r));
  for (; it < max_iter; ++it) {
    if (res <= stop) break;
    apply(p, q);
    const double pq = dot(p, q);
    if (!(pq > 0)) break;
    const double alpha = rz / pq;
    parallel_for(0, n, 1 << 15, [&](std::int64_t s, std::int64_t e) {
      for (std::int64_t i = s; i < e; ++i) {
        const auto u = static_cast<std::size_t>(i);
        x[u] += alpha * p[u];
        r[u] -= alpha * q[u];
        z[u] = r[u] / diag[u];
      }
    });
    res = std::sqrt(dot(r, r));
    const double rz_new = dot(r, z);
    const double beta = rz_new / rz;
    rz = rz_new;
    parallel_for(0, n, 1 << 15, [&](std::int64_t s, std::int64_t e) {
      for (std::int64_t i = s; i < e; ++i) {
        const auto u = static_cast<std::size_t>(i);
        p[u] = z[u] + beta * p[u];
      }
    });
    if ((it & 15) == 0)
      progress.report((comp + static_cast<double>(it) / max_iter) / 3.0, "gradient vector flow");
  }
  for (std::int64_t o = 0; o < n; ++o)
    result[o] = static_cast<float>(x[static_cast<std::size_t>(o)]);
  *rel = bnorm > 0 ? res / bnorm : res;
  return it;
}

constexpr int kSmoothingSteps = 2;

// Multigrid V-cycles from v⁰ = ∇f until the relative residual ≤ tol; returns the cycles done.
int mg_component(detail::GvfMultigrid& mg, const Grid& G, const std::vector<float>& b,
                 const float* fgrad, float* result, double tol, int max_cycles, Progress& progress,
                 int comp, double* rel) {
  const std::int64_t n = G.count();
  const auto N = static_cast<std::size_t>(n);
  std::vector<double> x(fgrad, fgrad + n), rhs(N);
  for (std::size_t s = 0; s < N; ++s)
    rhs[s] = static_cast<double>(b[s]) * fgrad[s];
  const double bnorm = std::sqrt(dot(rhs, rhs));
  const double stop = tol * (bnorm > 0 ? bnorm : 1.0);
  double res = mg.residual_norm(rhs.data(), x.data());
  int cyc = 0;
  while (res > stop && cyc < max_cycles) {
    mg.cycle(rhs.data(), x.data());
    ++cyc;
    res = mg.residual_norm(rhs.data(), x.data());
    progress.report(
        (comp + std::min(1.0, std::log(bnorm / std::max(res, 1e-300)) / std::log(1.0 / tol))) / 3.0,
        "gradient vector flow");
  }
  for (std::size_t s = 0; s < N; ++s)
    result[s] = static_cast<float>(x[s]);
  *rel = bnorm > 0 ? res / bnorm : res;
  return cyc;
}

// CG preconditioned by one symmetric V-cycle from zero; returns the iterations done.
int mgcg_component(detail::GvfMultigrid& mg, const Grid& G, const std::vector<float>& b,
                   const float* fgrad, float* result, double tol, int max_iter, Progress& progress,
                   int comp, double* rel) {
  const std::int64_t n = G.count();
  const auto N = static_cast<std::size_t>(n);
  std::vector<double> x(fgrad, fgrad + n), r(N), z(N), p(N), q(N);
  for (std::size_t s = 0; s < N; ++s)
    z[s] = static_cast<double>(b[s]) * fgrad[s]; // rhs
  const double bnorm = std::sqrt(dot(z, z));
  const double stop = tol * (bnorm > 0 ? bnorm : 1.0);
  mg.apply(x.data(), q.data());
  for (std::size_t s = 0; s < N; ++s)
    r[s] = z[s] - q[s];
  auto precondition = [&] {
    std::fill(z.begin(), z.end(), 0.0);
    mg.cycle(r.data(), z.data());
  };
  int it = 0;
  double res = std::sqrt(dot(r, r));
  if (res > stop) {
    precondition();
    p = z;
    double rz = dot(r, z);
    for (; it < max_iter;) {
      mg.apply(p.data(), q.data());
      const double pq = dot(p, q);
      if (!(pq > 0)) break;
      const double alpha = rz / pq;
      parallel_for(0, n, 1 << 15, [&](std::int64_t s0, std::int64_t e) {
        for (std::int64_t i = s0; i < e; ++i) {
          const auto u = static_cast<std::size_t>(i);
          x[u] += alpha * p[u];
          r[u] -= alpha * q[u];
        }
      });
      ++it;
      res = std::sqrt(dot(r, r));
      progress.report(
          (comp + std::min(1.0, std::log(bnorm / std::max(res, 1e-300)) / std::log(1.0 / tol))) /
              3.0,
          "gradient vector flow");
      if (res <= stop) break;
      precondition();
      const double rz_new = dot(r, z);
      const double beta = rz_new / rz;
      rz = rz_new;
      parallel_for(0, n, 1 << 15, [&](std::int64_t s0, std::int64_t e) {
        for (std::int64_t i = s0; i < e; ++i) {
          const auto u = static_cast<std::size_t>(i);
          p[u] = z[u] + beta * p[u];
        }
      });
    }
  }
  for (std::size_t s = 0; s < N; ++s)
    result[s] = static_cast<float>(x[s]);
  *rel = bnorm > 0 ? res / bnorm : res;
  return it;
}

// b = Σ_c grad_c² (float), checking finiteness.
std::vector<float> edge_strength(const VectorImage& grad, int comps, float* bmax) {
  const std::int64_t n = grad.c[0].count();
  std::vector<float> b(static_cast<std::size_t>(n));
  float mx = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    double s = 0;
    for (int c = 0; c < comps; ++c) {
      const double v = grad.c[static_cast<std::size_t>(c)][i];
      s += v * v;
    }
    if (!std::isfinite(s))
      throw InputError("gradient vector flow: the edge map has non-finite values");
    b[static_cast<std::size_t>(i)] = static_cast<float>(s);
    mx = std::max(mx, b[static_cast<std::size_t>(i)]);
  }
  *bmax = mx;
  return b;
}

} // namespace

double gvf_stable_time_step(const ImageGeometry& g, double mu) {
  const Grid G(g);
  const double s = G.ix2 + G.iy2 + G.iz2;
  return s > 0 ? 1.0 / (2.0 * mu * s) : 1.0 / (2.0 * mu);
}

namespace {

// The solve; the final residuals (one more pass) are computed only when `stats` is given.
VectorImage solve_gvf(const VectorImage& grad, const GvfOptions& opt, GvfStats* stats_out,
                      Progress& progress) {
  const ImageGeometry& g = grad.geometry();
  detail::check_filter_input(g, grad.c[0].count(), "gradient vector flow");
  check_gvf_options(opt);
  const Grid G(g);
  const int comps = detail::spatial_axes(g);
  float bmax = 0;
  const std::vector<float> b = edge_strength(grad, comps, &bmax);
  const double bound = gvf_stable_time_step(g, opt.mu);
  double dt = opt.time_step;
  if (dt > bound * (1 + 1e-9))
    throw ParameterError("time_step " + error_number(dt) +
                         " exceeds the stable bound 1/(2 mu sum 1/h^2) = " + error_number(bound) +
                         " for this spacing and mu");
  if (dt == 0) {
    // 0.95 × the bound of the full iteration, 2 / (b_max + 4 μ Σ 1/h²) (= the Courant bound when
    // b_max is small), capped by the Courant bound.
    const double full = 2.0 / (bmax + 2.0 / bound);
    dt = 0.95 * std::min(bound, full);
  }
  GvfStats stats;
  VectorImage out;
  for (int c = 0; c < 3; ++c)
    out.c[static_cast<std::size_t>(c)] = Image<float>(g, 0.0f);
  std::unique_ptr<detail::GvfMultigrid> mg;
  if (opt.solver == GvfSolver::multigrid || opt.solver == GvfSolver::multigrid_cg) {
    mg = std::make_unique<detail::GvfMultigrid>(
        std::array<std::int64_t, 3>{g.size[0], g.size[1], g.size[2]},
        std::array<double, 3>{g.spacing[0], g.spacing[1], g.spacing[2]}, b.data(), opt.mu,
        kSmoothingSteps);
    stats.levels = mg->levels();
  }
  bool converged = true;
  for (int c = 0; c < comps; ++c) {
    const auto C = static_cast<std::size_t>(c);
    const float* f = grad.c[C].data();
    float* res = out.c[C].data();
    switch (opt.solver) {
    case GvfSolver::explicit_euler:
      explicit_component(G, b, f, res, opt.mu, dt, opt.iterations, progress, c);
      stats.iterations[C] = opt.iterations;
      if (stats_out) stats.relative_residual[C] = relative(residual_norms(G, b, f, res, opt.mu));
      break;
    case GvfSolver::conjugate_gradient:
      stats.iterations[C] = cg_component(G, b, f, res, opt.mu, opt.tolerance, opt.iterations,
                                         progress, c, &stats.relative_residual[C]);
      break;
    case GvfSolver::multigrid:
      stats.iterations[C] = mg_component(*mg, G, b, f, res, opt.tolerance, opt.cycles, progress, c,
                                         &stats.relative_residual[C]);
      break;
    case GvfSolver::multigrid_cg:
      stats.iterations[C] = mgcg_component(*mg, G, b, f, res, opt.tolerance, opt.cycles, progress,
                                           c, &stats.relative_residual[C]);
      break;
    }
    converged = converged && stats.relative_residual[C] <= opt.tolerance;
  }
  stats.converged = opt.solver != GvfSolver::explicit_euler && converged;
  if (stats_out) *stats_out = stats;
  progress.report(1.0, "gradient vector flow");
  return out;
}

} // namespace

VectorImage gradient_vector_flow_from_gradient(const VectorImage& grad, const GvfOptions& opt,
                                               Progress& progress) {
  return solve_gvf(grad, opt, nullptr, progress);
}

VectorImage gradient_vector_flow_from_gradient(const VectorImage& grad, const GvfOptions& opt,
                                               GvfStats& stats, Progress& progress) {
  return solve_gvf(grad, opt, &stats, progress);
}

double gvf_relative_residual(const VectorImage& grad, const VectorImage& v, double mu) {
  const ImageGeometry& g = grad.geometry();
  detail::check_filter_input(g, grad.c[0].count(), "gvf_relative_residual");
  detail::check_finite_positive(mu, "mu");
  for (int c = 0; c < 3; ++c)
    if (v.c[static_cast<std::size_t>(c)].geometry().size != g.size ||
        grad.c[static_cast<std::size_t>(c)].geometry().size != g.size)
      throw InputError("gvf_relative_residual: the field and the gradient differ in size");
  const Grid G(g);
  const int comps = detail::spatial_axes(g);
  float bmax = 0;
  const std::vector<float> b = edge_strength(grad, comps, &bmax);
  double worst = 0;
  for (int c = 0; c < comps; ++c) {
    const auto C = static_cast<std::size_t>(c);
    worst = std::max(worst, relative(residual_norms(G, b, grad.c[C].data(), v.c[C].data(), mu)));
  }
  return worst;
}

namespace {

VectorImage gvf_of_edge_map(ImageView<const float> edge_map, const GvfOptions& opt, GvfStats* stats,
                            Progress& progress) {
  const ImageGeometry& g = edge_map.geometry;
  detail::check_filter_input(g, edge_map.count(), "gradient vector flow");
  check_gvf_options(opt);
  Image<float> f(g);
  double mx = 0;
  for (std::int64_t i = 0; i < edge_map.count(); ++i) {
    if (!std::isfinite(edge_map[i]))
      throw InputError("gradient vector flow: the edge map has non-finite values");
    mx = std::max(mx, std::abs(double(edge_map[i])));
  }
  const double s = (opt.normalize_edge_map && mx > 0) ? 1.0 / mx : 1.0;
  for (std::int64_t i = 0; i < edge_map.count(); ++i)
    f[i] = static_cast<float>(edge_map[i] * s);
  VectorImage grad = gradient(f.cview(), {.sigma_mm = 0.0, .frame = GradientFrame::axes});
  VectorImage v = solve_gvf(grad, opt, stats, progress);
  if (opt.frame == GradientFrame::world && !g.direction.isIdentity(0.0)) {
    const Mat3d d = g.direction;
    for (std::int64_t i = 0; i < v.c[0].count(); ++i) {
      const Vec3d w = d * Vec3d(v.c[0][i], v.c[1][i], v.c[2][i]);
      for (int c = 0; c < 3; ++c)
        v.c[static_cast<std::size_t>(c)][i] = static_cast<float>(w[c]);
    }
  }
  return v;
}

} // namespace

VectorImage gradient_vector_flow(ImageView<const float> edge_map, const GvfOptions& opt,
                                 Progress& progress) {
  return gvf_of_edge_map(edge_map, opt, nullptr, progress);
}

VectorImage gradient_vector_flow(ImageView<const float> edge_map, const GvfOptions& opt,
                                 GvfStats& stats, Progress& progress) {
  return gvf_of_edge_map(edge_map, opt, &stats, progress);
}

} // namespace anatomesh
