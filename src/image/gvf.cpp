// Gradient vector flow: explicit Euler (Xu & Prince) and preconditioned conjugate gradient.
#include "anatomesh/image/gvf.hpp"
#include "image/detail/filter_util.hpp"

#include <algorithm>
#include <cmath>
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
  parallel_for(0, ny * nz, std::max<std::int64_t>(1, 16384 / nx), [&](std::int64_t r0,
                                                                      std::int64_t r1) {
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
        const double lap = (xm + xp - 2 * ci) * G.ix2 + (double(ym[i]) + yp[i] - 2 * ci) * G.iy2 +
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
    throw ParameterError("time_step must be ≥ 0 (0 = automatic), got " +
                         std::to_string(o.time_step));
  if (!std::isfinite(o.tolerance) || o.tolerance <= 0 || o.tolerance >= 1)
    throw ParameterError("tolerance must be in (0, 1), got " + std::to_string(o.tolerance));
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

void cg_component(const Grid& G, const std::vector<float>& b, const float* fgrad, float* result,
                  double mu, double tol, int max_iter, Progress& progress, int comp) {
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
  for (std::size_t i = 0; i < N; ++i) r[i] = rhs[i] - q[i];
  const double bnorm = std::sqrt(dot(rhs, rhs));
  const double stop = tol * (bnorm > 0 ? bnorm : 1.0);
  for (std::size_t i = 0; i < N; ++i) z[i] = r[i] / diag[i];
  p = z;
  double rz = dot(r, z);
  for (int it = 0; it < max_iter; ++it) {
    if (std::sqrt(dot(r, r)) <= stop) break;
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
}

} // namespace

double gvf_stable_time_step(const ImageGeometry& g, double mu) {
  const Grid G(g);
  const double s = G.ix2 + G.iy2 + G.iz2;
  return s > 0 ? 1.0 / (2.0 * mu * s) : 1.0 / (2.0 * mu);
}

VectorImage gradient_vector_flow_from_gradient(const VectorImage& grad, const GvfOptions& opt,
                                               Progress& progress) {
  const ImageGeometry& g = grad.geometry();
  detail::check_filter_input(g, grad.c[0].count(), "gradient vector flow");
  check_gvf_options(opt);
  const Grid G(g);
  const std::int64_t n = G.count();
  const int comps = detail::spatial_axes(g);
  std::vector<float> b(static_cast<std::size_t>(n));
  float bmax = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    double s = 0;
    for (int c = 0; c < comps; ++c) {
      const double v = grad.c[static_cast<std::size_t>(c)][i];
      s += v * v;
    }
    if (!std::isfinite(s))
      throw InputError("gradient vector flow: the edge map has non-finite values");
    b[static_cast<std::size_t>(i)] = static_cast<float>(s);
    bmax = std::max(bmax, b[static_cast<std::size_t>(i)]);
  }
  const double bound = gvf_stable_time_step(g, opt.mu);
  double dt = opt.time_step;
  if (dt > bound * (1 + 1e-9))
    throw ParameterError("time_step " + std::to_string(dt) +
                         " exceeds the stable bound 1/(2 mu sum 1/h^2) = " +
                         std::to_string(bound) + " for this spacing and mu");
  if (dt == 0) {
    // 0.95 × the bound of the full iteration, 2 / (b_max + 4 μ Σ 1/h²) (= the Courant bound when
    // b_max is small), capped by the Courant bound.
    const double full = 2.0 / (bmax + 2.0 / bound);
    dt = 0.95 * std::min(bound, full);
  }
  VectorImage out;
  for (int c = 0; c < 3; ++c) out.c[static_cast<std::size_t>(c)] = Image<float>(g, 0.0f);
  for (int c = 0; c < comps; ++c) {
    const float* f = grad.c[static_cast<std::size_t>(c)].data();
    float* res = out.c[static_cast<std::size_t>(c)].data();
    if (opt.solver == GvfSolver::explicit_euler)
      explicit_component(G, b, f, res, opt.mu, dt, opt.iterations, progress, c);
    else
      cg_component(G, b, f, res, opt.mu, opt.tolerance, opt.iterations, progress, c);
  }
  progress.report(1.0, "gradient vector flow");
  return out;
}

VectorImage gradient_vector_flow(ImageView<const float> edge_map, const GvfOptions& opt,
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
  for (std::int64_t i = 0; i < edge_map.count(); ++i) f[i] = static_cast<float>(edge_map[i] * s);
  VectorImage grad =
      gradient(f.cview(), {.sigma_mm = 0.0, .frame = GradientFrame::axes});
  VectorImage v = gradient_vector_flow_from_gradient(grad, opt, progress);
  if (opt.frame == GradientFrame::world && !g.direction.isIdentity(0.0)) {
    const Mat3d d = g.direction;
    for (std::int64_t i = 0; i < v.c[0].count(); ++i) {
      const Vec3d w = d * Vec3d(v.c[0][i], v.c[1][i], v.c[2][i]);
      for (int c = 0; c < 3; ++c) v.c[static_cast<std::size_t>(c)][i] = static_cast<float>(w[c]);
    }
  }
  return v;
}

} // namespace anatomesh
