// `anatomesh phantom KIND OUT`: synthetic images with exact ground-truth labels.
#include "command.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/io/image_io.hpp"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <iostream>
#include <tuple>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

class PhantomCommand final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("KIND", kind_,
                   "sphere, ellipsoid, torus, two-spheres, shepp-logan, brain3, beating, "
                   "ultrasound")
        ->required();
    app.add_option("OUT", out_, "output image (e.g. phantom.nii.gz)")->required();
    app.add_option("--size", size_, "samples per axis (2..2048)")->default_val(64);
    app.add_option("--spacing", spacing_, "voxel spacing SX,SY,SZ in mm (each > 0)")
        ->default_str("1,1,1");
    app.add_option("--origin", origin_, "world position X,Y,Z (mm, LPS) of voxel (0,0,0)")
        ->default_str("0,0,0");
    app.add_option("--noise", noise_, "standard deviation of Gaussian noise (intensity units; "
                                      "objects are ~100)")
        ->default_val(0.0);
    bias_opt_ =
        app.add_option("--bias", bias_, "brain3: smooth multiplicative bias field of +-F (0..0.9)")
            ->default_val(0.0);
    // CLI11 converts "-1" to an unsigned 2^64 - 1 without a word: refused instead
    app.add_option("--seed", seed_, "noise seed (an integer >= 0)")
        ->default_val(1)
        ->check(CLI::Validator(
            [](std::string& v) {
              return v.find('-') != std::string::npos ? "a seed is an integer >= 0, got " + v
                                                      : std::string();
            },
            ""));
    frames_opt_ =
        app.add_option("--frames", frames_, "beating: number of frames (8..1024)")->default_val(8);
    planes_opt_ = app.add_option("--planes", planes_,
                                 "ultrasound: image planes through the common axis (2..3600)")
                      ->default_val(32);
    app.add_option("--labels", labels_, "also write the exact label map to this file");
  }

  void run(Context& ctx) override {
    const PhantomKind kind = parse_phantom_kind(kind_);
    // an option of another kind would be ignored without a word (and unchecked)
    for (const auto& [opt, owner, name] :
         {std::tuple{bias_opt_, PhantomKind::brain3, "brain3"},
          std::tuple{frames_opt_, PhantomKind::beating, "beating"},
          std::tuple{planes_opt_, PhantomKind::ultrasound, "ultrasound"}})
      if (opt->count() > 0 && kind != owner)
        throw UsageError(opt->get_name() + ": only applies to the " + name + " phantom");
    PhantomOptions o;
    o.size = size_;
    if (!spacing_.empty()) {
      auto s = parse_numbers(spacing_, 3, "--spacing");
      for (double v : s)
        if (!(v > 0)) throw ParameterError("--spacing: every entry must be > 0 mm, got '" + spacing_ + "'");
      o.spacing = {s[0], s[1], s[2]};
    }
    if (!origin_.empty()) {
      auto s = parse_numbers(origin_, 3, "--origin");
      o.origin = {s[0], s[1], s[2]};
    }
    if (!(noise_ >= 0 && noise_ <= 1e6)) // objects are ~100; floats overflow near 1e38
      throw ParameterError("--noise must be in [0, 1e6] intensity units, got " +
                           error_number(noise_));
    o.noise_sigma = noise_;
    o.bias = bias_;
    o.seed = seed_;
    o.frames = frames_;
    o.planes = planes_;

    ctx.check_image_output(out_, true);
    if (!labels_.empty()) {
      ctx.check_image_output(labels_, true);
      if (fs::absolute(labels_) == fs::absolute(out_))
        throw ParameterError("--labels must name a different file than OUT");
    }

    Phantom p;
    {
      auto t = ctx.time(Phase::compute);
      p = make_phantom(kind, o);
    }
    nlohmann::json objects = nlohmann::json::array();
    for (const auto& obj : p.objects) {
      nlohmann::json e = {{"name", obj.name},
                          {"label", obj.label},
                          {"volume_mm3", obj.volume_mm3},
                          {"area_mm2", obj.area_mm2}};
      if (!obj.frame_volumes_mm3.empty()) e["frame_volumes_mm3"] = obj.frame_volumes_mm3;
      objects.push_back(e);
    }
    const auto& g = p.image.geometry();
    nlohmann::json params = {{"kind", phantom_kind_name(kind)},
                             {"size", o.size},
                             {"spacing", {o.spacing[0], o.spacing[1], o.spacing[2]}},
                             {"origin", {o.origin[0], o.origin[1], o.origin[2]}},
                             {"noise", o.noise_sigma},
                             {"bias", o.bias},
                             {"seed", o.seed}};
    if (kind == PhantomKind::beating) params["frames"] = o.frames;
    if (kind == PhantomKind::ultrasound) params["planes"] = o.planes;
    nlohmann::json metrics = {{"objects", objects}};
    if (kind == PhantomKind::ultrasound) {
      const auto& u = p.ultrasound;
      metrics["ultrasound"] = {
          {"axis_point", {u.axis_point[0], u.axis_point[1], u.axis_point[2]}},
          {"axis_direction", {u.axis_direction[0], u.axis_direction[1], u.axis_direction[2]}},
          {"radial_reference",
           {u.radial_reference[0], u.radial_reference[1], u.radial_reference[2]}},
          {"plane_angles_rad", u.plane_angles_rad},
          {"radial_spacing_mm", u.radial_spacing_mm},
          {"axial_spacing_mm", u.axial_spacing_mm},
          {"radial_samples", u.radial_samples},
          {"axial_samples", u.axial_samples}};
    }
    {
      auto t = ctx.time(Phase::write);
      const AnyImage image(std::move(p.image)), labels(std::move(p.labels));
      // what the label file's format cannot hold (a 3D PNG, say) stops both files
      if (!labels_.empty()) check_image_writable(labels, labels_, {.force = ctx.force()});
      write_image(image, out_, {.force = ctx.force()});
      ctx.write_sidecar(out_, {}, params, metrics);
      if (!labels_.empty()) {
        write_image(labels, labels_, {.force = ctx.force()});
        ctx.write_sidecar(labels_, {}, params, metrics);
      }
    }
    nlohmann::json j = ctx.summary();
    j["kind"] = phantom_kind_name(kind);
    j["output"] = out_;
    if (!labels_.empty()) j["labels"] = labels_;
    j["size"] = {g.size[0], g.size[1], g.size[2]};
    if (g.dimension == 4) j["size"].push_back(g.size[3]);
    j["spacing"] = {g.spacing[0], g.spacing[1], g.spacing[2]};
    j["objects"] = objects;
    if (metrics.contains("ultrasound")) j["ultrasound"] = metrics["ultrasound"];
    if (!ctx.json()) {
      std::cout << fmt::format("wrote {}{}\n", out_, labels_.empty() ? "" : " and " + labels_);
      for (const auto& obj : p.objects)
        std::cout << fmt::format("  label {} {}: volume {:.6g} mm^3, area {:.6g} mm^2\n", obj.label,
                                 obj.name, obj.volume_mm3, obj.area_mm2);
    }
    ctx.finish(j);
  }

private:
  std::string kind_, out_, labels_;
  std::string spacing_, origin_;
  std::int64_t size_ = 64;
  double noise_ = 0, bias_ = 0;
  std::uint64_t seed_ = 1;
  CLI::Option *bias_opt_ = nullptr, *frames_opt_ = nullptr, *planes_opt_ = nullptr;
  int frames_ = 8, planes_ = 32;
};

const Registrar reg{{
    .name = "phantom",
    .synopsis = "write a synthetic image with exact ground-truth labels",
    .description =
        "Kinds: sphere, ellipsoid, torus (genus 1), two-spheres (touching), shepp-logan (3D), "
        "brain3 (three nested tissue classes with a smooth bias field of +-F and Gaussian noise), "
        "beating (4D ellipsoid whose radii follow a known curve), ultrasound (planes through one "
        "common axis at equal angles). Objects are defined analytically in world millimetres and "
        "centred in the field of view; --json lists the analytic volume and area of each object "
        "(also stored in the sidecar OUT.json).",
    .examples = {"anatomesh phantom sphere sphere.nii.gz --size 64 --spacing 1,1,2",
                 "anatomesh phantom brain3 brain.nii.gz --labels brain_labels.nii.gz --bias 0.2 "
                 "--noise 5 --json"},
    .references = {"L. A. Shepp, B. F. Logan, The Fourier reconstruction of a head section, IEEE "
                   "Trans. Nucl. Sci. 21(3), 1974.",
                   "P. Toft, The Radon Transform: Theory and Implementation, PhD thesis, DTU, 1996."},
    .make = [] { return std::make_unique<PhantomCommand>(); },
}};

} // namespace
} // namespace anatomesh::cli
