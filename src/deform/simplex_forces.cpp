#include "anatomesh/deform/simplex_forces.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/memory.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/distance.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/mesh/voxelize.hpp"

#include "deform/detail/internal_forces.hpp"
#include "deform/detail/simd2.hpp"
#include "deform/detail/simplex_math.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace anatomesh {
namespace {

/// The search samples ceil(range / step) points on each side of every vertex, every iteration:
/// a range of metres on a sub-millimetre grid would take hours (and overflow the sample count
/// for absurd ranges), so it is refused up front, naming the option.
constexpr double kMaxSearchSteps = 100000; // in the message below too
void check_search_steps(double range_mm, double step_mm) {
  const double steps = std::ceil(range_mm / step_mm);
  if (steps > kMaxSearchSteps)
    throw ParameterError("--range: " + error_number(range_mm) + " mm needs " +
                         (std::isfinite(steps) ? error_number(steps) + " search" : "countless") +
                         " steps of " + error_number(step_mm) +
                         " mm along each normal, more than 100000; use a shorter range");
}

/// --threshold: a gradient magnitude (image units per mm), 0 = a tenth of the maximum.
void check_threshold(double t) {
  if (!(t >= 0) || !std::isfinite(t))
    throw ParameterError("--threshold: must be a finite gradient magnitude >= 0 (0 = a tenth "
                         "of the image's maximum), got " +
                         error_number(t));
}

/// Trilinear sample of a scalar image at continuous index `x`; false outside the grid.
bool sample_scalar(const Image<float>& img, const Vec3d& x, double& out) {
  const auto& s = img.geometry().size;
  for (int a = 0; a < 3; ++a)
    if (!(x[a] >= 0 && x[a] <= static_cast<double>(s[static_cast<std::size_t>(a)] - 1))) return false;
  std::array<std::int64_t, 3> i0{};
  std::array<double, 3> fr{};
  std::array<std::int64_t, 3> st{1, s[0], s[0] * s[1]};
  for (int a = 0; a < 3; ++a) {
    const auto n = s[static_cast<std::size_t>(a)];
    const auto ia = std::min<std::int64_t>(static_cast<std::int64_t>(x[a]), std::max<std::int64_t>(n - 2, 0));
    i0[static_cast<std::size_t>(a)] = ia;
    fr[static_cast<std::size_t>(a)] = x[a] - static_cast<double>(ia);
    if (n == 1) st[static_cast<std::size_t>(a)] = 0;
  }
  const float* p = img.data() + (i0[2] * s[1] + i0[1]) * s[0] + i0[0];
  auto L = [](double a, double b, double t) { return a + (b - a) * t; };
  const double c00 = L(p[0], p[st[0]], fr[0]), c10 = L(p[st[1]], p[st[1] + st[0]], fr[0]);
  const double c01 = L(p[st[2]], p[st[2] + st[0]], fr[0]);
  const double c11 = L(p[st[2] + st[1]], p[st[2] + st[1] + st[0]], fr[0]);
  out = L(L(c00, c10, fr[1]), L(c01, c11, fr[1]), fr[2]);
  return true;
}

/// The interpolation cell of an in-grid continuous index `x` on a grid of size `s` (the cell's
/// first corner, clamped at the upper faces; a 2D grid has one layer) and the fractions within
/// it, in float as the gradient interpolation uses them.
struct CellPos {
  std::int64_t i, j, k; ///< first corner
  float fx, fy, fz;     ///< in [0, 1]
};
inline CellPos locate_cell(const std::array<std::int64_t, 4>& s, const Vec3d& x) {
  const bool flat = s[2] == 1;
  CellPos c;
  c.i = std::min<std::int64_t>(static_cast<std::int64_t>(x[0]), std::max<std::int64_t>(s[0] - 2, 0));
  c.j = std::min<std::int64_t>(static_cast<std::int64_t>(x[1]), std::max<std::int64_t>(s[1] - 2, 0));
  c.k = flat ? 0 : std::min<std::int64_t>(static_cast<std::int64_t>(x[2]), std::max<std::int64_t>(s[2] - 2, 0));
  c.fx = static_cast<float>(x[0] - static_cast<double>(c.i));
  c.fy = static_cast<float>(x[1] - static_cast<double>(c.j));
  c.fz = flat ? 0.f : static_cast<float>(x[2] - static_cast<double>(c.k));
  return c;
}

/// Trilinear interpolation of the interleaved float field `g` (grid size `s`, one padding
/// element at the end) in cell `c`: along x, then y, then z, single-precision products and
/// sums in that order whatever the instruction set (no fused multiply-add on this target), so
/// every caller gets the same bits.
inline Vec3d interpolate(const Eigen::Vector3f* g, const std::array<std::int64_t, 4>& s,
                         const CellPos& c) {
  const std::int64_t dx = s[0] > 1 ? 1 : 0, dy = s[1] > 1 ? s[0] : 0, dz = s[2] == 1 ? 0 : s[0] * s[1];
  const Eigen::Vector3f* p = g + (c.k * s[1] + c.j) * s[0] + c.i;
  const float fx = c.fx, fy = c.fy, fz = c.fz;
#if defined(__SSE2__)
  // Each corner loaded as four floats, the fourth lane (the next voxel's x, or the padding)
  // ignored: three lanes at once.
  const auto ld = [p](std::int64_t o) { return _mm_loadu_ps(p[o].data()); };
  const auto lerp = [](__m128 a, __m128 b, __m128 wa, __m128 wb) {
    return _mm_add_ps(_mm_mul_ps(a, wa), _mm_mul_ps(b, wb));
  };
  const __m128 ax = _mm_set1_ps(1 - fx), bx = _mm_set1_ps(fx);
  const __m128 ay = _mm_set1_ps(1 - fy), by = _mm_set1_ps(fy);
  const __m128 az = _mm_set1_ps(1 - fz), bz = _mm_set1_ps(fz);
  const __m128 c00 = lerp(ld(0), ld(dx), ax, bx), c10 = lerp(ld(dy), ld(dy + dx), ax, bx);
  const __m128 c01 = lerp(ld(dz), ld(dz + dx), ax, bx);
  const __m128 c11 = lerp(ld(dz + dy), ld(dz + dy + dx), ax, bx);
  const __m128 v = lerp(lerp(c00, c10, ay, by), lerp(c01, c11, ay, by), az, bz);
  alignas(16) float out[4];
  _mm_store_ps(out, v);
  return Vec3d(out[0], out[1], out[2]);
#else
  const Eigen::Vector3f c00 = p[0] * (1 - fx) + p[dx] * fx;
  const Eigen::Vector3f c10 = p[dy] * (1 - fx) + p[dy + dx] * fx;
  const Eigen::Vector3f c01 = p[dz] * (1 - fx) + p[dz + dx] * fx;
  const Eigen::Vector3f c11 = p[dz + dy] * (1 - fx) + p[dz + dy + dx] * fx;
  const Eigen::Vector3f v = (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz;
  return v.cast<double>();
#endif
}

} // namespace

Regularity parse_regularity(std::string_view n) {
  if (n == "c0") return Regularity::c0;
  if (n == "c1") return Regularity::c1;
  if (n == "c2") return Regularity::c2;
  if (n == "g2") return Regularity::g2;
  if (n == "shape") return Regularity::shape;
  throw ParameterError("--regularity: unknown value '" + std::string(n) +
                       "' (allowed: c0, c1, c2, g2, shape)");
}

Neighborhoods Neighborhoods::build(const SimplexMesh& mesh, int rigidity) {
  if (rigidity < 1 || rigidity > 20)
    throw ParameterError("--rigidity: " + std::to_string(rigidity) + " is outside [1, 20]");
  Neighborhoods nb;
  nb.rigidity = rigidity;
  const auto n = static_cast<std::int32_t>(mesh.vertex_count());
  nb.offsets.reserve(static_cast<std::size_t>(n) + 1);
  nb.offsets.push_back(0);
  std::vector<std::int32_t> mark(static_cast<std::size_t>(n), -1);
  std::vector<std::int32_t> frontier, next;
  for (std::int32_t i = 0; i < n; ++i) {
    mark[static_cast<std::size_t>(i)] = i;
    frontier.assign(1, i);
    for (int level = 0; level < rigidity; ++level) {
      next.clear();
      for (auto v : frontier)
        for (auto w : mesh.neighbors[static_cast<std::size_t>(v)])
          if (mark[static_cast<std::size_t>(w)] != i) {
            mark[static_cast<std::size_t>(w)] = i;
            next.push_back(w);
            nb.items.push_back(w);
          }
      frontier.swap(next);
    }
    nb.offsets.push_back(static_cast<std::int32_t>(nb.items.size()));
  }
  return nb;
}

namespace detail {

void check_internal_options(const SimplexMesh& mesh, const InternalForceOptions& opt,
                            const SimplexReference* ref) {
  const bool memory = opt.regularity == Regularity::shape || opt.shape_memory;
  if (memory && (ref == nullptr || ref->eps.size() != mesh.vertex_count() ||
                 ref->phi.size() != mesh.vertex_count()))
    throw ParameterError("shape memory / shape prior needs a reference with one entry per vertex");
  if (!(opt.curvature_gain >= 0 && opt.curvature_gain < 1))
    throw ParameterError("curvature-adaptive metric: the gain must be in [0, 1)");
}

void internal_forces_range_scalar(const SimplexMesh& mesh, const SimplexGeometry& g,
                                  const Neighborhoods& nbh, const InternalForceOptions& opt,
                                  const SimplexReference* ref, std::int64_t b, std::int64_t e,
                                  Vec3d* f) {
  const bool shape = opt.regularity == Regularity::shape;
  const bool memory = shape || opt.shape_memory;
  const bool adaptive = !memory && opt.curvature_gain > 0;
  const Vec3d* pts = mesh.points.data();
  const double* phi = g.phi.data();
  const std::int32_t* off = nbh.offsets.data();
  const std::int32_t* items = nbh.items.data();
  for (auto ii = b; ii < e; ++ii) {
    const auto i = static_cast<std::size_t>(ii);
    const auto& nb = mesh.neighbors[i];
    const Vec3d& P = pts[i];
    const Vec3d& a = pts[static_cast<std::size_t>(nb[0])];
    const Vec3d& bb = pts[static_cast<std::size_t>(nb[1])];
    const Vec3d& c = pts[static_cast<std::size_t>(nb[2])];
    Vec3d Ft; // reference foot ε̃1 a + ε̃2 b + ε̃3 c
    if (!memory && !adaptive) {
      Ft = (a + bb + c) * (1.0 / 3.0);
    } else {
      Vec3d eps_ref = memory ? ref->eps[i] : Vec3d::Constant(1.0 / 3.0);
      if (adaptive) {
        const Vec3d Hn(std::abs(g.H[static_cast<std::size_t>(nb[0])]),
                       std::abs(g.H[static_cast<std::size_t>(nb[1])]),
                       std::abs(g.H[static_cast<std::size_t>(nb[2])]));
        const double Hbar = Hn.mean();
        if (Hbar * g.r[i] > 1e-3) {
          for (int k = 0; k < 3; ++k)
            eps_ref[k] = std::clamp(1.0 / 3.0 + opt.curvature_gain * (Hn[k] - Hbar) / Hbar, 0.05, 0.9);
          eps_ref /= eps_ref.sum();
        }
      }
      Ft = eps_ref[0] * a + eps_ref[1] * bb + eps_ref[2] * c;
    }
    const double r = g.r[i];
    if (r <= 0.0) { // degenerate neighbours: only pull towards the reference foot
      f[i] = Ft - P;
      continue;
    }
    const Vec3d& nrm = g.normal[i];
    if (shape) {
      // Exact reference point F̃ + L(r, d̃, φ⁰) n (ALGORITHMS §5 "which d?").
      const double dt = (Ft - g.center[i]).norm();
      f[i] = Ft + simplex_height(r, dt, ref->phi[i]) * nrm - P;
      continue;
    }
    const Vec3d f_tg = Ft - g.foot[i];
    double sin_star = 0.0, cos_star = 1.0; // of the target angle φ*
    switch (opt.regularity) {
    case Regularity::c0:
      f[i] = f_tg;
      continue;
    case Regularity::c1: break; // φ* = 0
    case Regularity::c2: {
      double sum = 0;
      const auto o0 = off[i], o1 = off[i + 1];
      for (auto k = o0; k < o1; ++k) sum += phi[items[k]];
      simplex_sincos(o1 > o0 ? sum / (o1 - o0) : 0.0, sin_star, cos_star);
      break;
    }
    case Regularity::g2: {
      double sum = 0;
      const auto o0 = off[i], o1 = off[i + 1];
      for (auto k = o0; k < o1; ++k) sum += g.H[static_cast<std::size_t>(items[k])];
      const double mean = o1 > o0 ? sum / (o1 - o0) : 0.0;
      // φ* = asin(r · mean H), on the branch of φ (|φ*| > π/2 where |φ| > π/2): sin φ* is
      // r · mean H itself and cos φ* takes the sign of cos φ.
      sin_star = std::clamp(r * mean, -1.0, 1.0);
      cos_star = std::sqrt(std::max(0.0, 1.0 - sin_star * sin_star));
      if (std::cos(phi[i]) < 0) cos_star = -cos_star;
      break;
    }
    case Regularity::shape: break;
    }
    const double L = simplex_height_sc(r, g.d[i], sin_star, cos_star);
    f[i] = f_tg + (L - g.h[i]) * nrm;
  }
}

#if defined(__SSE2__)
namespace {
using namespace simd2;

/// simplex_sincos's series for |φ| ≤ 1/2, in the same operation order.
inline void sincos_series(D2 phi, D2& s, D2& c) {
  const D2 z = _mm_mul_pd(phi, phi), z2 = _mm_mul_pd(z, z), z4 = _mm_mul_pd(z2, z2);
  const auto term = [&](double a, double b) {
    return _mm_sub_pd(splat(a), _mm_mul_pd(z, splat(b)));
  };
  const D2 s01 = term(1.0, 1.0 / 6.0), s23 = term(1.0 / 120.0, 1.0 / 5040.0);
  const D2 s45 = term(1.0 / 362880.0, 1.0 / 39916800.0);
  const D2 s67 = term(1.0 / 6227020800.0, 1.0 / 1307674368000.0);
  s = _mm_mul_pd(phi, _mm_add_pd(_mm_add_pd(s01, _mm_mul_pd(z2, s23)),
                                 _mm_mul_pd(z4, _mm_add_pd(s45, _mm_mul_pd(z2, s67)))));
  const D2 c01 = term(1.0, 0.5), c23 = term(1.0 / 24.0, 1.0 / 720.0);
  const D2 c45 = term(1.0 / 40320.0, 1.0 / 3628800.0);
  const D2 c67 = term(1.0 / 479001600.0, 1.0 / 87178291200.0);
  const D2 hi = _mm_add_pd(_mm_add_pd(c45, _mm_mul_pd(z2, c67)),
                           _mm_mul_pd(z4, splat(1.0 / 20922789888000.0)));
  c = _mm_add_pd(_mm_add_pd(c01, _mm_mul_pd(z2, c23)), _mm_mul_pd(z4, hi));
}

/// The C1 / C2 branch of internal_forces_range_scalar (uniform metric, no shape memory) for the
/// vertices i and i + 1; returns the mask of the lanes it holds for (r > 0, the series for sin
/// and cos of φ*, the height's square root and quotient regular): the others take the scalar code.
inline int internal_pair(const SimplexMesh& m, const SimplexGeometry& g, const Neighborhoods& nbh,
                         bool c2, std::size_t i, Vec3d* f) {
  const auto& n0 = m.neighbors[i];
  const auto& n1 = m.neighbors[i + 1];
  auto pt = [&](std::int32_t j) -> const Vec3d& { return m.points[static_cast<std::size_t>(j)]; };
  const V2 a = load2(pt(n0[0]), pt(n1[0])), b = load2(pt(n0[1]), pt(n1[1])),
           c = load2(pt(n0[2]), pt(n1[2]));
  const V2 Ft = splat(1.0 / 3.0) * ((a + b) + c);
  const V2 f_tg = Ft - load2(g.foot[i], g.foot[i + 1]);
  const D2 r = _mm_loadu_pd(&g.r[i]), d = _mm_loadu_pd(&g.d[i]), h = _mm_loadu_pd(&g.h[i]);
  D2 sn = _mm_setzero_pd(), cs = splat(1.0);
  D2 ok = _mm_cmpgt_pd(r, _mm_setzero_pd());
  if (c2) {
    // the lanes' sums in registers (a store of two doubles read back as one vector would stall)
    const auto lane_sum = [&](std::size_t v, double& count) {
      const auto o0 = nbh.offsets[v], o1 = nbh.offsets[v + 1];
      double acc = 0;
      for (auto q = o0; q < o1; ++q)
        acc += g.phi[static_cast<std::size_t>(nbh.items[static_cast<std::size_t>(q)])];
      count = o1 > o0 ? static_cast<double>(o1 - o0) : 1.0; // (no items: sum 0, mean 0)
      return acc;
    };
    double n0c = 0, n1c = 0;
    const double s0 = lane_sum(i, n0c), s1 = lane_sum(i + 1, n1c);
    const D2 mean = _mm_div_pd(_mm_set_pd(s1, s0), _mm_set_pd(n1c, n0c));
    ok = _mm_and_pd(ok, _mm_cmple_pd(_mm_andnot_pd(splat(-0.0), mean), splat(0.5)));
    sincos_series(mean, sn, cs);
  }
  // simplex_height_sc
  const D2 r2 = _mm_mul_pd(r, r);
  const D2 kk = _mm_sub_pd(r2, _mm_mul_pd(d, d));
  const D2 ks = _mm_mul_pd(kk, sn);
  const D2 arg = _mm_add_pd(_mm_mul_pd(_mm_mul_pd(r2, cs), cs), _mm_mul_pd(ks, sn));
  const D2 den = _mm_add_pd(_mm_sqrt_pd(arg), _mm_mul_pd(r, cs));
  ok = _mm_and_pd(ok, _mm_cmpge_pd(arg, _mm_setzero_pd()));
  ok = _mm_and_pd(ok, _mm_cmpgt_pd(_mm_andnot_pd(splat(-0.0), den), splat(1e-300)));
  const D2 L = _mm_div_pd(ks, den);
  const V2 out = f_tg + _mm_sub_pd(L, h) * load2(g.normal[i], g.normal[i + 1]);
  const int mask = _mm_movemask_pd(ok);
  if (mask & 1) store_lane<0>(f[i], out);
  if (mask & 2) store_lane<1>(f[i + 1], out);
  return mask;
}
} // namespace
#endif

void internal_forces_range(const SimplexMesh& mesh, const SimplexGeometry& g,
                           const Neighborhoods& nbh, const InternalForceOptions& opt,
                           const SimplexReference* ref, std::int64_t b, std::int64_t e, Vec3d* f) {
#if defined(__SSE2__)
  const bool plain =
      !(opt.regularity == Regularity::shape || opt.shape_memory) && !(opt.curvature_gain > 0);
  if (plain && (opt.regularity == Regularity::c1 || opt.regularity == Regularity::c2)) {
    // Two vertices at a time; a lane the pair does not hold for takes the scalar code, which
    // computes the same bits wherever the lane is valid.
    const bool c2 = opt.regularity == Regularity::c2;
    std::int64_t ii = b;
    for (; ii + 1 < e; ii += 2) {
      const int mask = internal_pair(mesh, g, nbh, c2, static_cast<std::size_t>(ii), f);
      if (!(mask & 1)) internal_forces_range_scalar(mesh, g, nbh, opt, ref, ii, ii + 1, f);
      if (!(mask & 2)) internal_forces_range_scalar(mesh, g, nbh, opt, ref, ii + 1, ii + 2, f);
    }
    if (ii < e) internal_forces_range_scalar(mesh, g, nbh, opt, ref, ii, e, f);
    return;
  }
#endif
  internal_forces_range_scalar(mesh, g, nbh, opt, ref, b, e, f);
}

} // namespace detail

void internal_forces(const SimplexMesh& mesh, const SimplexGeometry& g, const Neighborhoods& nbh,
                     const InternalForceOptions& opt, const SimplexReference* ref,
                     std::vector<Vec3d>& f) {
  detail::check_internal_options(mesh, opt, ref);
  const auto n = static_cast<std::int64_t>(mesh.vertex_count());
  f.resize(static_cast<std::size_t>(n));
  parallel_for(0, n, 1024, [&](std::int64_t b, std::int64_t e) {
    detail::internal_forces_range(mesh, g, nbh, opt, ref, b, e, f.data());
  });
}

GradientSearch::GradientSearch(Image<float> gx, Image<float> gy, Image<float> gz,
                               GradientSearchOptions opt, Image<float> intensity)
    : grid_(gx.geometry()), opt_(opt), intensity_(std::move(intensity)) {
  if (!gx.geometry().same_grid(gy.geometry()) || !gx.geometry().same_grid(gz.geometry()))
    throw ParameterError("gradient components are on different grids");
  if (!(opt_.range_mm > 0) || !std::isfinite(opt_.range_mm))
    throw ParameterError("--range: must be positive (mm)");
  if (!(opt_.min_cos >= 0 && opt_.min_cos < 1))
    throw ParameterError("gradient search: min_cos must be in [0, 1)");
  if (!(opt_.step_mm >= 0) || !std::isfinite(opt_.step_mm))
    throw ParameterError("search step: must be >= 0 mm (0 = half the smallest spacing)");
  check_threshold(opt_.threshold);
  if (!std::isfinite(opt_.balloon_mm)) throw ParameterError("--balloon: must be finite");
  const bool window = std::isfinite(opt_.window_low) || std::isfinite(opt_.window_high);
  if (std::isnan(opt_.window_low) || std::isnan(opt_.window_high) ||
      opt_.window_low > opt_.window_high)
    throw ParameterError("--window: needs low <= high");
  if (!(opt_.window_offset_mm >= 0) || !std::isfinite(opt_.window_offset_mm))
    throw ParameterError("--window: the offset must be >= 0 mm");
  if (window && (intensity_.empty() || !intensity_.geometry().same_grid(gx.geometry())))
    throw ParameterError("--window: needs the smoothed intensity image on the gradient's grid");
  if (!window) intensity_ = Image<float>();
  world_to_index_ = grid_.spacing.cwiseInverse().asDiagonal() * grid_.direction.transpose();
  // One padding element: sample_index loads each corner as four floats (SSE), the fourth
  // lane being the next voxel's (or the padding's) and ignored.
  // On huge pages: the search reads a few cells near each vertex all over the 12-byte-a-voxel
  // field, and on 4 KiB pages nearly every such read is also a TLB miss.
  huge_reserve(g_, static_cast<std::size_t>(gx.count()) + 1);
  g_.assign(static_cast<std::size_t>(gx.count()) + 1, Eigen::Vector3f::Zero());
  double mx = 0;
  for (std::int64_t i = 0; i < gx.count(); ++i) {
    g_[static_cast<std::size_t>(i)] = Eigen::Vector3f(gx[i], gy[i], gz[i]);
    mx = std::max(mx, static_cast<double>(g_[static_cast<std::size_t>(i)].norm()));
  }
  if (opt_.step_mm <= 0) opt_.step_mm = 0.5 * grid_.spacing.minCoeff();
  check_search_steps(opt_.range_mm, opt_.step_mm);
  if (opt_.threshold <= 0) opt_.threshold = 0.1 * mx;

  // Cell bits: a voxel is hot when |g| exceeds the threshold less a relative margin that covers
  // the rounding of the float interpolation; a cell is hot when one of its corners is.
  const auto& s = grid_.size;
  const double thr = opt_.threshold * (1.0 - 1e-5);
  const auto N = gx.count();
  std::vector<std::uint8_t> hot_voxel(static_cast<std::size_t>(N));
  parallel_for(0, N, 1 << 16, [&](std::int64_t b, std::int64_t e) {
    for (auto v = b; v < e; ++v)
      hot_voxel[static_cast<std::size_t>(v)] =
          static_cast<double>(g_[static_cast<std::size_t>(v)].norm()) > thr;
  });
  const std::int64_t cx = std::max<std::int64_t>(s[0] - 1, 1), cy = std::max<std::int64_t>(s[1] - 1, 1),
                     cz = std::max<std::int64_t>(s[2] - 1, 1);
  const std::int64_t dx = s[0] > 1 ? 1 : 0, dy = s[1] > 1 ? s[0] : 0, dz = s[2] > 1 ? s[0] * s[1] : 0;
  std::vector<std::uint8_t> hot_cell(static_cast<std::size_t>(cx * cy * cz));
  parallel_for(0, cy * cz, 64, [&](std::int64_t r0, std::int64_t r1) {
    for (auto row = r0; row < r1; ++row) {
      const std::int64_t j = row % cy, k = row / cy;
      const std::uint8_t* p = hot_voxel.data() + (k * s[1] + j) * s[0];
      std::uint8_t* out = hot_cell.data() + row * cx;
      for (std::int64_t i = 0; i < cx; ++i) {
        const std::uint8_t* q = p + i;
        out[i] = q[0] | q[dx] | q[dy] | q[dy + dx] | q[dz] | q[dz + dx] | q[dz + dy] | q[dz + dy + dx];
      }
    }
  });
  hot_voxel = {};
  cells_ = {cx, cy, cz};
  blocks_ = {(cx + 7) / 8, (cy + 7) / 8, (cz + 7) / 8};
  const auto pack = [&](const std::vector<std::uint8_t>& cell) {
    auto words = huge_vector<std::uint64_t>(static_cast<std::size_t>(8 * blocks_[0] * blocks_[1] * blocks_[2]));
    // One z-slab of blocks per task: the slabs' words are disjoint.
    parallel_for(0, blocks_[2], 1, [&](std::int64_t b0, std::int64_t b1) {
      for (auto kz = 8 * b0; kz < std::min(8 * b1, cz); ++kz)
        for (std::int64_t j = 0; j < cy; ++j) {
          const std::uint8_t* row = cell.data() + (kz * cy + j) * cx;
          for (std::int64_t i = 0; i < cx; ++i)
            if (row[i]) {
              const auto [w, bit] = cell_word(i, j, kz);
              words[w] |= std::uint64_t{1} << bit;
            }
        }
    });
    return words;
  };
  hot_ = pack(hot_cell);

  // Brick bits (4³ cells) dilated by the bricks a whole search line can reach: the samples of a
  // line lie within T = K·step/min spacing (+1 for the cell of the floor) cells of its vertex
  // per axis, hence within ceil(T/4) bricks.
  bricks_ = {(cx + 3) / 4, (cy + 3) / 4, (cz + 3) / 4};
  std::vector<std::uint8_t> brick(static_cast<std::size_t>(bricks_[0] * bricks_[1] * bricks_[2]), 0);
  for (std::int64_t kb = 0; kb < bricks_[2]; ++kb)
    for (std::int64_t jb = 0; jb < bricks_[1]; ++jb)
      for (std::int64_t ib = 0; ib < bricks_[0]; ++ib) {
        const auto [w, bit] = cell_word(4 * ib, 4 * jb, 4 * kb); // a brick is one 64-bit word
        (void)bit;
        brick[static_cast<std::size_t>((kb * bricks_[1] + jb) * bricks_[0] + ib)] = hot_[w] != 0;
      }
  const int K = static_cast<int>(std::ceil(opt_.range_mm / opt_.step_mm));
  const double T = K * opt_.step_mm / grid_.spacing.minCoeff() + 1.0;
  const auto R = static_cast<std::int64_t>(std::ceil(std::ceil(T) / 4.0));
  const std::array<std::int64_t, 3> bstride{1, bricks_[0], bricks_[0] * bricks_[1]};
  std::vector<std::uint8_t> tmp(brick.size());
  for (int a = 0; a < 3; ++a) {
    const std::int64_t na = bricks_[static_cast<std::size_t>(a)], st = bstride[static_cast<std::size_t>(a)];
    for (std::int64_t q = 0; q < static_cast<std::int64_t>(brick.size()); ++q) {
      const std::int64_t c = (q / st) % na;
      std::uint8_t v = 0;
      for (std::int64_t d = std::max<std::int64_t>(-R, -c); d <= std::min<std::int64_t>(R, na - 1 - c) && !v; ++d)
        v = brick[static_cast<std::size_t>(q + d * st)];
      tmp[static_cast<std::size_t>(q)] = v;
    }
    brick.swap(tmp);
  }
  near_hot_.assign((brick.size() + 63) / 64, 0);
  for (std::size_t q = 0; q < brick.size(); ++q)
    if (brick[q]) near_hot_[q >> 6] |= std::uint64_t{1} << (q & 63);

  // The same reach at cell resolution: hot cells dilated by Rc = ceil(T) cells per axis (a
  // cube), by running counts along x, then y, then z (O(cells) each, independent rows).
  const auto Rc = static_cast<std::int64_t>(std::ceil(T));
  std::vector<std::uint8_t>& dil = hot_cell; // dilated in place, row by row from a copy
  const auto dilate = [&](std::int64_t lines, std::int64_t len, auto base_of, std::int64_t stride,
                          std::int64_t inner) {
    std::vector<std::uint8_t> src = dil;
    parallel_for(0, lines, 16, [&](std::int64_t l0, std::int64_t l1) {
      std::vector<std::int32_t> cnt(static_cast<std::size_t>(inner));
      for (auto l = l0; l < l1; ++l) {
        const std::int64_t base = base_of(l);
        std::fill(cnt.begin(), cnt.end(), 0);
        for (std::int64_t p = 0; p < std::min(Rc, len); ++p)
          for (std::int64_t x = 0; x < inner; ++x) cnt[static_cast<std::size_t>(x)] += src[static_cast<std::size_t>(base + p * stride + x)];
        for (std::int64_t p = 0; p < len; ++p) {
          if (p + Rc < len)
            for (std::int64_t x = 0; x < inner; ++x) cnt[static_cast<std::size_t>(x)] += src[static_cast<std::size_t>(base + (p + Rc) * stride + x)];
          if (p - Rc - 1 >= 0)
            for (std::int64_t x = 0; x < inner; ++x) cnt[static_cast<std::size_t>(x)] -= src[static_cast<std::size_t>(base + (p - Rc - 1) * stride + x)];
          for (std::int64_t x = 0; x < inner; ++x)
            dil[static_cast<std::size_t>(base + p * stride + x)] = cnt[static_cast<std::size_t>(x)] > 0;
        }
      }
    });
  };
  dilate(cy * cz, cx, [&](std::int64_t l) { return l * cx; }, 1, 1);              // x
  dilate(cz, cy, [&](std::int64_t l) { return l * cy * cx; }, cx, cx);            // y
  dilate(cy, cz, [&](std::int64_t l) { return l * cx; }, cy * cx, cx);            // z
  near_hot_cell_ = pack(dil);
}

inline bool GradientSearch::cell_bit(const std::vector<std::uint64_t>& bits, const Vec3d& x) const {
  const CellPos c = locate_cell(grid_.size, x); // the cell sample_index interpolates in
  const auto [w, bit] = cell_word(c.i, c.j, c.k);
  return ((bits[w] >> bit) & 1u) != 0;
}

bool GradientSearch::may_pass_threshold(const Vec3d& x) const {
  const auto& s = grid_.size;
  if (!(x[0] >= 0 && x[1] >= 0 && x[0] <= static_cast<double>(s[0] - 1) &&
        x[1] <= static_cast<double>(s[1] - 1)))
    return false;
  if (s[2] > 1 && !(x[2] >= 0 && x[2] <= static_cast<double>(s[2] - 1))) return false;
  return cell_bit(hot_, x);
}

bool GradientSearch::sample_index(const Vec3d& x, Vec3d& grad) const {
  const auto& s = grid_.size;
  if (!(x[0] >= 0 && x[1] >= 0 && x[0] <= static_cast<double>(s[0] - 1) &&
        x[1] <= static_cast<double>(s[1] - 1)))
    return false;
  if (s[2] != 1 && !(x[2] >= 0 && x[2] <= static_cast<double>(s[2] - 1))) return false;
  grad = interpolate(g_.data(), s, locate_cell(s, x));
  return true;
}

void ExternalForce::compute_range(const SimplexMesh&, const SimplexGeometry&, std::int64_t,
                                  std::int64_t, Vec3d*, std::uint8_t*) const {
  throw std::logic_error("ExternalForce::compute_range: this force is not per vertex");
}

void GradientSearch::compute(const SimplexMesh& mesh, const SimplexGeometry& g,
                             std::vector<Vec3d>& f, std::vector<std::uint8_t>& found) const {
  const auto n = static_cast<std::int64_t>(mesh.vertex_count());
  f.resize(static_cast<std::size_t>(n));
  found.resize(static_cast<std::size_t>(n));
  // Chunks of 128 vertices: the cost per vertex varies (a line near an edge samples, one far
  // from it does not), so small chunks let the threads balance; no reduction depends on them.
  parallel_for(0, n, 128, [&](std::int64_t b, std::int64_t e) {
    compute_range(mesh, g, b, e, f.data(), found.data());
  });
}

void GradientSearch::compute_range(const SimplexMesh& mesh, const SimplexGeometry& g,
                                   std::int64_t b, std::int64_t e, Vec3d* f,
                                   std::uint8_t* found) const {
  const int K = static_cast<int>(std::ceil(opt_.range_mm / opt_.step_mm));
  const double sign = opt_.polarity == Polarity::bright ? -1.0 : 1.0; // expected sgn(g·n)
  const bool window = !intensity_.empty();
  const double woff = opt_.window_offset_mm > 0 ? opt_.window_offset_mm : 2.0 * opt_.step_mm;
  const auto& s = grid_.size;
  const double hx = static_cast<double>(s[0] - 1), hy = static_cast<double>(s[1] - 1),
               hz = s[2] > 1 ? static_cast<double>(s[2] - 1) : 0.0;
  const auto in_grid = [&](const Vec3d& x) {
    return x[0] >= 0 && x[1] >= 0 && x[2] >= 0 && x[0] <= hx && x[1] <= hy && x[2] <= hz;
  };
  const auto hot_cell = [&](const CellPos& c) { // cell_bit(hot_, x) for a located x
    const auto [w, bit] = cell_word(c.i, c.j, c.k);
    return ((hot_[w] >> bit) & 1u) != 0;
  };
  // Samples k = −K−1 .. K+1 of the current vertex's line, taken lazily in the nearest-first
  // scan order (a candidate needs its two neighbours for the maximum test), so a mesh that
  // sits on its boundary samples a handful of points instead of the whole line. `stamp` marks
  // the samples already taken for vertex `ii`; the result is the same as sampling the whole
  // line first.
  constexpr std::size_t kStack = 128;
  const auto L = static_cast<std::size_t>(2 * K + 3);
  double mag_s[kStack];
  std::uint8_t ok_s[kStack];
  std::int64_t stamp_s[kStack];
  std::vector<double> mag_v;
  std::vector<std::uint8_t> ok_v;
  std::vector<std::int64_t> stamp_v;
  double* mag = mag_s;
  std::uint8_t* ok = ok_s;
  std::int64_t* stamp = stamp_s;
  if (L > kStack) {
    mag_v.resize(L);
    ok_v.resize(L);
    stamp_v.resize(L);
    mag = mag_v.data();
    ok = ok_v.data();
    stamp = stamp_v.data();
  }
  std::fill(stamp, stamp + L, std::int64_t{-1});
  // The gradient rows of vertex ii + kAhead's first three samples (k = −1, 0, 1: what a vertex
  // on its boundary reads) are requested while vertex ii is searched: the loop would otherwise
  // wait on each miss in turn. A sample's cell spans four rows of two corners (28 bytes from
  // its first corner: two 16-byte loads), i.e. one or two cache lines a row, so both ends of
  // each row are requested, and the rows of k = ±1 only where their cell is not k = 0's. Only
  // for lines whose vertex cell is hot (the others take no sample there), so that a mesh far
  // from the boundary does not fetch what it never reads.
  // The normals of [b, e) are computed before this call. Hints only: no result depends on them.
  // The line's start and step in continuous index, needed for that, are kept in a ring for the
  // vertex's own turn.
  // Two stages: kFar vertices ahead the line start is computed and the cell-bit words of its
  // vertex cell (hot_, and near_hot_cell_ read where that cell is not hot) are requested; kAhead
  // ahead those words are read (by then in cache) to choose the gradient rows to request.
  // Without the first stage the rows' choice waited on a miss of the 2 MB bit array.
  constexpr std::int64_t kAhead = 6, kFar = 14, kRing = 16;
  static_assert(kAhead < kFar && kFar < kRing);
  // The brick test comes first, in the first stage: near_hot_ (one bit per brick of 4³ cells,
  // 32 KB for 256³) stays in cache, and a line whose brick is not near a hot one is cold
  // without reading the cell-resolution arrays at all (its vertex cell is not hot either: a
  // brick's bit includes its own cells). Only the other lines request their words.
  struct LineStart {
    Vec3d x0, dx; ///< continuous index of the vertex, and of one step along its normal
    bool in;      ///< x0 inside the grid
    bool near;    ///< where `in`: the brick of x0 is near a hot one (near_hot_)
    CellPos c0;   ///< where `in`: the cell of x0 (locate_cell), for its bits
  };
  std::array<LineStart, kRing> ring;
  const std::int64_t row_y = s[0], row_z = s[2] > 1 ? s[0] * s[1] : 0;
  const auto prefetch_bits = [&](std::int64_t v) {
    const auto vi = static_cast<std::size_t>(v);
    LineStart& ls = ring[static_cast<std::size_t>(v % kRing)];
    ls.x0 = world_to_index_ * (mesh.points[vi] - grid_.origin);
    ls.dx = world_to_index_ * (opt_.step_mm * g.normal[vi]);
    ls.in = in_grid(ls.x0);
    if (!ls.in) return;
    const auto ib = static_cast<std::int64_t>(ls.x0[0]) >> 2,
               jb = static_cast<std::int64_t>(ls.x0[1]) >> 2,
               kb = static_cast<std::int64_t>(ls.x0[2]) >> 2;
    const auto q = static_cast<std::size_t>(
        (std::min(kb, bricks_[2] - 1) * bricks_[1] + std::min(jb, bricks_[1] - 1)) * bricks_[0] +
        std::min(ib, bricks_[0] - 1));
    ls.near = ((near_hot_[q >> 6] >> (q & 63)) & 1u) != 0;
    if (!ls.near) return;
    ls.c0 = locate_cell(s, ls.x0);
    const CellPos& c0 = ls.c0;
    const std::size_t w = cell_word(c0.i, c0.j, c0.k).first;
    __builtin_prefetch(&hot_[w]);
    __builtin_prefetch(&near_hot_cell_[w]);
  };
  const auto prefetch = [&](std::int64_t v) {
    const LineStart& ls = ring[static_cast<std::size_t>(v % kRing)];
    const Vec3d& x = ls.x0;
    const Vec3d& d = ls.dx;
    if (!ls.in || !ls.near) return;
    const CellPos& c0 = ls.c0;
    if (!hot_cell(c0)) return;
    const auto rows = [&](const CellPos& c) {
      const auto* q = reinterpret_cast<const char*>(g_.data() + (c.k * s[1] + c.j) * s[0] + c.i);
      for (const std::int64_t o : {std::int64_t{0}, row_y, row_z, row_y + row_z}) {
        const char* r = q + o * static_cast<std::int64_t>(sizeof(Eigen::Vector3f));
        __builtin_prefetch(r);
        __builtin_prefetch(r + sizeof(Eigen::Vector3f) + 15); // last byte of the second load
      }
    };
    rows(c0);
    for (const Vec3d& xk : {Vec3d(x - d), Vec3d(x + d)}) { // the neighbours' cells, if others
      if (!in_grid(xk)) continue;
      const CellPos c = locate_cell(s, xk);
      if (c.i != c0.i || c.j != c0.j || c.k != c0.k) rows(c);
    }
  };
  for (auto ii = b; ii < std::min(e, b + kFar); ++ii)
    prefetch_bits(ii);
  for (auto ii = b; ii < std::min(e, b + kAhead); ++ii) prefetch(ii);
  for (auto ii = b; ii < e; ++ii) {
    const auto i = static_cast<std::size_t>(ii);
    if (ii + kFar < e) prefetch_bits(ii + kFar);
    if (ii + kAhead < e) prefetch(ii + kAhead);
    f[i] = Vec3d::Zero();
    found[i] = 0;
    const Vec3d& nrm = g.normal[i];
    if (nrm.squaredNorm() < 0.5) continue;
    const Vec3d balloon = opt_.balloon_mm * nrm;
    const LineStart& line = ring[static_cast<std::size_t>(ii % kRing)];
    const Vec3d& x0 = line.x0;
    const Vec3d& dxk = line.dx;
    // The whole line cold: its brick's bit (near_hot_, read kFar vertices ahead), else, where
    // the vertex cell is not hot (where it is, as on a converged mesh, both dilated masks are
    // set), the cell-resolution mask (near_hot_cell_, its word requested kFar vertices ahead).
    // Before the rest, which only the other lines need.
    if (line.in && !line.near) {
      f[i] = balloon;
      continue;
    }
    const bool hot_c0 = line.in && hot_cell(line.c0);
    if (line.in && !hot_c0) {
      const auto [w, bit] = cell_word(line.c0.i, line.c0.j, line.c0.k);
      if (!((near_hot_cell_[w] >> bit) & 1u)) {
        f[i] = balloon;
        continue;
      }
    }
    // When the whole line lies in the grid (a convex box), samples |k| ≤ K skip the bounds
    // tests.
    const bool inside = in_grid(x0 - K * dxk) && in_grid(x0 + K * dxk);
    const auto xk_of = [&](int k) { return Vec3d(x0 + static_cast<double>(k) * dxk); };
    // Whether sample k can be a candidate: inside the grid and in a hot cell (hot_).
    const auto hot = [&](int k) {
      const Vec3d xk = xk_of(k);
      return inside ? cell_bit(hot_, xk) : may_pass_threshold(xk);
    };
    // Magnitude and candidate test of sample k (gradient `gr`; `in` = inside the grid) into
    // the line's cache.
    const auto classify = [&](int k, bool in, const Vec3d& gr) {
      const auto idx = static_cast<std::size_t>(k + K + 1);
      stamp[idx] = ii;
      if (!in) {
        mag[idx] = -1.0;
        ok[idx] = 0;
        return;
      }
      const double m = gr.norm();
      const double gn = gr.dot(nrm);
      mag[idx] = m;
      ok[idx] = m > opt_.threshold && sign * gn > 0 && std::abs(gn) > opt_.min_cos * m;
      if (ok[idx] && window) { // intensity on the inner side of the candidate
        double v = 0;
        const Vec3d xin = xk_of(k) - world_to_index_ * (woff * nrm);
        ok[idx] = sample_scalar(intensity_, xin, v) && v >= opt_.window_low && v <= opt_.window_high;
      }
    };
    const auto probe = [&](int k) {
      const auto idx = static_cast<std::size_t>(k + K + 1);
      if (stamp[idx] == ii) return idx;
      const Vec3d xk = xk_of(k);
      Vec3d gr;
      if (inside && k >= -K && k <= K) {
        gr = interpolate(g_.data(), s, locate_cell(s, xk));
        classify(k, true, gr);
      } else {
        classify(k, sample_index(xk, gr), gr);
      }
      return idx;
    };
    // Candidate k (sample k and its neighbours taken, k a candidate) accepted when it is a
    // local maximum of |g| along the line: the force to its parabolic refinement.
    const auto accept = [&](int k) {
      const auto idx = static_cast<std::size_t>(k + K + 1);
      const double m0 = mag[idx - 1], m1 = mag[idx], m2 = mag[idx + 1];
      if (m1 < m0 || m1 < m2) return false;
      double off = 0.0;
      const double den = m0 - 2 * m1 + m2;
      if (m0 >= 0 && m2 >= 0 && den < 0) off = std::clamp(0.5 * (m0 - m2) / den, -0.5, 0.5);
      f[i] = ((k + off) * opt_.step_mm) * nrm;
      found[i] = 1;
      return true;
    };
    // On a converged mesh nearly every line's first candidate is the vertex's own sample k = 0,
    // and its maximum test needs k = ±1: when k = 0 is hot the three are taken together (three
    // independent chains of loads and arithmetic that overlap instead of following one another;
    // K ≥ 1, so all three lie in the grid). The scan below starts with k = 0, so where k = 0 is
    // accepted it would return the same; otherwise it goes on and finds the three taken.
    if (inside && hot_c0) {
      const CellPos c0 = locate_cell(s, xk_of(0));
      const CellPos cm = locate_cell(s, xk_of(-1)), cp = locate_cell(s, xk_of(1));
      const Vec3d gm = interpolate(g_.data(), s, cm), g0 = interpolate(g_.data(), s, c0),
                  gp = interpolate(g_.data(), s, cp);
      classify(-1, true, gm);
      classify(0, true, g0);
      classify(1, true, gp);
      if (ok[K + 1] && accept(0)) continue;
    }
    bool hit = false;
    for (int step = 0; step <= 2 * K; ++step) {
      const int k = (step % 2 == 1) ? (step + 1) / 2 : -(step / 2); // 0, 1, −1, 2, −2, ...
      if (!hot(k)) continue;
      const auto idx = probe(k);
      if (!ok[idx]) continue;
      probe(k - 1);
      probe(k + 1);
      if (accept(k)) { // else not a local maximum of |g| along the line
        hit = true;
        break;
      }
    }
    if (!hit) f[i] = balloon;
  }
}

namespace {

Mat3d world_to_index_matrix(const ImageGeometry& g) {
  return g.spacing.cwiseInverse().asDiagonal() * g.direction.transpose();
}

void check_line_options(const GradientSearchOptions& o) {
  if (!(o.range_mm > 0) || !std::isfinite(o.range_mm))
    throw ParameterError("--range: must be positive (mm)");
  if (!(o.step_mm >= 0) || !std::isfinite(o.step_mm))
    throw ParameterError("search step: must be >= 0 mm (0 = half the smallest spacing)");
  if (!std::isfinite(o.balloon_mm)) throw ParameterError("--balloon: must be finite");
  check_threshold(o.threshold);
}

double log_likelihood_ratio(double v, const IntensityModel& in, const IntensityModel& out) {
  const double zi = (v - in.mean) / in.sigma, zo = (v - out.mean) / out.sigma;
  return 0.5 * (zo * zo - zi * zi) + std::log(out.sigma / in.sigma);
}

class RegionSearch final : public ExternalForce {
public:
  RegionSearch(Image<float> smoothed, IntensityModel in, IntensityModel out, GradientSearchOptions o)
      : img_(std::move(smoothed)), in_(in), out_(out), opt_(o) {
    w2i_ = world_to_index_matrix(img_.geometry());
    if (opt_.step_mm <= 0) opt_.step_mm = 0.5 * img_.geometry().spacing.minCoeff();
    check_search_steps(opt_.range_mm, opt_.step_mm);
  }
  void compute(const SimplexMesh& mesh, const SimplexGeometry& g, std::vector<Vec3d>& f,
               std::vector<std::uint8_t>& found) const override {
    const auto n = static_cast<std::int64_t>(mesh.vertex_count());
    f.assign(static_cast<std::size_t>(n), Vec3d::Zero());
    found.assign(static_cast<std::size_t>(n), 0);
    const int K = static_cast<int>(std::ceil(opt_.range_mm / opt_.step_mm));
    const auto& grid = img_.geometry();
    parallel_for(0, n, 1024, [&](std::int64_t b, std::int64_t e) {
      std::vector<double> lam(static_cast<std::size_t>(2 * K + 1));
      std::vector<std::uint8_t> ok(static_cast<std::size_t>(2 * K + 1));
      for (auto ii = b; ii < e; ++ii) {
        const auto i = static_cast<std::size_t>(ii);
        const Vec3d& nrm = g.normal[i];
        if (nrm.squaredNorm() < 0.5) continue;
        const Vec3d x0 = w2i_ * (mesh.points[i] - grid.origin);
        const Vec3d dx = w2i_ * (opt_.step_mm * nrm);
        for (int k = -K; k <= K; ++k) {
          double v = 0;
          const auto idx = static_cast<std::size_t>(k + K);
          ok[idx] = sample_scalar(img_, x0 + static_cast<double>(k) * dx, v);
          lam[idx] = ok[idx] ? log_likelihood_ratio(v, in_, out_) : 0.0;
        }
        // Nearest + → − transition (inside on the inner side) between samples k and k+1.
        double best = std::numeric_limits<double>::infinity();
        for (int k = -K; k < K; ++k) {
          const auto a = static_cast<std::size_t>(k + K);
          if (!ok[a] || !ok[a + 1] || !(lam[a] > 0) || lam[a + 1] > 0) continue;
          const double t = (k + lam[a] / (lam[a] - lam[a + 1])) * opt_.step_mm;
          if (std::abs(t) < std::abs(best)) best = t;
        }
        if (std::isfinite(best)) {
          f[i] = best * nrm;
          found[i] = 1;
        } else if (ok[static_cast<std::size_t>(K)]) {
          f[i] = (lam[static_cast<std::size_t>(K)] > 0 ? opt_.range_mm : -opt_.range_mm) * nrm;
          found[i] = 1;
        } else if (opt_.balloon_mm != 0.0) {
          f[i] = opt_.balloon_mm * nrm;
        }
      }
    });
  }

  const ImageGeometry* grid() const override { return &img_.geometry(); }

private:
  Image<float> img_;
  IntensityModel in_, out_;
  GradientSearchOptions opt_;
  Mat3d w2i_;
};

class DistanceSearch final : public ExternalForce {
public:
  DistanceSearch(const Image<float>& image, double sigma_mm, const GradientSearchOptions& o,
                 const Image<std::uint8_t>* given)
      : grid_(image.geometry()), opt_(o) {
    w2i_ = world_to_index_matrix(grid_);
    const auto N = image.count();
    if (N >= std::numeric_limits<std::int32_t>::max())
      throw InputError("distance force: the image has too many voxels");
    std::vector<std::uint8_t> site(static_cast<std::size_t>(N), 0);
    const Mat3d i2w = grid_.index_to_world_matrix();
    if (given != nullptr) {
      if (!given->geometry().same_grid(grid_))
        throw ParameterError("distance force: the edge mask is not on the image's grid");
      for (std::int64_t v = 0; v < N; ++v)
        if ((*given)[v] != 0) {
          site[static_cast<std::size_t>(v)] = 1;
          edge_index_.push_back(v);
          edge_point_.push_back(grid_.index_to_world(index_of(v)));
          edge_grad_.push_back(Vec3d::Zero());
        }
      polarity_check_ = false;
    } else {
      const VectorImage grad = gradient(image.cview(), {.sigma_mm = sigma_mm});
      const Image<float> mag = grad.magnitude();
      double mx = 0, ilo = image[0], ihi = image[0];
      for (std::int64_t v = 0; v < N; ++v) {
        mx = std::max(mx, static_cast<double>(mag[v]));
        ilo = std::min(ilo, static_cast<double>(image[v]));
        ihi = std::max(ihi, static_cast<double>(image[v]));
      }
      // Rounding noise of the filters on a constant image is no edge.
      const double thr = std::max(o.threshold > 0 ? o.threshold : 0.1 * mx,
                                  1e-6 * (ihi - ilo) / grid_.spacing.maxCoeff());
      const bool constant = !(ihi > ilo);
      const double h = grid_.spacing.minCoeff();
      // Non-maximum suppression along the gradient and sub-voxel refinement (sequential scan
      // in index order, so the edge list is deterministic).
      for (std::int64_t v = 0; v < N; ++v) {
        const double m0 = mag[v];
        if (constant || !(m0 > thr)) continue;
        const Vec3d gw(grad.c[0][v], grad.c[1][v], grad.c[2][v]);
        const Vec3d u = gw / gw.norm();
        const Vec3d xi = index_of(v);
        const Vec3d du = w2i_ * (h * u);
        double mm = 0, mp = 0;
        const bool okm = sample_scalar(mag, xi - du, mm), okp = sample_scalar(mag, xi + du, mp);
        if ((okm && mm > m0) || (okp && mp >= m0)) continue;
        double off = 0;
        const double den = mm - 2 * m0 + mp;
        if (okm && okp && den < 0) off = std::clamp(0.5 * (mm - mp) / den, -0.5, 0.5);
        site[static_cast<std::size_t>(v)] = 1;
        edge_index_.push_back(v);
        edge_point_.push_back(grid_.origin + i2w * xi + off * h * u);
        edge_grad_.push_back(gw);
      }
      polarity_check_ = true;
    }
    if (edge_index_.empty())
      throw InputError("distance force: no edge voxel (lower --threshold or give an edge mask)");
    std::vector<std::int64_t> feat;
    squared_distance_to_sites(grid_, site, &feat);
    feature_.resize(feat.size());
    for (std::size_t v = 0; v < feat.size(); ++v) {
      const auto it = std::lower_bound(edge_index_.begin(), edge_index_.end(), feat[v]);
      feature_[v] = static_cast<std::int32_t>(it - edge_index_.begin());
    }
  }

  void compute(const SimplexMesh& mesh, const SimplexGeometry& g, std::vector<Vec3d>& f,
               std::vector<std::uint8_t>& found) const override {
    const auto n = static_cast<std::int64_t>(mesh.vertex_count());
    f.assign(static_cast<std::size_t>(n), Vec3d::Zero());
    found.assign(static_cast<std::size_t>(n), 0);
    const double sign = opt_.polarity == Polarity::bright ? -1.0 : 1.0;
    const auto& s = grid_.size;
    parallel_for(0, n, 1024, [&](std::int64_t b, std::int64_t e) {
      for (auto ii = b; ii < e; ++ii) {
        const auto i = static_cast<std::size_t>(ii);
        const Vec3d& nrm = g.normal[i];
        if (nrm.squaredNorm() < 0.5) continue;
        const Vec3d& p = mesh.points[i];
        const Vec3d x = w2i_ * (p - grid_.origin);
        bool inside = true;
        std::array<std::int64_t, 3> lo{};
        for (int a = 0; a < 3; ++a) {
          const auto na = s[static_cast<std::size_t>(a)];
          if (!(x[a] >= -0.5 && x[a] <= static_cast<double>(na) - 0.5)) inside = false;
          lo[static_cast<std::size_t>(a)] =
              std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(x[a])), 0, std::max<std::int64_t>(na - 2, 0));
        }
        if (inside) {
          // Nearest refined edge point among the features of the 8 surrounding voxels.
          double best = std::numeric_limits<double>::infinity();
          std::int32_t arg = -1;
          for (int c = 0; c < 8; ++c) {
            const std::int64_t ci = std::min(lo[0] + (c & 1), s[0] - 1);
            const std::int64_t cj = std::min(lo[1] + ((c >> 1) & 1), s[1] - 1);
            const std::int64_t ck = std::min(lo[2] + ((c >> 2) & 1), s[2] - 1);
            const auto q = feature_[static_cast<std::size_t>(grid_.offset(ci, cj, ck))];
            const double d2 = (edge_point_[static_cast<std::size_t>(q)] - p).squaredNorm();
            if (d2 < best) {
              best = d2;
              arg = q;
            }
          }
          const auto q = static_cast<std::size_t>(arg);
          const bool polar = !polarity_check_ || sign * edge_grad_[q].dot(nrm) > 0;
          if (std::sqrt(best) <= opt_.range_mm && polar) {
            f[i] = (edge_point_[q] - p).dot(nrm) * nrm;
            found[i] = 1;
            continue;
          }
        }
        if (opt_.balloon_mm != 0.0) f[i] = opt_.balloon_mm * nrm;
      }
    });
  }

  const ImageGeometry* grid() const override { return &grid_; }

private:
  Vec3d index_of(std::int64_t v) const {
    const auto sx = grid_.size[0], sy = grid_.size[1];
    return {static_cast<double>(v % sx), static_cast<double>((v / sx) % sy),
            static_cast<double>(v / (sx * sy))};
  }
  ImageGeometry grid_;
  GradientSearchOptions opt_;
  Mat3d w2i_;
  std::vector<std::int64_t> edge_index_; ///< sorted linear offsets of the edge voxels
  std::vector<Vec3d> edge_point_;        ///< refined world position of each edge
  std::vector<Vec3d> edge_grad_;         ///< world gradient at each edge (zero for a given mask)
  std::vector<std::int32_t> feature_;    ///< per voxel: index of the nearest edge
  bool polarity_check_ = true;
};

} // namespace

std::pair<IntensityModel, IntensityModel> estimate_region_models(const Image<float>& image,
                                                                 const SimplexMesh& mesh,
                                                                 double band_mm) {
  if (!(band_mm > 0) || !std::isfinite(band_mm))
    throw ParameterError("region force: the estimation band must be > 0 mm");
  const Image<std::uint8_t> in = voxelize(mesh.to_triangles(), image.geometry());
  const auto N = in.count();
  std::int64_t nin = 0;
  for (std::int64_t v = 0; v < N; ++v) nin += in[v] != 0;
  if (nin == 0 || nin == N)
    throw InputError("region force: the mesh must have voxels of the image both inside and "
                     "outside it to estimate the intensity models");
  std::vector<std::uint8_t> site_in(static_cast<std::size_t>(N)), site_out(static_cast<std::size_t>(N));
  for (std::int64_t v = 0; v < N; ++v) {
    site_in[static_cast<std::size_t>(v)] = in[v] != 0;
    site_out[static_cast<std::size_t>(v)] = in[v] == 0;
  }
  const auto d_to_in = squared_distance_to_sites(image.geometry(), site_in);   // for outside voxels
  const auto d_to_out = squared_distance_to_sites(image.geometry(), site_out); // for inside voxels
  const double b2 = band_mm * band_mm;
  std::vector<double> x;
  std::vector<std::uint8_t> side;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (std::int64_t v = 0; v < N; ++v) {
    const auto u = static_cast<std::size_t>(v);
    const double val = image[v];
    if (!std::isfinite(val)) continue;
    lo = std::min(lo, val);
    hi = std::max(hi, val);
    const std::uint8_t sd = in[v] != 0 ? 0 : 1;
    if ((sd == 0 ? d_to_out[u] : d_to_in[u]) > b2) continue;
    x.push_back(val);
    side.push_back(sd);
  }
  double s[2] = {0, 0}, s2[2] = {0, 0};
  std::int64_t c[2] = {0, 0};
  for (std::size_t k = 0; k < x.size(); ++k) {
    s[side[k]] += x[k];
    s2[side[k]] += x[k] * x[k];
    ++c[side[k]];
  }
  if (c[0] < 2 || c[1] < 2)
    throw InputError("region force: too few voxels in the interior/exterior band of the mesh");
  const double floor_sigma = std::max(1e-6 * (hi - lo), 1e-12);
  IntensityModel m[2];
  double w[2] = {0.5, 0.5};
  for (int k = 0; k < 2; ++k) {
    const double mean = s[k] / static_cast<double>(c[k]);
    const double var = std::max(0.0, s2[k] / static_cast<double>(c[k]) - mean * mean);
    m[k] = {mean, std::max(std::sqrt(var), floor_sigma)};
  }
  if (std::abs(m[0].mean - m[1].mean) < 1e-3 * std::max(m[0].sigma, m[1].sigma)) {
    // Bands alike: start from the lower and upper quartiles of all samples instead.
    std::vector<double> y = x;
    std::sort(y.begin(), y.end());
    const double sd = std::max(0.25 * (y[3 * y.size() / 4] - y[y.size() / 4]), floor_sigma);
    m[0] = {y[3 * y.size() / 4], sd};
    m[1] = {y[y.size() / 4], sd};
  }
  // EM on the two-Gaussian mixture (deterministic sequential sums).
  double inner_mass[2] = {0, 0};
  for (int it = 0; it < 30; ++it) {
    double R[2] = {0, 0}, S[2] = {0, 0}, S2[2] = {0, 0};
    inner_mass[0] = inner_mass[1] = 0;
    for (std::size_t k = 0; k < x.size(); ++k) {
      double p[2];
      for (int j = 0; j < 2; ++j) {
        const double z = (x[k] - m[j].mean) / m[j].sigma;
        p[j] = w[j] / m[j].sigma * std::exp(-0.5 * z * z);
      }
      const double tot = p[0] + p[1];
      const double r0 = tot > 0 ? p[0] / tot : (std::abs(x[k] - m[0].mean) < std::abs(x[k] - m[1].mean) ? 1.0 : 0.0);
      const double r[2] = {r0, 1.0 - r0};
      for (int j = 0; j < 2; ++j) {
        R[j] += r[j];
        S[j] += r[j] * x[k];
        S2[j] += r[j] * x[k] * x[k];
        if (side[k] == 0) inner_mass[j] += r[j];
      }
    }
    for (int j = 0; j < 2; ++j) {
      if (R[j] < 1.0) continue; // an emptied component keeps its parameters
      const double mean = S[j] / R[j];
      m[j] = {mean, std::max(std::sqrt(std::max(0.0, S2[j] / R[j] - mean * mean)), floor_sigma)};
      w[j] = R[j] / static_cast<double>(x.size());
    }
  }
  if (inner_mass[1] > inner_mass[0]) std::swap(m[0], m[1]);
  return {m[0], m[1]};
}

ExternalForceKind parse_external_force(std::string_view n) {
  if (n == "gradient") return ExternalForceKind::gradient;
  if (n == "region") return ExternalForceKind::region;
  if (n == "distance") return ExternalForceKind::distance;
  throw ParameterError("--external-force: unknown value '" + std::string(n) +
                       "' (allowed: gradient, region, distance)");
}

std::unique_ptr<ExternalForce> make_external_force(const Image<float>& image,
                                                   const SimplexMesh& mesh,
                                                   const ExternalForceOptions& opt) {
  if (!(opt.sigma_mm > 0) || !std::isfinite(opt.sigma_mm))
    throw ParameterError("--sigma: must be > 0 mm");
  if (image.geometry().dimension < 3 || image.size(2) < 2)
    throw InputError("external force: the image must be 3D");
  check_line_options(opt.search);
  if (opt.kind != ExternalForceKind::distance) // before the filtering, which takes a while
    check_search_steps(opt.search.range_mm, opt.search.step_mm > 0
                                                ? opt.search.step_mm
                                                : 0.5 * image.geometry().spacing.minCoeff());
  switch (opt.kind) {
  case ExternalForceKind::gradient: {
    const VectorImage grad = gradient(image.cview(), {.sigma_mm = opt.sigma_mm});
    const bool window = std::isfinite(opt.search.window_low) || std::isfinite(opt.search.window_high);
    GradientSearchOptions so = opt.search;
    if (window && so.window_offset_mm == 0) so.window_offset_mm = 2.0 * opt.sigma_mm;
    return std::make_unique<GradientSearch>(
        grad.c[0], grad.c[1], grad.c[2], so,
        window ? gaussian(image.cview(), {.sigma_mm = opt.sigma_mm}) : Image<float>());
  }
  case ExternalForceKind::region: {
    const auto& r = opt.region;
    if (!(r.band_mm >= 0) || !std::isfinite(r.band_mm))
      throw ParameterError("region force: the band must be >= 0 mm");
    for (const auto* m : {&r.inside, &r.outside})
      if (*m && (!std::isfinite((*m)->mean) || !((*m)->sigma > 0) || !std::isfinite((*m)->sigma)))
        throw ParameterError("--inside/--outside: need a finite mean and a standard deviation > 0");
    IntensityModel in{}, out{};
    if (r.inside && r.outside) {
      in = *r.inside;
      out = *r.outside;
    } else {
      const auto est = estimate_region_models(image, mesh, r.band_mm > 0 ? r.band_mm : opt.search.range_mm);
      in = r.inside ? *r.inside : est.first;
      out = r.outside ? *r.outside : est.second;
    }
    if (std::abs(in.mean - out.mean) < 1e-3 * std::min(in.sigma, out.sigma))
      throw InputError("region force: the inside and outside intensity models are "
                       "indistinguishable (means " +
                       error_number(in.mean) + " and " + error_number(out.mean) + ")");
    return std::make_unique<RegionSearch>(gaussian(image.cview(), {.sigma_mm = opt.sigma_mm}), in,
                                          out, opt.search);
  }
  case ExternalForceKind::distance:
    return std::make_unique<DistanceSearch>(image, opt.sigma_mm, opt.search, opt.distance.edges);
  }
  throw ParameterError("--external-force: unknown kind");
}

} // namespace anatomesh
