// 2-simplex mesh deformation against ITK's DeformableSimplexMesh3DBalloonForceFilter in the same
// run, on a 256³ ellipsoid phantom (1 mm voxels, origin 0: ITK's filter accepts nothing else),
// with about 2k, 10k and 40k vertices and 1 or 2 threads (anatomesh::set_threads; ITK's filter
// is single-threaded whatever the pool size).
//
// Both start from the same mesh: the dual of a geodesic sphere of frequency f (20 f² simplex
// vertices: f = 10, 22, 45 give 2000, 9680, 40500), copied vertex by vertex into an
// itk::SimplexMesh with the same neighbour order. Each benchmark iteration runs ours and then
// ITK's (interleaved, so that load from the other engineers' processes hits both alike); the
// counters are medians over the iterations:
//  - PerIteration: 20 deformation iterations of each, from the initial sphere;
//    ours_ms_it, itk_ms_it = milliseconds per iteration, ratio = itk / ours (> 1: we are faster),
//    ratio_paired = the median of the ratios of each pair (ours and ITK timed back to back; a
//    small mesh runs several pairs per benchmark iteration, `pairs` in all).
//    Our external force is a line search (±3 mm, 15 samples per vertex), ITK's one gradient
//    lookup; PerIterationShortRange runs ours with ±0.5 mm (5 samples) to compare like with like.
//  - Convergence: ours runs until its stopping rule holds (mean displacement < 0.02 mm for 3
//    iterations; at most 400), ITK runs the same number of iterations (it has no stopping rule);
//    ours_s, itk_s, iterations, ratio, and the Dice of both against the exact labels.
//  - ConvergedSearch: ours only, the CPU µs of one gradient line search over the converged mesh
//    (every vertex on the boundary: the search's late-iteration cost).
//  - ThreadSpeedup: ours only, 1 against 2 threads, and the ceiling that two independent
//    single-threaded copies running at once set on this machine (see there).
//  - Phases: ours only, the CPU ms of each phase of a step (geometry, internal, external force)
//    and of a whole step, to see where an iteration's time goes.
// Wall seconds and process CPU seconds (ours_cpu_*, itk_cpu_*, cpu_ratio) are both reported: on
// the shared 2-core machine the wall figures swing by 2-5x with the other engineers' builds,
// while at one thread the CPU figures are steady (at two threads ours_cpu sums both threads).
// The image pre-processing (our Gaussian gradient; ITK's edge map and its gradient) is done once,
// outside the timings.
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/deform/simplex_deformer.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "anatomesh/mesh/voxelize.hpp"

#include "bench_support.hpp"
#include "support/itk_bridge.hpp"
#include "support/itk_simplex.hpp"

#include <benchmark/benchmark.h>
#include <itkDefaultDynamicMeshTraits.h>
#include <itkDeformableSimplexMesh3DBalloonForceFilter.h>
#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkGradientRecursiveGaussianImageFilter.h>
#include <itkMultiThreaderBase.h>
#include <itkSigmoidImageFilter.h>
#include <itkSimplexMesh.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <ctime>
#include <map>
#include <memory>
#include <vector>

using namespace anatomesh;

namespace {

using test::ItkBalloon;
using test::ItkSimplex;
using clock_type = std::chrono::steady_clock;

double secs(clock_type::time_point a, clock_type::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

double cpu_now() { return bench::process_cpu_s(); }

/// Wall and process CPU seconds of one call of f.
struct Timing {
  double wall = 0, cpu = 0;
};
template <class F> Timing timing(F&& f) {
  const double c0 = cpu_now();
  const auto t0 = clock_type::now();
  f();
  const auto t1 = clock_type::now();
  return {secs(t0, t1), cpu_now() - c0};
}
using bench::median;
using bench::threads;

/// Class-I geodesic sphere of frequency f (20 f² triangles, outward), unit radius. Points shared
/// by faces are merged exactly: each is keyed by its integer barycentric weights on the
/// icosahedron's corner ids.
TriMesh geodesic_sphere(int f) {
  const TriMesh ico = make_icosahedron();
  TriMesh out;
  std::map<std::array<int, 6>, std::int32_t> ids;
  auto vertex = [&](const Tri& t, int i, int j) {
    const int wa = f - i - j;
    std::array<std::pair<int, int>, 3> w{
        {{wa ? t[0] : -1, wa}, {i ? t[1] : -1, i}, {j ? t[2] : -1, j}}};
    std::sort(w.begin(), w.end());
    std::array<int, 6> key{};
    for (std::size_t k = 0; k < 3; ++k) {
      key[2 * k] = w[k].first;
      key[2 * k + 1] = w[k].second;
    }
    const auto [it, fresh] = ids.emplace(key, static_cast<std::int32_t>(out.points.size()));
    if (fresh) {
      const Vec3d p = (double(f - i - j) * ico.points[static_cast<std::size_t>(t[0])] +
                       double(i) * ico.points[static_cast<std::size_t>(t[1])] +
                       double(j) * ico.points[static_cast<std::size_t>(t[2])]) /
                      double(f);
      out.points.push_back(p.normalized());
    }
    return it->second;
  };
  for (const Tri& t : ico.triangles)
    for (int i = 0; i < f; ++i)
      for (int j = 0; i + j < f; ++j) {
        out.triangles.push_back({vertex(t, i, j), vertex(t, i + 1, j), vertex(t, i, j + 1)});
        if (i + j + 1 < f)
          out.triangles.push_back(
              {vertex(t, i + 1, j), vertex(t, i + 1, j + 1), vertex(t, i, j + 1)});
      }
  return out;
}

struct Scene {
  Phantom ph;
  Vec3d centre;
  std::unique_ptr<GradientSearch> search;
  std::unique_ptr<GradientSearch> local; ///< range 0.5 mm: about ITK's one-sample force cost
  ItkBalloon::GradientImageType::Pointer itk_gradient;
};

const Scene& scene() {
  static const Scene s = [] {
    Scene r;
    PhantomOptions po;
    po.size = 256;
    po.noise_sigma = 5.0;
    po.seed = 5;
    r.ph = make_phantom(PhantomKind::ellipsoid, po); // semi-axes 102.4, 76.8, 56.3 mm
    r.centre = r.ph.image.geometry().index_to_world(Vec3d(127.5, 127.5, 127.5));
    {
      const VectorImage g = gradient(r.ph.image.cview(), {.sigma_mm = 1.0});
      r.search = std::make_unique<GradientSearch>(
          g.c[0], g.c[1], g.c[2],
          GradientSearchOptions{.range_mm = 3.0, .polarity = Polarity::bright, .balloon_mm = 1.0});
      r.local = std::make_unique<GradientSearch>(
          g.c[0], g.c[1], g.c[2],
          GradientSearchOptions{.range_mm = 0.5, .polarity = Polarity::bright, .balloon_mm = 1.0});
    }
    r.itk_gradient = test::itk_edge_gradient(r.ph.image, 1.0);
    return r;
  }();
  return s;
}

/// The initial model: a sphere of 45 mm inside the ellipsoid (its smallest semi-axis is 56 mm).
SimplexMesh initial_mesh(int frequency) {
  SimplexMesh m = SimplexMesh::dual_of(geodesic_sphere(frequency));
  for (auto& p : m.points)
    p = scene().centre + 45.0 * p.normalized();
  return m;
}


SimplexDeformOptions our_options(int iterations) {
  SimplexDeformOptions o;
  o.internal.regularity = Regularity::c2;
  o.alpha = 0.3;
  o.beta = 0.5;
  o.iterations = iterations;
  o.mean_tolerance_mm = 0.02;
  return o;
}

/// ITK with the peer's parameters (../shared/peers/seg), on the scene's gradient.
ItkBalloon::Pointer itk_filter(const SimplexMesh& init, int iterations) {
  return test::itk_balloon_filter(init, scene().itk_gradient, iterations);
}

double dice_of(const SimplexMesh& m) {
  const auto lab = voxelize(m.to_triangles(), scene().ph.labels.geometry());
  std::int64_t a = 0, b = 0, both = 0;
  for (std::int64_t i = 0; i < lab.count(); ++i) {
    a += lab[i] != 0;
    b += scene().ph.labels[i] != 0;
    both += lab[i] != 0 && scene().ph.labels[i] != 0;
  }
  return 2.0 * double(both) / double(a + b);
}

void per_iteration(benchmark::State& s, const GradientSearch* search) {
  const int f = static_cast<int>(s.range(0));
  threads(static_cast<int>(s.range(1)));
  const SimplexMesh init = initial_mesh(f);
  constexpr int kIters = 20;
  // Pairs (ours, then ITK) per benchmark iteration: about 20,000 vertices' worth, so that the
  // small meshes, whose pair takes milliseconds, give enough pairs for steady medians.
  const int pairs = std::max(1, 20000 / static_cast<int>(init.vertex_count()));
  std::vector<double> to, tp, co, cp, rp;
  for (auto _ : s) {
    double wall = 0;
    for (int pair = 0; pair < pairs; ++pair) {
      SimplexDeformer ours(init, search, our_options(kIters));
      const Timing o = timing([&] {
        for (int k = 0; k < kIters; ++k)
          ours.step();
      });
      auto df = itk_filter(init, kIters);
      const Timing p = timing([&] { df->Update(); });
      to.push_back(o.wall / kIters);
      tp.push_back(p.wall / kIters);
      co.push_back(o.cpu / kIters);
      cp.push_back(p.cpu / kIters);
      rp.push_back(tp.back() / to.back());
      wall += o.wall + p.wall;
    }
    s.SetIterationTime(wall);
  }
  s.counters["pairs"] = double(to.size());
  s.counters["vertices"] = double(init.vertex_count());
  s.counters["ours_ms_it"] = 1e3 * median(to);
  s.counters["itk_ms_it"] = 1e3 * median(tp);
  s.counters["ratio"] = median(tp) / median(to);
  s.counters["ratio_paired"] = median(rp);
  s.counters["ours_us_vertex_it"] = 1e6 * median(to) / double(init.vertex_count());
  s.counters["ours_cpu_ms_it"] = 1e3 * median(co);
  s.counters["itk_cpu_ms_it"] = 1e3 * median(cp);
  s.counters["cpu_ratio"] = median(cp) / median(co);
}

/// Our line search over ±3 mm (15 samples per vertex and iteration) against ITK's force.
void BM_PerIteration(benchmark::State& s) {
  per_iteration(s, scene().search.get());
}
/// Our search over ±0.5 mm (5 samples): about the cost of ITK's force (one gradient lookup), so
/// that the ratio measures the deformer itself (geometry, internal forces, update).
void BM_PerIterationShortRange(benchmark::State& s) {
  per_iteration(s, scene().local.get());
}

/// The phases of one step, each timed alone (CPU ms per call, medians) on the mesh after 10
/// iterations from the initial sphere: geometry (compute_geometry), internal (C2 forces),
/// external (the ±3 mm gradient line search) and step (a whole SimplexDeformer::step()).
void BM_Phases(benchmark::State& s) {
  const int f = static_cast<int>(s.range(0));
  threads(static_cast<int>(s.range(1)));
  SimplexDeformer warm(initial_mesh(f), scene().search.get(), our_options(100));
  for (int k = 0; k < 10; ++k)
    warm.step();
  const SimplexMesh& m = warm.mesh();
  const SimplexDeformOptions opt = our_options(100);
  const Neighborhoods nbh = Neighborhoods::build(m, opt.rigidity);
  SimplexGeometry g;
  std::vector<Vec3d> fi, fe;
  std::vector<std::uint8_t> found;
  constexpr int kReps = 20;
  std::vector<double> tg, ti, te, ts;
  auto time = [&](auto&& fn) {
    const double c0 = cpu_now();
    for (int k = 0; k < kReps; ++k)
      fn();
    return (cpu_now() - c0) / kReps;
  };
  for (auto _ : s) {
    const auto w0 = clock_type::now();
    tg.push_back(time([&] { compute_geometry(m, g); }));
    ti.push_back(time([&] { internal_forces(m, g, nbh, opt.internal, nullptr, fi); }));
    te.push_back(time([&] { scene().search->compute(m, g, fe, found); }));
    SimplexDeformer d(m, scene().search.get(), opt);
    ts.push_back(time([&] { d.step(); }));
    s.SetIterationTime(secs(w0, clock_type::now()));
  }
  s.counters["vertices"] = double(m.vertex_count());
  s.counters["geometry_ms"] = 1e3 * median(tg);
  s.counters["internal_ms"] = 1e3 * median(ti);
  s.counters["external_ms"] = 1e3 * median(te);
  s.counters["step_ms"] = 1e3 * median(ts);
}

/// The ±3 mm gradient line search alone on the converged mesh (ours run to its stopping rule
/// first), where every vertex sits on the boundary and takes about three trilinear samples:
/// the late-iteration cost of the search. search_us = CPU µs per GradientSearch::compute() over
/// the whole mesh (median over blocks of 10 calls, 20 blocks per benchmark iteration),
/// search_us_min = the fastest block (the least disturbed by other processes on a shared
/// machine), ns_vertex = the median per vertex; found = the share of vertices with a boundary point.
void BM_ConvergedSearch(benchmark::State& s) {
  const int f = static_cast<int>(s.range(0));
  threads(static_cast<int>(s.range(1)));
  SimplexDeformer ours(initial_mesh(f), scene().search.get(), our_options(400));
  ours.run();
  const SimplexMesh& m = ours.mesh();
  SimplexGeometry g;
  compute_geometry(m, g);
  std::vector<Vec3d> fe;
  std::vector<std::uint8_t> found;
  constexpr int kBlocks = 20, kReps = 10;
  std::vector<double> tc;
  for (auto _ : s) {
    const auto w0 = clock_type::now();
    for (int blk = 0; blk < kBlocks; ++blk) {
      const double c0 = cpu_now();
      for (int k = 0; k < kReps; ++k) {
        scene().search->compute(m, g, fe, found);
        benchmark::DoNotOptimize(fe.data());
      }
      tc.push_back((cpu_now() - c0) / kReps);
    }
    s.SetIterationTime(secs(w0, clock_type::now()));
  }
  s.counters["vertices"] = double(m.vertex_count());
  s.counters["iterations"] = ours.iterations_done();
  s.counters["search_us"] = 1e6 * median(tc);
  s.counters["search_us_min"] = 1e6 * *std::min_element(tc.begin(), tc.end());
  s.counters["ns_vertex"] = 1e9 * median(tc) / double(m.vertex_count());
  s.counters["found"] = double(std::count(found.begin(), found.end(), std::uint8_t{1})) /
                        double(m.vertex_count());
}

/// Ours only: 200 steps from the initial sphere (restarted every 20 steps, as PerIteration), for
/// profiling (`perf record`) without ITK's share of the samples; ours_cpu_ms_it as above.
void BM_OursSteps(benchmark::State& s) {
  const int f = static_cast<int>(s.range(0));
  threads(static_cast<int>(s.range(1)));
  const SimplexMesh init = initial_mesh(f);
  std::vector<double> to, co;
  for (auto _ : s) {
    const double c0 = cpu_now();
    const auto t0 = clock_type::now();
    for (int rep = 0; rep < 10; ++rep) {
      SimplexDeformer ours(init, scene().search.get(), our_options(20));
      for (int k = 0; k < 20; ++k)
        ours.step();
    }
    const auto t1 = clock_type::now();
    to.push_back(secs(t0, t1) / 200);
    co.push_back((cpu_now() - c0) / 200);
    s.SetIterationTime(secs(t0, t1));
  }
  s.counters["vertices"] = double(init.vertex_count());
  s.counters["ours_ms_it"] = 1e3 * median(to);
  s.counters["ours_cpu_ms_it"] = 1e3 * median(co);
}

/// Our 2-thread speed-up against what this machine allows. Every iteration runs 20 steps from
/// the initial sphere on 1 thread (t1), on 2 threads (t2), and as two single-threaded copies at
/// once (bench::two_copies: each its own deformer on the same image), so that slow drifts hit
/// all three alike. speedup = t1 / t2; copies_ceiling and copies_static as two_copies explains.
/// Those two copies evolve identically and read the same voxels of the image at the same time.
/// copies_ceiling_apart runs the second copy on the initial mesh turned 180° about the z axis
/// through the phantom's centre instead (the ellipsoid is symmetric under it, so the work is
/// the same; turned_1t_ms_it times it alone): it reads other voxels, as the two halves of one
/// mesh do on two threads. On the 2-vCPU test machine both ceilings are about 2.0 at 2k and 10k
/// vertices; at 40k the copies on the same voxels are the slower (1.67-1.79 against 1.97-2.03),
/// below what our two threads reach there, so copies_ceiling_apart is the bound to compare with.
/// Medians over the iterations.
void BM_ThreadSpeedup(benchmark::State& s) {
  const int f = static_cast<int>(s.range(0));
  const SimplexMesh init = initial_mesh(f);
  SimplexMesh turned = init;
  for (auto& p : turned.points) {
    p[0] = 2 * scene().centre[0] - p[0];
    p[1] = 2 * scene().centre[1] - p[1];
  }
  constexpr int kIters = 20;
  // the deformer is made before `start`; only the steps are timed
  const auto steps_from = [&](const SimplexMesh& m, auto&& start) {
    SimplexDeformer ours(m, scene().search.get(), our_options(kIters));
    start();
    const auto t0 = clock_type::now();
    for (int k = 0; k < kIters; ++k)
      ours.step();
    return secs(t0, clock_type::now());
  };
  const auto twenty = [&](auto&& start) { return steps_from(init, start); };
  const auto alone = [] {};
  std::vector<double> t1, t1t, t2, bal, fixed, apart;
  for (auto _ : s) {
    threads(1);
    t1.push_back(twenty(alone));
    t1t.push_back(steps_from(turned, alone));
    threads(2);
    t2.push_back(twenty(alone));
    const bench::Copies c = bench::two_copies(t1.back(), twenty);
    bal.push_back(c.ceiling);
    fixed.push_back(c.fixed);
    // the same, the second copy on the turned mesh: t1 / ta + t1_turned / tb
    std::atomic<int> copy{0};
    double ta = 0, tb = 0;
    bench::two_copies(t1.back(), [&](auto&& start) {
      const bool second = copy.fetch_add(1) == 1;
      const double t = steps_from(second ? turned : init, start);
      (second ? tb : ta) = t;
      return t;
    });
    apart.push_back(t1.back() / ta + t1t.back() / tb);
    s.SetIterationTime(t1.back() + t1t.back() + t2.back() + c.slower_s + std::max(ta, tb));
  }
  s.counters["vertices"] = double(init.vertex_count());
  s.counters["ours_1t_ms_it"] = 1e3 * median(t1) / kIters;
  s.counters["turned_1t_ms_it"] = 1e3 * median(t1t) / kIters;
  s.counters["ours_2t_ms_it"] = 1e3 * median(t2) / kIters;
  s.counters["speedup"] = median(t1) / median(t2);
  s.counters["copies_ceiling"] = median(bal);
  s.counters["copies_ceiling_apart"] = median(apart);
  s.counters["copies_static"] = median(fixed);
}

void BM_Convergence(benchmark::State& s) {
  const int f = static_cast<int>(s.range(0));
  threads(static_cast<int>(s.range(1)));
  const SimplexMesh init = initial_mesh(f);
  std::vector<double> to, tp, co, cp;
  int iterations = 0;
  bool converged = false;
  SimplexMesh ours_mesh, itk_mesh = init;
  for (auto _ : s) {
    std::unique_ptr<SimplexDeformer> ours; // made inside the timing
    const Timing o = timing([&] {
      ours = std::make_unique<SimplexDeformer>(init, scene().search.get(), our_options(400));
      ours->run();
    });
    iterations = ours->iterations_done();
    converged = ours->converged();
    auto df = itk_filter(init, iterations);
    const Timing p = timing([&] { df->Update(); });
    to.push_back(o.wall);
    tp.push_back(p.wall);
    co.push_back(o.cpu);
    cp.push_back(p.cpu);
    s.SetIterationTime(o.wall + p.wall);
    ours_mesh = ours->mesh();
    const auto* pts = df->GetOutput()->GetPoints();
    for (std::size_t i = 0; i < init.vertex_count(); ++i)
      for (int a = 0; a < 3; ++a)
        itk_mesh.points[i][a] = pts->ElementAt(i)[static_cast<unsigned>(a)];
  }
  s.counters["vertices"] = double(init.vertex_count());
  s.counters["iterations"] = iterations;
  s.counters["converged"] = converged ? 1 : 0;
  s.counters["ours_s"] = median(to);
  s.counters["itk_s"] = median(tp);
  s.counters["ratio"] = median(tp) / median(to);
  s.counters["ours_cpu_s"] = median(co);
  s.counters["itk_cpu_s"] = median(cp);
  s.counters["dice_ours"] = dice_of(ours_mesh);
  s.counters["dice_itk"] = dice_of(itk_mesh);
}

void args(benchmark::internal::Benchmark* b) {
  for (int f : {10, 22, 45})
    for (int t : {1, 2})
      b->Args({f, t});
  b->ArgNames({"freq", "threads"})->UseManualTime()->Unit(benchmark::kMillisecond);
}

} // namespace

BENCHMARK(BM_PerIteration)->Apply(args)->Iterations(3);
BENCHMARK(BM_PerIterationShortRange)->Apply(args)->Iterations(3);
BENCHMARK(BM_Convergence)->Apply(args)->Iterations(3);
BENCHMARK(BM_Phases)->Apply(args)->Iterations(3);
BENCHMARK(BM_OursSteps)->Apply(args)->Iterations(5);
BENCHMARK(BM_ConvergedSearch)->Apply(args)->Iterations(5);
BENCHMARK(BM_ThreadSpeedup)
    ->ArgName("freq")
    ->Arg(10)
    ->Arg(22)
    ->Arg(45)
    ->UseManualTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(15);

BENCHMARK_MAIN();
