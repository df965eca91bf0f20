// `anatomesh overlay IMAGE MESH OUT.png`: axial, coronal and sagittal slices with the contour of a
// surface mesh (its exact intersection with each slice plane) drawn over them.
#include "anatomesh/core/error.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/report/slices.hpp"

#include "command.hpp"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <iostream>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

class Overlay final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("IMAGE", image_, "input image (frame 0 of a 4D image is drawn)")->required();
    app.add_option("MESH", mesh_, "surface mesh in world LPS mm (.vtp .vtk .stl .ply .obj .off)")
        ->required();
    app.add_option("OUT", out_, "output picture (.png)")->required();
    add_assume_ras_flag(app, assume_ras_);
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("--labels", labels_, "label map blended in colour under the contour");
    app.add_option("--reference", reference_,
                   "second mesh drawn in another colour (e.g. a reference surface)");
    app.add_option("--world", world_,
                   "world point X,Y,Z (mm, LPS) the planes pass through "
                   "(default: the centre of the mesh's bounding box)");
    app.add_option("--window", window_, "grey window LO,HI (default: percentiles 1 and 99.5)");
  }

  void run(Context& ctx) override {
    std::error_code ec;
    for (const auto& f : {image_, mesh_, labels_, reference_})
      if (!f.empty() && !fs::exists(f, ec)) throw IoError("'" + f + "' does not exist");
    {
      std::string ext = fs::path(out_).extension().string();
      for (auto& ch : ext)
        ch = char(std::tolower(static_cast<unsigned char>(ch)));
      if (ext != ".png") throw ParameterError("OUT '" + out_ + "' must be a .png file");
    }
    ctx.check_output_with_sidecar(out_);
    Image<float> img;
    Image<std::int32_t> lab;
    TriMesh mesh, ref;
    {
      auto t = ctx.time(Phase::read);
      img = to_float(read_image(image_, image_read_options(allow_external_data_)));
      mesh = read_mesh(mesh_, mesh_read_options(assume_ras_));
      if (!reference_.empty()) ref = read_mesh(reference_, mesh_read_options(assume_ras_));
      if (!labels_.empty())
        lab = std::get<Image<std::int32_t>>(cast_image(read_image(labels_, image_read_options(allow_external_data_)), PixelType::i32));
    }
    if (mesh.empty()) throw InputError("'" + mesh_ + "' has no triangles");
    {
      // A mesh beside the image (RAS written without saying so, another patient position) gives
      // panels with the contour over black, or no contour: say so instead of a quiet picture.
      const ImageGeometry& g = img.geometry();
      Vec3d lo = Vec3d::Constant(INFINITY), hi = Vec3d::Constant(-INFINITY);
      for (int c = 0; c < 8; ++c) {
        const Vec3d ijk((c & 1) ? g.size[0] - 0.5 : -0.5, (c & 2) ? g.size[1] - 0.5 : -0.5,
                        (c & 4) ? g.size[2] - 0.5 : -0.5);
        const Vec3d w = g.index_to_world(ijk);
        lo = lo.cwiseMin(w);
        hi = hi.cwiseMax(w);
      }
      const Bounds b = mesh_bounds(mesh);
      if (!b.empty && ((b.max.array() < lo.array()).any() || (b.min.array() > hi.array()).any()))
        ctx.warn(
            fmt::format("'{}' (x {:g}..{:g}, y {:g}..{:g}, z {:g}..{:g} mm LPS) lies outside "
                        "'{}' (x {:g}..{:g}, y {:g}..{:g}, z {:g}..{:g}): check that both are in "
                        "the same world coordinates",
                        mesh_, b.min[0], b.max[0], b.min[1], b.max[1], b.min[2], b.max[2], image_,
                        lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]));
    }
    report::SliceViewOptions o;
    if (!window_.empty()) {
      auto w = parse_numbers(window_, 2, "--window");
      if (!(w[1] > w[0]))
        throw ParameterError("--window LO,HI needs LO < HI, got '" + window_ + "'");
      o.window = std::array<double, 2>{w[0], w[1]};
    }
    if (!world_.empty()) {
      o.world_point = parse_world_point(ctx, world_, img.geometry(), image_);
    } else {
      Vec3d lo = mesh.points[0], hi = mesh.points[0];
      for (const auto& p : mesh.points) {
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
      o.world_point = 0.5 * (lo + hi);
    }
    report::SliceView view;
    std::size_t segments = 0;
    {
      auto t = ctx.time(Phase::compute);
      view = report::render_orthogonal_slices(img, labels_.empty() ? nullptr : &lab, o);
      if (!reference_.empty()) report::draw_mesh_contour(view, ref, {0, 255, 0});
      report::draw_mesh_contour(view, mesh, {255, 255, 0});
      for (const auto& p : view.panels)
        segments += report::mesh_contour(mesh, p.plane).size();
    }
    nlohmann::json metrics = slice_view_metrics(view, img.geometry());
    metrics["contour_segments"] = segments;
    {
      auto t = ctx.time(Phase::write);
      report::write_png(view.image, out_, ctx.force());
      std::vector<fs::path> inputs{fs::path(image_), fs::path(mesh_)};
      for (const auto& f : {labels_, reference_})
        if (!f.empty()) inputs.emplace_back(f);
      ctx.write_sidecar(out_, inputs,
                        {{"labels", labels_},
                         {"reference", reference_},
                         {"world", world_},
                         {"window", window_},
                         {"assume_ras", assume_ras_}},
                        metrics);
    }
    nlohmann::json j = ctx.summary();
    j["output"] = out_;
    for (auto& [k, v] : metrics.items())
      j[k] = v;
    if (!ctx.json())
      std::cout << fmt::format("wrote {} ({} contour segments; planes through ({:g}, {:g}, "
                               "{:g}) mm LPS)\n",
                               out_, segments, view.world_point[0], view.world_point[1],
                               view.world_point[2]);
    ctx.finish(j);
  }

private:
  bool assume_ras_ = false; ///< --assume-ras
  bool allow_external_data_ = false; ///< --allow-external-data
  std::string image_, mesh_, out_, labels_, reference_, world_, window_;
};

const Registrar reg{{
    .name = "overlay",
    .synopsis = "draw slices of an image with the contour of a surface mesh over them (PNG)",
    .description =
        "Axial | coronal | sagittal panels as in 'anatomesh slices' (world axes, radiological "
        "orientation, square millimetre pixels), through the centre of the mesh's bounding box by "
        "default. The mesh's exact intersection with each plane is drawn in yellow, --reference "
        "in green, over the optional --labels colours: the way to judge a deformable model "
        "without voxelising it.",
    .examples = {"anatomesh overlay t1.nii.gz brain.vtp brain.png",
                 "anatomesh overlay t1.nii.gz brain.vtp brain.png --reference mask_surface.vtp"},
    .references = {},
    .make = [] { return std::make_unique<Overlay>(); },
}};

} // namespace
} // namespace anatomesh::cli
