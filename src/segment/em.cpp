#include "anatomesh/segment/em.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/segment/threshold.hpp"
#include "segment/detail/smooth.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <numeric>
#include <string>

namespace anatomesh {

namespace {

constexpr std::int64_t grain = 1 << 15;

struct ClassSums {
  std::vector<double> w, wy, wyy;
};

/// Log-domain moments of a class for the gain estimate (delta method: σ_log = σ / m).
void set_log_moments(EmClass& c) {
  c.mean_log = std::log(c.mean);
  c.sigma_log = c.sigma / c.mean;
}

void check_mrf(double lambda, int sweeps) {
  if (!(lambda >= 0) || !(lambda <= 10))
    throw ParameterError("--mrf: " + error_number(lambda) + " is out of range (allowed 0..10)");
  if (sweeps < 0 || sweeps > 100)
    throw ParameterError("--mrf-iterations: " + std::to_string(sweeps) +
                         " is out of range (allowed 0..100)");
}

} // namespace

EmSegmenter::EmSegmenter(const Image<float>& image, const Image<std::uint8_t>* mask,
                         const EmOptions& o)
    : geometry_(image.geometry()), options_(o), image_(&image) {
  const int K = o.classes;
  if (K < 2 || K > 16)
    throw ParameterError("--classes: " + std::to_string(K) + " is out of range (allowed 2..16)");
  if (o.max_iterations < 1 || o.max_iterations > 1000)
    throw ParameterError("--iterations: " + std::to_string(o.max_iterations) +
                         " is out of range (allowed 1..1000)");
  if (o.tied_variance_iterations < 0 || o.tied_variance_iterations > 1000)
    throw ParameterError("tied_variance_iterations: " + std::to_string(o.tied_variance_iterations) +
                         " is out of range (allowed 0..1000)");
  if (!(o.tolerance > 0) || !std::isfinite(o.tolerance))
    throw ParameterError("--tolerance: must be > 0");
  if (!(o.bias_smoothness_mm > 0) || !(o.bias_smoothness_mm <= 1e4))
    throw ParameterError("--bias-smoothness: " + error_number(o.bias_smoothness_mm) +
                         " mm is out of range (allowed 0 < sigma <= 10000)");
  check_mrf(o.mrf_strength, o.mrf_iterations);
  if (image.empty()) throw InputError("EM: the image is empty");
  if (geometry_.size[3] != 1) throw InputError("EM: 4D images are not supported (one frame at a time)");
  if (mask && mask->count() != image.count())
    throw InputError("--mask: size " + std::to_string(mask->count()) +
                     " voxels differs from the image (" + std::to_string(image.count()) + ")");
  for (std::int64_t i = 0; i < image.count(); ++i) {
    const float v = image[i];
    if (mask) {
      if (!(*mask)[i]) continue;
      if (!std::isfinite(v))
        throw InputError("EM: the image has a non-finite value inside the mask at voxel " +
                         std::to_string(i));
    } else if (!(std::isfinite(v) && v > 0)) {
      continue;
    }
    index_.push_back(i);
  }
  if (index_.empty())
    throw InputError(mask ? "--mask: the mask is empty" : "EM: the image has no positive voxels");
  // Log intensities, with non-positive values clamped to 1e-3 × the median.
  std::vector<float> vals(index_.size());
  for (std::size_t n = 0; n < index_.size(); ++n) vals[n] = image[index_[n]];
  std::vector<float> sorted = vals;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                   sorted.end());
  const double median = sorted[sorted.size() / 2];
  const double floor_v = median > 0 ? 1e-3 * median : 1e-6;
  y_.resize(index_.size());
  for (std::size_t n = 0; n < index_.size(); ++n)
    y_[n] = std::log(std::max<double>(vals[n], floor_v));
  // Distinct values (up to K).
  std::vector<double> distinct;
  for (double v : y_) {
    if (std::find(distinct.begin(), distinct.end(), v) == distinct.end()) distinct.push_back(v);
    if (static_cast<int>(distinct.size()) >= K) break;
  }
  if (distinct.size() == 1)
    throw InputError("EM: the image is constant inside the mask (" + error_number(vals[0]) +
                     "): nothing to classify");
  if (static_cast<int>(distinct.size()) < K)
    throw ParameterError("--classes: " + std::to_string(K) + " classes but the image has only " +
                         std::to_string(distinct.size()) + " distinct values inside the mask");

  // Initial hard assignment.
  std::vector<int> cls(y_.size(), 0);
  if (o.init == EmInit::otsu) {
    Image<std::uint8_t> m(geometry_, 0);
    for (auto i : index_) m[i] = 1;
    const auto t = multi_otsu_thresholds(image.cview(), K, {.bins = 256, .mask = &m});
    for (std::size_t n = 0; n < y_.size(); ++n)
      cls[n] = static_cast<int>(std::lower_bound(t.begin(), t.end(), double(vals[n])) - t.begin());
  } else {
    // 1D k-means on the intensities (linear, where the classes are modelled; in the log domain
    // a dark noisy class is skewed and would be split).
    std::vector<double> ys(vals.begin(), vals.end());
    std::sort(ys.begin(), ys.end());
    std::vector<double> c(static_cast<std::size_t>(K));
    // Centres evenly spaced over the 0.5–99.5 % range (quantile centres would split a large
    // class, e.g. CSF, in two).
    const double q0 = ys[static_cast<std::size_t>(0.005 * static_cast<double>(ys.size() - 1))];
    const double q1 = ys[static_cast<std::size_t>(0.995 * static_cast<double>(ys.size() - 1))];
    for (int j = 0; j < K; ++j) c[static_cast<std::size_t>(j)] = q0 + (j + 0.5) / K * (q1 - q0);
    // Lloyd iterations on the sorted 1D samples (prefix sums make each O(K log N)).
    std::vector<double> pre(ys.size() + 1, 0.0);
    for (std::size_t n = 0; n < ys.size(); ++n) pre[n + 1] = pre[n] + ys[n];
    for (int it = 0; it < 100; ++it) {
      std::vector<double> nc = c;
      std::size_t a = 0;
      for (int j = 0; j < K; ++j) {
        const std::size_t b =
            j + 1 < K ? static_cast<std::size_t>(
                            std::upper_bound(ys.begin(), ys.end(),
                                             0.5 * (c[static_cast<std::size_t>(j)] +
                                                    c[static_cast<std::size_t>(j + 1)])) -
                            ys.begin())
                      : ys.size();
        if (b > a) nc[static_cast<std::size_t>(j)] = (pre[b] - pre[a]) / double(b - a);
        a = std::max(a, b);
      }
      std::sort(nc.begin(), nc.end());
      if (nc == c) break;
      c = nc;
    }
    for (std::size_t n = 0; n < y_.size(); ++n) {
      int best = 0;
      for (int j = 1; j < K; ++j)
        if (std::abs(vals[n] - c[static_cast<std::size_t>(j)]) <
            std::abs(vals[n] - c[static_cast<std::size_t>(best)]))
          best = j;
      cls[n] = best;
    }
  }
  classes_.assign(static_cast<std::size_t>(K), {});
  std::vector<double> sw(static_cast<std::size_t>(K), 0), sx(sw), sxx(sw);
  for (std::size_t n = 0; n < y_.size(); ++n) {
    const auto j = static_cast<std::size_t>(cls[n]);
    const double x = std::exp(y_[n]);
    sw[j] += 1;
    sx[j] += x;
    sxx[j] += x * x;
  }
  const auto [vmin_it, vmax_it] = std::minmax_element(vals.begin(), vals.end());
  const double vmin = std::max<double>(*vmin_it, floor_v), vrange = double(*vmax_it) - vmin;
  sigma_floor_ = std::max(1e-3 * vrange, 1e-9);
  for (std::size_t j = 0; j < classes_.size(); ++j) {
    auto& c = classes_[j];
    const double w = std::max(sw[j], 1.0);
    c.mean = sw[j] > 0 ? sx[j] / w : vmin + (double(j) + 0.5) / K * vrange;
    c.sigma = std::max(std::sqrt(std::max(sxx[j] / w - c.mean * c.mean, 0.0)),
                       std::max(sigma_floor_, 0.05 * vrange / K));
    c.prior = std::max(sw[j] / double(y_.size()), 1e-6);
  }
  if (o.tied_variance_iterations > 0) {
    double pooled = 0;
    for (std::size_t j = 0; j < classes_.size(); ++j)
      pooled += sw[j] * classes_[j].sigma * classes_[j].sigma;
    const double sp = std::max(std::sqrt(pooled / double(y_.size())), sigma_floor_);
    for (auto& c : classes_) c.sigma = sp;
  }
  for (auto& c : classes_) set_log_moments(c);
  beta_.assign(y_.size(), 0.0);
  w_.assign(y_.size() * static_cast<std::size_t>(K), 0.0f);
}

void EmSegmenter::e_step() {
  const auto K = static_cast<std::size_t>(options_.classes);
  std::vector<double> inv(K), ls(K), mu(K);
  for (std::size_t j = 0; j < K; ++j) {
    inv[j] = 1.0 / classes_[j].sigma;
    ls[j] = std::log(classes_[j].prior) - std::log(classes_[j].sigma);
    mu[j] = classes_[j].mean;
  }
  x_.resize(y_.size());
  parallel_for(0, static_cast<std::int64_t>(y_.size()), grain,
               [&](std::int64_t a, std::int64_t b) {
                 std::vector<double> l(K);
                 for (std::int64_t n = a; n < b; ++n) {
                   const auto u = static_cast<std::size_t>(n);
                   const double x = std::exp(y_[u] - beta_[u]); // bias-corrected intensity
                   x_[u] = x;
                   double mx = -1e300;
                   for (std::size_t j = 0; j < K; ++j) {
                     const double z = (x - mu[j]) * inv[j];
                     l[j] = ls[j] - 0.5 * z * z;
                     mx = std::max(mx, l[j]);
                   }
                   double s = 0;
                   for (std::size_t j = 0; j < K; ++j) s += (l[j] = std::exp(l[j] - mx));
                   float* w = &w_[u * K];
                   for (std::size_t j = 0; j < K; ++j) w[j] = static_cast<float>(l[j] / s);
                 }
               });
}

void EmSegmenter::update_classes() {
  const auto K = static_cast<std::size_t>(options_.classes);
  const ClassSums zero{std::vector<double>(K, 0), std::vector<double>(K, 0),
                       std::vector<double>(K, 0)};
  const ClassSums s = parallel_reduce(
      0, static_cast<std::int64_t>(y_.size()), grain, zero,
      [&](std::int64_t a, std::int64_t b) {
        ClassSums c = zero;
        for (std::int64_t n = a; n < b; ++n) {
          const double r = x_[static_cast<std::size_t>(n)];
          const float* w = &w_[static_cast<std::size_t>(n) * K];
          for (std::size_t j = 0; j < K; ++j) {
            c.w[j] += w[j];
            c.wy[j] += w[j] * r;
            c.wyy[j] += w[j] * r * r;
          }
        }
        return c;
      },
      [&](ClassSums acc, const ClassSums& c) {
        for (std::size_t j = 0; j < K; ++j) {
          acc.w[j] += c.w[j];
          acc.wy[j] += c.wy[j];
          acc.wyy[j] += c.wyy[j];
        }
        return acc;
      });
  const bool tied = iterations_ < options_.tied_variance_iterations;
  double pooled = 0, total = 0;
  for (std::size_t j = 0; j < K; ++j) {
    auto& c = classes_[j];
    if (s.w[j] < 1e-9) {
      c.prior = 1e-6;
      continue;
    }
    c.mean = std::max(s.wy[j] / s.w[j], 1e-12);
    c.sigma = std::max(std::sqrt(std::max(s.wyy[j] / s.w[j] - c.mean * c.mean, 0.0)),
                       sigma_floor_);
    c.prior = std::max(s.w[j] / double(y_.size()), 1e-6);
    pooled += s.w[j] * c.sigma * c.sigma;
    total += s.w[j];
  }
  if (tied && total > 0) {
    const double sp = std::max(std::sqrt(pooled / total), sigma_floor_);
    for (auto& c : classes_) c.sigma = sp;
  }
  for (auto& c : classes_) set_log_moments(c);
}

double EmSegmenter::update_bias() {
  const auto K = static_cast<std::size_t>(options_.classes);
  const std::size_t M = y_.size();
  std::vector<double> num(M), den(M);
  std::vector<double> inv2(K);
  for (std::size_t j = 0; j < K; ++j) inv2[j] = 1.0 / (classes_[j].sigma_log * classes_[j].sigma_log);
  parallel_for(0, static_cast<std::int64_t>(M), grain, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t n = a; n < b; ++n) {
      const auto u = static_cast<std::size_t>(n);
      const float* w = &w_[u * K];
      double r = 0, p = 0;
      for (std::size_t j = 0; j < K; ++j) {
        r += w[j] * (y_[u] - classes_[j].mean_log) * inv2[j];
        p += w[j] * inv2[j];
      }
      num[u] = r;
      den[u] = p;
    }
  });
  // Only the masked voxels are filtered and sampled; the whole-grid field is built once, in
  // result().
  auto f = std::make_shared<detail::CoarseLowpass>(
      detail::coarse_lowpass(geometry_, index_, num, den, options_.bias_smoothness_mm));
  std::vector<double> field;
  detail::sample_lowpass(*f, geometry_, index_, field);
  double mean = 0;
  for (double v : field) mean += v;
  mean /= double(M);
  double change = 0;
  for (std::size_t n = 0; n < M; ++n) {
    const double b = field[n] - mean;
    change = std::max(change, std::abs(b - beta_[n]));
    beta_[n] = b;
  }
  lowpass_ = std::move(f);
  bias_offset_ = mean;
  return change;
}

double EmSegmenter::step() {
  e_step();
  std::vector<double> old_means(classes_.size());
  for (std::size_t j = 0; j < classes_.size(); ++j) old_means[j] = classes_[j].mean_log;
  update_classes();
  double change = 0;
  if (options_.estimate_bias) {
    change = update_bias();
  }
  for (std::size_t j = 0; j < classes_.size(); ++j)
    change = std::max(change, std::abs(classes_[j].mean_log - old_means[j]));
  ++iterations_;
  last_change_ = change;
  converged_ = iterations_ > std::max(1, options_.tied_variance_iterations) &&
               change < options_.tolerance;
  return change;
}

EmResult EmSegmenter::run(Progress& progress) {
  while (iterations_ < options_.max_iterations) {
    progress.report(double(iterations_) / options_.max_iterations, "EM");
    step();
    if (converged_) break;
  }
  e_step(); // posteriors consistent with the final parameters
  progress.report(1.0, "EM");
  return result();
}

std::vector<std::uint8_t> EmSegmenter::hard_labels(EmLabelRule rule, double lambda,
                                                    int sweeps) const {
  const auto K = static_cast<std::size_t>(options_.classes);
  const auto M = static_cast<std::int64_t>(y_.size());
  // Data term D_nj (log-likelihood up to a constant) of the label rule.
  std::vector<double> bias(K), inv(K), mu(K);
  double pooled = 0, total = 0;
  for (const auto& c : classes_) {
    pooled += c.prior * c.sigma * c.sigma;
    total += c.prior;
  }
  const double sp = std::max(std::sqrt(pooled / total), sigma_floor_);
  for (std::size_t j = 0; j < K; ++j) {
    const auto& c = classes_[j];
    mu[j] = c.mean;
    if (rule == EmLabelRule::posterior) {
      inv[j] = 1.0 / c.sigma;
      bias[j] = std::log(c.prior) - std::log(c.sigma);
    } else {
      inv[j] = 1.0 / sp;
      bias[j] = 0;
    }
  }
  std::vector<float> data(static_cast<std::size_t>(M) * K), q(data.size());
  const auto normalise = [K](const double* l, float* out) {
    double mx = -1e300;
    for (std::size_t j = 0; j < K; ++j) mx = std::max(mx, l[j]);
    double s = 0;
    double e[16];
    for (std::size_t j = 0; j < K; ++j) s += (e[j] = std::exp(l[j] - mx));
    for (std::size_t j = 0; j < K; ++j) out[j] = static_cast<float>(e[j] / s);
  };
  parallel_for(0, M, grain, [&](std::int64_t a, std::int64_t b) {
    double l[16];
    for (std::int64_t n = a; n < b; ++n) {
      const auto u = static_cast<std::size_t>(n);
      const double x = std::exp(y_[u] - beta_[u]); // corrected by the current gain
      for (std::size_t j = 0; j < K; ++j) {
        const double z = (x - mu[j]) * inv[j];
        l[j] = bias[j] - 0.5 * z * z;
        data[u * K + j] = static_cast<float>(l[j]);
      }
      normalise(l, &q[u * K]);
    }
  });
  if (lambda > 0 && sweeps > 0) {
    // Slot of each grid voxel in the masked arrays (−1 outside the mask).
    const auto& g = geometry_;
    const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
    std::vector<std::int32_t> slot(static_cast<std::size_t>(nx * ny * nz), -1);
    for (std::int64_t n = 0; n < M; ++n)
      slot[static_cast<std::size_t>(index_[static_cast<std::size_t>(n)])] =
          static_cast<std::int32_t>(n);
    // Neighbour weights ∝ 1/spacing over the axes the image has, normalised to mean 1.
    const std::int64_t extent[3] = {nx, ny, nz}, stride[3] = {1, nx, nx * ny};
    double wsum = 0;
    int axes = 0;
    double cw[3] = {0, 0, 0};
    for (int a = 0; a < 3; ++a)
      if (extent[a] > 1) {
        cw[a] = 1.0 / g.spacing[a];
        wsum += cw[a];
        ++axes;
      }
    for (double& c : cw) c = wsum > 0 ? c * axes / wsum : 0;
    std::vector<float> prev(q.size());
    for (int it = 0; it < sweeps; ++it) {
      prev.swap(q);
      // Jacobi sweep: every voxel reads only `prev`, so the result is thread-count independent.
      parallel_for(0, M, grain, [&](std::int64_t a, std::int64_t b) {
        double l[16];
        for (std::int64_t n = a; n < b; ++n) {
          const auto u = static_cast<std::size_t>(n);
          const std::int64_t off = index_[u];
          const std::int64_t c[3] = {off % nx, (off / nx) % ny, off / (nx * ny)};
          for (std::size_t j = 0; j < K; ++j) l[j] = data[u * K + j];
          for (int ax = 0; ax < 3; ++ax) {
            if (cw[ax] == 0) continue;
            const double wb = lambda * cw[ax];
            if (c[ax] > 0) {
              const std::int32_t s = slot[static_cast<std::size_t>(off - stride[ax])];
              if (s >= 0)
                for (std::size_t j = 0; j < K; ++j) l[j] += wb * prev[std::size_t(s) * K + j];
            }
            if (c[ax] + 1 < extent[ax]) {
              const std::int32_t s = slot[static_cast<std::size_t>(off + stride[ax])];
              if (s >= 0)
                for (std::size_t j = 0; j < K; ++j) l[j] += wb * prev[std::size_t(s) * K + j];
            }
          }
          normalise(l, &q[u * K]);
        }
      });
    }
  }
  std::vector<std::uint8_t> out(static_cast<std::size_t>(M));
  parallel_for(0, M, grain, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t n = a; n < b; ++n) {
      const float* w = &q[static_cast<std::size_t>(n) * K];
      std::size_t best = 0;
      for (std::size_t j = 1; j < K; ++j)
        if (w[j] > w[best]) best = j;
      out[static_cast<std::size_t>(n)] = static_cast<std::uint8_t>(best);
    }
  });
  return out;
}

std::vector<std::uint8_t> EmSegmenter::rank() const {
  // Class order by increasing mean.
  const std::size_t K = classes_.size();
  std::vector<std::size_t> order(K);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return classes_[a].mean_log < classes_[b].mean_log;
  });
  std::vector<std::uint8_t> rank(K);
  for (std::size_t k = 0; k < K; ++k) rank[order[k]] = static_cast<std::uint8_t>(k + 1);
  return rank;
}

Image<std::uint8_t> EmSegmenter::labels(EmLabelRule rule, double mrf_strength,
                                        int mrf_iterations) const {
  check_mrf(mrf_strength, mrf_iterations);
  const std::vector<std::uint8_t> rank = this->rank();
  const std::vector<std::uint8_t> hard = hard_labels(rule, mrf_strength, mrf_iterations);
  Image<std::uint8_t> out(geometry_, 0);
  for (std::size_t n = 0; n < index_.size(); ++n) out[index_[n]] = rank[hard[n]];
  return out;
}

EmResult EmSegmenter::result() const {
  const auto K = static_cast<std::size_t>(options_.classes);
  EmResult r;
  const std::vector<std::uint8_t> rank = this->rank();
  r.classes.resize(K);
  for (std::size_t j = 0; j < K; ++j) r.classes[rank[j] - 1u] = classes_[j];
  r.labels = Image<std::uint8_t>(geometry_, 0);
  if (options_.probabilities)
    for (std::size_t k = 0; k < K; ++k) r.probabilities.emplace_back(geometry_, 0.0f);
  const std::vector<std::uint8_t> hard =
      hard_labels(options_.label_rule, options_.mrf_strength, options_.mrf_iterations);
  for (std::size_t n = 0; n < y_.size(); ++n) {
    const float* w = &w_[n * K];
    r.labels[index_[n]] = rank[hard[n]];
    if (options_.probabilities)
      for (std::size_t j = 0; j < K; ++j) r.probabilities[rank[j] - 1u][index_[n]] = w[j];
  }
  const std::vector<float> beta_full =
      lowpass_ ? detail::sample_lowpass_full(*lowpass_, geometry_, bias_offset_)
               : std::vector<float>(static_cast<std::size_t>(geometry_.frame_voxels()), 0.0f);
  r.bias_field = Image<float>(geometry_, 1.0f);
  r.corrected = Image<float>(geometry_, 0.0f);
  float* gain = r.bias_field.data();
  float* corr = r.corrected.data();
  const float* in = image_->data();
  parallel_for(0, r.bias_field.count(), 1 << 16, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t i = a; i < b; ++i) {
      const float g = std::exp(beta_full[static_cast<std::size_t>(i)]);
      gain[i] = g;
      corr[i] = in[i] / g;
    }
  });
  r.iterations = iterations_;
  r.converged = converged_;
  r.last_change = last_change_;
  return r;
}

EmResult em_segment(const Image<float>& image, const Image<std::uint8_t>* mask,
                    const EmOptions& options, Progress& progress) {
  EmSegmenter s(image, mask, options);
  return s.run(progress);
}

} // namespace anatomesh
