// `anatomesh convert IN OUT`: image → image (optionally casting the pixel type), mesh → mesh
// (optionally writing RAS coordinates for 3D Slicer).
#include "command.hpp"

#include "anatomesh/mesh/mesh_check.hpp" // mesh checks in the summary
#include "anatomesh/core/error.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"

#include <fmt/format.h>

#include <filesystem>
#include <iostream>
#include <optional>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

class Convert final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("IN", in_, "input image (file or DICOM folder) or mesh")->required();
    add_assume_ras_flag(app, assume_ras_);
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("OUT", out_, "output image or mesh; the format follows the extension")
        ->required();
    app.add_option("--pixel-type", pixel_type_,
                   "images: convert samples to u8, i16, u16, i32, f32 or f64 (rounded and clamped "
                   "to the type's range)");
    app.add_flag("--allow-irregular", allow_irregular_,
                 "DICOM: accept series with gaps or unequal slice spacing (stacked at the mean "
                 "step; the irregularity is reported)");
    app.add_flag("--ras", ras_,
                 "meshes: write RAS coordinates (3D Slicer's model convention) instead of LPS");
  }

  void run(Context& ctx) override {
    std::error_code ec;
    if (!fs::exists(in_, ec)) throw IoError("'" + in_ + "' does not exist");
    const bool in_image = is_image_path(in_) && !(is_mesh_path(in_) && !fs::is_directory(in_, ec));
    const bool in_mesh = !in_image && is_mesh_path(in_);
    const bool out_image = is_image_path(out_) && !is_mesh_path(out_);
    const bool out_mesh = is_mesh_path(out_);
    if (!in_image && !in_mesh) throw FormatError("'" + in_ + "': unknown input file extension");
    if (!out_image && !out_mesh) throw FormatError("'" + out_ + "': unknown output file extension");
    if (in_image && out_mesh)
      throw ParameterError("cannot convert image '" + in_ + "' to mesh '" + out_ +
                           "': extract a surface first (anatomesh surface)");
    if (in_mesh && out_image)
      throw ParameterError("cannot convert mesh '" + in_ + "' to image '" + out_ +
                           "': use a mesh extension (.vtp .vtk .stl .ply .obj .off)");
    if (in_image && ras_)
      throw UsageError("--ras applies to mesh outputs only (image files keep their own "
                           "orientation header)");
    if (in_mesh && !pixel_type_.empty())
      throw UsageError("--pixel-type applies to images only");
    if (in_image && assume_ras_)
      throw UsageError("--assume-ras applies to mesh inputs only (image files say their "
                           "orientation)");
    if (allow_irregular_ && !is_dicom_path(in_))
      throw UsageError("--allow-irregular applies to DICOM series only (a folder or a .dcm, "
                           ".dicom or .ima file)");
    std::optional<PixelType> target;
    if (!pixel_type_.empty()) target = parse_pixel_type(pixel_type_, "--pixel-type");
    ctx.check_output_with_sidecar(out_);

    nlohmann::json j = ctx.summary();
    j["input"] = in_;
    j["output"] = out_;
    nlohmann::json params = {{"pixel_type", pixel_type_.empty() ? nullptr : nlohmann::json(pixel_type_)},
                             {"ras", ras_},
                             {"allow_irregular", allow_irregular_}};
    nlohmann::json metrics = nlohmann::json::object();
    std::string coords = "LPS";
    if (in_image) {
      AnyImage img;
      {
        auto t = ctx.time(Phase::read);
        ImageReadResult rr = read_image_ex(in_, {.max_bytes = 0, .allow_irregular_slices = allow_irregular_, .allow_external_data = allow_external_data_});
        for (const auto& w : rr.dicom.warnings) ctx.warn("'" + in_ + "': " + w);
        for (const auto& w : rr.warnings) ctx.warn("'" + in_ + "': " + w);
        img = std::move(rr.image);
      }
      const PixelType from = pixel_type(img);
      if (target && *target != from) {
        auto t = ctx.time(Phase::compute);
        img = cast_image(img, *target);
      }
      {
        auto t = ctx.time(Phase::write);
        write_image(img, out_, {.force = ctx.force()});
      }
      const auto& g = geometry(img);
      j["kind"] = "image";
      j["pixel_type_in"] = std::string(pixel_type_name(from));
      j["pixel_type"] = std::string(pixel_type_name(pixel_type(img)));
      j["size"] = {g.size[0], g.size[1], g.size[2]};
      metrics = {{"pixel_type", j["pixel_type"]}, {"voxels", g.voxel_count()}};
      if (!ctx.json())
        std::cout << fmt::format("wrote {} ({} -> {}, {} voxels)\n", out_, pixel_type_name(from),
                                 pixel_type_name(pixel_type(img)), g.voxel_count());
    } else {
      MeshReadResult r;
      {
        auto t = ctx.time(Phase::read);
        r = read_mesh_ex(in_, mesh_read_options(assume_ras_));
      }
      if (r.mesh.empty()) // every mesh output format holds triangles
        throw InputError("'" + in_ + "' has no triangles (" + std::to_string(r.mesh.vertex_count()) +
                         " vertices): nothing to convert");
      const CoordinateSystem cs = ras_ ? CoordinateSystem::RAS : CoordinateSystem::LPS;
      coords = std::string(coordinate_system_name(cs));
      {
        auto t = ctx.time(Phase::write);
        write_mesh(r.mesh, out_, {.force = ctx.force(), .coordinates = cs});
      }
      j["kind"] = "mesh";
      j["vertices"] = static_cast<std::int64_t>(r.mesh.vertex_count());
      j["triangles"] = static_cast<std::int64_t>(r.mesh.triangle_count());
      j["coordinate_system_in"] = std::string(coordinate_system_name(r.file_coordinates));
      j["coordinate_system"] = coords;
      // mesh check (command.hpp): the volume only where it is defined, the defects reported
      const MeshCheck check = mesh_check(r.mesh);
      metrics = {{"vertices", j["vertices"]}, {"triangles", j["triangles"]},
                 {"area_mm2", mesh_area(r.mesh)}, {"volume_mm3", enclosed_volume(r.mesh, check)},
                 {"check", mesh_check_json(check)}};
      j["check"] = metrics["check"];
      warn_mesh_check(ctx, check, "'" + in_ + "'");
      if (!r.source_space.empty()) { // FreeSurfer, GIFTI: the space the points were read in
        j["source_space"] = r.source_space;
        metrics["source_space"] = r.source_space;
      }
      if (!ctx.json())
        std::cout << fmt::format("wrote {} ({} vertices, {} triangles, {})\n", out_,
                                 r.mesh.vertex_count(), r.mesh.triangle_count(), coords);
    }
    {
      auto t = ctx.time(Phase::write);
      ctx.write_sidecar(out_, {fs::path(in_)}, params, metrics, coords);
    }
    j["sidecar"] = out_ + ".json";
    ctx.finish(j);
  }

private:
  bool assume_ras_ = false; ///< --assume-ras
  bool allow_external_data_ = false; ///< --allow-external-data
  std::string in_, out_, pixel_type_;
  bool ras_ = false, allow_irregular_ = false;
};

const Registrar reg{{
    .name = "convert",
    .synopsis = "convert an image to another image format, or a mesh to another mesh format",
    .description =
        "Formats follow the extensions. Images keep their exact geometry (spacing, origin, "
        "direction) and, unless --pixel-type is given, their pixel type. Meshes are written in LPS "
        "millimetres unless --ras is given; the coordinate system is recorded in the file where "
        "the format allows and in the sidecar OUT.json. An image cannot become a mesh here "
        "(extract a surface instead).",
    .examples = {"anatomesh convert t1.nii.gz t1.nrrd",
                 "anatomesh convert ct_dicom/ ct.nii.gz --pixel-type i16",
                 "anatomesh convert skin.vtp skin.stl --ras"},
    .references = {},
    .make = [] { return std::make_unique<Convert>(); },
}};

} // namespace
} // namespace anatomesh::cli
