#include "anatomesh/deform/simplex_forces.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/filters.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace anatomesh {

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

void internal_forces(const SimplexMesh& mesh, const SimplexGeometry& g, const Neighborhoods& nbh,
                     const InternalForceOptions& opt, const SimplexReference* ref,
                     std::vector<Vec3d>& f) {
  const bool shape = opt.regularity == Regularity::shape;
  const bool memory = shape || opt.shape_memory;
  const auto n = static_cast<std::int64_t>(mesh.vertex_count());
  if (memory && (ref == nullptr || ref->eps.size() != mesh.vertex_count() ||
                 ref->phi.size() != mesh.vertex_count()))
    throw ParameterError("shape memory / shape prior needs a reference with one entry per vertex");
  f.resize(static_cast<std::size_t>(n));
  parallel_for(0, n, 4096, [&](std::int64_t b, std::int64_t e) {
    for (auto ii = b; ii < e; ++ii) {
      const auto i = static_cast<std::size_t>(ii);
      const auto& nb = mesh.neighbors[i];
      const Vec3d& P = mesh.points[i];
      const Vec3d& a = mesh.points[static_cast<std::size_t>(nb[0])];
      const Vec3d& bb = mesh.points[static_cast<std::size_t>(nb[1])];
      const Vec3d& c = mesh.points[static_cast<std::size_t>(nb[2])];
      const Vec3d eps_ref = memory ? ref->eps[i] : Vec3d::Constant(1.0 / 3.0);
      const Vec3d Ft = eps_ref[0] * a + eps_ref[1] * bb + eps_ref[2] * c; // reference foot
      if (g.r[i] <= 0.0) { // degenerate neighbours: only pull towards the reference foot
        f[i] = Ft - P;
        continue;
      }
      const Vec3d& nrm = g.normal[i];
      if (shape) {
        // Exact reference point F̃ + L(r, d̃, φ⁰) n (ALGORITHMS §5 "which d?").
        const double dt = (Ft - g.center[i]).norm();
        f[i] = Ft + simplex_height(g.r[i], dt, ref->phi[i]) * nrm - P;
        continue;
      }
      const Vec3d f_tg = Ft - g.foot[i];
      double phi_star = 0.0;
      switch (opt.regularity) {
      case Regularity::c0:
        f[i] = f_tg;
        continue;
      case Regularity::c1: phi_star = 0.0; break;
      case Regularity::c2:
      case Regularity::g2: {
        double sum = 0;
        const auto o0 = nbh.offsets[i], o1 = nbh.offsets[i + 1];
        for (auto k = o0; k < o1; ++k) {
          const auto j = static_cast<std::size_t>(nbh.items[static_cast<std::size_t>(k)]);
          sum += opt.regularity == Regularity::c2 ? g.phi[j] : g.H[j];
        }
        const double mean = o1 > o0 ? sum / (o1 - o0) : 0.0;
        if (opt.regularity == Regularity::c2) {
          phi_star = mean;
        } else {
          phi_star = std::asin(std::clamp(g.r[i] * mean, -1.0, 1.0));
          // Keep the branch of φ: |φ*| > π/2 when |φ| > π/2.
          if (std::cos(g.phi[i]) < 0) phi_star = (phi_star >= 0 ? M_PI : -M_PI) - phi_star;
        }
        break;
      }
      case Regularity::shape: break;
      }
      const double L = simplex_height(g.r[i], g.d[i], phi_star);
      f[i] = f_tg + (L - g.h[i]) * nrm;
    }
  });
}

GradientSearch::GradientSearch(Image<float> gx, Image<float> gy, Image<float> gz,
                               GradientSearchOptions opt)
    : grid_(gx.geometry()), opt_(opt) {
  if (!gx.geometry().same_grid(gy.geometry()) || !gx.geometry().same_grid(gz.geometry()))
    throw ParameterError("gradient components are on different grids");
  if (!(opt_.range_mm > 0) || !std::isfinite(opt_.range_mm))
    throw ParameterError("--range: must be positive (mm)");
  if (!(opt_.min_cos >= 0 && opt_.min_cos < 1))
    throw ParameterError("gradient search: min_cos must be in [0, 1)");
  if (!std::isfinite(opt_.balloon_mm)) throw ParameterError("--balloon: must be finite");
  world_to_index_ = grid_.spacing.cwiseInverse().asDiagonal() * grid_.direction.transpose();
  g_.resize(static_cast<std::size_t>(gx.count()));
  double mx = 0;
  for (std::int64_t i = 0; i < gx.count(); ++i) {
    g_[static_cast<std::size_t>(i)] = Eigen::Vector3f(gx[i], gy[i], gz[i]);
    mx = std::max(mx, static_cast<double>(g_[static_cast<std::size_t>(i)].norm()));
  }
  if (opt_.step_mm <= 0) opt_.step_mm = 0.5 * grid_.spacing.minCoeff();
  if (opt_.threshold <= 0) opt_.threshold = 0.1 * mx;
}

bool GradientSearch::sample_index(const Vec3d& x, Vec3d& grad) const {
  const auto& s = grid_.size;
  const bool flat = s[2] == 1;
  if (!(x[0] >= 0 && x[1] >= 0 && x[0] <= static_cast<double>(s[0] - 1) &&
        x[1] <= static_cast<double>(s[1] - 1)))
    return false;
  if (!flat && !(x[2] >= 0 && x[2] <= static_cast<double>(s[2] - 1))) return false;
  const auto i0 = std::min<std::int64_t>(static_cast<std::int64_t>(x[0]), std::max<std::int64_t>(s[0] - 2, 0));
  const auto j0 = std::min<std::int64_t>(static_cast<std::int64_t>(x[1]), std::max<std::int64_t>(s[1] - 2, 0));
  const auto k0 = flat ? 0 : std::min<std::int64_t>(static_cast<std::int64_t>(x[2]), std::max<std::int64_t>(s[2] - 2, 0));
  const float fx = static_cast<float>(x[0] - static_cast<double>(i0));
  const float fy = static_cast<float>(x[1] - static_cast<double>(j0));
  const float fz = flat ? 0.f : static_cast<float>(x[2] - static_cast<double>(k0));
  const std::int64_t dx = s[0] > 1 ? 1 : 0, dy = s[1] > 1 ? s[0] : 0, dz = flat ? 0 : s[0] * s[1];
  const auto* p = g_.data() + (k0 * s[1] + j0) * s[0] + i0;
  const Eigen::Vector3f c00 = p[0] * (1 - fx) + p[dx] * fx;
  const Eigen::Vector3f c10 = p[dy] * (1 - fx) + p[dy + dx] * fx;
  const Eigen::Vector3f c01 = p[dz] * (1 - fx) + p[dz + dx] * fx;
  const Eigen::Vector3f c11 = p[dz + dy] * (1 - fx) + p[dz + dy + dx] * fx;
  const Eigen::Vector3f v = (c00 * (1 - fy) + c10 * fy) * (1 - fz) + (c01 * (1 - fy) + c11 * fy) * fz;
  grad = v.cast<double>();
  return true;
}

void GradientSearch::compute(const SimplexMesh& mesh, const SimplexGeometry& g,
                             std::vector<Vec3d>& f, std::vector<std::uint8_t>& found) const {
  const auto n = static_cast<std::int64_t>(mesh.vertex_count());
  f.assign(static_cast<std::size_t>(n), Vec3d::Zero());
  found.assign(static_cast<std::size_t>(n), 0);
  const int K = static_cast<int>(std::ceil(opt_.range_mm / opt_.step_mm));
  const double sign = opt_.polarity == Polarity::bright ? -1.0 : 1.0; // expected sgn(g·n)
  parallel_for(0, n, 1024, [&](std::int64_t b, std::int64_t e) {
    std::vector<double> mag(static_cast<std::size_t>(2 * K + 3), -1.0);
    std::vector<std::uint8_t> ok(static_cast<std::size_t>(2 * K + 3), 0);
    for (auto ii = b; ii < e; ++ii) {
      const auto i = static_cast<std::size_t>(ii);
      const Vec3d& nrm = g.normal[i];
      if (nrm.squaredNorm() < 0.5) continue;
      // Sample the whole line once (k = −K−1 .. K+1) in index space, then scan nearest-first.
      const Vec3d x0 = world_to_index_ * (mesh.points[i] - grid_.origin);
      const Vec3d dxk = world_to_index_ * (opt_.step_mm * nrm);
      for (int k = -K - 1; k <= K + 1; ++k) {
        Vec3d gr;
        const auto idx = static_cast<std::size_t>(k + K + 1);
        if (!sample_index(x0 + static_cast<double>(k) * dxk, gr)) {
          mag[idx] = -1.0;
          ok[idx] = 0;
          continue;
        }
        const double m = gr.norm();
        const double gn = gr.dot(nrm);
        mag[idx] = m;
        ok[idx] = m > opt_.threshold && sign * gn > 0 && std::abs(gn) > opt_.min_cos * m;
      }
      for (int step = 0; step <= 2 * K; ++step) {
        const int k = (step % 2 == 1) ? (step + 1) / 2 : -(step / 2); // 0, 1, −1, 2, −2, ...
        const auto idx = static_cast<std::size_t>(k + K + 1);
        if (!ok[idx]) continue;
        const double m0 = mag[idx - 1], m1 = mag[idx], m2 = mag[idx + 1];
        if (m1 < m0 || m1 < m2) continue; // not a local maximum of |g| along the line
        double off = 0.0;
        const double den = m0 - 2 * m1 + m2;
        if (m0 >= 0 && m2 >= 0 && den < 0) off = std::clamp(0.5 * (m0 - m2) / den, -0.5, 0.5);
        f[i] = ((k + off) * opt_.step_mm) * nrm;
        found[i] = 1;
        break;
      }
      if (!found[i] && opt_.balloon_mm != 0.0) f[i] = opt_.balloon_mm * nrm;
    }
  });
}

ExternalForceKind parse_external_force(std::string_view n) {
  if (n == "gradient") return ExternalForceKind::gradient;
  if (n == "region") return ExternalForceKind::region;
  if (n == "distance") return ExternalForceKind::distance;
  throw ParameterError("--external-force: unknown value '" + std::string(n) +
                       "' (allowed: gradient, region, distance)");
}

std::unique_ptr<ExternalForce> make_external_force(const Image<float>& image,
                                                   const SimplexMesh& /*mesh*/,
                                                   const ExternalForceOptions& opt) {
  if (!(opt.sigma_mm > 0) || !std::isfinite(opt.sigma_mm))
    throw ParameterError("--sigma: must be > 0 mm");
  switch (opt.kind) {
  case ExternalForceKind::gradient: {
    const VectorImage grad = gradient(image.cview(), {.sigma_mm = opt.sigma_mm});
    return std::make_unique<GradientSearch>(grad.c[0], grad.c[1], grad.c[2], opt.search);
  }
  case ExternalForceKind::region:
  case ExternalForceKind::distance: break;
  }
  throw ParameterError("--external-force: only 'gradient' is available in this build");
}

} // namespace anatomesh
