// Exact Euclidean distance transform (Felzenszwalb–Huttenlocher) with the feature transform.
#include "anatomesh/image/distance.hpp"
#include "anatomesh/core/memory.hpp"
#include "image/detail/filter_util.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace anatomesh {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// One FH pass over a line: f (squared distances in mm², may be inf) → d, with arg the position of
// the parabola that realises the minimum (−1 when all are inf). Scratch v, z of size n, n+1.
void envelope_1d(const double* f, double* d, std::int64_t* arg, std::int64_t n, double w2,
                 std::int64_t* v, double* z) {
  std::int64_t k = -1;
  for (std::int64_t q = 0; q < n; ++q) {
    if (f[q] == kInf) continue;
    if (k < 0) {
      k = 0;
      v[0] = q;
      z[0] = -kInf;
      z[1] = kInf;
      continue;
    }
    const double fq = f[q] + w2 * static_cast<double>(q) * static_cast<double>(q);
    double s;
    for (;;) {
      const std::int64_t r = v[k];
      const double fr = f[r] + w2 * static_cast<double>(r) * static_cast<double>(r);
      s = (fq - fr) / (2.0 * w2 * static_cast<double>(q - r));
      if (s <= z[k] && k > 0) {
        --k;
        continue;
      }
      break;
    }
    if (s <= z[k]) { // k == 0 and the new parabola dominates everywhere
      v[0] = q;
      z[0] = -kInf;
      z[1] = kInf;
      continue;
    }
    ++k;
    v[k] = q;
    z[k] = s;
    z[k + 1] = kInf;
  }
  if (k < 0) {
    for (std::int64_t p = 0; p < n; ++p) {
      d[p] = kInf;
      arg[p] = -1;
    }
    return;
  }
  std::int64_t j = 0;
  for (std::int64_t p = 0; p < n; ++p) {
    while (z[j + 1] < static_cast<double>(p)) ++j;
    const double t = static_cast<double>(p - v[j]);
    d[p] = w2 * t * t + f[v[j]];
    arg[p] = v[j];
  }
}

} // namespace

std::vector<double> squared_distance_to_sites(const ImageGeometry& g,
                                              const std::vector<std::uint8_t>& site,
                                              std::vector<std::int64_t>* feature) {
  const std::int64_t total = g.frame_voxels();
  std::vector<double> dist = huge_vector<double>(static_cast<std::size_t>(total));
  const bool want_feature = feature != nullptr;
  if (want_feature) feature->assign(static_cast<std::size_t>(total), -1);
  parallel_for(0, total, 1 << 16, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      dist[static_cast<std::size_t>(i)] = site[static_cast<std::size_t>(i)] ? 0.0 : kInf;
      if (want_feature && site[static_cast<std::size_t>(i)]) (*feature)[static_cast<std::size_t>(i)] = i;
    }
  });
  const int axes = detail::spatial_axes(g);
  for (int a = 0; a < axes; ++a) {
    const detail::AxisLines lines(g, a);
    const std::int64_t n = lines.length, st = lines.stride;
    if (n == 1 && a > 0) continue;
    const double w2 = g.spacing[a] * g.spacing[a];
    const std::int64_t grain = std::max<std::int64_t>(1, 8192 / n);
    parallel_for(0, lines.count, grain, [&](std::int64_t l0, std::int64_t l1) {
      // Lines are handled in batches of up to kBatch neighbours in memory (consecutive line
      // numbers of axes 1 and 2 are adjacent voxels), gathered and scattered sample-major so
      // that each strided access brings in one cache line for the whole batch (one line at a
      // time, the 2^k strides of the z axis alias in the cache and miss on every sample).
      constexpr std::int64_t kBatch = 8;
      const auto len = static_cast<std::size_t>(n);
      std::vector<double> f(len * kBatch), z(len + 1);
      std::vector<std::int64_t> arg(len), v(len), feat(want_feature ? len * kBatch : 0);
      std::vector<double> out(len * kBatch);
      std::vector<std::int64_t> out_feat(want_feature ? len * kBatch : 0);
      for (std::int64_t l = l0; l < l1;) {
        const std::int64_t base = lines.line_start(l);
        std::int64_t nb = 1;
        if (a > 0)
          while (nb < kBatch && l + nb < l1 && lines.line_start(l + nb) == base + nb) ++nb;
        for (std::int64_t i = 0; i < n; ++i)
          for (std::int64_t b = 0; b < nb; ++b)
            f[static_cast<std::size_t>(b * n + i)] = dist[static_cast<std::size_t>(base + b + i * st)];
        if (want_feature)
          for (std::int64_t i = 0; i < n; ++i)
            for (std::int64_t b = 0; b < nb; ++b)
              feat[static_cast<std::size_t>(b * n + i)] =
                  (*feature)[static_cast<std::size_t>(base + b + i * st)];
        std::uint32_t touched = 0; // bit b: line b has a finite sample and is rewritten
        for (std::int64_t b = 0; b < nb; ++b) {
          const double* fb = f.data() + b * n;
          bool any = false;
          for (std::int64_t i = 0; i < n && !any; ++i) any = fb[i] != kInf;
          if (!any) continue;
          touched |= 1u << b;
          envelope_1d(fb, out.data() + b * n, arg.data(), n, w2, v.data(), z.data());
          if (want_feature)
            for (std::int64_t i = 0; i < n; ++i)
              out_feat[static_cast<std::size_t>(b * n + i)] =
                  feat[static_cast<std::size_t>(b * n + arg[static_cast<std::size_t>(i)])];
        }
        if (touched)
          for (std::int64_t i = 0; i < n; ++i)
            for (std::int64_t b = 0; b < nb; ++b) {
              if (!(touched >> b & 1u)) continue;
              dist[static_cast<std::size_t>(base + b + i * st)] = out[static_cast<std::size_t>(b * n + i)];
              if (want_feature)
                (*feature)[static_cast<std::size_t>(base + b + i * st)] =
                    out_feat[static_cast<std::size_t>(b * n + i)];
            }
        l += nb;
      }
    });
  }
  return dist;
}

DistanceResult distance_transform(ImageView<const std::uint8_t> mask, const DistanceOptions& opt) {
  const ImageGeometry& g = mask.geometry;
  detail::check_filter_input(g, mask.count(), "distance transform");
  const std::int64_t total = g.frame_voxels();
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  std::int64_t fg = 0;
  fg = parallel_reduce(
      std::int64_t{0}, total, std::int64_t{1} << 16, std::int64_t{0},
      [&](std::int64_t b, std::int64_t e) {
        std::int64_t c = 0;
        for (std::int64_t i = b; i < e; ++i) c += mask[i] != 0;
        return c;
      },
      [](std::int64_t x, std::int64_t y) { return x + y; });
  if (fg == 0) throw InputError("distance transform: the mask is empty (no foreground voxel)");
  std::vector<std::uint8_t> site = huge_vector<std::uint8_t>(static_cast<std::size_t>(total));
  if (!opt.signed_distance) {
    parallel_for(0, total, 1 << 16, [&](std::int64_t b, std::int64_t e) {
      for (std::int64_t i = b; i < e; ++i) site[static_cast<std::size_t>(i)] = mask[i] != 0;
    });
  } else {
    if (fg == total)
      throw InputError("signed distance transform: the mask has no background voxel, so no "
                       "boundary");
    const std::int64_t dz = nz > 1 ? 1 : 0;
    parallel_for(0, nz * ny, 16, [&](std::int64_t r0, std::int64_t r1) {
      for (std::int64_t r = r0; r < r1; ++r) {
        const std::int64_t k = r / ny, j = r % ny;
        for (std::int64_t i = 0; i < nx; ++i) {
          const std::int64_t o = g.offset(i, j, k);
          if (!mask[o]) continue;
          bool contour = false;
          for (std::int64_t c = -dz; c <= dz && !contour; ++c)
            for (std::int64_t b = -1; b <= 1 && !contour; ++b)
              for (std::int64_t a = -1; a <= 1; ++a) {
                if (!g.contains(i + a, j + b, k + c)) continue;
                if (!mask[g.offset(i + a, j + b, k + c)]) {
                  contour = true;
                  break;
                }
              }
          site[static_cast<std::size_t>(o)] = contour;
        }
      }
    });
  }
  DistanceResult res;
  std::vector<double> d2 =
      squared_distance_to_sites(g, site, opt.feature_transform ? &res.feature : nullptr);
  res.distance.buffer() = huge_vector<float>(static_cast<std::size_t>(total));
  res.distance.set_geometry(g);
  float* out = res.distance.data();
  const bool sgn = opt.signed_distance;
  parallel_for(0, total, 1 << 16, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const float v = static_cast<float>(std::sqrt(d2[static_cast<std::size_t>(i)]));
      out[i] = (sgn && mask[i]) ? -v : v;
    }
  });
  return res;
}

} // namespace anatomesh
