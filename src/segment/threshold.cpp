#include "anatomesh/segment/threshold.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace anatomesh {

namespace {

struct Histogram {
  double min = 0, width = 1;
  std::vector<double> count;
  std::int64_t distinct_up_to_k = 0; // number of distinct values, capped
};

/// Histogram of finite (masked) samples over [min, max + (max − min)/(bins·100)] in `bins`
/// equal bins (ITK's ImageToHistogramFilter with its default marginal scale of 100).
Histogram histogram(ImageView<const float> img, const OtsuOptions& o, int cap_distinct,
                    const char* what) {
  if (o.bins < 2 || o.bins > 65536)
    throw ParameterError("--bins: " + std::to_string(o.bins) + " is out of range (2..65536)");
  const std::uint8_t* m = nullptr;
  if (o.mask) {
    if (o.mask->count() != img.count()) throw InputError("--mask: its size differs from the image");
    m = o.mask->data();
  }
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  std::int64_t n = 0;
  std::vector<float> distinct;
  for (std::int64_t i = 0; i < img.count(); ++i) {
    if (m && !m[i]) continue;
    const float v = img[i];
    if (!std::isfinite(v)) continue;
    lo = std::min(lo, double(v));
    hi = std::max(hi, double(v));
    ++n;
    if (static_cast<int>(distinct.size()) < cap_distinct &&
        std::find(distinct.begin(), distinct.end(), v) == distinct.end())
      distinct.push_back(v);
  }
  if (n == 0)
    throw InputError(std::string(what) + ": no finite samples" + (m ? " inside the mask" : ""));
  if (!(hi > lo))
    throw InputError(std::string(what) + ": the image is constant (" + error_number(lo) +
                     "): no threshold separates it");
  Histogram h;
  h.min = lo;
  const double max = hi + (hi - lo) / o.bins / 100.0;
  h.width = (max - lo) / o.bins;
  h.count.assign(static_cast<std::size_t>(o.bins), 0.0);
  for (std::int64_t i = 0; i < img.count(); ++i) {
    if (m && !m[i]) continue;
    const float v = img[i];
    if (!std::isfinite(v)) continue;
    auto b = static_cast<std::int64_t>((v - lo) / h.width);
    b = std::clamp<std::int64_t>(b, 0, o.bins - 1);
    h.count[static_cast<std::size_t>(b)] += 1;
  }
  h.distinct_up_to_k = static_cast<std::int64_t>(distinct.size());
  return h;
}

} // namespace

Image<std::uint8_t> binary_threshold(ImageView<const float> img, double lower, double upper) {
  if (std::isnan(lower)) throw ParameterError("--lower: must be a number");
  if (std::isnan(upper)) throw ParameterError("--upper: must be a number");
  if (lower > upper)
    throw ParameterError("--lower/--upper: lower (" + error_number(lower) +
                         ") is greater than upper (" + error_number(upper) + ")");
  Image<std::uint8_t> out(img.geometry);
  std::uint8_t* o = out.data();
  parallel_for(0, img.count(), 1 << 16, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t i = a; i < b; ++i) o[i] = img[i] >= lower && img[i] <= upper;
  });
  return out;
}

std::vector<double> multi_otsu_thresholds(ImageView<const float> img, int K,
                                          const OtsuOptions& o) {
  if (K < 2 || K > 16)
    throw ParameterError("--multi-otsu: " + std::to_string(K) +
                         " classes is out of range (allowed 2..16)");
  const Histogram h = histogram(img, o, K, "--multi-otsu");
  if (h.distinct_up_to_k < K)
    throw ParameterError("--multi-otsu: " + std::to_string(K) + " classes but the image has only " +
                         std::to_string(h.distinct_up_to_k) + " distinct values");
  const int nb = static_cast<int>(h.count.size());
  if (K > nb) throw ParameterError("--multi-otsu: more classes than histogram bins");
  // Prefix sums of frequency and first moment (bin centres, as ITK's measurement vectors).
  double total = 0;
  for (double c : h.count) total += c;
  std::vector<double> P(static_cast<std::size_t>(nb + 1), 0.0), S(P);
  for (int b = 0; b < nb; ++b) {
    const double p = h.count[static_cast<std::size_t>(b)] / total;
    const double x = h.min + (b + 0.5) * h.width;
    P[static_cast<std::size_t>(b + 1)] = P[static_cast<std::size_t>(b)] + p;
    S[static_cast<std::size_t>(b + 1)] = S[static_cast<std::size_t>(b)] + p * x;
  }
  auto cost = [&](int a, int b) {
    const double w = P[static_cast<std::size_t>(b)] - P[static_cast<std::size_t>(a)];
    const double s = S[static_cast<std::size_t>(b)] - S[static_cast<std::size_t>(a)];
    return w > 0 ? s * s / w : 0.0;
  };
  // best[k][b]: classes 0..k covering bins [0, b), each class non-empty in bins.
  const double ninf = -std::numeric_limits<double>::infinity();
  std::vector<std::vector<double>> best(static_cast<std::size_t>(K),
                                        std::vector<double>(static_cast<std::size_t>(nb + 1), ninf));
  std::vector<std::vector<int>> arg(static_cast<std::size_t>(K),
                                    std::vector<int>(static_cast<std::size_t>(nb + 1), -1));
  for (int b = 1; b <= nb; ++b) best[0][static_cast<std::size_t>(b)] = cost(0, b);
  for (int k = 1; k < K; ++k)
    for (int b = k + 1; b <= nb; ++b)
      for (int a = k; a < b; ++a) {
        const double prev = best[static_cast<std::size_t>(k - 1)][static_cast<std::size_t>(a)];
        if (prev == ninf) continue;
        const double v = prev + cost(a, b);
        if (v > best[static_cast<std::size_t>(k)][static_cast<std::size_t>(b)] * (1 + 1e-14) ||
            arg[static_cast<std::size_t>(k)][static_cast<std::size_t>(b)] < 0) {
          best[static_cast<std::size_t>(k)][static_cast<std::size_t>(b)] = v;
          arg[static_cast<std::size_t>(k)][static_cast<std::size_t>(b)] = a;
        }
      }
  std::vector<double> t(static_cast<std::size_t>(K - 1));
  int b = nb;
  for (int k = K - 1; k >= 1; --k) {
    const int a = arg[static_cast<std::size_t>(k)][static_cast<std::size_t>(b)];
    t[static_cast<std::size_t>(k - 1)] = h.min + a * h.width; // upper edge of bin a − 1
    b = a;
  }
  return t;
}

double otsu_threshold(ImageView<const float> img, const OtsuOptions& o) {
  return multi_otsu_thresholds(img, 2, o)[0];
}

Image<std::uint8_t> apply_thresholds(ImageView<const float> img, const std::vector<double>& t,
                                     const Image<std::uint8_t>* mask) {
  if (!std::is_sorted(t.begin(), t.end()))
    throw ParameterError("thresholds must be ascending");
  if (mask && mask->count() != img.count())
    throw InputError("--mask: its size differs from the image");
  Image<std::uint8_t> out(img.geometry);
  std::uint8_t* o = out.data();
  const std::uint8_t* m = mask ? mask->data() : nullptr;
  parallel_for(0, img.count(), 1 << 16, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t i = a; i < b; ++i) {
      if (m && !m[i]) {
        o[i] = 0;
        continue;
      }
      const double v = img[i];
      const auto k = static_cast<int>(std::lower_bound(t.begin(), t.end(), v) - t.begin());
      o[i] = static_cast<std::uint8_t>(m ? k + 1 : k);
    }
  });
  return out;
}

} // namespace anatomesh
