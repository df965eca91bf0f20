// Image filters against ITK in the same run: recursive Gaussian (256³), exact signed distance
// transform (256³), gradient vector flow (256³, explicit, 10 iterations), each with 1 and 2
// threads (anatomesh::set_threads / itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads).
// Each iteration runs ours then ITK's on the same input (interleaved, so that load from other
// processes hits both alike); counters are medians over the iterations: ours_s, itk_s and
// ratio = itk_s / ours_s (> 1: we are faster).
//
// GVF solvers to the same residual (BM_GvfSolvers/n/threads/explicit iterations): each iteration
// runs the explicit scheme for the given iterations, measures the relative steady-state residual
// r_E of its result, then times multigrid, multigrid-preconditioned CG and Jacobi-CG solving to
// tolerance r_E (interleaved), and multigrid and MG-CG to 1e-6; counters: CPU seconds (process
// CPU time: steadier than wall time on a shared machine), cycles / iterations per component
// (median over components), residuals, and ratios explicit / MG-CG and CG / MG-CG.
// BM_GvfVsItkSameResidual/n/threads/ITK iterations: ITK's GradientVectorFlowImageFilter (which
// ignores the spacing, so the grid has unit spacing) for the given iterations, the steady-state
// residual of its output, and our MG-CG to that residual: ratio = ITK / ours.
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/distance.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/gvf.hpp"
#include "support/itk_bridge.hpp"
#include "bench_support.hpp"

#include <benchmark/benchmark.h>
#include <itkGradientVectorFlowImageFilter.h>
#include <itkMultiThreaderBase.h>
#include <itkSignedMaurerDistanceMapImageFilter.h>
#include <itkSmoothingRecursiveGaussianImageFilter.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <array>
#include <map>
#include <string>
#include <utility>
#include <random>
#include <vector>

using namespace anatomesh;

namespace {

ImageGeometry grid(std::int64_t n) {
  ImageGeometry g;
  g.size = {n, n, n, 1};
  g.spacing = Vec3d(0.9, 1.0, 1.2);
  return g;
}

const Image<float>& image(std::int64_t n) {
  static std::map<std::int64_t, Image<float>> cache;
  auto it = cache.find(n);
  if (it != cache.end()) return it->second;
  Image<float> img(grid(n));
  std::mt19937 rng(1);
  std::normal_distribution<float> noise(0.f, 5.f);
  const double c = n / 2.0;
  for (std::int64_t k = 0; k < n; ++k)
    for (std::int64_t j = 0; j < n; ++j)
      for (std::int64_t i = 0; i < n; ++i) {
        const double r = std::sqrt((i - c) * (i - c) + (j - c) * (j - c) + (k - c) * (k - c));
        img(i, j, k) = (r < 0.35 * n ? 100.f : 20.f) + noise(rng);
      }
  return cache.emplace(n, std::move(img)).first->second;
}

Image<std::uint8_t> mask(std::int64_t n) {
  const Image<float>& img = image(n);
  Image<std::uint8_t> m(img.geometry(), 0);
  for (std::int64_t i = 0; i < m.count(); ++i) m[i] = img[i] > 60.f;
  return m;
}

using bench::median;
using bench::paired;
using bench::threads;

void BM_Gaussian(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Image<float>& img = image(256);
  auto in = test::to_itk(img);
  paired(
      s, [&] { benchmark::DoNotOptimize(gaussian(img.cview(), {.sigma_mm = 2.0}).data()); },
      [&] {
        auto f = itk::SmoothingRecursiveGaussianImageFilter<itk::Image<float, 3>,
                                                            itk::Image<float, 3>>::New();
        f->SetInput(in);
        f->SetSigma(2.0);
        f->Update();
        benchmark::DoNotOptimize(f->GetOutput()->GetBufferPointer());
      });
}

void BM_Distance(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Image<std::uint8_t> m = mask(256);
  auto in = test::to_itk(m);
  paired(
      s,
      [&] {
        benchmark::DoNotOptimize(
            distance_transform(m.cview(), {.signed_distance = true}).distance.data());
      },
      [&] {
        auto f = itk::SignedMaurerDistanceMapImageFilter<itk::Image<std::uint8_t, 3>,
                                                         itk::Image<float, 3>>::New();
        f->SetInput(in);
        f->SetUseImageSpacing(true);
        f->SetSquaredDistance(false);
        f->Update();
        benchmark::DoNotOptimize(f->GetOutput()->GetBufferPointer());
      });
}

constexpr int kGvfIterations = 10;
constexpr double kMu = 0.2;

void BM_Gvf(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Image<float> edge = gradient_magnitude(image(256).cview(), {.sigma_mm = 1.0});
  const VectorImage grad = gradient(edge.cview(), {.frame = GradientFrame::axes});
  using V = itk::CovariantVector<float, 3>;
  using VI = itk::Image<V, 3>;
  auto in = VI::New();
  auto tmp = test::to_itk(edge);
  in->CopyInformation(tmp);
  in->SetRegions(tmp->GetLargestPossibleRegion());
  in->Allocate();
  V* p = in->GetBufferPointer();
  for (std::int64_t n = 0; n < edge.count(); ++n)
    for (int c = 0; c < 3; ++c) p[n][c] = grad.c[static_cast<std::size_t>(c)][n];
  paired(
      s,
      [&] {
        benchmark::DoNotOptimize(gradient_vector_flow_from_gradient(
                                     grad, {.mu = kMu, .iterations = kGvfIterations,
                                            .time_step = 1.0 / (8 * kMu)})
                                     .c[0]
                                     .data());
      },
      [&] {
        auto f = itk::GradientVectorFlowImageFilter<VI, VI, float>::New();
        f->SetInput(in);
        f->SetNoiseLevel(kMu);
        f->SetIterationNum(kGvfIterations);
        f->Update();
        benchmark::DoNotOptimize(f->GetOutput()->GetBufferPointer());
      });
}

// Gradient of the normalised edge map of image(n) (as gradient_vector_flow computes it), on a grid
// of the given spacing.
VectorImage gvf_input(std::int64_t n, const Vec3d& spacing) {
  Image<float> edge = gradient_magnitude(image(n).cview(), {.sigma_mm = 1.0});
  ImageGeometry g = edge.geometry();
  g.spacing = spacing;
  Image<float> e(g);
  float mx = 0;
  for (float v : edge.buffer()) mx = std::max(mx, v);
  for (std::int64_t i = 0; i < e.count(); ++i) e[i] = edge[i] / mx;
  return gradient(e.cview(), {.frame = GradientFrame::axes});
}

double max_of(const std::array<double, 3>& a) { return std::max({a[0], a[1], a[2]}); }
double median_of(const std::array<int, 3>& a) {
  std::array<int, 3> b = a;
  std::sort(b.begin(), b.end());
  return b[1];
}

// Times f() in process CPU seconds and wall seconds.
template <class F> std::pair<double, double> timed(F&& f) {
  const double c0 = bench::process_cpu_s();
  const auto t0 = std::chrono::steady_clock::now();
  f();
  const auto t1 = std::chrono::steady_clock::now();
  return {bench::process_cpu_s() - c0, std::chrono::duration<double>(t1 - t0).count()};
}

void BM_GvfSolvers(benchmark::State& s) {
  const std::int64_t n = s.range(0);
  threads(static_cast<int>(s.range(1)));
  const int explicit_iterations = static_cast<int>(s.range(2));
  const VectorImage grad = gvf_input(n, Vec3d(1.0, 1.0, 2.5));
  std::map<std::string, std::vector<double>> t;
  GvfStats se, sm, sk, sc, sm6, sk6;
  for (auto _ : s) {
    double wall = 0;
    auto run = [&](const char* name, const GvfOptions& o, GvfStats& st) {
      const auto [cpu, w] = timed([&] {
        benchmark::DoNotOptimize(gradient_vector_flow_from_gradient(grad, o, st).c[0].data());
      });
      t[std::string(name) + "_cpu_s"].push_back(cpu);
      wall += w;
    };
    run("explicit", {.mu = kMu, .iterations = explicit_iterations}, se);
    const double rE = max_of(se.relative_residual);
    run("mg", {.mu = kMu, .solver = GvfSolver::multigrid, .tolerance = rE}, sm);
    run("mgcg", {.mu = kMu, .solver = GvfSolver::multigrid_cg, .tolerance = rE}, sk);
    run("cg", {.mu = kMu, .iterations = 100000, .solver = GvfSolver::conjugate_gradient,
               .tolerance = rE},
        sc);
    run("mg_1e-6", {.mu = kMu, .solver = GvfSolver::multigrid, .tolerance = 1e-6}, sm6);
    run("mgcg_1e-6", {.mu = kMu, .solver = GvfSolver::multigrid_cg, .tolerance = 1e-6}, sk6);
    s.SetIterationTime(wall);
  }
  for (const auto& [k, v] : t) s.counters[k] = median(v);
  s.counters["explicit_residual"] = max_of(se.relative_residual);
  s.counters["mg_cycles"] = median_of(sm.iterations);
  s.counters["mgcg_iterations"] = median_of(sk.iterations);
  s.counters["cg_iterations"] = median_of(sc.iterations);
  s.counters["mg_cycles_1e-6"] = median_of(sm6.iterations);
  s.counters["mgcg_iterations_1e-6"] = median_of(sk6.iterations);
  s.counters["levels"] = sm.levels;
  s.counters["explicit/mgcg"] = median(t["explicit_cpu_s"]) / median(t["mgcg_cpu_s"]);
  s.counters["cg/mgcg"] = median(t["cg_cpu_s"]) / median(t["mgcg_cpu_s"]);
  s.counters["mg/mgcg"] = median(t["mg_cpu_s"]) / median(t["mgcg_cpu_s"]);
}

void BM_GvfVsItkSameResidual(benchmark::State& s) {
  const std::int64_t n = s.range(0);
  threads(static_cast<int>(s.range(1)));
  const int itk_iterations = static_cast<int>(s.range(2));
  const VectorImage grad = gvf_input(n, Vec3d(1.0, 1.0, 1.0));
  using V = itk::CovariantVector<float, 3>;
  using VI = itk::Image<V, 3>;
  auto in = VI::New();
  auto tmp = test::to_itk(grad.c[0]);
  in->CopyInformation(tmp);
  in->SetRegions(tmp->GetLargestPossibleRegion());
  in->Allocate();
  V* p = in->GetBufferPointer();
  for (std::int64_t i = 0; i < grad.c[0].count(); ++i)
    for (int c = 0; c < 3; ++c) p[i][c] = grad.c[static_cast<std::size_t>(c)][i];
  std::vector<double> to, ti, ro, ri;
  GvfStats st;
  for (auto _ : s) {
    VectorImage itk_v;
    const auto [ci, wi] = timed([&] {
      auto f = itk::GradientVectorFlowImageFilter<VI, VI, float>::New();
      f->SetInput(in);
      f->SetNoiseLevel(kMu);
      f->SetIterationNum(itk_iterations);
      f->Update();
      const V* q = f->GetOutput()->GetBufferPointer();
      for (int c = 0; c < 3; ++c) {
        itk_v.c[static_cast<std::size_t>(c)] = Image<float>(grad.geometry());
        for (std::int64_t i = 0; i < grad.c[0].count(); ++i)
          itk_v.c[static_cast<std::size_t>(c)][i] = q[i][c];
      }
    });
    const double r_itk = gvf_relative_residual(grad, itk_v, kMu);
    const auto [co, wo] = timed([&] {
      benchmark::DoNotOptimize(
          gradient_vector_flow_from_gradient(
              grad, {.mu = kMu, .solver = GvfSolver::multigrid_cg, .tolerance = r_itk}, st)
              .c[0]
              .data());
    });
    to.push_back(co), ti.push_back(ci), ri.push_back(r_itk), ro.push_back(max_of(st.relative_residual));
    s.SetIterationTime(wi + wo);
  }
  s.counters["itk_cpu_s"] = median(ti);
  s.counters["ours_cpu_s"] = median(to);
  s.counters["cpu_ratio"] = median(ti) / median(to);
  s.counters["itk_residual"] = median(ri);
  s.counters["ours_residual"] = median(ro);
  s.counters["mgcg_iterations"] = median_of(st.iterations);
}

} // namespace

BENCHMARK(BM_Gaussian)->Arg(1)->Arg(2)->Iterations(5)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Distance)->Arg(1)->Arg(2)->Iterations(5)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Gvf)->Arg(1)->Arg(2)->Iterations(3)->UseManualTime()->Unit(benchmark::kMillisecond);
// n, threads, explicit iterations (run alone with --benchmark_filter=BM_Gvf[SV]: minutes)
BENCHMARK(BM_GvfSolvers)
    ->Args({128, 1, 500})
    ->Iterations(3)
    ->UseManualTime()
    ->Unit(benchmark::kSecond);
BENCHMARK(BM_GvfSolvers)
    ->Args({256, 1, 200})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kSecond);
// n, threads, ITK iterations
BENCHMARK(BM_GvfVsItkSameResidual)
    ->Args({128, 1, 20})
    ->Args({128, 2, 20})
    ->Iterations(3)
    ->UseManualTime()
    ->Unit(benchmark::kSecond);
BENCHMARK(BM_GvfVsItkSameResidual)
    ->Args({256, 1, 20})
    ->Iterations(1)
    ->UseManualTime()
    ->Unit(benchmark::kSecond);

BENCHMARK_MAIN();
