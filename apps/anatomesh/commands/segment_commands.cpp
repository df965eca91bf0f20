// `anatomesh segment threshold|grow|confidence|em IN OUT ...`: voxel segmentation.
#include "command.hpp"
#include "segment_simplex.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/segment/em.hpp"
#include "anatomesh/segment/region_grow.hpp"
#include "anatomesh/segment/threshold.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <sstream>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

/// Parses "X,Y,Z" (or "X,Y" for 2D) into a voxel index; with `world`, mm mapped through `g`.
Index3 parse_seed(const std::string& text, const ImageGeometry& g, bool world) {
  const auto n = static_cast<std::size_t>(std::count(text.begin(), text.end(), ',')) + 1;
  if (n != 2 && n != 3) throw ParameterError("--seed: '" + text + "' is not X,Y,Z");
  if (n == 2 && g.dimension >= 3 && g.size[2] > 1)
    throw ParameterError("--seed: '" + text + "' has two coordinates, but the image is 3D (" +
                         std::to_string(g.size[2]) + " slices): give X,Y,Z");
  std::vector<double> v = parse_numbers(text, n, "--seed");
  if (v.size() == 2) v.push_back(0);
  if (v.size() != 3 || !std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]))
    throw ParameterError("--seed: '" + text + "' is not X,Y,Z");
  Vec3d idx(v[0], v[1], v[2]);
  if (world) idx = g.world_to_index(idx);
  for (int a = 0; a < 3; ++a)
    if (!world && idx[a] != std::round(idx[a]))
      throw ParameterError("--seed: '" + text + "' must be integer voxel indices (or use --seed-world)");
  // checked here, before rounding to integers, which would wrap coordinates beyond 2^63
  const std::int64_t nz = g.dimension >= 3 ? g.size[2] : 1;
  const std::array<std::int64_t, 3> size{g.size[0], g.size[1], nz};
  for (int a = 0; a < 3; ++a)
    if (!(std::round(idx[a]) >= 0 && std::round(idx[a]) <= double(size[std::size_t(a)] - 1)))
      throw ParameterError(
          fmt::format("--seed: {}{} is outside the image (size {}x{}x{}{})", text,
                      world ? " mm" : "", size[0], size[1], size[2],
                      world ? fmt::format("; voxel {:g},{:g},{:g}", idx[0], idx[1], idx[2]) : ""));
  return {std::llround(idx[0]), std::llround(idx[1]), std::llround(idx[2])};
}

Image<std::uint8_t> read_mask(const std::string& path, const ImageGeometry& g, const ImageReadOptions& ro) {
  const Image<float> m = to_float(read_image(path, ro));
  if (!m.geometry().same_grid(g, 1e-4))
    throw InputError("--mask: '" + path + "' is not on the grid of the input image");
  Image<std::uint8_t> out(g, 0);
  for (std::int64_t i = 0; i < out.count(); ++i) out[i] = m[i] != 0 && !std::isnan(m[i]);
  return out;
}

nlohmann::json seeds_json(const std::vector<Index3>& s) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& x : s) j.push_back({x[0], x[1], x[2]});
  return j;
}

std::int64_t count_nonzero(const Image<std::uint8_t>& m) {
  std::int64_t n = 0;
  for (auto v : m.buffer()) n += v != 0;
  return n;
}

class SegmentCommand final : public Command {
public:
  void add_options(CLI::App& app) override {
    add_allow_external_data_flag(app, allow_external_data_);
    app.require_subcommand(1, 1);
    auto io = [&](CLI::App* s) {
      s->add_option("IN", in_, "input image")->required();
      s->add_option("OUT", out_, "output label image")->required();
    };
    threshold_ = app.add_subcommand("threshold", "band threshold, Otsu, or multi-level Otsu");
    io(threshold_);
    threshold_->add_option("--lower", lower_, "lower bound (inclusive) of the band");
    threshold_->add_option("--upper", upper_, "upper bound (inclusive) of the band");
    threshold_->add_flag("--otsu", otsu_, "Otsu's threshold: foreground is I > t");
    threshold_->add_option("--multi-otsu", multi_otsu_, "K classes (2..16): labels 0..K-1")
        ->check(CLI::Range(2, 16));
    bins_opt_ = threshold_->add_option("--bins", bins_, "histogram bins for Otsu (2..65536)")
                    ->default_val(128);
    threshold_->add_option("--mask", mask_, "only voxels with mask != 0 (output 0 outside)");

    grow_ = app.add_subcommand("grow", "connected threshold region growing from seeds");
    io(grow_);
    grow_->add_option("--seed", seeds_, "seed X,Y,Z in voxel indices (repeatable)")->required();
    grow_->add_flag("--seed-world", seed_world_, "seeds are world LPS mm");
    grow_->add_option("--lower", lower_, "lower bound (inclusive)")->required();
    grow_->add_option("--upper", upper_, "upper bound (inclusive)")->required();
    grow_->add_option("--connectivity", connectivity_, "6, 18 or 26 (4/8 in 2D)")->default_val(6);

    confidence_ = app.add_subcommand("confidence", "confidence connected (ITK's algorithm)");
    io(confidence_);
    confidence_->add_option("--seed", seeds_, "seed X,Y,Z in voxel indices (repeatable)")
        ->required();
    confidence_->add_flag("--seed-world", seed_world_, "seeds are world LPS mm");
    confidence_->add_option("--multiplier", multiplier_, "band half-width in sigmas (> 0)")
        ->default_val(2.5);
    confidence_->add_option("--iterations", iterations_, "re-estimations (0..100)")->default_val(4);
    confidence_->add_option("--radius", radius_, "seed neighbourhood radius in voxels (0..20)")
        ->default_val(1);
    confidence_->add_option("--connectivity", connectivity_, "6, 18 or 26")->default_val(6);

    em_ = app.add_subcommand("em", "EM tissue classes with a gain field (Wells et al. 1996)");
    io(em_);
    em_->add_option("--classes", classes_, "K classes (2..16), numbered by intensity")
        ->default_val(3);
    em_->add_option("--mask", mask_, "voxels to classify (default: every voxel > 0)");
    em_->add_option("--bias-field", bias_out_, "write the estimated gain field here");
    em_->add_option("--corrected", corrected_out_, "write the bias-corrected image here");
    em_->add_option("--probabilities", prob_prefix_,
                    "write per-class posteriors to PREFIX<k>.nii.gz");
    em_->add_option("--iterations", em_iterations_, "maximum iterations (1..1000)")
        ->default_val(30);
    em_->add_option("--bias-smoothness", smoothness_, "sigma of the gain low-pass in mm (> 0)")
        ->default_val(30.0);
    em_->add_option("--init", init_, "kmeans or otsu")->default_val("kmeans");
    em_->add_flag("--no-bias", no_bias_, "plain Gaussian mixture (no gain field)");
    em_->add_option("--label-rule", label_rule_,
                    "final labels: nearest-mean (pooled sigma, equal priors: midpoint "
                    "boundaries) or posterior (per-class sigma and priors)")
        ->default_val("nearest-mean");
    em_->add_option("--mrf", mrf_, "Potts prior strength on the final labels (0 = off, 0..10)")
        ->default_val(1.0);
    em_->add_option("--mrf-iterations", mrf_iterations_, "mean-field sweeps (0..100)")
        ->default_val(3);

    simplex_ = app.add_subcommand("simplex", "deformable 2-simplex mesh (Delingette 1999)");
    add_simplex_options(simplex_, simplex_args_);
  }

  void run(Context& ctx) override {
    if (simplex_->parsed()) {
      run_simplex(ctx, simplex_args_);
      return;
    }
    ctx.check_image_output(out_, true);
    for (const auto* p : {&bias_out_, &corrected_out_})
      if (!p->empty()) ctx.check_image_output(*p);
    if (em_->parsed() && !prob_prefix_.empty())
      for (int k = 1; k <= std::min(classes_, 16); ++k)
        ctx.check_output(prob_file(k)); // 2..16 checked later
    Image<float> img;
    {
      auto t = ctx.time(Phase::read);
      img = to_float(read_image(in_, image_read_options(allow_external_data_)));
    }
    nlohmann::json params, metrics;
    Image<std::uint8_t> out;
    std::vector<fs::path> inputs{in_};
    if (threshold_->parsed()) run_threshold(ctx, img, out, params, metrics, inputs);
    else if (grow_->parsed() || confidence_->parsed()) run_grow(ctx, img, out, params, metrics);
    else run_em(ctx, img, out, params, metrics, inputs);
    {
      auto t = ctx.time(Phase::write);
      write_image(AnyImage(std::move(out)), out_, {.force = ctx.force()});
      ctx.write_sidecar(out_, inputs, params, metrics);
    }
    nlohmann::json j = ctx.summary();
    j["output"] = out_;
    j["parameters"] = params;
    j.update(metrics);
    if (!ctx.json()) std::cout << "wrote " << out_ << "\n" << metrics.dump(2) << "\n";
    ctx.finish(j);
  }

private:
  void run_threshold(Context& ctx, const Image<float>& img, Image<std::uint8_t>& out,
                     nlohmann::json& params, nlohmann::json& metrics,
                     std::vector<fs::path>& inputs) {
    for (const char* name : {"--lower", "--upper"}) // NaN stands for "not given" below
      if (threshold_->get_option(name)->count() > 0 &&
          std::isnan(std::string(name) == "--lower" ? lower_ : upper_))
        throw ParameterError(std::string(name) + ": must be a number, got nan");
    const int modes = (otsu_ ? 1 : 0) + (multi_otsu_ ? 1 : 0) +
                      (!std::isnan(lower_) || !std::isnan(upper_) ? 1 : 0);
    if (modes != 1)
      throw UsageError("segment threshold: give exactly one of --lower/--upper, --otsu, "
                           "--multi-otsu K");
    if (bins_opt_->count() > 0 && !otsu_ && !multi_otsu_)
      throw UsageError("--bins: only applies to --otsu and --multi-otsu");
    Image<std::uint8_t> mask;
    if (!mask_.empty()) {
      auto t = ctx.time(Phase::read);
      mask = read_mask(mask_, img.geometry(), image_read_options(allow_external_data_));
      inputs.push_back(mask_);
    }
    auto t = ctx.time(Phase::compute);
    const Image<std::uint8_t>* m = mask_.empty() ? nullptr : &mask;
    if (otsu_ || multi_otsu_) {
      const int K = otsu_ ? 2 : multi_otsu_;
      const auto th = multi_otsu_thresholds(img.cview(), K, {.bins = bins_, .mask = m});
      out = apply_thresholds(img.cview(), th, m);
      params = {{"method", otsu_ ? "otsu" : "multi-otsu"}, {"classes", K}, {"bins", bins_}};
      metrics["thresholds"] = th;
    } else {
      const double lo = std::isnan(lower_) ? -INFINITY : lower_;
      const double hi = std::isnan(upper_) ? INFINITY : upper_;
      out = binary_threshold(img.cview(), lo, hi);
      if (m)
        for (std::int64_t i = 0; i < out.count(); ++i) out[i] = (*m)[i] ? out[i] : 0;
      params = {{"method", "band"}, {"lower", lo}, {"upper", hi}};
    }
    metrics["foreground_voxels"] = count_nonzero(out);
    if (metrics["foreground_voxels"] == 0) {
      const ImageStats st = image_stats(AnyImage(img));
      ctx.warn(fmt::format("the mask is empty: no voxel of '{}' passes the threshold (its finite "
                           "values span {:g}..{:g})",
                           in_, st.min, st.max));
    }
  }

  void run_grow(Context& ctx, const Image<float>& img, Image<std::uint8_t>& out,
                nlohmann::json& params, nlohmann::json& metrics) {
    std::vector<Index3> seeds;
    for (const auto& s : seeds_) seeds.push_back(parse_seed(s, img.geometry(), seed_world_));
    auto t = ctx.time(Phase::compute);
    if (grow_->parsed()) {
      out = connected_threshold(img.cview(), seeds,
                                {.lower = lower_, .upper = upper_, .connectivity = connectivity_});
      params = {{"method", "connected-threshold"}, {"lower", lower_}, {"upper", upper_},
                {"connectivity", connectivity_}, {"seeds", seeds_json(seeds)}};
    } else {
      auto r = confidence_connected(img.cview(), seeds,
                                    {.multiplier = multiplier_, .iterations = iterations_,
                                     .initial_radius = radius_, .connectivity = connectivity_});
      out = std::move(r.mask);
      params = {{"method", "confidence-connected"}, {"multiplier", multiplier_},
                {"iterations", iterations_}, {"radius", radius_},
                {"connectivity", connectivity_}, {"seeds", seeds_json(seeds)}};
      metrics["mean"] = r.mean;
      metrics["stddev"] = std::sqrt(r.variance);
      metrics["lower"] = r.lower;
      metrics["upper"] = r.upper;
    }
    const std::int64_t n = count_nonzero(out);
    if (n == 0 && grow_->parsed()) {
      // every seed lies outside [lower, upper]: say where, rather than write an empty mask
      const Index3& s0 = seeds.front();
      throw InputError(fmt::format("segment grow: the region is empty: no seed lies in [--lower "
                                   "{:g}, --upper {:g}] (seed {},{},{} has {:g} in '{}')",
                                   lower_, upper_, s0[0], s0[1], s0[2], img(s0[0], s0[1], s0[2]),
                                   in_));
    }
    metrics["voxels"] = n;
    metrics["volume_mm3"] = double(n) * img.geometry().voxel_volume();
  }

  void run_em(Context& ctx, const Image<float>& img, Image<std::uint8_t>& out,
              nlohmann::json& params, nlohmann::json& metrics, std::vector<fs::path>& inputs) {
    if (init_ != "kmeans" && init_ != "otsu")
      throw ParameterError("--init: '" + init_ + "' (allowed: kmeans, otsu)");
    if (label_rule_ != "nearest-mean" && label_rule_ != "posterior")
      throw ParameterError("--label-rule: '" + label_rule_ +
                           "' (allowed: nearest-mean, posterior)");
    // options that --no-bias or --mrf 0 would leave without effect (or with an output of ones)
    if (no_bias_)
      for (const char* name : {"--bias-smoothness", "--bias-field", "--corrected"})
        if (em_->get_option(name)->count() > 0)
          throw UsageError(std::string(name) + ": there is no gain field with --no-bias");
    if (mrf_ == 0 && em_->get_option("--mrf-iterations")->count() > 0)
      throw UsageError("--mrf-iterations: only applies with --mrf > 0");
    Image<std::uint8_t> mask;
    if (!mask_.empty()) {
      auto t = ctx.time(Phase::read);
      mask = read_mask(mask_, img.geometry(), image_read_options(allow_external_data_));
      inputs.push_back(mask_);
    }
    EmResult r;
    {
      auto t = ctx.time(Phase::compute);
      r = em_segment(img, mask_.empty() ? nullptr : &mask,
                     {.classes = classes_, .max_iterations = em_iterations_,
                      .bias_smoothness_mm = smoothness_, .estimate_bias = !no_bias_,
                      .init = init_ == "otsu" ? EmInit::otsu : EmInit::kmeans,
                      .probabilities = !prob_prefix_.empty(),
                      .label_rule = label_rule_ == "posterior" ? EmLabelRule::posterior
                                                               : EmLabelRule::nearest_mean,
                      .mrf_strength = mrf_, .mrf_iterations = mrf_iterations_},
                     ctx.progress());
    }
    params = {{"method", "em"}, {"classes", classes_}, {"iterations", em_iterations_},
              {"bias_smoothness_mm", smoothness_}, {"init", init_}, {"bias", !no_bias_},
              {"label_rule", label_rule_}, {"mrf", mrf_}, {"mrf_iterations", mrf_iterations_}};
    nlohmann::json cls = nlohmann::json::array();
    for (std::size_t k = 0; k < r.classes.size(); ++k) {
      std::int64_t n = 0;
      for (auto v : r.labels.buffer()) n += v == k + 1;
      cls.push_back({{"label", k + 1}, {"mean", r.classes[k].mean},
                     {"sigma_log", r.classes[k].sigma_log}, {"prior", r.classes[k].prior},
                     {"voxels", n}, {"volume_mm3", double(n) * img.geometry().voxel_volume()}});
    }
    metrics["classes"] = cls;
    metrics["iterations"] = r.iterations;
    metrics["converged"] = r.converged;
    auto t = ctx.time(Phase::write);
    const ImageWriteOptions w{.force = ctx.force()};
    const AnyImage bias(std::move(r.bias_field)), corrected(std::move(r.corrected));
    std::vector<AnyImage> prob;
    for (auto& pk : r.probabilities)
      prob.emplace_back(std::move(pk));
    // every output checked against what its format can hold before the first is written
    if (!bias_out_.empty()) check_image_writable(bias, bias_out_, w);
    if (!corrected_out_.empty()) check_image_writable(corrected, corrected_out_, w);
    for (std::size_t k = 0; k < prob.size(); ++k)
      check_image_writable(prob[k], prob_file(static_cast<int>(k) + 1), w);
    check_image_writable(r.labels.geometry(), PixelType::u8, out_, w);
    if (!bias_out_.empty()) write_image(bias, bias_out_, w);
    if (!corrected_out_.empty()) write_image(corrected, corrected_out_, w);
    for (std::size_t k = 0; k < prob.size(); ++k)
      write_image(prob[k], prob_file(static_cast<int>(k) + 1), w);
    out = std::move(r.labels);
  }

  /// The probability map of class k (1-based) for --probabilities PREFIX.
  std::string prob_file(int k) const { return prob_prefix_ + std::to_string(k) + ".nii.gz"; }

  CLI::App *threshold_ = nullptr, *grow_ = nullptr, *confidence_ = nullptr, *em_ = nullptr,
           *simplex_ = nullptr;
  SimplexArgs simplex_args_;
  std::string in_, out_, mask_, bias_out_, corrected_out_, prob_prefix_, init_ = "kmeans",
      label_rule_ = "nearest-mean";
  std::vector<std::string> seeds_;
  double lower_ = NAN, upper_ = NAN, multiplier_ = 2.5, smoothness_ = 30;
  bool otsu_ = false, seed_world_ = false, no_bias_ = false;
  bool allow_external_data_ = false; ///< --allow-external-data
  CLI::Option* bins_opt_ = nullptr;
  int multi_otsu_ = 0, bins_ = 128, connectivity_ = 6, iterations_ = 4, radius_ = 1;
  int classes_ = 3, em_iterations_ = 30, mrf_iterations_ = 3;
  double mrf_ = 1.0;
};

const Registrar reg{{
    .name = "segment",
    .synopsis = "segmentation: threshold, grow, confidence, em (voxels); simplex (deformable mesh)",
    .description =
        "Voxel segmentation (threshold, grow, confidence, em) and a deformable surface (simplex). "
        "'threshold': a band [--lower, --upper], "
        "Otsu, or multi-level Otsu (K classes). 'grow': connected threshold from seeds (voxel "
        "indices; --seed-world for mm). 'confidence': ITK's confidence-connected region growing "
        "(mean +- k sigma around the seeds, re-estimated N times). 'em': Gaussian tissue classes "
        "of the bias-corrected intensity with a smooth multiplicative gain field estimated in the "
        "log domain (Wells et al.); final labels 1..K by increasing intensity from the nearest "
        "corrected mean with a light Potts prior (Van Leemput et al.), optional gain field, "
        "corrected image and posteriors. 'simplex': a "
        "2-simplex mesh deformed by internal (C0/C1/C2/G2/shape) and gradient line-scan forces, "
        "rigid -> similarity -> affine -> local, optionally coarse-to-fine; writes the mesh, a "
        "voxelised label map and the iteration trace.",
    .examples = {"anatomesh segment threshold t1.nii.gz mask.nii.gz --otsu",
                 "anatomesh segment grow slice.png wm.nii.gz --seed 60,116 --lower 150 --upper 180",
                 "anatomesh segment confidence slice.png wm.nii.gz --seed 60,116 --multiplier 2.5 "
                 "--iterations 5 --radius 2",
                 "anatomesh segment em t1.nii.gz classes.nii.gz --classes 3 --mask brain.nii.gz "
                 "--bias-field gain.nii.gz",
                 "anatomesh segment simplex t1.nii.gz brain.vtp --init sphere:127,160,127,60 "
                 "--rigidity 4 --alpha 0.6 --beta 0.2 --sigma 3 --balloon 0.5 --labels-out "
                 "brain.nii.gz"},
    .references = {"N. Otsu, A threshold selection method from gray-level histograms, IEEE SMC "
                   "9(1), 1979",
                   "W. M. Wells, W. E. L. Grimson, R. Kikinis, F. A. Jolesz, Adaptive "
                   "segmentation of MRI data, IEEE TMI 15(4), 1996",
                   "K. Van Leemput, F. Maes, D. Vandermeulen, P. Suetens, Automated model-based "
                   "tissue classification of MR images of the brain, IEEE TMI 18(10), 1999",
                   "H. Delingette, General object reconstruction based on simplex meshes, IJCV "
                   "32(2), 1999",
                   "J. Montagnat, H. Delingette, Globally constrained deformable models for 3D "
                   "object reconstruction, Signal Processing 71(2), 1998"},
    .make = [] { return std::make_unique<SegmentCommand>(); },
}};

} // namespace
} // namespace anatomesh::cli
