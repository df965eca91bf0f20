// Geometric multigrid for the GVF steady state (see multigrid.hpp for the method).
#include "image/detail/multigrid.hpp"

#include "anatomesh/core/parallel.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

namespace anatomesh::detail {
namespace {

constexpr std::int64_t kCoarsest = 512; // cells solved directly

// One axis of a level: cell widths (mm) and 1 / (distance between the centres of cells i, i+1)
// (0 for the last cell: no face).
struct Axis {
  std::int64_t n = 1;
  double h = 1;                                 // nominal spacing (mm), for the coarsening rule
  std::vector<double> w, inv_d, inv_dm, centre; // inv_dm[i] = inv_d[i-1] (0 for i = 0)
  void finish() {
    inv_dm.assign(static_cast<std::size_t>(n), 0.0);
    for (std::int64_t i = 1; i < n; ++i)
      inv_dm[static_cast<std::size_t>(i)] = inv_d[static_cast<std::size_t>(i - 1)];
  }
};

// Prolongation along one axis: fine cell i takes w0·E(j0) + w1·E(j1); restriction is its
// transpose, stored per coarse cell J as the list (start[J] … start[J+1]) of (fine, weight).
struct Transfer {
  std::vector<std::int64_t> j0, j1;
  std::vector<double> w0, w1;
  std::vector<std::int64_t> start, fine;
  std::vector<double> wt;
};

} // namespace

struct GvfMultigrid::Level {
  std::array<Axis, 3> ax;
  std::int64_t nx = 1, ny = 1, nz = 1;
  bool uniform_x = false;              // equal widths and centre distances along x
  double mu_s = 0;                     // μ / (fine cell volume)
  std::vector<double> c, rhs, u, r;    // c, rhs, u unused at level 0 (external); r everywhere
  std::array<Transfer, 3> down;        // to the next coarser level
  Eigen::LDLT<Eigen::MatrixXd> direct; // coarsest level only
  std::int64_t count() const { return nx * ny * nz; }
};

namespace {

using Level = GvfMultigrid::Level;

std::int64_t row_grain(std::int64_t nx) {
  return std::max<std::int64_t>(1, 16384 / nx);
}

// Per-row constants of the stencil of row (j, k): face coefficients are
//   x: ax · inv_d[i],  y: wx[i] · cy*,  z: wx[i] · cz*.
struct Row {
  double ax, cym, cyp, czm, czp;
  std::int64_t o, oym, oyp, ozm, ozp; // offsets of the row and its neighbour rows
};

Row row_of(const Level& L, std::int64_t r) {
  const std::int64_t j = r % L.ny, k = r / L.ny;
  const auto& Y = L.ax[1];
  const auto& Z = L.ax[2];
  const auto J = static_cast<std::size_t>(j), K = static_cast<std::size_t>(k);
  Row w{};
  w.ax = L.mu_s * Y.w[J] * Z.w[K];
  w.cym = L.mu_s * Z.w[K] * Y.inv_dm[J];
  w.cyp = L.mu_s * Z.w[K] * Y.inv_d[J];
  w.czm = L.mu_s * Y.w[J] * Z.inv_dm[K];
  w.czp = L.mu_s * Y.w[J] * Z.inv_d[K];
  w.o = r * L.nx;
  w.oym = j > 0 ? w.o - L.nx : w.o;
  w.oyp = j + 1 < L.ny ? w.o + L.nx : w.o;
  w.ozm = k > 0 ? w.o - L.nx * L.ny : w.o;
  w.ozp = k + 1 < L.nz ? w.o + L.nx * L.ny : w.o;
  return w;
}

// Calls f(i, diag, off) for the cells i of row `w` with i ≡ first (mod step), where
// (A u)_i = diag · u_i − off. Where the x axis is uniform (equal widths and centre distances:
// always on the finest level) the inner cells use constant coefficients.
template <class CT, class F>
inline void row_stencil(const Level& L, const Row& w, const CT* c, const double* u,
                        std::int64_t first, std::int64_t step, F&& f) {
  const auto& X = L.ax[0];
  const double* wx = X.w.data();
  const double* idx = X.inv_d.data();
  const double* idm = X.inv_dm.data();
  const double* uc = u + w.o;
  const double* ym = u + w.oym;
  const double* yp = u + w.oyp;
  const double* zm = u + w.ozm;
  const double* zp = u + w.ozp;
  const CT* cc = c + w.o;
  const std::int64_t nx = L.nx;
  auto generic = [&](std::int64_t i) {
    const double W = w.ax * idm[i], E = w.ax * idx[i];
    const double S = wx[i] * w.cym, N = wx[i] * w.cyp, D = wx[i] * w.czm, U = wx[i] * w.czp;
    const double um = uc[i > 0 ? i - 1 : i], up = uc[i + 1 < nx ? i + 1 : i];
    const double off = W * um + E * up + S * ym[i] + N * yp[i] + D * zm[i] + U * zp[i];
    const double diag = static_cast<double>(cc[i]) + W + E + S + N + D + U;
    f(i, diag, off);
  };
  if (!L.uniform_x || nx < 3) {
    for (std::int64_t i = first; i < nx; i += step)
      generic(i);
    return;
  }
  std::int64_t i = first;
  if (i == 0) generic(0), i += step;
  const double Wc = w.ax * idx[0], S = wx[0] * w.cym, N = wx[0] * w.cyp, D = wx[0] * w.czm,
               U = wx[0] * w.czp;
  const double sum = 2 * Wc + S + N + D + U;
  for (; i < nx - 1; i += step) {
    const double off = Wc * (uc[i - 1] + uc[i + 1]) + S * ym[i] + N * yp[i] + D * zm[i] + U * zp[i];
    f(i, static_cast<double>(cc[i]) + sum, off);
  }
  if (i == nx - 1) generic(i);
}

template <class CT>
void smooth_colour(const Level& L, const CT* c, const double* rhs, double* u, int colour) {
  const std::int64_t rows = L.ny * L.nz;
  parallel_for(0, rows, row_grain(L.nx), [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const Row w = row_of(L, r);
      const std::int64_t j = r % L.ny, k = r / L.ny;
      const std::int64_t first = (j + k + colour) & 1;
      double* uc = u + w.o;
      const double* bc = rhs + w.o;
      row_stencil(L, w, c, u, first, 2, [&](std::int64_t i, double diag, double off) {
        if (diag > 0) uc[i] = (bc[i] + off) / diag;
      });
    }
  });
}

template <class CT>
void residual_of(const Level& L, const CT* c, const double* rhs, const double* u, double* r) {
  parallel_for(0, L.ny * L.nz, row_grain(L.nx), [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t q = r0; q < r1; ++q) {
      const Row w = row_of(L, q);
      const double* uc = u + w.o;
      const double* bc = rhs + w.o;
      double* rc = r + w.o;
      row_stencil(L, w, c, u, 0, 1, [&](std::int64_t i, double diag, double off) {
        rc[i] = bc[i] - (diag * uc[i] - off);
      });
    }
  });
}

double norm2(const double* v, std::int64_t n) {
  return std::sqrt(parallel_reduce(
      0, n, 1 << 15, 0.0,
      [&](std::int64_t s, std::int64_t e) {
        double acc = 0;
        for (std::int64_t i = s; i < e; ++i)
          acc += v[i] * v[i];
        return acc;
      },
      [](double a, double b) { return a + b; }));
}

// out (coarse) = Pᵀ in (fine), tensor product of the per-axis restrictions.
template <class T> void restrict_to(const Level& F, const Level& C, const T* in, double* out) {
  const auto& tx = F.down[0];
  const auto& ty = F.down[1];
  const auto& tz = F.down[2];
  parallel_for(0, C.ny * C.nz, row_grain(C.nx), [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t q = r0; q < r1; ++q) {
      const auto K = static_cast<std::size_t>(q % C.ny), L = static_cast<std::size_t>(q / C.ny);
      double* o = out + q * C.nx;
      for (std::int64_t J = 0; J < C.nx; ++J)
        o[J] = 0;
      for (std::int64_t a = tz.start[L]; a < tz.start[L + 1]; ++a)
        for (std::int64_t b = ty.start[K]; b < ty.start[K + 1]; ++b) {
          const auto A = static_cast<std::size_t>(a), B = static_cast<std::size_t>(b);
          const double wyz = tz.wt[A] * ty.wt[B];
          const T* row = in + (tz.fine[A] * F.ny + ty.fine[B]) * F.nx;
          for (std::int64_t J = 0; J < C.nx; ++J) {
            double s = 0;
            for (std::int64_t e = tx.start[static_cast<std::size_t>(J)];
                 e < tx.start[static_cast<std::size_t>(J) + 1]; ++e)
              s += tx.wt[static_cast<std::size_t>(e)] *
                   static_cast<double>(row[tx.fine[static_cast<std::size_t>(e)]]);
            o[J] += wyz * s;
          }
        }
    }
  });
}

// u (fine) += P e (coarse), trilinear.
void prolong_add(const Level& F, const Level& C, const double* e, double* u) {
  const auto& tx = F.down[0];
  const auto& ty = F.down[1];
  const auto& tz = F.down[2];
  parallel_for(0, F.ny * F.nz, row_grain(F.nx), [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t q = r0; q < r1; ++q) {
      const auto j = static_cast<std::size_t>(q % F.ny), k = static_cast<std::size_t>(q / F.ny);
      const double* c00 = e + (tz.j0[k] * C.ny + ty.j0[j]) * C.nx;
      const double* c10 = e + (tz.j0[k] * C.ny + ty.j1[j]) * C.nx;
      const double* c01 = e + (tz.j1[k] * C.ny + ty.j0[j]) * C.nx;
      const double* c11 = e + (tz.j1[k] * C.ny + ty.j1[j]) * C.nx;
      const double w00 = tz.w0[k] * ty.w0[j], w10 = tz.w0[k] * ty.w1[j];
      const double w01 = tz.w1[k] * ty.w0[j], w11 = tz.w1[k] * ty.w1[j];
      double* uf = u + q * F.nx;
      for (std::int64_t i = 0; i < F.nx; ++i) {
        const auto I = static_cast<std::size_t>(i);
        const std::int64_t a = tx.j0[I], b = tx.j1[I];
        const double xa = tx.w0[I], xb = tx.w1[I];
        uf[i] += w00 * (xa * c00[a] + xb * c00[b]) + w10 * (xa * c10[a] + xb * c10[b]) +
                 w01 * (xa * c01[a] + xb * c01[b]) + w11 * (xa * c11[a] + xb * c11[b]);
      }
    }
  });
}

Axis fine_axis(std::int64_t n, double h) {
  Axis a;
  a.n = n;
  a.h = h;
  a.w.assign(static_cast<std::size_t>(n), h);
  a.inv_d.assign(static_cast<std::size_t>(n), 1.0 / h);
  a.inv_d.back() = 0.0;
  a.centre.resize(static_cast<std::size_t>(n));
  for (std::int64_t i = 0; i < n; ++i)
    a.centre[static_cast<std::size_t>(i)] = (i + 0.5) * h;
  a.finish();
  return a;
}

// Coarsens axis `f` (pairs of cells) into `c` and fills the transfer `t`; or copies it (identity
// transfer) when `halve` is false.
void coarsen_axis(const Axis& f, bool halve, Axis& c, Transfer& t) {
  const auto n = static_cast<std::size_t>(f.n);
  t.j0.resize(n), t.j1.resize(n), t.w0.resize(n), t.w1.resize(n);
  if (!halve) {
    c = f;
    for (std::size_t i = 0; i < n; ++i)
      t.j0[i] = t.j1[i] = static_cast<std::int64_t>(i), t.w0[i] = 1.0, t.w1[i] = 0.0;
  } else {
    c.n = (f.n + 1) / 2;
    c.h = 2 * f.h;
    const auto m = static_cast<std::size_t>(c.n);
    c.w.assign(m, 0.0);
    c.centre.assign(m, 0.0);
    c.inv_d.assign(m, 0.0);
    for (std::size_t J = 0; J < m; ++J) {
      const std::size_t a = 2 * J, b = std::min(2 * J + 1, n - 1);
      const double lo = f.centre[a] - 0.5 * f.w[a], hi = f.centre[b] + 0.5 * f.w[b];
      c.w[J] = hi - lo;
      c.centre[J] = 0.5 * (lo + hi);
    }
    for (std::size_t J = 0; J + 1 < m; ++J)
      c.inv_d[J] = 1.0 / (c.centre[J + 1] - c.centre[J]);
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t J = i / 2;
      const double x = f.centre[i];
      std::size_t nb = J;
      if (x < c.centre[J] && J > 0) nb = J - 1;
      if (x > c.centre[J] && J + 1 < m) nb = J + 1;
      t.j0[i] = static_cast<std::int64_t>(J);
      t.j1[i] = static_cast<std::int64_t>(nb);
      if (nb == J) {
        t.w0[i] = 1.0, t.w1[i] = 0.0;
      } else {
        const double s = std::abs(x - c.centre[J]) / std::abs(c.centre[nb] - c.centre[J]);
        t.w0[i] = 1.0 - s, t.w1[i] = s;
      }
    }
  }
  c.finish();
  // transpose: per coarse cell, its (fine, weight) list in fine order
  const auto m = static_cast<std::size_t>(c.n);
  std::vector<std::vector<std::pair<std::int64_t, double>>> lists(m);
  for (std::size_t i = 0; i < n; ++i) {
    const auto fi = static_cast<std::int64_t>(i);
    if (t.w0[i] > 0) lists[static_cast<std::size_t>(t.j0[i])].push_back({fi, t.w0[i]});
    if (t.w1[i] > 0) lists[static_cast<std::size_t>(t.j1[i])].push_back({fi, t.w1[i]});
  }
  t.start.assign(m + 1, 0);
  t.fine.clear();
  t.wt.clear();
  for (std::size_t J = 0; J < m; ++J) {
    for (const auto& [fi, wt] : lists[J])
      t.fine.push_back(fi), t.wt.push_back(wt);
    t.start[J + 1] = static_cast<std::int64_t>(t.fine.size());
  }
}

template <class CT> void factor_direct(Level& L, const CT* c) {
  const std::int64_t n = L.count();
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  for (std::int64_t q = 0; q < L.ny * L.nz; ++q) {
    const Row w = row_of(L, q);
    const std::int64_t j = q % L.ny, k = q / L.ny;
    for (std::int64_t i = 0; i < L.nx; ++i) {
      const auto I = static_cast<std::size_t>(i);
      const std::int64_t p = w.o + i;
      const double W = w.ax * L.ax[0].inv_dm[I], E = w.ax * L.ax[0].inv_d[I];
      const double wx = L.ax[0].w[I];
      const double S = wx * w.cym, N = wx * w.cyp, D = wx * w.czm, U = wx * w.czp;
      A(p, p) = static_cast<double>(c[p]) + W + E + S + N + D + U;
      if (i > 0) A(p, p - 1) = -W;
      if (i + 1 < L.nx) A(p, p + 1) = -E;
      if (j > 0) A(p, w.oym + i) = -S;
      if (j + 1 < L.ny) A(p, w.oyp + i) = -N;
      if (k > 0) A(p, w.ozm + i) = -D;
      if (k + 1 < L.nz) A(p, w.ozp + i) = -U;
    }
  }
  L.direct.compute(A);
}

} // namespace

GvfMultigrid::GvfMultigrid(const std::array<std::int64_t, 3>& size,
                           const std::array<double, 3>& spacing, const float* c, double mu,
                           int smoothing_steps)
    : c0_(c), nu_(std::max(1, smoothing_steps)) {
  auto L0 = std::make_unique<Level>();
  for (int a = 0; a < 3; ++a)
    L0->ax[static_cast<std::size_t>(a)] =
        fine_axis(size[static_cast<std::size_t>(a)], spacing[static_cast<std::size_t>(a)]);
  L0->nx = size[0], L0->ny = size[1], L0->nz = size[2];
  L0->uniform_x = true;
  L0->mu_s = mu / (spacing[0] * spacing[1] * spacing[2]);
  L0->r.resize(static_cast<std::size_t>(L0->count()));
  levels_.push_back(std::move(L0));
  while (levels_.back()->count() > kCoarsest) {
    Level& F = *levels_.back();
    double hmin = 0;
    for (const Axis& a : F.ax)
      if (a.n > 1 && (hmin == 0 || a.h < hmin)) hmin = a.h;
    auto C = std::make_unique<Level>();
    for (std::size_t a = 0; a < 3; ++a) {
      const bool halve = F.ax[a].n > 1 && F.ax[a].h <= std::sqrt(2.0) * hmin * (1 + 1e-9);
      coarsen_axis(F.ax[a], halve, C->ax[a], F.down[a]);
    }
    C->nx = C->ax[0].n, C->ny = C->ax[1].n, C->nz = C->ax[2].n;
    {
      const Axis& x = C->ax[0];
      bool uni = true;
      for (std::int64_t i = 0; i < x.n; ++i) {
        const auto I = static_cast<std::size_t>(i);
        uni = uni && x.w[I] == x.w[0] && (i + 1 == x.n || x.inv_d[I] == x.inv_d[0]);
      }
      C->uniform_x = uni;
    }
    C->mu_s = F.mu_s;
    const auto m = static_cast<std::size_t>(C->count());
    C->c.resize(m), C->rhs.resize(m), C->u.resize(m), C->r.resize(m);
    if (levels_.size() == 1)
      restrict_to(F, *C, c0_, C->c.data());
    else
      restrict_to(F, *C, F.c.data(), C->c.data());
    levels_.push_back(std::move(C));
  }
  Level& last = *levels_.back();
  if (levels_.size() == 1)
    factor_direct(last, c0_);
  else
    factor_direct(last, last.c.data());
}

GvfMultigrid::~GvfMultigrid() = default;

int GvfMultigrid::levels() const {
  return static_cast<int>(levels_.size());
}

std::array<std::int64_t, 3> GvfMultigrid::level_size(int l) const {
  const Level& L = *levels_[static_cast<std::size_t>(l)];
  return {L.nx, L.ny, L.nz};
}

double GvfMultigrid::residual_norm(const double* rhs, const double* u) {
  Level& L = *levels_[0];
  residual_of(L, c0_, rhs, u, L.r.data());
  return norm2(L.r.data(), L.count());
}

void GvfMultigrid::apply(const double* u, double* out) const {
  const Level& L = *levels_[0];
  parallel_for(0, L.ny * L.nz, row_grain(L.nx), [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t q = r0; q < r1; ++q) {
      const Row w = row_of(L, q);
      const double* uc = u + w.o;
      double* oc = out + w.o;
      row_stencil(L, w, c0_, u, 0, 1,
                  [&](std::int64_t i, double diag, double off) { oc[i] = diag * uc[i] - off; });
    }
  });
}

void GvfMultigrid::cycle(const double* rhs, double* u) {
  level_cycle(0, rhs, u);
}

void GvfMultigrid::level_cycle(int l, const double* rhs, double* u) {
  Level& L = *levels_[static_cast<std::size_t>(l)];
  const std::int64_t n = L.count();
  if (static_cast<std::size_t>(l) + 1 == levels_.size()) {
    // Direct solve of the correction: u ← u + A⁻¹ (rhs − A u).
    if (l == 0)
      residual_of(L, c0_, rhs, u, L.r.data());
    else
      residual_of(L, L.c.data(), rhs, u, L.r.data());
    const Eigen::Map<const Eigen::VectorXd> r(L.r.data(), n);
    const Eigen::VectorXd e = L.direct.solve(r);
    for (std::int64_t i = 0; i < n; ++i)
      u[i] += e[i];
    return;
  }
  auto smooth = [&](int first) {
    for (int colour : {first, 1 - first}) {
      if (l == 0)
        smooth_colour(L, c0_, rhs, u, colour);
      else
        smooth_colour(L, L.c.data(), rhs, u, colour);
    }
  };
  for (int s = 0; s < nu_; ++s)
    smooth(0);
  if (l == 0)
    residual_of(L, c0_, rhs, u, L.r.data());
  else
    residual_of(L, L.c.data(), rhs, u, L.r.data());
  Level& C = *levels_[static_cast<std::size_t>(l) + 1];
  restrict_to(L, C, L.r.data(), C.rhs.data());
  std::fill(C.u.begin(), C.u.end(), 0.0);
  // W-cycle (two coarse corrections) where the coarse grid has at most a quarter of the cells
  // (so the work stays O(N)), V-cycle where only one axis was halved.
  const int gamma = C.count() * 4 <= n ? 2 : 1;
  for (int pass = 0; pass < gamma; ++pass)
    level_cycle(l + 1, C.rhs.data(), C.u.data());
  prolong_add(L, C, C.u.data(), u);
  for (int s = 0; s < nu_; ++s)
    smooth(1);
}

} // namespace anatomesh::detail
