// `anatomesh components IN OUT`: connected components labelled by size, with a table.
#include "command.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/segment/components.hpp"

#include <cmath>
#include <filesystem>
#include <iostream>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

class ComponentsCommand final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("IN", in_, "input mask (voxels != 0 are foreground)")->required();
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("OUT", out_, "output label image (i32: 1 = largest)")->required();
    app.add_option("--connectivity", connectivity_, "6, 18 or 26 (4/8 in 2D)")->default_val(26);
    app.add_flag("--fill-holes", fill_holes_, "fill enclosed background cavities first");
    app.add_flag("--largest", largest_, "write only the largest component (as a 0/1 mask)");
    app.add_option("--max-table", max_table_, "rows of the printed table (0 = all)")
        ->check(CLI::Range(0, 1000000000))
        ->default_val(20);
  }

  void run(Context& ctx) override {
    ctx.check_image_output(out_, true);
    Image<float> in;
    {
      auto t = ctx.time(Phase::read);
      in = to_float(read_image(in_, image_read_options(allow_external_data_)));
    }
    Image<std::uint8_t> mask(in.geometry(), 0);
    for (std::int64_t i = 0; i < in.count(); ++i) mask[i] = in[i] != 0 && !std::isnan(in[i]);
    Components c;
    {
      auto t = ctx.time(Phase::compute);
      if (fill_holes_) mask = fill_holes(mask.cview(), connectivity_);
      c = connected_components(mask.cview(), connectivity_);
    }
    if (largest_ && c.table.empty()) throw InputError("--largest: '" + in_ + "' is an empty mask");
    nlohmann::json table = nlohmann::json::array();
    for (const auto& r : c.table)
      table.push_back({{"label", r.label},
                       {"voxels", r.voxels},
                       {"volume_mm3", r.volume_mm3},
                       {"centroid_mm", {r.centroid_mm[0], r.centroid_mm[1], r.centroid_mm[2]}},
                       {"bbox_min", {r.bbox_min[0], r.bbox_min[1], r.bbox_min[2]}},
                       {"bbox_max", {r.bbox_max[0], r.bbox_max[1], r.bbox_max[2]}}});
    const nlohmann::json params = {{"connectivity", connectivity_},
                                   {"fill_holes", fill_holes_},
                                   {"largest", largest_}};
    const nlohmann::json metrics = {{"components", c.table.size()}, {"table", table}};
    {
      auto t = ctx.time(Phase::write);
      if (largest_) {
        Image<std::uint8_t> l(in.geometry(), 0);
        for (std::int64_t i = 0; i < l.count(); ++i) l[i] = c.labels[i] == 1;
        write_image(AnyImage(std::move(l)), out_, {.force = ctx.force()});
      } else {
        write_image(AnyImage(std::move(c.labels)), out_, {.force = ctx.force()});
      }
      ctx.write_sidecar(out_, {in_}, params, metrics);
    }
    nlohmann::json j = ctx.summary();
    j["output"] = out_;
    j["parameters"] = params;
    j.update(metrics);
    if (!ctx.json()) {
      std::cout << "wrote " << out_ << ": " << c.table.size() << " components\n";
      std::cout << "label     voxels   volume_mm3   centroid_mm\n";
      for (std::size_t k = 0; k < c.table.size() && (max_table_ == 0 || k < std::size_t(max_table_)); ++k) {
        const auto& r = c.table[k];
        std::cout << r.label << "  " << r.voxels << "  " << r.volume_mm3 << "  (" << r.centroid_mm[0]
                  << ", " << r.centroid_mm[1] << ", " << r.centroid_mm[2] << ")\n";
      }
    }
    ctx.finish(j);
  }

private:
  std::string in_, out_;
  bool allow_external_data_ = false; ///< --allow-external-data
  int connectivity_ = 26, max_table_ = 20;
  bool fill_holes_ = false, largest_ = false;
};

const Registrar reg{{
    .name = "components",
    .synopsis = "connected components of a mask, labelled by decreasing size",
    .description = "Labels the connected components of {IN != 0} with the 6, 18 or 26 "
                   "neighbourhood; label 1 is the largest. The JSON summary and sidecar hold a "
                   "table (voxels, volume in mm^3, world centroid, index bounding box). "
                   "--fill-holes fills enclosed cavities first; --largest keeps label 1 only.",
    .examples = {"anatomesh components mask.nii.gz cc.nii.gz --connectivity 6 --json",
                 "anatomesh components mask.nii.gz brain.nii.gz --fill-holes --largest"},
    .references = {"A. Rosenfeld, J. L. Pfaltz, Sequential operations in digital picture "
                   "processing, JACM 13(4), 1966"},
    .make = [] { return std::make_unique<ComponentsCommand>(); },
}};

} // namespace
} // namespace anatomesh::cli
