// `anatomesh filter gaussian|gradient|edge-potential|diffuse|distance|gvf|resample IN OUT ...`
#include "command.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/distance.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/gvf.hpp"
#include "anatomesh/image/resample.hpp"
#include "anatomesh/io/image_io.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <optional>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

// A vector field as a 4D image whose 3 frames are the x, y, z (LPS world) components.
Image<float> stack_components(const VectorImage& v) {
  ImageGeometry g = v.geometry();
  g.dimension = 4;
  g.size[3] = 3;
  Image<float> out(g);
  const std::int64_t n = v.c[0].count();
  for (int c = 0; c < 3; ++c)
    std::copy(v.c[static_cast<std::size_t>(c)].data(), v.c[static_cast<std::size_t>(c)].data() + n,
              out.data() + c * n);
  return out;
}

class Filter final : public Command {
public:
  void add_options(CLI::App& app) override {
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("OPERATION", op_,
                   "gaussian | gradient | edge-potential | diffuse | distance | gvf | resample")
        ->required()
        ->check(CLI::IsMember({"gaussian", "gradient", "edge-potential", "diffuse", "distance",
                               "gvf", "resample"}));
    app.add_option("IN", in_, "input image (any pixel type; distance: nonzero = foreground)")
        ->required();
    app.add_option("OUT", out_, "output image (float; vectors as 3 frames x, y, z in LPS)")
        ->required();
    app.add_option("--sigma", sigma_,
                   "Gaussian scale in mm (> 0); gradient: 0 = central differences (default 0); "
                   "gaussian and edge-potential: default 1");
    app.add_flag("--vector", vector_, "gradient: write the 3-component field instead of |grad|");
    app.add_flag("--normalize", normalize_,
                 "edge-potential: divide |grad| by its maximum first (P in [0.5, 1])");
    app.add_option("--iterations", iterations_,
                   "diffuse: iterations 1..10000 (default 5); gvf: explicit iterations or CG "
                   "iteration cap, 1..1000000 (default 200)");
    app.add_option("--conductance", conductance_,
                   "diffuse: conductance K relative to the mean gradient (> 0, default 1)");
    app.add_flag("--curvature", curvature_, "diffuse: curvature-driven instead of Perona-Malik");
    app.add_option("--time-step", time_step_,
                   "diffuse / gvf (explicit): time step; 0 = the stable bound (default)");
    app.add_flag("--signed", signed_, "distance: signed (inside negative, boundary 0)");
    app.add_option("--mu", mu_, "gvf: regularisation mu (> 0, default 0.2)");
    app.add_option("--solver", solver_,
                   "gvf: explicit (Xu-Prince iteration, default), or the steady state by cg "
                   "(Jacobi-preconditioned conjugate gradient), multigrid (W-cycles; O(N), the "
                   "fastest) or mgcg (multigrid-preconditioned CG: fewer, dearer iterations)")
        ->check(CLI::IsMember({"explicit", "cg", "multigrid", "mgcg"}));
    app.add_option("--tolerance", tolerance_,
                   "gvf (cg, multigrid, mgcg): stop at this relative residual, in (0, 1) "
                   "(default 1e-6)");
    app.add_option("--cycles", cycles_,
                   "gvf (multigrid, mgcg): cap on cycles / iterations, 1..10000 (default 100)");
    app.add_option("--spacing", spacing_, "resample: new spacing in mm, 'x,y,z' (2D: 'x,y')");
    app.add_flag("--nearest", nearest_, "resample: nearest neighbour (labels) instead of linear");
  }

  void run(Context& ctx) override {
    std::error_code ec;
    if (!fs::exists(in_, ec)) throw IoError("'" + in_ + "' does not exist");
    check_options();
    ctx.check_image_output(out_, true);
    AnyImage img;
    {
      auto t = ctx.time(Phase::read);
      img = read_image(in_, image_read_options(allow_external_data_));
    }
    const ImageGeometry& g = geometry(img);
    if (g.size[3] > 1)
      throw InputError("'" + in_ + "' is 4D (" + std::to_string(g.size[3]) +
                       " frames): filter needs a 2D or 3D image");
    nlohmann::json params = {{"operation", op_}};
    nlohmann::json metrics = nlohmann::json::object();
    AnyImage result;
    {
      auto t = ctx.time(Phase::compute);
      result = compute(ctx, img, params, metrics);
    }
    {
      auto t = ctx.time(Phase::write);
      write_image(result, out_, {.force = ctx.force()});
      ctx.write_sidecar(out_, {fs::path(in_)}, params, metrics);
    }
    nlohmann::json j = ctx.output_summary(in_, out_, params, metrics);
    j["operation"] = op_;
    if (!ctx.json())
      std::cout << fmt::format("wrote {} ({} of {})\n", out_, op_, in_);
    ctx.finish(j);
  }

private:
  void check_options() const {
    auto only = [&](bool given, const char* opt, std::initializer_list<const char*> ops) {
      if (!given) return;
      for (const char* o : ops)
        if (op_ == o) return;
      throw UsageError(std::string(opt) + " does not apply to 'filter " + op_ + "'");
    };
    only(sigma_.has_value(), "--sigma", {"gaussian", "gradient", "edge-potential"});
    only(vector_, "--vector", {"gradient"});
    only(normalize_, "--normalize", {"edge-potential"});
    only(iterations_.has_value(), "--iterations", {"diffuse", "gvf"});
    only(conductance_.has_value(), "--conductance", {"diffuse"});
    only(curvature_, "--curvature", {"diffuse"});
    only(time_step_.has_value(), "--time-step", {"diffuse", "gvf"});
    only(signed_, "--signed", {"distance"});
    only(mu_.has_value(), "--mu", {"gvf"});
    only(!solver_.empty(), "--solver", {"gvf"});
    only(tolerance_.has_value(), "--tolerance", {"gvf"});
    only(cycles_.has_value(), "--cycles", {"gvf"});
    if (op_ == "gvf") {
      const bool steady = solver_ == "cg" || solver_ == "multigrid" || solver_ == "mgcg";
      if (tolerance_ && !steady)
        throw UsageError("--tolerance needs --solver cg, multigrid or mgcg");
      if (cycles_ && solver_ != "multigrid" && solver_ != "mgcg")
        throw UsageError("--cycles needs --solver multigrid or mgcg");
      if (time_step_ && steady)
        throw UsageError("--time-step applies to --solver explicit only");
      if (iterations_ && (solver_ == "multigrid" || solver_ == "mgcg"))
        throw UsageError("--iterations does not apply to --solver " + solver_ +
                             "; its cap is --cycles");
    }
    only(!spacing_.empty(), "--spacing", {"resample"});
    only(nearest_, "--nearest", {"resample"});
    if (op_ == "resample" && spacing_.empty())
      throw UsageError("filter resample needs --spacing x,y,z (mm)");
  }

  AnyImage compute(Context& ctx, const AnyImage& img, nlohmann::json& params,
                   nlohmann::json& metrics) const {
    const ImageGeometry& g = geometry(img);
    if (op_ == "resample") {
      std::vector<double> s;
      if (g.size[2] == 1 && spacing_.find(',') == spacing_.rfind(','))
        s = parse_numbers(spacing_, 2, "--spacing"), s.push_back(g.spacing[2]);
      else
        s = parse_numbers(spacing_, 3, "--spacing");
      params["spacing_mm"] = s;
      params["interpolation"] = nearest_ ? "nearest" : "linear";
      const AnyImage out = resample(img, {.spacing = Vec3d(s[0], s[1], s[2]),
                                          .interpolation = nearest_ ? Interpolation::nearest
                                                                    : Interpolation::linear});
      const auto& go = geometry(out);
      metrics["size"] = {go.size[0], go.size[1], go.size[2]};
      return out;
    }
    if (op_ == "distance") {
      const Image<float> f = to_float(img);
      Image<std::uint8_t> mask(f.geometry(), 0);
      for (std::int64_t n = 0; n < f.count(); ++n)
        mask[n] = f[n] != 0.0f && !std::isnan(f[n]);
      params["signed"] = signed_;
      DistanceResult r = distance_transform(mask.cview(), {.signed_distance = signed_});
      const auto [lo, hi] = std::minmax_element(r.distance.buffer().begin(), r.distance.buffer().end());
      metrics["min_mm"] = *lo;
      metrics["max_mm"] = *hi;
      return std::move(r.distance);
    }
    // Smoothing, gradients, diffusion and GVF would spread a NaN or an infinity over its
    // neighbourhood (resampling keeps it local; distance reads a mask).
    require_finite(img, in_, "filter " + op_);
    const Image<float> f = to_float(img);
    if (op_ == "gaussian") {
      const double s = sigma_.value_or(1.0);
      params["sigma_mm"] = s;
      return gaussian(f.cview(), {.sigma_mm = s});
    }
    if (op_ == "gradient") {
      const double s = sigma_.value_or(0.0);
      params["sigma_mm"] = s;
      params["vector"] = vector_;
      if (vector_) {
        params["layout"] = "3 frames: x, y, z components in LPS world coordinates (per mm)";
        return stack_components(gradient(f.cview(), {.sigma_mm = s}));
      }
      return gradient_magnitude(f.cview(), {.sigma_mm = s});
    }
    if (op_ == "edge-potential") {
      const double s = sigma_.value_or(1.0);
      params["sigma_mm"] = s;
      params["normalize"] = normalize_;
      return edge_potential(f.cview(), {.sigma_mm = s, .normalize = normalize_});
    }
    if (op_ == "diffuse") {
      const DiffusionOptions o{.kind = curvature_ ? DiffusionKind::curvature : DiffusionKind::gradient,
                               .iterations = iterations_.value_or(5),
                               .conductance = conductance_.value_or(1.0),
                               .time_step = time_step_.value_or(0.0)};
      params["kind"] = curvature_ ? "curvature" : "gradient";
      params["iterations"] = o.iterations;
      params["conductance"] = o.conductance;
      params["time_step"] = o.time_step > 0 ? o.time_step : diffusion_stable_time_step(g);
      return anisotropic_diffusion(f.cview(), o, ctx.progress());
    }
    // gvf
    const GvfSolver solver = solver_ == "cg"          ? GvfSolver::conjugate_gradient
                             : solver_ == "multigrid" ? GvfSolver::multigrid
                             : solver_ == "mgcg"      ? GvfSolver::multigrid_cg
                                                      : GvfSolver::explicit_euler;
    const GvfOptions o{.mu = mu_.value_or(0.2),
                       .iterations = iterations_.value_or(200),
                       .time_step = time_step_.value_or(0.0),
                       .solver = solver,
                       .tolerance = tolerance_.value_or(1e-6),
                       .cycles = cycles_.value_or(100)};
    params["mu"] = o.mu;
    params["solver"] = solver_.empty() ? "explicit" : solver_;
    if (solver == GvfSolver::explicit_euler) {
      params["iterations"] = o.iterations;
    } else {
      params["tolerance"] = o.tolerance;
      if (solver == GvfSolver::conjugate_gradient)
        params["max_iterations"] = o.iterations;
      else
        params["max_cycles"] = o.cycles;
    }
    params["layout"] = "3 frames: x, y, z components in LPS world coordinates";
    GvfStats st;
    VectorImage v = gradient_vector_flow(f.cview(), o, st, ctx.progress());
    const int comps = g.size[2] > 1 ? 3 : 2;
    metrics["iterations"] = std::vector<int>(st.iterations.begin(), st.iterations.begin() + comps);
    metrics["relative_residual"] =
        std::vector<double>(st.relative_residual.begin(), st.relative_residual.begin() + comps);
    if (solver != GvfSolver::explicit_euler) metrics["converged"] = st.converged;
    if (solver == GvfSolver::multigrid || solver == GvfSolver::multigrid_cg)
      metrics["levels"] = st.levels;
    if (solver != GvfSolver::explicit_euler && !st.converged)
      ctx.warn(fmt::format("gvf: the {} solver stopped at relative residual {:.3g} above the "
                           "tolerance {:g}; raise --{}",
                           params["solver"].get<std::string>(),
                           *std::max_element(st.relative_residual.begin(),
                                             st.relative_residual.end()),
                           o.tolerance,
                           solver == GvfSolver::conjugate_gradient ? "iterations" : "cycles"));
    return stack_components(v);
  }

  std::string op_, in_, out_, solver_, spacing_;
  bool allow_external_data_ = false; ///< --allow-external-data
  std::optional<double> sigma_, conductance_, time_step_, mu_, tolerance_;
  std::optional<int> iterations_, cycles_;
  bool vector_ = false, normalize_ = false, curvature_ = false, signed_ = false, nearest_ = false;
};

const Registrar reg{{
    .name = "filter",
    .synopsis = "image filters: Gaussian, gradient, edge potential, diffusion, distance, GVF, "
                "resampling",
    .description =
        "All sizes are in millimetres and honour the image's spacing and direction. gaussian: "
        "recursive (Deriche) Gaussian, constant extension at the borders. gradient: |grad| (or "
        "--vector: the LPS world-frame field) of the image smoothed by --sigma. edge-potential: "
        "P = 1/(1 + |grad(G_sigma * I)|). diffuse: Perona-Malik (or --curvature) anisotropic "
        "diffusion with ITK's discretisation. distance: exact Euclidean distance to the nonzero "
        "voxels (or --signed: inside negative). gvf: gradient vector flow of the edge map IN. "
        "resample: to --spacing, linear or --nearest. Vector outputs are 4D images of 3 frames.",
    .examples = {"anatomesh filter gaussian t1.nii.gz t1_s2.nii.gz --sigma 2",
                 "anatomesh filter edge-potential t1.nii.gz p.nii.gz --sigma 1.5",
                 "anatomesh filter diffuse ct.nii.gz ct_d.nii.gz --iterations 10 --conductance 2",
                 "anatomesh filter distance mask.nii.gz d.nii.gz --signed",
                 "anatomesh filter gvf edges.nii.gz gvf.nii.gz --mu 0.2 --iterations 500",
                 "anatomesh filter gvf edges.nii.gz gvf.nii.gz --mu 0.2 --solver multigrid --tolerance 1e-5",
                 "anatomesh filter resample ct.nii.gz ct_1mm.nii.gz --spacing 1,1,1"},
    .references = {"Deriche R. Recursively implementing the Gaussian and its derivatives. INRIA "
                   "RR-1893, 1993.",
                   "Perona P, Malik J. Scale-space and edge detection using anisotropic "
                   "diffusion. IEEE PAMI 12(7), 1990.",
                   "Felzenszwalb PF, Huttenlocher DP. Distance transforms of sampled functions. "
                   "Theory of Computing 8, 2012.",
                   "Xu C, Prince JL. Snakes, shapes, and gradient vector flow. IEEE TIP 7(3), "
                   "1998.",
                   "Trottenberg U, Oosterlee CW, Schueller A. Multigrid. Academic Press, 2001."},
    .make = [] { return std::make_unique<Filter>(); },
}};

} // namespace
} // namespace anatomesh::cli
