// Segmentation against ITK in the same run, each with 1 and 2 threads
// (anatomesh::set_threads / itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads):
//  - EM with a gain field on brain3 (128³, ±25 % bias, noise σ 3) against ITK's
//    N4BiasFieldCorrection (3 levels × 20/15/10 iterations) + 3-class ScalarImageKmeans;
//  - connected components (26-connected) of a 256³ mask of 3000 random overlapping balls against
//    itk::ConnectedComponentImageFilter (fully connected).
// Ratio = ITK time / ours (> 1: we are faster).
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/segment/components.hpp"
#include "anatomesh/segment/em.hpp"
#include "support/itk_bridge.hpp"

#include <benchmark/benchmark.h>
#include <itkConnectedComponentImageFilter.h>
#include <itkMultiThreaderBase.h>
#include <itkN4BiasFieldCorrectionImageFilter.h>
#include <itkScalarImageKmeansImageFilter.h>

#include <algorithm>
#include <random>
#include <vector>

using namespace anatomesh;

namespace {

void threads(int t) {
  set_threads(t);
  itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(static_cast<itk::ThreadIdType>(t));
}

struct Brain {
  Phantom ph;
  Image<std::uint8_t> mask;
};

const Brain& brain() {
  static const Brain b = [] {
    Brain r{make_phantom(PhantomKind::brain3, {.size = 128, .spacing = {1.0, 1.0, 1.2},
                                               .noise_sigma = 3.0, .bias = 0.25, .seed = 4}),
            {}};
    r.mask = Image<std::uint8_t>(r.ph.labels.geometry(), 0);
    for (std::int64_t i = 0; i < r.mask.count(); ++i) r.mask[i] = r.ph.labels[i] > 0;
    return r;
  }();
  return b;
}

const Image<std::uint8_t>& balls() {
  static const Image<std::uint8_t> m = [] {
    constexpr std::int64_t n = 256;
    ImageGeometry g;
    g.size = {n, n, n, 1};
    g.spacing = Vec3d(0.9, 1.0, 1.2);
    Image<std::uint8_t> img(g, 0);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> pos(0, n), rad(1.5, 9);
    for (int b = 0; b < 3000; ++b) {
      const double cx = pos(rng), cy = pos(rng), cz = pos(rng), r = rad(rng);
      const auto lo = [&](double c) { return std::max<std::int64_t>(0, static_cast<std::int64_t>(c - r)); };
      const auto hi = [&](double c) { return std::min<std::int64_t>(n - 1, static_cast<std::int64_t>(c + r) + 1); };
      for (std::int64_t k = lo(cz); k <= hi(cz); ++k)
        for (std::int64_t j = lo(cy); j <= hi(cy); ++j)
          for (std::int64_t i = lo(cx); i <= hi(cx); ++i)
            if ((i - cx) * (i - cx) + (j - cy) * (j - cy) + (k - cz) * (k - cz) <= r * r)
              img(i, j, k) = 1;
    }
    return img;
  }();
  return m;
}

void BM_Em_Ours(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Brain& b = brain();
  for (auto _ : s)
    benchmark::DoNotOptimize(
        em_segment(b.ph.image, &b.mask, {.classes = 3, .max_iterations = 40, .bias_smoothness_mm = 6})
            .labels.data());
}
void BM_N4Kmeans_Itk(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  using F = itk::Image<float, 3>;
  using M = itk::Image<std::uint8_t, 3>;
  const Brain& b = brain();
  auto in = test::to_itk(b.ph.image);
  auto mk = test::to_itk(b.mask);
  for (auto _ : s) {
    auto n4 = itk::N4BiasFieldCorrectionImageFilter<F, M, F>::New();
    n4->SetInput(in);
    n4->SetMaskImage(mk);
    n4->SetNumberOfFittingLevels(3);
    itk::N4BiasFieldCorrectionImageFilter<F, M, F>::VariableSizeArrayType it(3);
    it[0] = 20;
    it[1] = 15;
    it[2] = 10;
    n4->SetMaximumNumberOfIterations(it);
    n4->Update();
    // k-means on the masked voxels, packed into an n × 1 × 1 image (the filter has no mask).
    const float* c = n4->GetOutput()->GetBufferPointer();
    std::vector<float> v;
    for (std::int64_t i = 0; i < b.mask.count(); ++i)
      if (b.mask[i]) v.push_back(c[i]);
    auto packed = F::New();
    F::RegionType r;
    r.SetSize(0, v.size());
    r.SetSize(1, 1);
    r.SetSize(2, 1);
    packed->SetRegions(r);
    packed->Allocate();
    std::copy(v.begin(), v.end(), packed->GetBufferPointer());
    std::sort(v.begin(), v.end());
    auto km = itk::ScalarImageKmeansImageFilter<F, M>::New();
    km->SetInput(packed);
    for (double q : {1.0 / 6, 0.5, 5.0 / 6})
      km->AddClassWithInitialMean(v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))]);
    km->Update();
    benchmark::DoNotOptimize(km->GetOutput()->GetBufferPointer());
  }
}

void BM_Components_Ours(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Image<std::uint8_t>& m = balls();
  for (auto _ : s) benchmark::DoNotOptimize(connected_components(m.cview(), 26).table.size());
}
void BM_Components_Itk(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  auto in = test::to_itk(balls());
  for (auto _ : s) {
    auto f = itk::ConnectedComponentImageFilter<itk::Image<std::uint8_t, 3>,
                                                itk::Image<std::uint32_t, 3>>::New();
    f->SetInput(in);
    f->SetFullyConnected(true);
    f->Update();
    benchmark::DoNotOptimize(f->GetObjectCount());
  }
}

} // namespace

BENCHMARK(BM_Em_Ours)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();
BENCHMARK(BM_N4Kmeans_Itk)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(2)->UseRealTime();
BENCHMARK(BM_Components_Ours)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
BENCHMARK(BM_Components_Itk)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();

BENCHMARK_MAIN();
