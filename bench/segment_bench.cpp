// Segmentation against ITK in the same run, with 1 and 2 threads
// (anatomesh::set_threads / itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads).
// Each iteration runs ours and then ITK's on the same input (interleaved, so that load from
// other processes hits both alike); the counters are medians over the iterations:
// ours_s, itk_s and ratio = itk_s / ours_s (> 1: we are faster).
//  - EM with a gain field against ITK's N4BiasFieldCorrection (3 levels × 20/15/10 iterations)
//    + 3-class ScalarImageKmeans, on a 256³ brain3 phantom with partial volume (PSF σ 1 mm),
//    ±25 % bias and noise σ 6; also the mean Dice over CSF/grey/white of both (dice_ours,
//    dice_itk, and per class dice_*_1..3) against the exact labels, and ours read without the
//    spatial prior (dice_ours_nomrf) and with the per-class posterior (dice_ours_posterior_nomrf).
//  - connected components (26-connected) of a 256³ mask of 3000 random overlapping balls against
//    itk::ConnectedComponentImageFilter (fully connected) + RelabelComponentImageFilter (both
//    sides then label by size).
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/segment/components.hpp"
#include "anatomesh/segment/em.hpp"
#include "segment/segment_fixtures.hpp"
#include "support/itk_bridge.hpp"
#include "bench_support.hpp"

#include <benchmark/benchmark.h>
#include <itkConnectedComponentImageFilter.h>
#include <itkMultiThreaderBase.h>
#include <itkN4BiasFieldCorrectionImageFilter.h>
#include <itkRelabelComponentImageFilter.h>
#include <itkScalarImageKmeansImageFilter.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <ctime>
#include <optional>
#include <random>
#include <vector>

using namespace anatomesh;

namespace {

using bench::median;
using bench::paired;
using bench::threads;

struct Brain {
  Phantom ph;
  Image<std::uint8_t> mask;
};

const Brain& brain() {
  static const Brain b = [] {
    Brain r{test::partial_volume_brain3({.size = 256, .spacing = {1.0, 1.0, 1.2},
                                         .noise_sigma = 6.0, .bias = 0.25, .seed = 4},
                                        1.0),
            {}};
    r.mask = Image<std::uint8_t>(r.ph.labels.geometry(), 0);
    for (std::int64_t i = 0; i < r.mask.count(); ++i) r.mask[i] = r.ph.labels[i] > 0;
    return r;
  }();
  return b;
}

/// Our EM with its default labels (nearest corrected mean + mean-field Potts prior, β 1, 3
/// sweeps). Gain low-pass σ 12 mm: about the knot spacing of N4's finest B-spline level here
/// (3 fitting levels from 4 control points per axis: 256 mm / 16 = 16 mm).
constexpr EmOptions kEm{.classes = 3, .max_iterations = 40, .bias_smoothness_mm = 12};

/// N4 then 3-class k-means on the masked voxels (packed into an n × 1 × 1 image: the k-means
/// filter has no mask); labels 1..3 by increasing final mean, 0 outside the mask.
Image<std::uint8_t> itk_n4_kmeans(const Brain& b) {
  using F = itk::Image<float, 3>;
  using M = itk::Image<std::uint8_t, 3>;
  auto n4 = itk::N4BiasFieldCorrectionImageFilter<F, M, F>::New();
  n4->SetInput(test::to_itk(b.ph.image));
  n4->SetMaskImage(test::to_itk(b.mask));
  n4->SetNumberOfFittingLevels(3);
  itk::N4BiasFieldCorrectionImageFilter<F, M, F>::VariableSizeArrayType it(3);
  it[0] = 20;
  it[1] = 15;
  it[2] = 10;
  n4->SetMaximumNumberOfIterations(it);
  n4->Update();
  const float* c = n4->GetOutput()->GetBufferPointer();
  std::vector<std::int64_t> idx;
  std::vector<float> v;
  for (std::int64_t i = 0; i < b.mask.count(); ++i)
    if (b.mask[i]) {
      idx.push_back(i);
      v.push_back(c[i]);
    }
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
  const auto means = km->GetFinalMeans();
  std::array<int, 3> order{0, 1, 2};
  std::sort(order.begin(), order.end(), [&](int x, int y) { return means[x] < means[y]; });
  std::array<std::uint8_t, 3> label_of{};
  for (int k = 0; k < 3; ++k) label_of[static_cast<std::size_t>(order[static_cast<std::size_t>(k)])] = static_cast<std::uint8_t>(k + 1);
  Image<std::uint8_t> out(b.mask.geometry(), 0);
  const std::uint8_t* kl = km->GetOutput()->GetBufferPointer();
  for (std::size_t k = 0; k < idx.size(); ++k) out[idx[k]] = label_of[kl[k]];
  return out;
}

double mean_dice(const Image<std::uint8_t>& l, const Image<std::uint8_t>& truth) {
  double d = 0;
  for (int c = 1; c <= 3; ++c) d += test::dice(l, truth, c, c) / 3;
  return d;
}

void BM_EmVsN4Kmeans(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Brain& b = brain();
  Image<std::uint8_t> a, r;
  std::optional<EmSegmenter> em;
  paired(
      s,
      [&] {
        em.emplace(b.ph.image, &b.mask, kEm);
        a = em->run().labels;
      },
      [&] { r = itk_n4_kmeans(b); });
  s.counters["dice_ours"] = mean_dice(a, b.ph.labels);
  s.counters["dice_itk"] = mean_dice(r, b.ph.labels);
  // The same fit read with the other label rules (untimed): no spatial prior, and the
  // per-class-σ posterior without it.
  s.counters["dice_ours_nomrf"] =
      mean_dice(em->labels(EmLabelRule::nearest_mean, 0, 0), b.ph.labels);
  s.counters["dice_ours_posterior_nomrf"] =
      mean_dice(em->labels(EmLabelRule::posterior, 0, 0), b.ph.labels);
  for (int c = 1; c <= 3; ++c) {
    s.counters["dice_ours_" + std::to_string(c)] = test::dice(a, b.ph.labels, c, c);
    s.counters["dice_itk_" + std::to_string(c)] = test::dice(r, b.ph.labels, c, c);
  }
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

void BM_Components(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Image<std::uint8_t>& m = balls();
  auto in = test::to_itk(m);
  std::size_t ours_n = 0, itk_n = 0;
  paired(
      s, [&] { ours_n = connected_components(m.cview(), 26).table.size(); },
      [&] {
        using L = itk::Image<std::uint32_t, 3>;
        auto f = itk::ConnectedComponentImageFilter<itk::Image<std::uint8_t, 3>, L>::New();
        f->SetInput(in);
        f->SetFullyConnected(true);
        auto rl = itk::RelabelComponentImageFilter<L, L>::New();
        rl->SetInput(f->GetOutput());
        rl->Update();
        itk_n = rl->GetNumberOfObjects();
      });
  s.counters["components"] = static_cast<double>(ours_n);
  if (ours_n != itk_n) s.SkipWithError("component counts differ from ITK");
}

/// Connected components alone, against ITK's ConnectedComponentImageFilter without relabelling.
void BM_ComponentsUnsorted(benchmark::State& s) {
  threads(static_cast<int>(s.range(0)));
  const Image<std::uint8_t>& m = balls();
  auto in = test::to_itk(m);
  paired(
      s, [&] { benchmark::DoNotOptimize(connected_components(m.cview(), 26).table.size()); },
      [&] {
        auto f = itk::ConnectedComponentImageFilter<itk::Image<std::uint8_t, 3>,
                                                    itk::Image<std::uint32_t, 3>>::New();
        f->SetInput(in);
        f->SetFullyConnected(true);
        f->Update();
        benchmark::DoNotOptimize(f->GetObjectCount());
      });
}

} // namespace

BENCHMARK(BM_Components)->Arg(1)->Arg(2)->Iterations(5)->UseManualTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ComponentsUnsorted)->Arg(1)->Arg(2)->Iterations(5)->UseManualTime()->Unit(benchmark::kMillisecond);
// One paired iteration: ITK's N4 takes minutes on the shared machine.
BENCHMARK(BM_EmVsN4Kmeans)->Arg(1)->Arg(2)->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
