#include "anatomesh/segment/region_grow.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/segment/connectivity.hpp"

#include <cmath>
#include <string>

namespace anatomesh {

namespace {

void check_seeds(const ImageGeometry& g, const std::vector<Index3>& seeds) {
  if (seeds.empty()) throw InputError("--seed: at least one seed is needed");
  for (const auto& s : seeds)
    if (!g.contains(s[0], s[1], s[2]))
      throw InputError("--seed: " + std::to_string(s[0]) + "," + std::to_string(s[1]) + "," +
                       std::to_string(s[2]) + " is outside the image (size " +
                       std::to_string(g.size[0]) + "x" + std::to_string(g.size[1]) + "x" +
                       std::to_string(g.size[2]) + ")");
}

/// Breadth-first flood fill from the seeds of the voxels accepted by `in(value)` (first frame).
template <class Pred>
Image<std::uint8_t> flood(ImageView<const float> img, const std::vector<Index3>& seeds,
                          int connectivity, Pred&& in) {
  ImageGeometry g = img.geometry;
  const bool planar = g.size[2] == 1;
  const auto nb = neighbour_offsets(connectivity, planar);
  Image<std::uint8_t> out(g, 0);
  std::vector<std::int64_t> queue;
  for (const auto& s : seeds) {
    const std::int64_t o = g.offset(s[0], s[1], s[2]);
    if (!out[o] && in(img[o])) {
      out[o] = 1;
      queue.push_back(o);
    }
  }
  const std::int64_t nx = g.size[0], nxy = g.size[0] * g.size[1];
  for (std::size_t q = 0; q < queue.size(); ++q) {
    const std::int64_t v = queue[q];
    const std::int64_t k = v / nxy, j = (v % nxy) / nx, i = v % nx;
    for (const auto& d : nb) {
      const std::int64_t a = i + d[0], b = j + d[1], c = k + d[2];
      if (!g.contains(a, b, c)) continue;
      const std::int64_t w = (c * g.size[1] + b) * nx + a;
      if (out[w] || !in(img[w])) continue;
      out[w] = 1;
      queue.push_back(w);
    }
  }
  return out;
}

} // namespace

Image<std::uint8_t> connected_threshold(ImageView<const float> img,
                                        const std::vector<Index3>& seeds,
                                        const ConnectedThresholdOptions& o) {
  if (std::isnan(o.lower) || std::isnan(o.upper) || o.lower > o.upper)
    throw ParameterError("--lower/--upper: need lower <= upper (got " + error_number(o.lower) +
                         ", " + error_number(o.upper) + ")");
  check_connectivity(o.connectivity);
  check_seeds(img.geometry, seeds);
  const float lo = static_cast<float>(o.lower), hi = static_cast<float>(o.upper);
  return flood(img, seeds, o.connectivity, [&](float v) { return lo <= v && v <= hi; });
}

ConfidenceConnectedResult confidence_connected(ImageView<const float> img,
                                               const std::vector<Index3>& seeds,
                                               const ConfidenceConnectedOptions& o) {
  if (!(o.multiplier > 0) || !std::isfinite(o.multiplier))
    throw ParameterError("--multiplier: must be > 0 (got " + error_number(o.multiplier) + ")");
  if (o.iterations < 0 || o.iterations > 100)
    throw ParameterError("--iterations: " + std::to_string(o.iterations) +
                         " is out of range (0..100)");
  if (o.initial_radius < 0 || o.initial_radius > 20)
    throw ParameterError("--radius: " + std::to_string(o.initial_radius) +
                         " is out of range (0..20)");
  check_connectivity(o.connectivity);
  const ImageGeometry& g = img.geometry;
  check_seeds(g, seeds);
  const bool planar = g.size[2] == 1;
  const int R = o.initial_radius;
  // Seed statistics over clamped boxes (ITK's zero-flux Neumann boundary).
  double mean = 0, variance = 0;
  {
    double sum_sq = 0, total = 0;
    for (const auto& s : seeds) {
      double sum = 0, n = 0;
      const int rk = planar ? 0 : R;
      for (int dk = -rk; dk <= rk; ++dk)
        for (int dj = -R; dj <= R; ++dj)
          for (int di = -R; di <= R; ++di) {
            auto cl = [](std::int64_t x, std::int64_t n) { return x < 0 ? 0 : x >= n ? n - 1 : x; };
            const double v = img(cl(s[0] + di, g.size[0]), cl(s[1] + dj, g.size[1]),
                                 cl(s[2] + dk, g.size[2]));
            sum += v;
            sum_sq += v * v;
            n += 1;
          }
      mean += sum / n;
      total += n;
    }
    mean /= double(seeds.size());
    variance = total > 1 ? (sum_sq - mean * mean * total) / (total - 1) : 0.0;
  }
  double lowest = img(seeds[0][0], seeds[0][1], seeds[0][2]), highest = lowest;
  for (const auto& s : seeds) {
    const double v = img(s[0], s[1], s[2]);
    if (std::isnan(v)) throw InputError("--seed: the image is NaN at a seed");
    lowest = std::min(lowest, v);
    highest = std::max(highest, v);
  }
  ConfidenceConnectedResult r;
  auto band = [&] {
    const double sd = std::sqrt(std::max(variance, 0.0));
    r.lower = std::min(mean - o.multiplier * sd, lowest);
    r.upper = std::max(mean + o.multiplier * sd, highest);
    const float lo = static_cast<float>(r.lower), hi = static_cast<float>(r.upper);
    r.mask = flood(img, seeds, o.connectivity, [&](float v) { return lo <= v && v <= hi; });
    r.mean = mean;
    r.variance = variance;
  };
  band();
  for (int it = 0; it < o.iterations; ++it) {
    double sum = 0, sum_sq = 0, n = 0;
    for (std::int64_t i = 0; i < r.mask.count(); ++i)
      if (r.mask[i]) {
        const double v = img[i];
        sum += v;
        sum_sq += v * v;
        n += 1;
      }
    mean = sum / n;
    variance = n > 1 ? (sum_sq - sum * sum / n) / (n - 1) : 0.0;
    if (std::abs(variance) < 1e-300) break;
    band();
  }
  return r;
}

} // namespace anatomesh
