// `anatomesh compare A B`: distances between two meshes, overlap and boundary distances between
// two label images, or the distance from a mesh to a label image's boundary.
#include "anatomesh/core/error.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/distance.hpp"

#include "command.hpp"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <iostream>
#include <tuple>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

// JSON has no infinity: report null for a distance that does not exist (label missing on a side).
nlohmann::json num(double v) { return std::isfinite(v) ? nlohmann::json(v + 0.0) : nlohmann::json(); }

nlohmann::json stats_json(const DistanceStats& s) {
  return {{"samples", s.samples}, {"mean_mm", num(s.mean)}, {"rms_mm", num(s.rms)},
          {"p95_mm", num(s.p95)}, {"max_mm", num(s.max)}};
}

enum class Kind { mesh, image };

Kind kind_of(const std::string& p) {
  std::error_code ec;
  if (!fs::exists(p, ec)) throw IoError("'" + p + "' does not exist");
  if (is_mesh_path(p) && !fs::is_directory(p, ec)) return Kind::mesh;
  if (is_image_path(p)) return Kind::image;
  throw FormatError("'" + p + "': unknown file extension (meshes: .vtp .vtk .stl .ply .obj .off; "
                    "label images: .nii .nii.gz .nrrd .mha .mhd ...)");
}

Image<std::int32_t> read_labels(const std::string& p, const ImageReadOptions& ro) {
  AnyImage img = read_image(p, ro);
  const PixelType t = pixel_type(img);
  if (t == PixelType::f32 || t == PixelType::f64) {
    const Image<double> d = to_double(img);
    for (double v : d.buffer())
      if (!std::isfinite(v) || v != std::round(v))
        throw InputError("'" + p + "' is not a label image (it has non-integer values)");
  }
  if (geometry(img).size[3] != 1)
    throw InputError("'" + p + "' has " + std::to_string(geometry(img).size[3]) +
                     " frames; a 3D label image is needed");
  return std::get<Image<std::int32_t>>(cast_image(img, PixelType::i32));
}

class Compare final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("A", a_, "first mesh or label image (the reference)")->required();
    app.add_option("B", b_, "second mesh or label image")->required();
    add_assume_ras_flag(app, assume_ras_);
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("--label", label_,
                   "the label compared (0 = all, the default): mesh + label image, the label "
                   "whose boundary the mesh is compared with (0 = every nonzero voxel); two label "
                   "images, only this label's measures")
        ->check(CLI::Range(0, 2147483647));
    subdivision_opt_ =
        app.add_option("--subdivision", subdivision_,
                       "meshes: samples on each triangle are the centroids of its k×k subdivision "
                       "besides the vertices (0..16)")
            ->check(CLI::Range(0, 16));
  }

  void run(Context& ctx) override {
    const Kind ka = kind_of(a_), kb = kind_of(b_);
    nlohmann::json j = ctx.summary();
    j["a"] = a_;
    j["b"] = b_;
    if (ka == Kind::image && kb == Kind::image) {
      // two label images are compared voxel by voxel: no triangles to sample, no mesh to read
      if (subdivision_opt_->count() > 0)
        throw UsageError("--subdivision applies when A or B is a mesh");
      if (assume_ras_) throw UsageError("--assume-ras applies when A or B is a mesh");
      compare_images(ctx, j);
    } else {
      compare_meshes(ctx, j, ka, kb);
    }
    ctx.finish(j);
  }

private:
  bool assume_ras_ = false; ///< --assume-ras
  bool allow_external_data_ = false; ///< --allow-external-data
  void compare_meshes(Context& ctx, nlohmann::json& j, Kind ka, Kind kb) {
    if (ka == Kind::mesh && kb == Kind::mesh && label_ != 0)
      throw UsageError("--label: only applies when one of A and B is a label image");
    TriMesh ma, mb;
    Image<std::uint8_t> mask;
    const bool with_image = ka == Kind::image || kb == Kind::image;
    {
      auto t = ctx.time(Phase::read);
      if (ka == Kind::mesh) ma = read_mesh(a_, mesh_read_options(assume_ras_));
      if (kb == Kind::mesh) mb = read_mesh(b_, mesh_read_options(assume_ras_));
      for (const auto& [m, k, path] : {std::tuple{&ma, ka, &a_}, std::tuple{&mb, kb, &b_}})
        if (k == Kind::mesh && m->triangles.empty())
          throw InputError("'" + *path + "' has no triangles: there is no surface to measure");
      if (with_image) {
        const Image<std::int32_t> l = read_labels(ka == Kind::image ? a_ : b_, image_read_options(allow_external_data_));
        mask = Image<std::uint8_t>(l.geometry(), 0);
        std::int64_t in = 0;
        for (std::int64_t n = 0; n < l.count(); ++n) {
          const std::int32_t v = l[n];
          in += mask[n] = label_ == 0 ? (v != 0) : (v == label_);
        }
        if (in == 0)
          throw InputError(label_ == 0 ? fmt::format("'{}' has no labelled (nonzero) voxel",
                                                     ka == Kind::image ? a_ : b_)
                                       : fmt::format("--label {}: no voxel of '{}' has this label",
                                                     label_, ka == Kind::image ? a_ : b_));
      }
    }
    SurfaceDistance d;
    {
      auto t = ctx.time(Phase::compute);
      const SurfaceDistanceOptions o{.triangle_subdivision = subdivision_};
      if (with_image)
        d = mesh_label_distance(ka == Kind::mesh ? ma : mb, mask.cview(), 1, o);
      else
        d = surface_distance(ma, mb, o);
    }
    j["kind"] = with_image ? "mesh-label" : "mesh-mesh";
    if (with_image) j["label"] = label_;
    // For mesh + image, "a_to_b" is always mesh → label boundary.
    j["a_to_b"] = stats_json(d.a_to_b);
    j["b_to_a"] = stats_json(d.b_to_a);
    j["hausdorff_mm"] = num(d.hausdorff);
    j["mean_mm"] = num(d.mean);
    if (!ctx.json()) {
      std::cout << fmt::format("{} distance ({} samples on triangles: subdivision {})\n",
                               with_image ? "mesh to label boundary" : "mesh to mesh",
                               d.a_to_b.samples + d.b_to_a.samples, subdivision_);
      auto line = [](const char* name, const DistanceStats& s) {
        std::cout << fmt::format("  {:<8} mean {:.4f}  rms {:.4f}  p95 {:.4f}  max {:.4f} mm\n",
                                 name, s.mean, s.rms, s.p95, s.max);
      };
      line(with_image ? "mesh→lbl" : "A→B", d.a_to_b);
      line(with_image ? "lbl→mesh" : "B→A", d.b_to_a);
      std::cout << fmt::format("  hausdorff {:.4f} mm, mean {:.4f} mm\n", d.hausdorff, d.mean);
    }
  }

  void compare_images(Context& ctx, nlohmann::json& j) {
    Image<std::int32_t> la, lb;
    {
      auto t = ctx.time(Phase::read);
      la = read_labels(a_, image_read_options(allow_external_data_));
      lb = read_labels(b_, image_read_options(allow_external_data_));
    }
    if (!la.geometry().same_grid(lb.geometry(), 1e-4)) {
      const auto grid = [](const ImageGeometry& g) {
        return fmt::format("{}x{}x{} voxels of {:g}x{:g}x{:g} mm at ({:g}, {:g}, {:g})", g.size[0],
                           g.size[1], g.size[2], g.spacing[0], g.spacing[1], g.spacing[2],
                           g.origin[0], g.origin[1], g.origin[2]);
      };
      throw InputError(fmt::format(
          "'{}' ({}) and '{}' ({}{}) are not on one grid, which Dice and Jaccard need; compare "
          "their surfaces instead (anatomesh surface --label L for each, then compare the meshes)",
          a_, grid(la.geometry()), b_, grid(lb.geometry()),
          la.geometry().direction.isApprox(lb.geometry().direction, 1e-6) ? ""
                                                                          : ", another direction"));
    }
    std::vector<LabelComparison> r;
    {
      auto t = ctx.time(Phase::compute);
      if (label_ != 0) { // only this label: compared as two masks, the others never measured
        std::int64_t na = 0, nb = 0;
        for (std::int64_t i = 0; i < la.count(); ++i) {
          na += la[i] = la[i] == label_;
          nb += lb[i] = lb[i] == label_;
        }
        if (na == 0 && nb == 0)
          throw InputError(
              fmt::format("--label {}: no voxel of '{}' or '{}' has this label", label_, a_, b_));
        r = compare_labels(la.cview(), lb.cview());
        for (auto& c : r)
          c.label = label_;
      } else {
        r = compare_labels(la.cview(), lb.cview());
      }
    }
    j["kind"] = "label-label";
    auto arr = nlohmann::json::array();
    for (const auto& c : r)
      arr.push_back({{"label", c.label},
                     {"voxels_a", c.voxels_a},
                     {"voxels_b", c.voxels_b},
                     {"intersection", c.intersection},
                     {"dice", c.dice},
                     {"jaccard", c.jaccard},
                     {"volume_a_mm3", c.volume_a_mm3},
                     {"volume_b_mm3", c.volume_b_mm3},
                     {"volume_difference_mm3", c.volume_difference_mm3},
                     {"hausdorff_mm", num(c.hausdorff_mm)},
                     {"hd95_mm", num(c.hd95_mm)},
                     {"mean_surface_mm", num(c.mean_surface_mm)}});
    j["labels"] = arr;
    if (!ctx.json()) {
      std::cout << fmt::format("{:>6} {:>8} {:>8} {:>12} {:>10} {:>10} {:>10}\n", "label", "dice",
                               "jaccard", "dvol mm3", "HD mm", "HD95 mm", "mean mm");
      for (const auto& c : r)
        std::cout << fmt::format("{:>6} {:>8.4f} {:>8.4f} {:>12.3f} {:>10.4f} {:>10.4f} {:>10.4f}\n",
                                 c.label, c.dice, c.jaccard, c.volume_difference_mm3,
                                 c.hausdorff_mm, c.hd95_mm, c.mean_surface_mm);
    }
  }

  std::string a_, b_;
  int label_ = 0;
  int subdivision_ = 2;
  CLI::Option* subdivision_opt_ = nullptr;
};

const Registrar reg{{
    .name = "compare",
    .synopsis = "distances between meshes and/or label images, Dice and Jaccard of labels",
    .description =
        "Two meshes: mean, RMS, 95th-percentile and maximum (Hausdorff) of the exact "
        "point-to-triangle distances in both directions, sampled at the vertices and at points on "
        "the triangles. Two label images on the same grid: per label Dice, Jaccard, volumes and "
        "their difference (B - A), Hausdorff, HD95 and mean distance of the label boundaries in "
        "mm (boundary voxel centres, exact Euclidean distances in world coordinates). A mesh and a "
        "label image: the distance from the mesh to the label's block boundary (the faces between "
        "label and non-label voxels). Distances that do not exist (a label missing on one side) "
        "are null in --json.",
    .examples = {"anatomesh compare brain_mc.vtp brain_dual.vtp --json",
                 "anatomesh compare seg.nii.gz truth.nii.gz",
                 "anatomesh compare surface.vtp labels.nii.gz --label 3"},
    .references = {"Taha & Hanbury 2015, Metrics for evaluating 3D medical image segmentation",
                   "Ericson 2004, Real-Time Collision Detection, 5.1.5 (closest point on triangle)"},
    .make = [] { return std::make_unique<Compare>(); },
}};

} // namespace
} // namespace anatomesh::cli
