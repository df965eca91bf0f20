// `anatomesh info PATH`: geometry and statistics of an image, or topology and measures of a mesh.
#include "command.hpp"

#include "anatomesh/mesh/mesh_check.hpp" // mesh checks in the summary
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/format.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <iostream>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

std::string human_bytes(double b) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
  int u = 0;
  while (b >= 1024 && u < 4) {
    b /= 1024;
    ++u;
  }
  return fmt::format("{:.1f} {}", b, units[u]);
}

// `+ 0.0` turns −0 into +0 so that JSON shows 0, not -0.0.
nlohmann::json vec_json(const Vec3d& v) { return {v[0] + 0.0, v[1] + 0.0, v[2] + 0.0}; }

class Info final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("PATH", path_, "image file, DICOM folder, or mesh file")->required();
    add_assume_ras_flag(app, assume_ras_);
    add_allow_external_data_flag(app, allow_external_data_);
  }

  void run(Context& ctx) override {
    std::error_code ec;
    if (!fs::exists(path_, ec)) throw IoError("'" + path_ + "' does not exist");
    if (is_mesh_path(path_) && !fs::is_directory(path_, ec)) {
      run_mesh(ctx);
    } else if (is_image_path(path_)) {
      if (assume_ras_)
        throw UsageError("--assume-ras applies to mesh files only (image files say their "
                             "orientation)");
      run_image(ctx);
    } else
      throw FormatError("'" + path_ + "': unknown file extension (images: .nii .nii.gz .nrrd .nhdr "
                        ".mha .mhd .png .tif .mgh .mgz .inr .inr.gz .dcm or a DICOM folder; meshes: .vtp .vtk .stl .ply "
                        ".obj .off .gii, FreeSurfer lh.* rh.*)");
  }

private:
  bool assume_ras_ = false; ///< --assume-ras
  bool allow_external_data_ = false; ///< --allow-external-data
  void run_image(Context& ctx) {
    ImageReadResult r;
    {
      auto t = ctx.time(Phase::read);
      // info only inspects: irregular DICOM series are read (at their mean step) and their
      // irregularities reported as warnings instead of being refused.
      r = read_image_ex(path_, {.max_bytes = 0, .allow_irregular_slices = true, .allow_external_data = allow_external_data_});
    }
    ImageStats s;
    {
      auto t = ctx.time(Phase::compute);
      s = image_stats(r.image);
    }
    const ImageGeometry& g = geometry(r.image);
    const PixelType pt = pixel_type(r.image);
    const double bytes = static_cast<double>(g.voxel_count()) * double(pixel_type_size(pt));

    nlohmann::json j = ctx.summary();
    j["kind"] = "image";
    j["path"] = path_;
    j["dimension"] = g.dimension;
    auto size = nlohmann::json::array();
    for (int a = 0; a < std::max(g.dimension, 2); ++a) size.push_back(g.size[std::size_t(a)]);
    j["size"] = size;
    j["spacing"] = vec_json(g.spacing);
    j["origin"] = vec_json(g.origin);
    auto dir = nlohmann::json::array();
    for (int r0 = 0; r0 < 3; ++r0)
      for (int c = 0; c < 3; ++c) dir.push_back(g.direction(r0, c) + 0.0);
    j["direction"] = dir;
    j["handedness"] = g.handedness() < 0 ? "left" : "right";
    if (g.dimension == 4) {
      j["time_step"] = g.time_step;
      j["time_origin"] = g.time_origin;
    }
    j["coordinate_system"] = "LPS";
    j["pixel_type"] = std::string(pixel_type_name(pt));
    j["voxels"] = g.voxel_count();
    j["voxel_volume_mm3"] = g.voxel_volume();
    j["min"] = s.min;
    j["max"] = s.max;
    j["mean"] = s.mean;
    j["stddev"] = s.stddev;
    j["finite"] = s.finite;
    j["nan"] = s.nan;
    j["inf"] = s.inf;
    j["memory_bytes"] = static_cast<std::int64_t>(bytes);
    const bool is_dicom = !r.dicom.series_uid.empty() || r.dicom.slices > 0;
    if (is_dicom) {
      const auto& d = r.dicom;
      j["dicom"] = {{"series_uid", d.series_uid},
                    {"slices", d.slices},
                    {"min_step_mm", d.min_step_mm},
                    {"max_step_mm", d.max_step_mm},
                    {"mean_step_mm", d.mean_step_mm},
                    {"slice_thickness_mm", d.slice_thickness_mm},
                    {"unequal_spacing", d.unequal_spacing},
                    {"gaps", d.gaps},
                    {"gantry_tilt", d.gantry_tilt},
                    {"rescale_slope", d.rescale_slope},
                    {"rescale_intercept", d.rescale_intercept},
                    {"warnings", d.warnings}};
    }
    for (const auto& w : r.dicom.warnings) ctx.warn("'" + path_ + "': " + w);
    for (const auto& w : r.warnings) ctx.warn("'" + path_ + "': " + w);
    if (r.scaling.applied)
      j["scaling"] = {{"slope", r.scaling.slope},
                      {"intercept", r.scaling.intercept},
                      {"stored_type", r.scaling.stored_type}};
    if (s.nan > 0 || s.inf > 0)
      ctx.warn(fmt::format("'{}' has {} NaN and {} infinite samples", path_, s.nan, s.inf));

    if (!ctx.json()) {
      std::string sz;
      for (std::size_t a = 0; a < size.size(); ++a)
        sz += (a ? " x " : "") + std::to_string(size[a].get<std::int64_t>());
      std::cout << fmt::format("{}: image\n", path_);
      std::cout << fmt::format("  size:        {}\n", sz);
      std::cout << fmt::format("  spacing:     {} {} {} mm\n", g.spacing[0], g.spacing[1],
                               g.spacing[2]);
      // display_value: never "-0" (a zero origin negated by the RAS→LPS flip is −0)
      std::cout << fmt::format("  origin:      {} {} {} mm (LPS)\n", display_value(g.origin[0]),
                               display_value(g.origin[1]), display_value(g.origin[2]));
      for (int r0 = 0; r0 < 3; ++r0)
        std::cout << fmt::format("  {}  {: .6f} {: .6f} {: .6f}\n",
                                 r0 == 0 ? "direction:" : "          ",
                                 display_value(g.direction(r0, 0), 6),
                                 display_value(g.direction(r0, 1), 6),
                                 display_value(g.direction(r0, 2), 6));
      std::cout << fmt::format("  handedness:  {}\n", g.handedness() < 0 ? "left" : "right");
      if (g.dimension == 4) std::cout << fmt::format("  time step:   {} s\n", g.time_step);
      std::cout << fmt::format("  pixel type:  {}\n", pixel_type_name(pt));
      if (r.scaling.applied)
        std::cout << fmt::format("  scaling:     stored {} x {} {} {}\n", r.scaling.stored_type,
                                 r.scaling.slope, r.scaling.intercept < 0 ? "-" : "+",
                                 std::abs(r.scaling.intercept));
      std::cout << fmt::format("  min / max:   {} / {}\n", display_value(s.min),
                               display_value(s.max));
      std::cout << fmt::format("  mean (sd):   {} ({})\n", display_value(s.mean), s.stddev);
      std::cout << fmt::format("  NaN / Inf:   {} / {}\n", s.nan, s.inf);
      std::cout << fmt::format("  memory:      {}\n", human_bytes(bytes));
      if (is_dicom) {
        std::cout << fmt::format("  DICOM:       {} slices, step {:.4g}..{:.4g} mm, thickness {:.4g} mm\n",
                                 r.dicom.slices, r.dicom.min_step_mm, r.dicom.max_step_mm,
                                 r.dicom.slice_thickness_mm);
        for (const auto& w : r.dicom.warnings) std::cout << "  warning:     " << w << "\n";
      }
    }
    ctx.finish(j);
  }

  void run_mesh(Context& ctx) {
    MeshReadResult r;
    {
      auto t = ctx.time(Phase::read);
      r = read_mesh_ex(path_, mesh_read_options(assume_ras_));
    }
    MeshCheck check;
    double area = 0;
    nlohmann::json volume;
    Bounds b;
    {
      auto t = ctx.time(Phase::compute);
      check = mesh_check(r.mesh);
      area = mesh_area(r.mesh);
      volume = enclosed_volume(r.mesh, check);
      b = mesh_bounds(r.mesh);
    }
    const MeshTopology& topo = check.topology;
    const nlohmann::json cj = mesh_check_json(check);
    nlohmann::json j = ctx.summary();
    j["kind"] = "mesh";
    j["path"] = path_;
    j["vertices"] = static_cast<std::int64_t>(r.mesh.vertex_count());
    j["referenced_vertices"] = topo.vertices;
    j["unreferenced_vertices"] = topo.unreferenced_vertices;
    j["edges"] = topo.edges;
    j["triangles"] = topo.triangles;
    j["bounds"] = b.empty ? nlohmann::json(nullptr)
                          : nlohmann::json{{"min", vec_json(b.min)}, {"max", vec_json(b.max)}};
    j["area_mm2"] = area;
    j["volume_mm3"] = volume;
    j["components"] = topo.components;
    j["boundary_edges"] = topo.boundary_edges;
    j["boundary_loops"] = topo.boundary_loops;
    j["nonmanifold_edges"] = topo.nonmanifold_edges;
    j["nonmanifold_vertices"] = topo.nonmanifold_vertices;
    j["euler"] = topo.euler;
    j["genus"] = topo.genus;
    j["closed"] = topo.closed;
    j["oriented"] = topo.oriented;
    for (const char* key : {"self_intersections", "self_intersecting_triangles", "degenerate_triangles",
                            "duplicate_vertices", "duplicate_triangles"})
      j[key] = cj[key];
    j["check"] = cj;
    j["coordinate_system"] = "LPS";
    j["file_coordinate_system"] = std::string(coordinate_system_name(r.file_coordinates));
    j["file_coordinates_declared"] = r.coordinates_declared;
    if (!r.source_space.empty()) j["source_space"] = r.source_space; // FreeSurfer, GIFTI
    nlohmann::json attrs = nlohmann::json::object();
    for (const auto& [name, a] : r.mesh.vertex_attributes.items())
      attrs["vertex:" + name] = a.components;
    for (const auto& [name, a] : r.mesh.face_attributes.items())
      attrs["face:" + name] = a.components;
    j["attributes"] = attrs;
    if (r.mesh.empty()) ctx.warn("'" + path_ + "' has no triangles");
    warn_mesh_check(ctx, check, "'" + path_ + "'");

    if (!ctx.json()) {
      std::cout << fmt::format("{}: mesh (file in {}{})\n", path_,
                               coordinate_system_name(r.file_coordinates),
                               r.coordinates_declared ? "" : ", assumed");
      if (!r.source_space.empty()) std::cout << "  read as:     " << r.source_space << "\n";
      std::cout << fmt::format("  vertices:    {} ({} unreferenced)\n", r.mesh.vertex_count(),
                               topo.unreferenced_vertices);
      std::cout << fmt::format("  triangles:   {}\n", topo.triangles);
      std::cout << fmt::format("  edges:       {}\n", topo.edges);
      if (!b.empty)
        std::cout << fmt::format("  bounds:      [{:.4g} {:.4g} {:.4g}] .. [{:.4g} {:.4g} {:.4g}] mm (LPS)\n",
                                 display_value(b.min[0]), display_value(b.min[1]),
                                 display_value(b.min[2]), display_value(b.max[0]),
                                 display_value(b.max[1]), display_value(b.max[2]));
      std::cout << fmt::format("  area:        {:.6g} mm^2\n", area);
      const bool crossing = check.self_intersecting();
      std::cout << "  volume:      " << volume_text(volume, "mm^3")
                << (!volume.is_null() ? ""
                    : crossing       ? " (the mesh intersects itself)"
                                     : " (the mesh is not closed and oriented)")
                << "\n";
      print_check(check);
      std::cout << fmt::format("  components:  {}\n", topo.components);
      std::cout << fmt::format("  boundary:    {} edges, {} loops\n", topo.boundary_edges,
                               topo.boundary_loops);
      std::cout << fmt::format("  non-manifold: {} edges, {} vertices\n", topo.nonmanifold_edges,
                               topo.nonmanifold_vertices);
      std::cout << fmt::format("  euler:       {}\n", topo.euler);
      // A self-intersecting surface is closed and of genus g only as a graph of triangles.
      const char* as_graph = crossing ? " (as connectivity only: the surface intersects itself)" : "";
      if (topo.genus < 0) // the library's −1: no genus for a non-manifold or non-orientable mesh
        std::cout << "  genus:       undefined (non-manifold or non-orientable)\n";
      else
        std::cout << fmt::format("  genus:       {}{}\n", topo.genus, as_graph);
      std::cout << fmt::format("  closed:      {}{}\n", topo.closed ? "yes" : "no",
                               topo.closed ? as_graph : "");
      std::cout << fmt::format("  oriented:    {}\n", topo.oriented ? "yes" : "no");
    }
    ctx.finish(j);
  }

  static void print_check(const MeshCheck& c) {
    const auto& si = c.intersections;
    std::cout << fmt::format("  self-intersections: {} triangle pairs, {} triangles", si.count, si.faces);
    if (si.count > 0) {
      std::cout << " (";
      for (int k = 0, n = 0; k < 4; ++k)
        if (si.by_kind[std::size_t(k)] > 0)
          std::cout << (n++ ? ", " : "") << si.by_kind[std::size_t(k)] << " "
                    << intersection_kind_name(static_cast<IntersectionKind>(k));
      std::cout << ")";
    }
    std::cout << "\n";
    if (!si.pairs.empty()) {
      std::cout << "  first pairs: ";
      for (std::size_t k = 0; k < si.pairs.size(); ++k)
        std::cout << (k ? ", " : "") << "(" << si.pairs[k][0] << "," << si.pairs[k][1] << " "
                  << intersection_kind_name(si.kinds[k]) << ")";
      std::cout << "\n";
    }
    std::cout << fmt::format("  degenerate:  {} triangles (zero area, exact)\n", c.degenerate_triangles);
    std::cout << fmt::format("  duplicates:  {} vertices, {} triangles\n", c.duplicate_vertices,
                             c.duplicate_triangles);
  }

  std::string path_;
};

const Registrar reg{{
    .name = "info",
    .synopsis = "geometry and statistics of an image, topology and measures of a mesh",
    .description =
        "Images: size, spacing (mm), origin (mm, LPS), direction cosines (row-major), pixel type, "
        "min/max/mean over finite samples, counts of NaN and Inf, memory; DICOM series also show "
        "their slice spacing and any irregularity (gaps, unequal spacing, gantry tilt).\n"
        "Meshes: vertices, triangles, bounds, area, enclosed volume (divergence theorem; closed, "
        "oriented meshes without self-intersections only), "
        "connected components, boundary and non-manifold edges and vertices, Euler "
        "characteristic, genus, closed, oriented; self-intersecting triangle pairs (exact "
        "predicates; count, triangles involved, kinds, the first 20 pairs), degenerate "
        "(zero-area) triangles, duplicate vertices and triangles; \"check\" in --json holds all "
        "of these.\n"
        "--json prints one object with \"kind\" = \"image\" or \"mesh\" and the keys above.",
    .examples = {"anatomesh info t1.nii.gz", "anatomesh info dicom_folder/ --json",
                 "anatomesh info skin.vtp --json"},
    .references = {},
    .make = [] { return std::make_unique<Info>(); },
}};

} // namespace
} // namespace anatomesh::cli
