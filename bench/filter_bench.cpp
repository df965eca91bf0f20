// Image filters against ITK in the same run: recursive Gaussian (256³), exact signed distance
// transform (256³), gradient vector flow (256³, explicit, 10 iterations), each with 1 and 2
// threads (anatomesh::set_threads / itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads).
// Each iteration runs ours then ITK's on the same input (interleaved, so that load from other
// processes hits both alike); counters are medians over the iterations: ours_s, itk_s and
// ratio = itk_s / ours_s (> 1: we are faster).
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
#include <map>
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

} // namespace

BENCHMARK(BM_Gaussian)->Arg(1)->Arg(2)->Iterations(5)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Distance)->Arg(1)->Arg(2)->Iterations(5)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Gvf)->Arg(1)->Arg(2)->Iterations(3)->UseManualTime()->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
