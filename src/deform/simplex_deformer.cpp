#include "anatomesh/deform/simplex_deformer.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/deform/simplex_collision.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "deform/detail/internal_forces.hpp"
#include "deform/detail/simd2.hpp"

#include <Eigen/IterativeLinearSolvers>
#include <Eigen/SparseCore>

#include <algorithm>
#include <cmath>
#include <string>

namespace anatomesh {

Scheme parse_scheme(std::string_view n) {
  if (n == "explicit") return Scheme::explicit_euler;
  if (n == "implicit-damping") return Scheme::implicit_damping;
  if (n == "semi-implicit") return Scheme::semi_implicit;
  throw ParameterError("--scheme: unknown value '" + std::string(n) +
                       "' (allowed: explicit, implicit-damping, semi-implicit)");
}

std::vector<DeformStage> parse_schedule(std::string_view text) {
  std::vector<DeformStage> out;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const auto comma = text.find(',', pos);
    const auto item = text.substr(pos, comma == std::string_view::npos ? text.npos : comma - pos);
    if (item == "local") {
      if (!out.empty() && out.back().transform) {
        const auto cls = *out.back().transform;
        out.push_back({cls, 0.3});
        out.push_back({cls, 0.6});
      }
      out.push_back({std::nullopt, 1.0});
    } else {
      out.push_back({parse_transform_class(item), 0.0});
    }
    if (comma == std::string_view::npos) break;
    pos = comma + 1;
  }
  if (out.empty()) throw ParameterError("--schedule: empty");
  return out;
}

namespace {
/// The axis to number vertices along (see the header): the world direction of the slowest
/// memory axis of `grid` that has more than one sample, or the longest side of the mesh's
/// bounding box.
Vec3d locality_axis(const SimplexMesh& mesh, const ImageGeometry* grid) {
  if (grid != nullptr)
    for (int a = 2; a >= 0; --a)
      if (grid->size[static_cast<std::size_t>(a)] > 1) return grid->direction.col(a);
  const Bounds b = point_bounds(mesh.points);
  if (b.empty) return Vec3d::UnitZ(); // no finite point
  Vec3d axis = Vec3d::Zero();
  Eigen::Index longest = 0;
  (b.max - b.min).maxCoeff(&longest);
  axis[longest] = 1.0;
  return axis;
}
} // namespace

SimplexDeformer::SimplexDeformer(SimplexMesh mesh, const ExternalForce* search,
                                 SimplexDeformOptions opt)
    : out_(std::move(mesh)), search_(search), opt_(std::move(opt)) {
  if (out_.vertex_count() < 4) throw ParameterError("simplex mesh: fewer than 4 vertices");
  if (!(opt_.alpha > 0) || !std::isfinite(opt_.alpha) || opt_.alpha > 1e3)
    throw ParameterError("--alpha: must be in (0, 1000]");
  if (opt_.scheme != Scheme::semi_implicit && opt_.alpha >= 2.0)
    throw ParameterError("--alpha: must be below 2 for the explicit schemes (stability bound "
                         "alpha < 2 - damping); use --scheme semi-implicit for stiffer models");
  if (!(opt_.beta >= 0 && opt_.beta <= 1)) throw ParameterError("--beta: must be in [0, 1]");
  if (!(opt_.damping >= 0 && opt_.damping <= 1))
    throw ParameterError("--damping: must be in [0, 1]");
  if (opt_.iterations < 1 || opt_.iterations > 1000000)
    throw ParameterError("--iterations: must be in [1, 1000000]");
  if (!(opt_.max_step_mm > 0)) throw ParameterError("max step must be positive (mm)");
  if (opt_.collision_halvings < 0 || opt_.collision_halvings > 30)
    throw ParameterError("collision halvings: must be in [0, 30]");
  if (!(opt_.tolerance_mm >= 0) || !(opt_.mean_tolerance_mm >= 0))
    throw ParameterError("--tolerance: must be >= 0 mm");
  if (opt_.schedule.empty()) throw ParameterError("--schedule: empty");
  for (const auto& s : opt_.schedule)
    if (!(s.locality >= 0 && s.locality <= 1)) throw ParameterError("--locality: must be in [0, 1]");
  order_ = order_along(out_, locality_axis(out_, search_ != nullptr ? search_->grid() : nullptr));
  mesh_ = out_.permuted(order_);
  nbh_ = Neighborhoods::build(mesh_, opt_.rigidity);
  prev_ = mesh_.points;
  compute_geometry(mesh_, geom_);
  reference_ = SimplexReference::of(geom_);
}

void SimplexDeformer::set_reference(const SimplexReference& ref) {
  const std::size_t n = order_.size();
  if (ref.eps.size() != n || ref.phi.size() != n) {
    reference_ = ref; // the wrong size is reported by the first step, as for any bad reference
    return;
  }
  reference_.eps.resize(n);
  reference_.phi.resize(n);
  for (std::size_t j = 0; j < n; ++j) {
    const auto o = static_cast<std::size_t>(order_[j]);
    reference_.eps[j] = ref.eps[o];
    reference_.phi[j] = ref.phi[o];
  }
}

const SimplexMesh& SimplexDeformer::mesh() const {
  if (out_stale_) {
    for (std::size_t j = 0; j < order_.size(); ++j)
      out_.points[static_cast<std::size_t>(order_[j])] = mesh_.points[j];
    out_stale_ = false;
  }
  return out_;
}

void SimplexDeformer::solve_semi_implicit(const std::vector<Vec3d>& rhs, double a,
                                          std::vector<Vec3d>& out) {
  const auto n = static_cast<int>(mesh_.vertex_count());
  const bool memory =
      opt_.internal.regularity == Regularity::shape || opt_.internal.shape_memory;
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(static_cast<std::size_t>(n) * 4);
  for (int i = 0; i < n; ++i) {
    trip.emplace_back(i, i, 1.0 + a);
    const Vec3d w = memory ? reference_.eps[static_cast<std::size_t>(i)] : Vec3d::Constant(1.0 / 3.0);
    for (int k = 0; k < 3; ++k)
      trip.emplace_back(i, mesh_.neighbors[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)],
                        -a * w[k]);
  }
  Eigen::SparseMatrix<double> M(n, n);
  M.setFromTriplets(trip.begin(), trip.end());
  Eigen::VectorXd x(n), b(n);
  auto solve = [&](auto& solver) {
    solver.setTolerance(1e-10);
    solver.setMaxIterations(200);
    solver.compute(M);
    for (int c = 0; c < 3; ++c) {
      for (int i = 0; i < n; ++i) {
        b[i] = rhs[static_cast<std::size_t>(i)][c];
        x[i] = out[static_cast<std::size_t>(i)][c];
      }
      x = solver.solveWithGuess(b, x);
      for (int i = 0; i < n; ++i) out[static_cast<std::size_t>(i)][c] = x[i];
    }
  };
  if (memory) {
    Eigen::BiCGSTAB<Eigen::SparseMatrix<double>> s;
    solve(s);
  } else {
    Eigen::ConjugateGradient<Eigen::SparseMatrix<double>, Eigen::Lower | Eigen::Upper> s;
    solve(s);
  }
}

namespace {

/// Sums of one chunk of vertices, merged in chunk order (deterministic).
struct ChunkSums {
  double a = 0, b = 0;
  std::int64_t count = 0;
};

constexpr std::int64_t kGrain = 1024;
/// Vertices per chunk of the two passes of a step (explicit and implicit-damping schemes): small
/// enough for the threads to balance the line search's varying cost, and the same in both
/// passes, so that affinity_ runs a chunk's vertices on one thread in both.
constexpr std::int64_t kSweep = 128;

} // namespace

namespace detail {
namespace {
/// p + (nx − p) with the displacement clamped to `max_step` into out; returns its length.
inline double clamped_move(const Vec3d& p, const Vec3d& nx, double max_step, Vec3d& out) {
  Vec3d dp = nx - p;
  const double len = dp.norm();
  if (len > max_step) dp *= max_step / len;
  out = p + dp;
  return std::min(len, max_step);
}
} // namespace

StepLengths explicit_update_range_scalar(const Vec3d* points, const Vec3d* prev, const Vec3d* f_int,
                                         const Vec3d* f_ext, double damping, double alpha,
                                         double beta, double max_step, std::int64_t b,
                                         std::int64_t e, Vec3d* next) {
  StepLengths s;
  for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
    const Vec3d& p = points[i];
    const Vec3d local = alpha * f_int[i] + beta * f_ext[i];
    const Vec3d nx = p + (1 - damping) * (p - prev[i]) + local;
    const double l = clamped_move(p, nx, max_step, next[i]);
    s.sum += l;
    s.max = std::max(s.max, l);
  }
  return s;
}

StepLengths explicit_update_range(const Vec3d* points, const Vec3d* prev, const Vec3d* f_int,
                                  const Vec3d* f_ext, double damping, double alpha, double beta,
                                  double max_step, std::int64_t b, std::int64_t e, Vec3d* next) {
#if defined(__SSE2__)
  using namespace simd2;
  StepLengths s;
  const D2 keep = splat(1 - damping), a = splat(alpha), be = splat(beta), ms = splat(max_step);
  std::int64_t ii = b;
  for (; ii + 1 < e; ii += 2) {
    const auto i = static_cast<std::size_t>(ii);
    const V2 p = load2(points[i], points[i + 1]);
    const V2 local = a * load2(f_int[i], f_int[i + 1]) + be * load2(f_ext[i], f_ext[i + 1]);
    const V2 nx = (p + keep * (p - load2(prev[i], prev[i + 1]))) + local;
    const V2 dp = nx - p;
    const D2 len = _mm_sqrt_pd(squared_norm(dp));
    // dp · (max_step / len) where len > max_step, dp · 1 (itself, exactly) elsewhere
    const D2 clamp = _mm_cmpgt_pd(len, ms);
    const D2 factor =
        _mm_or_pd(_mm_and_pd(clamp, _mm_div_pd(ms, len)), _mm_andnot_pd(clamp, splat(1.0)));
    const V2 out = p + factor * dp;
    store_lane<0>(next[i], out);
    store_lane<1>(next[i + 1], out);
    const D2 l = _mm_min_pd(ms, len); // std::min(len, max_step), NaN included
    const double l0 = _mm_cvtsd_f64(l), l1 = _mm_cvtsd_f64(_mm_unpackhi_pd(l, l));
    s.sum += l0;
    s.sum += l1;
    s.max = std::max(s.max, l0);
    s.max = std::max(s.max, l1);
  }
  if (ii < e) {
    const StepLengths t = explicit_update_range_scalar(points, prev, f_int, f_ext, damping, alpha,
                                                       beta, max_step, ii, e, next);
    s.sum += t.sum;
    s.max = std::max(s.max, t.max);
  }
  return s;
#else
  return explicit_update_range_scalar(points, prev, f_int, f_ext, damping, alpha, beta, max_step, b,
                                      e, next);
#endif
}

} // namespace detail

DeformIteration SimplexDeformer::step() {
  const DeformStage& st = opt_.schedule[std::min(stage_, opt_.schedule.size() - 1)];
  const auto n = mesh_.vertex_count();
  const auto ni = static_cast<std::int64_t>(n);
  InternalForceOptions iopt = opt_.internal;
  const bool semi = opt_.scheme == Scheme::semi_implicit;
  if (semi && iopt.regularity == Regularity::shape) iopt.shape_memory = true;
  detail::check_internal_options(mesh_, iopt, &reference_);
  const double lambda = st.transform ? st.locality : 1.0;
  const bool global = st.transform.has_value();
  const bool per_vertex = search_ != nullptr && search_->per_vertex();
  // Without a global fit between them, the two passes of an explicit or implicit-damping step
  // run in one parallel region (parallel_phases): one fork and join per step instead of two.
  const bool one_region = per_vertex && !semi && !global;
  geom_.resize(n);
  f_ext_.resize(n);
  found_.resize(n);
  f_int_.resize(n);
  next_.resize(n);

  DeformIteration rec;
  rec.iteration = static_cast<int>(trace_.size());
  rec.stage = static_cast<int>(stage_);
  // Sums over the vertices that found a boundary, for one chunk (merged in chunk order).
  const auto found_sums = [&](std::int64_t b, std::int64_t e, ChunkSums& c) {
    for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i)
      if (found_[i]) {
        ++c.count;
        c.a += f_ext_[i].squaredNorm();
      }
  };
  // Geometry and external force in one pass, chunk by chunk: a vertex's search needs only its
  // own normal, just computed and still in cache. Chunks of 128 balance the search's varying
  // cost between threads.
  const auto geometry_and_search = [&](std::int64_t b, std::int64_t e) {
    detail::geometry_range(mesh_, geom_, b, e);
    search_->compute_range(mesh_, geom_, b, e, f_ext_.data(), found_.data());
  };

  Mat4d T = Mat4d::Identity(); // the global fit; with fewer than 4 found vertices T(p) − p = 0
  auto force_of = [&](std::size_t i) -> Vec3d {
    const Vec3d local = opt_.alpha * f_int_[i] + opt_.beta * f_ext_[i];
    if (!global) return local;
    const Vec3d glob = apply_transform(T, mesh_.points[i]) - mesh_.points[i];
    return Vec3d(lambda * local + (1 - lambda) * glob);
  };
  const double c = opt_.damping;
  const bool expl = opt_.scheme == Scheme::explicit_euler;
  const double gamma = 1 - c;
  const double inv_2mg = 1.0 / (2 - gamma); // multiplied per vertex: one division, not three
  const double mstep = opt_.max_step_mm;
  // Clamps the displacement of vertex i to the max step; returns its length.
  const auto clamp_step = [&](std::size_t i, const Vec3d& nx, Vec3d& out) {
    return detail::clamped_move(mesh_.points[i], nx, mstep, out);
  };
  struct Both {
    ChunkSums found, moved;
  };
  // The sweep of one chunk (explicit and implicit damping): its internal forces, then its update
  // into next_ (the internal force reads the neighbours' current positions, so nothing is
  // overwritten before the sweep ends: synchronous, Jacobi).
  const auto sweep = [&](std::int64_t b, std::int64_t e) {
    Both s;
    found_sums(b, e, s.found);
    detail::internal_forces_range(mesh_, geom_, nbh_, iopt, &reference_, b, e, f_int_.data());
    if (expl && !global) { // the common case, two vertices at a time
      const detail::StepLengths u = detail::explicit_update_range(
          mesh_.points.data(), prev_.data(), f_int_.data(), f_ext_.data(), c, opt_.alpha, opt_.beta,
          mstep, b, e, next_.data());
      s.moved.a = u.sum;
      s.moved.b = u.max;
      return s;
    }
    for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
      const Vec3d& p = mesh_.points[i];
      const Vec3d nx = expl ? Vec3d(p + (1 - c) * (p - prev_[i]) + force_of(i))
                            : Vec3d(((3 - gamma) * p - prev_[i] + force_of(i)) * inv_2mg);
      const double l = clamp_step(i, nx, next_[i]);
      s.moved.a += l;
      s.moved.b = std::max(s.moved.b, l);
    }
    return s;
  };
  // The trace's sums of the chunks, merged in chunk order.
  const auto merge = [](Both x, const Both& y) {
    x.found.a += y.found.a;
    x.found.count += y.found.count;
    x.moved.a += y.moved.a;
    x.moved.b = std::max(x.moved.b, y.moved.b);
    return x;
  };

  ChunkSums found, moved;
  if (one_region) {
    const std::int64_t chunks = (ni + kSweep - 1) / kSweep;
    std::vector<Both> parts(static_cast<std::size_t>(chunks));
    parallel_phases(0, ni, kSweep, 2, [&](int phase, std::int64_t b, std::int64_t e) {
      if (phase == 0)
        geometry_and_search(b, e);
      else
        parts[static_cast<std::size_t>(b / kSweep)] = sweep(b, e);
    });
    Both both;
    for (const Both& part : parts)
      both = merge(both, part);
    found = both.found;
    moved = both.moved;
  } else {
    if (per_vertex) {
      parallel_for(0, ni, kSweep, geometry_and_search, affinity_.get());
    } else if (search_ != nullptr) {
      compute_geometry(mesh_, geom_);
      search_->compute(mesh_, geom_, f_ext_, found_);
    } else {
      compute_geometry(mesh_, geom_);
      f_ext_.assign(n, Vec3d::Zero());
      found_.assign(n, 0);
    }
  }

  // Global fit on the vertices that found a boundary (targets c_i = p_i + f_ext,i).
  double residual = 0;
  if (global) {
    from_.clear();
    to_.clear();
    for (std::size_t i = 0; i < n; ++i)
      if (found_[i]) {
        from_.push_back(mesh_.points[i]);
        to_.push_back(mesh_.points[i] + f_ext_[i]);
      }
    if (from_.size() >= 4) {
      try {
        rec.transform = fit_transform(*st.transform, from_, to_);
      } catch (const InputError&) {
        rec.transform = Mat4d::Identity();
      }
      for (std::size_t k = 0; k < from_.size(); ++k)
        residual += (apply_transform(rec.transform, from_[k]) - to_[k]).squaredNorm();
    }
  }
  T = rec.transform;

  if (!semi) {
    if (!one_region) {
      const Both both = parallel_reduce(0, ni, kSweep, Both{}, sweep, merge, affinity_.get());
      found = both.found;
      moved = both.moved;
    }
    prev_.swap(mesh_.points); // prev_ = the positions of this iteration
    mesh_.points.swap(next_); // points = the new ones; next_ is scratch again
  } else {
    internal_forces(mesh_, geom_, nbh_, iopt, &reference_, f_int_);
    found = parallel_reduce(
        0, ni, kGrain, ChunkSums{},
        [&](std::int64_t b, std::int64_t e) {
          ChunkSums cs;
          found_sums(b, e, cs);
          return cs;
        },
        [](ChunkSums x, const ChunkSums& y) {
          x.a += y.a;
          x.count += y.count;
          return x;
        });
    // f_int = (W − I)p + L* n: the linear part goes to the left-hand side.
    const bool memory = iopt.shape_memory || iopt.regularity == Regularity::shape;
    rhs_.resize(n);
    parallel_for(0, ni, kGrain, [&](std::int64_t b, std::int64_t e) {
      for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
        const auto& nb = mesh_.neighbors[i];
        const Vec3d w = memory ? reference_.eps[i] : Vec3d::Constant(1.0 / 3.0);
        const Vec3d Wp = w[0] * mesh_.points[static_cast<std::size_t>(nb[0])] +
                         w[1] * mesh_.points[static_cast<std::size_t>(nb[1])] +
                         w[2] * mesh_.points[static_cast<std::size_t>(nb[2])];
        const Vec3d g_nl = f_int_[i] - (Wp - mesh_.points[i]);
        const Vec3d local = opt_.alpha * g_nl + opt_.beta * f_ext_[i];
        const Vec3d glob = global ? Vec3d(apply_transform(T, mesh_.points[i]) - mesh_.points[i])
                                  : Vec3d::Zero();
        rhs_[i] = mesh_.points[i] + (1 - c) * (mesh_.points[i] - prev_[i]) +
                  (global ? Vec3d(lambda * local + (1 - lambda) * glob) : local);
      }
    });
    std::copy(mesh_.points.begin(), mesh_.points.end(), next_.begin()); // warm start
    solve_semi_implicit(rhs_, lambda * opt_.alpha, next_);
    // Clamp the displacement and commit: every vertex reads only its own position and solution.
    moved = parallel_reduce(
        0, ni, kGrain, ChunkSums{},
        [&](std::int64_t b, std::int64_t e) {
          ChunkSums cs;
          for (auto i = static_cast<std::size_t>(b); i < static_cast<std::size_t>(e); ++i) {
            Vec3d nx;
            const double l = clamp_step(i, next_[i], nx);
            prev_[i] = mesh_.points[i];
            mesh_.points[i] = nx;
            cs.a += l;
            cs.b = std::max(cs.b, l);
          }
          return cs;
        },
        [](ChunkSums x, const ChunkSums& y) {
          x.a += y.a;
          x.b = std::max(x.b, y.b);
          return x;
        });
  }
  // Self-intersection prevention (simplex_collision.hpp): step halving against this
  // iteration's positions (prev_); the displacement statistics then follow the limited moves.
  if (opt_.prevent_self_intersection) {
    const CollisionLimit cl = limit_self_intersections(mesh_, prev_, opt_.collision_halvings);
    rec.collisions_halved = cl.halved;
    rec.collisions_frozen = cl.frozen;
    if (cl.halved + cl.frozen > 0) {
      moved = ChunkSums{};
      for (std::size_t i = 0; i < n; ++i) {
        const double l = (mesh_.points[i] - prev_[i]).norm();
        moved.a += l;
        moved.b = std::max(moved.b, l);
      }
    }
  }
  const auto nfound = static_cast<std::size_t>(found.count);
  rec.found_fraction = n ? static_cast<double>(nfound) / static_cast<double>(n) : 0.0;
  rec.external_energy = nfound ? found.a / static_cast<double>(nfound) : 0.0;
  const double mx = moved.b;
  rec.mean_displacement_mm = n ? moved.a / static_cast<double>(n) : 0.0;
  rec.max_displacement_mm = mx;
  trace_.push_back(rec);
  out_stale_ = true;

  // Stage control.
  ++stage_iter_;
  const bool final_stage = stage_ + 1 >= opt_.schedule.size();
  if (!final_stage) {
    const bool settled = last_residual_ >= 0 &&
                         std::abs(residual - last_residual_) <= 1e-3 * std::max(last_residual_, 1e-12);
    last_residual_ = residual;
    if (settled || stage_iter_ >= opt_.stage_iterations) {
      ++stage_;
      stage_iter_ = 0;
      last_residual_ = -1;
    }
  } else {
    const bool quiet = mx < opt_.tolerance_mm ||
                       (opt_.mean_tolerance_mm > 0 && rec.mean_displacement_mm < opt_.mean_tolerance_mm);
    quiet_iters_ = quiet ? quiet_iters_ + 1 : 0;
    if (quiet_iters_ >= 3) converged_ = true;
  }
  return rec;
}

bool SimplexDeformer::run(Progress& progress) {
  int global_budget = 0;
  for (std::size_t s = 0; s + 1 < opt_.schedule.size(); ++s) global_budget += opt_.stage_iterations;
  const int total = global_budget + opt_.iterations;
  int final_iters = 0;
  while (!converged_) {
    const bool final_stage = stage_ + 1 >= opt_.schedule.size();
    if (final_stage && final_iters >= opt_.iterations) break;
    step();
    if (final_stage) ++final_iters;
    progress.report(static_cast<double>(trace_.size()) / total, "deform");
  }
  return converged_;
}

} // namespace anatomesh
