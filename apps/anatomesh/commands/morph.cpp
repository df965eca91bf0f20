// `anatomesh morph erode|dilate|open|close|fill-holes|largest IN OUT [--radius MM]`
#include "command.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/morphology.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/segment/components.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <optional>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

class Morph final : public Command {
public:
  void add_options(CLI::App& app) override {
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("OPERATION", op_, "erode | dilate | open | close | fill-holes | largest")
        ->required()
        ->check(CLI::IsMember({"erode", "dilate", "open", "close", "fill-holes", "largest"}));
    app.add_option("IN", in_, "input mask (any pixel type; nonzero = foreground)")->required();
    app.add_option("OUT", out_, "output mask (u8, 0/1)")->required();
    app.add_option("--radius", radius_, "erode/dilate/open/close: ball radius in mm (>= 0)");
    app.add_option("--connectivity", connectivity_,
                   "fill-holes/largest: 6, 18 or 26 (3D; 2D images use 4 or 8), default 26")
        ->check(CLI::IsMember({4, 6, 8, 18, 26}));
  }

  void run(Context& ctx) override {
    std::error_code ec;
    if (!fs::exists(in_, ec)) throw IoError("'" + in_ + "' does not exist");
    const bool ball = op_ != "fill-holes" && op_ != "largest";
    if (ball && !radius_) throw UsageError("morph " + op_ + " needs --radius MM");
    if (!ball && radius_) throw UsageError("--radius does not apply to 'morph " + op_ + "'");
    if (ball && connectivity_)
      throw UsageError("--connectivity does not apply to 'morph " + op_ + "'");
    ctx.check_image_output(out_, true);
    AnyImage img;
    {
      auto t = ctx.time(Phase::read);
      img = read_image(in_, image_read_options(allow_external_data_));
    }
    if (geometry(img).size[3] > 1)
      throw InputError("'" + in_ + "' is 4D: morph needs a 2D or 3D mask");
    nlohmann::json params = {{"operation", op_}};
    Image<std::uint8_t> out;
    std::int64_t before = 0, after = 0;
    {
      auto t = ctx.time(Phase::compute);
      const Image<float> f = to_float(img);
      Image<std::uint8_t> mask(f.geometry(), 0);
      for (std::int64_t n = 0; n < f.count(); ++n) before += (mask[n] = f[n] != 0.0f);
      if (ball) {
        params["radius_mm"] = *radius_;
        const MorphOp op = op_ == "erode"    ? MorphOp::erode
                           : op_ == "dilate" ? MorphOp::dilate
                           : op_ == "open"   ? MorphOp::open
                                             : MorphOp::close;
        out = morphology(mask.cview(), op, {.radius_mm = *radius_});
      } else {
        const int c = connectivity_.value_or(26);
        params["connectivity"] = c;
        out = op_ == "largest" ? largest_component(mask.cview(), c) : fill_holes(mask.cview(), c);
      }
      for (auto v : out.buffer()) after += v != 0;
    }
    const nlohmann::json metrics = {{"voxels_in", before}, {"voxels_out", after},
                                    {"volume_mm3", after * out.geometry().voxel_volume()}};
    {
      auto t = ctx.time(Phase::write);
      write_image(AnyImage(std::move(out)), out_, {.force = ctx.force()});
      ctx.write_sidecar(out_, {fs::path(in_)}, params, metrics);
    }
    nlohmann::json j = ctx.output_summary(in_, out_, params, metrics);
    j["operation"] = op_;
    if (!ctx.json())
      std::cout << fmt::format("wrote {} ({}: {} -> {} voxels)\n", out_, op_, before, after);
    ctx.finish(j);
  }

private:
  std::string op_, in_, out_;
  bool allow_external_data_ = false; ///< --allow-external-data
  std::optional<double> radius_;
  std::optional<int> connectivity_;
};

const Registrar reg{{
    .name = "morph",
    .synopsis = "binary morphology with a ball in mm, hole filling, largest component",
    .description =
        "erode/dilate/open/close use a ball of --radius mm (an ellipsoid in voxels on anisotropic "
        "grids), computed exactly through the Euclidean distance transform, so the cost does not "
        "grow with the radius. Voxels outside the image count as foreground for erosion. "
        "fill-holes fills background regions not connected to the border; largest keeps the "
        "largest connected component (--connectivity).",
    .examples = {"anatomesh morph open mask.nii.gz mask_open.nii.gz --radius 2",
                 "anatomesh morph fill-holes mask.nii.gz filled.nii.gz",
                 "anatomesh morph largest mask.nii.gz brain.nii.gz --connectivity 6"},
    .references = {"Serra J. Image Analysis and Mathematical Morphology. Academic Press, 1982."},
    .make = [] { return std::make_unique<Morph>(); },
}};

} // namespace
} // namespace anatomesh::cli
