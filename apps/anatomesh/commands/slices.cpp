// `anatomesh slices IMAGE OUT.png`: axial, coronal and sagittal slices side by side.
#include "command.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/report/slices.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

class Slices final : public Command {
public:
  void add_options(CLI::App& app) override {
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("IMAGE", image_, "input image (frame 0 of a 4D image is drawn)")->required();
    app.add_option("OUT", out_, "output picture (.png)")->required();
    app.add_option("--labels", labels_, "label map drawn in colour on top (any grid: sampled in "
                                        "world space)");
    app.add_option("--window", window_, "grey window LO,HI in intensity units (default: 1st and "
                                        "99.5th percentiles)");
    auto* idx = app.add_option("--index", index_, "voxel index I,J,K the three planes pass through");
    auto* world = app.add_option("--world", world_, "world point X,Y,Z (mm, LPS) the planes pass "
                                                    "through (default: the image centre)");
    idx->excludes(world);
    app.add_option("--pixel-size", pixel_mm_,
                   "pixel size in mm (0 = automatic: the smallest "
                   "spacing, finer for small images)")
        ->default_val(0.0)
        ->check(real_range(0, 1000));
    app.add_option("--opacity", opacity_, "label overlay opacity (0..1)")
        ->default_val(0.45)
        ->check(real_range(0, 1));
  }

  void run(Context& ctx) override {
    report::SliceViewOptions o;
    o.pixel_mm = pixel_mm_;
    o.overlay_opacity = opacity_;
    if (!window_.empty()) {
      auto w = parse_numbers(window_, 2, "--window");
      if (!(w[1] > w[0])) throw ParameterError("--window LO,HI needs LO < HI, got '" + window_ + "'");
      o.window = std::array<double, 2>{w[0], w[1]};
    }
    std::error_code ec;
    if (!fs::exists(image_, ec)) throw IoError("'" + image_ + "' does not exist");
    if (!labels_.empty() && !fs::exists(labels_, ec))
      throw IoError("'" + labels_ + "' does not exist");
    {
      std::string ext = fs::path(out_).extension().string();
      for (auto& ch : ext) ch = char(std::tolower(static_cast<unsigned char>(ch)));
      if (ext != ".png") throw ParameterError("OUT '" + out_ + "' must be a .png file");
    }
    ctx.check_output_with_sidecar(out_);

    Image<float> img;
    Image<std::int32_t> lab;
    {
      auto t = ctx.time(Phase::read);
      img = to_float(read_image(image_, image_read_options(allow_external_data_)));
      if (!labels_.empty()) {
        AnyImage l = read_image(labels_, image_read_options(allow_external_data_));
        const PixelType pt = pixel_type(l);
        if (pt == PixelType::f32 || pt == PixelType::f64)
          ctx.warn("'" + labels_ + "' has floating-point samples: rounded to integer labels");
        lab = std::get<Image<std::int32_t>>(cast_image(l, PixelType::i32));
      }
    }
    const ImageGeometry& g = img.geometry();
    if (!index_.empty()) {
      auto v = parse_numbers(index_, 3, "--index");
      for (int a = 0; a < 3; ++a)
        if (v[std::size_t(a)] < 0 || v[std::size_t(a)] > double(g.size[std::size_t(a)] - 1))
          throw ParameterError(fmt::format("--index: {} is outside the image (0..{}, 0..{}, 0..{})",
                                           index_, g.size[0] - 1, g.size[1] - 1, g.size[2] - 1));
      o.world_point = g.index_to_world({v[0], v[1], v[2]});
    } else if (!world_.empty()) {
      o.world_point = parse_world_point(ctx, world_, g, image_);
    }

    report::SliceView view;
    {
      auto t = ctx.time(Phase::compute);
      view = report::render_orthogonal_slices(img, labels_.empty() ? nullptr : &lab, o);
    }
    const nlohmann::json metrics = slice_view_metrics(view, g);
    {
      auto t = ctx.time(Phase::write);
      report::write_png(view.image, out_, ctx.force());
      std::vector<fs::path> inputs{fs::path(image_)};
      if (!labels_.empty()) inputs.emplace_back(labels_);
      ctx.write_sidecar(out_, inputs,
                        {{"labels", labels_}, {"window", window_}, {"index", index_},
                         {"world", world_}, {"pixel_size", pixel_mm_}, {"opacity", opacity_}},
                        metrics);
    }
    nlohmann::json j = ctx.summary();
    j["output"] = out_;
    for (auto& [k, v] : metrics.items()) j[k] = v;
    if (!ctx.json())
      std::cout << fmt::format("wrote {} ({} x {} pixels: axial | coronal | sagittal through "
                               "({:g}, {:g}, {:g}) mm LPS, window {:.4g}..{:.4g})\n",
                               out_, view.image.width, view.image.height, view.world_point[0],
                               view.world_point[1], view.world_point[2], view.window[0],
                               view.window[1]);
    ctx.finish(j);
  }

private:
  std::string image_, out_, labels_, window_, index_, world_;
  bool allow_external_data_ = false; ///< --allow-external-data
  double pixel_mm_ = 0, opacity_ = 0.45;
};

const Registrar reg{{
    .name = "slices",
    .synopsis = "draw an axial, a coronal and a sagittal slice side by side into a PNG",
    .description =
        "The planes pass through one world point (default: the image centre) and are sampled "
        "along world axes through the full direction matrix, so oblique images are shown upright. "
        "Pixels are square in millimetres (anisotropic voxels are not squashed). Orientation as in "
        "3D Slicer (radiological): axial with anterior up and patient left on the right; coronal "
        "with superior up and patient left on the right; sagittal with superior up and anterior "
        "on the left. --labels blends a label map in colour (boundaries opaque).",
    .examples = {"anatomesh slices t1.nii.gz t1.png",
                 "anatomesh slices t1.nii.gz t1_mask.png --labels mask.nii.gz --window 0,200",
                 "anatomesh slices ct.nii.gz ct.png --world 10,-20,35"},
    .references = {},
    .make = [] { return std::make_unique<Slices>(); },
}};

} // namespace
} // namespace anatomesh::cli
