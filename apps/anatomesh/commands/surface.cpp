// `anatomesh surface IN OUT`: iso-surface of an image (MC33 marching cubes, marching tetrahedra),
// block surface of a label (cuberille, optionally with coplanar faces merged), surface nets of a
// label (dual), or the shared-interface complex of a label map (--labels) with closed per-label
// surfaces, in world coordinates with outward normals.
#include "command.hpp"

#include "anatomesh/mesh/mesh_check.hpp" // mesh checks in the summary
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/hash_prefetch.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/image_map.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/dual.hpp"
#include "anatomesh/mesh/face_merge.hpp"
#include "anatomesh/mesh/label_marching.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/multilabel.hpp"

#include <fmt/format.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <future>
#include <iostream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

/// The triangles of `m` with keep[t] set, unreferenced vertices dropped; every vertex and face
/// attribute follows.
TriMesh subset(const TriMesh& m, const std::vector<char>& keep) {
  TriMesh out;
  std::vector<std::int32_t> map(m.points.size(), -1);
  std::vector<std::size_t> kept_v, kept_f;
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    if (!keep[t]) continue;
    kept_f.push_back(t);
    Tri r;
    for (std::size_t k = 0; k < 3; ++k) {
      const auto v = static_cast<std::size_t>(m.triangles[t][k]);
      if (map[v] < 0) {
        map[v] = static_cast<std::int32_t>(out.points.size());
        out.points.push_back(m.points[v]);
        kept_v.push_back(v);
      }
      r[k] = map[v];
    }
    out.triangles.push_back(r);
  }
  auto carry = [](const AttributeSet& src, AttributeSet& dst, const std::vector<std::size_t>& ids) {
    for (const auto& [name, a] : src.items()) {
      const auto c = static_cast<std::size_t>(a.components);
      std::visit(
          [&](const auto& vals) {
            using V = typename std::decay_t<decltype(vals)>::value_type;
            auto& d = dst.add<V>(name, a.components, ids.size());
            for (std::size_t i = 0; i < ids.size(); ++i)
              for (std::size_t k = 0; k < c; ++k) d[c * i + k] = vals[c * ids[i] + k];
          },
          a.values);
    }
  };
  carry(m.vertex_attributes, out.vertex_attributes, kept_v);
  carry(m.face_attributes, out.face_attributes, kept_f);
  return out;
}

double triangle_area(const TriMesh& m, std::size_t t) {
  const auto& tr = m.triangles[t];
  const Vec3d& a = m.points[static_cast<std::size_t>(tr[0])];
  return 0.5 * (m.points[static_cast<std::size_t>(tr[1])] - a)
                   .cross(m.points[static_cast<std::size_t>(tr[2])] - a)
                   .norm();
}

/// Keeps the component with the largest area (all attributes follow).
TriMesh largest_component(const TriMesh& m) {
  const auto comp = triangle_components(m);
  if (comp.empty()) return m;
  const auto nc = static_cast<std::size_t>(*std::max_element(comp.begin(), comp.end()) + 1);
  std::vector<double> area(nc, 0.0);
  for (std::size_t t = 0; t < m.triangles.size(); ++t)
    area[static_cast<std::size_t>(comp[t])] += triangle_area(m, t);
  const auto best =
      static_cast<std::int32_t>(std::max_element(area.begin(), area.end()) - area.begin());
  std::vector<char> keep(m.triangles.size());
  for (std::size_t t = 0; t < keep.size(); ++t) keep[t] = comp[t] == best;
  return subset(m, keep);
}

/// Voxel faces between different labels, keyed (high, low); outside the image is 0.
std::map<std::pair<std::int32_t, std::int32_t>, std::int64_t>
interface_face_counts(const Image<std::int32_t>& lab) {
  std::map<std::pair<std::int32_t, std::int32_t>, std::int64_t> n;
  const auto& s = lab.geometry().size;
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) -> std::int32_t {
    return lab.geometry().contains(i, j, k) ? lab(i, j, k) : 0;
  };
  for (std::int64_t k = -1; k < s[2]; ++k)
    for (std::int64_t j = -1; j < s[1]; ++j)
      for (std::int64_t i = -1; i < s[0]; ++i) {
        const std::int32_t a = at(i, j, k);
        for (std::int32_t b : {at(i + 1, j, k), at(i, j + 1, k), at(i, j, k + 1)})
          if (a != b) ++n[{std::max(a, b), std::min(a, b)}];
      }
  return n;
}

/// Nonzero labels of `lab` with their voxel counts (ascending).
std::map<std::int32_t, std::int64_t> label_counts(const Image<std::int32_t>& lab) {
  std::unordered_map<std::int32_t, std::int64_t> counts;
  std::int32_t last = 0;
  std::int64_t run = 0;
  for (std::int64_t v = 0; v < lab.count(); ++v) {
    if (lab[v] == last) {
      ++run;
      continue;
    }
    if (last != 0) counts[last] += run;
    last = lab[v];
    run = 1;
  }
  if (last != 0) counts[last] += run;
  return {counts.begin(), counts.end()};
}

std::string list_labels(const std::map<std::int32_t, std::int64_t>& present) {
  if (present.empty()) return "none";
  std::string s;
  std::size_t n = 0;
  for (const auto& [l, c] : present) {
    if (n == 12) return s + ", ... (" + std::to_string(present.size()) + " labels)";
    s += (n++ ? ", " : "") + std::to_string(l);
  }
  return s;
}

/// Samples whose value equals `iso` exactly (compared in double, as marching cubes does). A
/// value that no float equals needs no pass; otherwise one parallel pass of float compares.
std::int64_t count_equal(ImageView<const float> f, double iso) {
  const auto x = static_cast<float>(iso);
  if (static_cast<double>(x) != iso) return 0;
  return parallel_reduce<std::int64_t>(
      0, f.count(), std::int64_t{1} << 20, std::int64_t{0},
      [&](std::int64_t b, std::int64_t e) {
        std::int64_t n = 0;
        for (std::int64_t v = b; v < e; ++v) n += f.data[v] == x;
        return n;
      },
      [](std::int64_t a, std::int64_t b) { return a + b; });
}

bool keeps_attributes(const std::string& path) {
  const std::string e = fs::path(path).extension().string();
  return e == ".vtp" || e == ".vtk";
}

/// Measures of a surface (`volume_mm3` null for an open one: enclosed_volume).
nlohmann::json mesh_metrics(const TriMesh& mesh) {
  const MeshCheck check = mesh_check(mesh); // command.hpp: self-intersections, degenerate, ...
  const MeshTopology& topo = check.topology;
  return {{"check", mesh_check_json(check)},
          {"vertices", topo.vertices},
          {"triangles", topo.triangles},
          {"area_mm2", mesh_area(mesh)},
          {"volume_mm3", enclosed_volume(mesh, check)},
          {"components", topo.components},
          {"euler", topo.euler},
          {"genus", topo.genus},
          {"closed", topo.closed},
          {"manifold", topo.nonmanifold_edges == 0 && topo.nonmanifold_vertices == 0},
          {"oriented", topo.oriented},
          {"boundary_edges", topo.boundary_edges},
          {"nonmanifold_edges", topo.nonmanifold_edges}};
}

class Surface final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("IN", in_, "input image (any format read_image accepts)")->required();
    add_allow_external_data_flag(app, allow_external_data_);
    app.add_option("OUT", out_, "output mesh (.vtp .vtk .stl .ply .obj .off)")->required();
    auto* g = app.add_option_group("level", "what to extract (one of)");
    g->add_option("--iso", iso_,
                 "iso-value in image units: samples >= it are inside (default: mid-range of "
                 "the image); extracted just below it when samples equal it (see the "
                 "description)");
    g->add_option("--label", label_, "extract the voxels equal to this label (1..2^31-1)")
        ->check(CLI::Range(1, 2147483647));
    g->add_option(
        "--labels", labels_,
        "'all' or a comma-separated list L1,L2,... of distinct nonzero labels: OUT is one "
        "interface complex (block form) holding each interface between two labels (or a label "
        "and the background 0) once, as triangles with the face attributes 'label_high' and "
        "'label_low' (the two labels, high > low; normals point from label_high into "
        "label_low) - threshold on them in ParaView or 3D Slicer; with --split, closed "
        "per-label surfaces that reuse exactly those triangles");
    g->require_option(0, 1);
    app.add_option("--method", method_,
                   "mc (MC33 marching cubes, default for --iso/--label), mt (marching "
                   "tetrahedra), cuberille (voxel faces; labels only; the only method of "
                   "--labels and --merge-faces), dual (surface nets on the voxel faces; --label "
                   "only)")
        ->check(CLI::IsMember({"mc", "mt", "cuberille", "dual"}));
    mt_split_opt_ =
        app.add_option("--mt-split", mt_split_, "tetrahedra per cell for --method mt: 5 or 6")
            ->check(CLI::IsMember({5, 6}));
    connectivity_opt_ =
        app.add_option(
               "--connectivity", connectivity_,
               "foreground connectivity of a label for cuberille/dual/--labels: 6 (default), "
               "18 or 26 (with --labels, only 6 makes the per-label surfaces share the "
               "complex's triangles exactly)")
            ->check(CLI::IsMember({6, 18, 26}));
    app.add_flag("--merge-faces", merge_faces_,
                 "block form only (--label L or --labels, method cuberille): merge coplanar voxel "
                 "faces (of one label pair, with --labels) into planar polygons (face attribute "
                 "'polygon'); the block geometry stays exact; reports the face counts before and "
                 "after");
    app.add_option("--split", split_,
                   "--labels: also write the closed surface of each label to DIR/<OUT "
                   "stem>_<L><OUT extension> (face attribute 'neighbour': the label across each "
                   "face); DIR is created if missing");
    app.add_flag("--largest", largest_, "keep only the largest connected component (by area)");
    app.add_flag("--cap", cap_, "close surfaces at the image border (default on for labels)");
    app.add_flag("--no-normals", no_normals_, "do not write gradient vertex normals");
  }

  void run(Context& ctx) override {
    ctx.check_mesh_output(out_, true);
    const bool label_input = label_.has_value() || labels_.has_value();
    // Options that do not go together are refused before the image is read.
    if (labels_) {
      if (method_ && *method_ != "cuberille")
        throw UsageError("--labels builds the shared-interface complex from voxel faces: "
                             "use --method cuberille (the default with --labels), or --label L "
                             "for one --method " + *method_ + " surface");
      if (merge_faces_ && connectivity_ != 6)
        throw UsageError("--merge-faces with --labels needs --connectivity 6 (got " +
                             std::to_string(connectivity_) + "): only then do neighbouring "
                             "labels share the merged triangles");
      if (largest_)
        throw UsageError("--largest applies to one surface (--iso or --label), not to "
                             "--labels");
    } else if (!split_.empty()) {
      throw UsageError("--split needs --labels");
    }
    if (merge_faces_) {
      if (!label_input)
        throw UsageError("--merge-faces merges voxel faces and needs --label L (it does not "
                             "apply to --iso)");
      if (method_ && *method_ != "cuberille")
        throw UsageError("--merge-faces needs --method cuberille (voxel faces), not --method " +
                             *method_);
    }
    const std::string method =
        method_ ? *method_ : (labels_ || merge_faces_ ? std::string("cuberille") : "mc");
    if ((method == "cuberille" || method == "dual") && !label_input)
      throw UsageError("--method " + method + " needs --label or --labels");
    // options of another method would be ignored without a word
    if (mt_split_opt_->count() > 0 && method != "mt")
      throw UsageError("--mt-split applies to --method mt only (the method is " + method + ")");
    if (connectivity_opt_->count() > 0 && (method == "mc" || method == "mt"))
      throw UsageError("--connectivity applies to the voxel-face methods (cuberille, dual) "
                           "and --labels: --method " +
                           method + " follows the interpolated image");

    AnyImage img;
    // An uncompressed float file with --iso is used in place, mapped from the file cache (no
    // volume-sized allocation or copy: docs/performance.md); anything else is read.
    std::optional<MappedImage> mapped;
    {
      auto t = ctx.time(Phase::read);
      if (iso_ && !label_input && !labels_) {
        mapped = map_image(in_, image_read_options(allow_external_data_));
        if (mapped && mapped->pixel_type() != PixelType::f32) mapped.reset();
      }
      if (!mapped) img = read_image(in_, image_read_options(allow_external_data_));
    }
    const ImageGeometry& g = mapped ? mapped->geometry() : geometry(img);
    if (g.size[3] != 1)
      throw InputError("'" + in_ + "' is 4D (" + std::to_string(g.size[3]) +
                       " frames); extract a frame first");
    if (g.size[2] == 1 && !cap_ && !label_input)
      throw InputError("'" + in_ + "' is a single slice (" + std::to_string(g.size[0]) + "x" +
                       std::to_string(g.size[1]) +
                       "): a surface needs 2 slices or more, or --cap to close the slice's "
                       "region into a slab");
    if (labels_) return run_labels(ctx, img);

    const bool cap = cap_ || label_input;
    TriMesh mesh;
    std::optional<MergedSurface> merged;
    nlohmann::json params = {{"method", method}, {"cap", cap}, {"largest", largest_}};
    {
      auto t = ctx.time(Phase::compute);
      if (!label_input) {
        // A float image is extracted in place; other types are converted once.
        std::optional<Image<float>> converted;
        const auto* as_float = std::get_if<Image<float>>(&img);
        const ImageView<const float> f = mapped     ? mapped->view<float>()
                                         : as_float ? as_float->cview()
                                                    : converted.emplace(to_float(img)).cview();
        double iso;
        if (iso_) {
          iso = *iso_;
        } else {
          const ImageStats s = image_stats(img);
          iso = 0.5 * (s.min + s.max);
          ctx.info(fmt::format("iso-value {} (mid-range)", iso));
        }
        if (!std::isfinite(iso)) throw ParameterError("--iso must be finite");
        // Samples >= iso are inside; the value extracted is off every sample value, so that no
        // vertex falls on a sample (zero-area triangles around it otherwise).
        const PixelType pt = mapped ? PixelType::f32 : pixel_type(img);
        const bool integer = pt != PixelType::f32 && pt != PixelType::f64;
        const std::int64_t equal = count_equal(f, iso); // as marching cubes compares them
        const double used = equal > 0 ? iso_between_samples(iso, integer) : iso;
        params["iso"] = iso;
        params["iso_used"] = used;
        params["samples_equal_iso"] = equal;
        if (used != iso) {
          iso_note_ = fmt::format("samples >= {} inside, extracted at {}", iso, used);
          ctx.info(fmt::format(
              "iso {}: {} samples equal it; samples >= {} are inside, extracted at {} ({}) so "
              "that no vertex falls on a sample",
              iso, equal, iso, used,
              integer ? "half-way to the next lower integer"
                      : "half a float step lower; triangles next to samples equal to the iso "
                        "are slivers, an iso between sample values avoids them"));
        }
        try {
          mesh = extract(method, f, used, cap, ctx);
        } catch (const Error&) { // NaN samples, a single slice: the library cannot name the
          rethrow_with_context("'" + in_ + "'"); // file (the error keeps its type)
        }
      } else {
        const Image<std::int32_t> lab =
            std::get<Image<std::int32_t>>(cast_image(img, PixelType::i32));
        params["label"] = *label_;
        Image<std::uint8_t> mask(lab.geometry(), 0);
        std::int64_t n = 0;
        for (std::int64_t v = 0; v < lab.count(); ++v) {
          mask[v] = lab[v] == *label_ ? 1 : 0;
          n += mask[v];
        }
        if (n == 0)
          throw InputError(fmt::format("--label {}: no voxel of '{}' has this label (labels "
                                       "present: {})",
                                       *label_, in_, list_labels(label_counts(lab))));
        label_voxel_volume_ = static_cast<double>(n) * lab.geometry().voxel_volume();
        if (method != "mc" && method != "mt") params["connectivity"] = connectivity_;
        if (merge_faces_) {
          params["merge_faces"] = true;
          merged = merged_block_surface(mask.cview(), {.connectivity = connectivity_, .label = 1});
          mesh = std::move(merged->mesh);
        } else if (method == "cuberille") {
          mesh = cuberille(mask.cview(), {.connectivity = connectivity_, .label = 1});
        } else if (method == "dual") {
          mesh = dual_surface(mask.cview(), {.connectivity = connectivity_, .label = 1});
        } else if (method == "mc" && no_normals_) {
          // Without gradient normals, MC33 of the indicator runs slab by slab (no float copy).
          mesh = label_marching_cubes(mask.cview(), {.label = 1});
        } else {
          Image<float> f(lab.geometry(), 0.0f);
          for (std::int64_t v = 0; v < lab.count(); ++v) f[v] = mask[v];
          mesh = extract(method, f.cview(), 0.5, cap, ctx);
        }
      }
      if (largest_ && !mesh.empty()) mesh = largest_component(mesh);
    }
    if (mesh.empty())
      throw InputError("'" + in_ + "': the surface is empty (the level is outside the value "
                       "range of the image)");
    prefetch_sha256(in_); // the sidecar's input hash, hashed while the mesh is measured and written
    // The mesh check (most of the measuring) runs while the file is written: both only read it.
    auto measuring = std::async(std::launch::async, [&mesh] { return mesh_metrics(mesh); });
    {
      auto t = ctx.time(Phase::write);
      write_mesh(mesh, out_, {.force = ctx.force()});
    }
    nlohmann::json metrics = measuring.get();
    // Voxel-face surfaces duplicate a vertex where the label touches itself along an edge or at
    // a corner (two sheets that touch): by design, not a defect to warn of.
    const bool split_vertices = method == "cuberille" || method == "dual";
    for (const auto& w : mesh_check_warnings(metrics["check"], "the surface", split_vertices))
      ctx.warn(w);
    if (label_voxel_volume_) metrics["voxel_volume_mm3"] = *label_voxel_volume_;
    if (merged) {
      // After --largest the polygons are those of the kept component.
      std::set<std::int32_t> polys;
      for (auto p : mesh.face_attributes.get<std::int32_t>("polygon")) polys.insert(p);
      metrics["face_merge"] = {{"voxel_faces", merged->faces_before},
                               {"polygons", static_cast<std::int64_t>(polys.size())},
                               {"triangles_before", merged->triangles_before},
                               {"triangles_after", static_cast<std::int64_t>(mesh.triangle_count())}};
      if (largest_) metrics["face_merge"]["polygons_all_components"] = merged->polygons;
    }
    {
      auto t = ctx.time(Phase::write);
      ctx.write_sidecar(out_, {fs::path(in_)}, params, metrics);
    }
    nlohmann::json j = ctx.summary();
    j["input"] = in_;
    j["output"] = out_;
    j["sidecar"] = out_ + ".json";
    j["parameters"] = params;
    j["metrics"] = metrics;
    if (!ctx.json()) {
      std::cout << fmt::format(
          "wrote {}: {} vertices, {} triangles, area {:.6g} mm2, volume "
          "{}, {} component(s), genus {}{}{}\n",
          out_, metrics["vertices"].get<std::int64_t>(), metrics["triangles"].get<std::int64_t>(),
          metrics["area_mm2"].get<double>(),
          volume_text(metrics["volume_mm3"]),
          metrics["components"].get<std::int64_t>(), metrics["genus"].get<std::int64_t>(),
          metrics["closed"].get<bool>() ? "" : " (open at the border; use --cap)",
          iso_note_.empty() ? "" : " (" + iso_note_ + ")");
      if (merged)
        std::cout << fmt::format("merged faces: {} voxel faces ({} triangles) -> {} polygons "
                                 "({} triangles)\n",
                                 merged->faces_before, merged->triangles_before,
                                 metrics["face_merge"]["polygons"].get<std::int64_t>(),
                                 mesh.triangle_count());
    }
    ctx.finish(j);
  }

private:
  TriMesh extract(const std::string& method, ImageView<const float> f, double iso, bool cap,
                  Context& ctx) {
    if (method == "mt")
      return marching_tetrahedra(f, iso,
                                 {.split = mt_split_, .compute_normals = !no_normals_,
                                  .cap = cap, .progress = &ctx.progress()});
    return marching_cubes(f, iso,
                          {.compute_normals = !no_normals_, .cap = cap, .progress = &ctx.progress()});
  }

  /// --labels: the interface complex of the requested labels (and, with --split, their closed
  /// surfaces).
  void run_labels(Context& ctx, const AnyImage& img) {
    const Image<std::int32_t> lab = std::get<Image<std::int32_t>>(cast_image(img, PixelType::i32));
    const auto present = label_counts(lab);
    if (present.empty()) throw InputError("'" + in_ + "' has no nonzero label");
    const std::vector<std::int32_t> want = parse_labels(present);
    const ImageGeometry& g = lab.geometry();

    // Per-label outputs, checked before the work.
    std::vector<fs::path> files;
    if (!split_.empty()) {
      if (fs::exists(split_) && !fs::is_directory(split_))
        throw IoError("--split: '" + split_ + "' exists and is not a folder");
      const fs::path o(out_);
      for (auto l : want) {
        fs::path p = fs::path(split_) / (o.stem().string() + "_" + std::to_string(l) +
                                         o.extension().string());
        if (fs::weakly_canonical(p) == fs::weakly_canonical(o))
          throw ParameterError("--split: the surface of label " + std::to_string(l) + " would "
                               "overwrite OUT '" + out_ + "'");
        files.push_back(std::move(p));
      }
      if (fs::is_directory(split_))
        for (const auto& p : files)
          ctx.check_mesh_output(p, true);
    }
    if (!keeps_attributes(out_))
      ctx.warn("'" + out_ + "' cannot store the face attributes label_high/label_low; write .vtp "
               "or .vtk to keep which labels each interface separates");

    MultiLabelSurfaces r;
    TriMesh cx;
    {
      auto t = ctx.time(Phase::compute);
      MultiLabelOptions mo{.connectivity = connectivity_, .labels = {}};
      mo.labels.assign(want.begin(), want.end());
      mo.progress = &ctx.progress();
      if (merge_faces_) r = std::move(merged_multilabel_surfaces(lab.cview(), mo).surfaces);
      else r = multilabel_surfaces(lab.cview(), mo);
      // The complex restricted to the interfaces of the requested labels, with one scalar
      // attribute per side (easy to threshold on in ParaView / 3D Slicer).
      const std::unordered_set<std::int32_t> wanted(want.begin(), want.end());
      const auto& pair = r.complex.face_attributes.get<std::int32_t>("labels");
      std::vector<char> keep(r.complex.triangle_count());
      for (std::size_t f = 0; f < keep.size(); ++f)
        keep[f] = wanted.count(pair[2 * f]) || wanted.count(pair[2 * f + 1]);
      cx = subset(r.complex, keep);
      const auto& p2 = cx.face_attributes.get<std::int32_t>("labels");
      auto& hi = cx.face_attributes.add<std::int32_t>("label_high", 1, cx.triangle_count());
      auto& lo = cx.face_attributes.add<std::int32_t>("label_low", 1, cx.triangle_count());
      for (std::size_t f = 0; f < cx.triangle_count(); ++f) {
        hi[f] = p2[2 * f];
        lo[f] = p2[2 * f + 1];
      }
      cx.face_attributes.erase("labels");
      for (TriMesh& s : r.surfaces) {
        const auto& ls = s.face_attributes.get<std::int32_t>("labels");
        auto& nb = s.face_attributes.add<std::int32_t>("neighbour", 1, s.triangle_count());
        for (std::size_t f = 0; f < s.triangle_count(); ++f) nb[f] = ls[2 * f + 1];
        s.face_attributes.erase("labels");
        s.face_attributes.erase("interface");
        s.face_attributes.erase("quad");
      }
    }

    // Measures: per interface, per label, and the union of the requested labels.
    const std::unordered_set<std::int32_t> wanted(want.begin(), want.end());
    std::map<std::pair<std::int32_t, std::int32_t>, std::pair<std::int64_t, double>> ifaces;
    double union_volume = 0;
    {
      const auto& hi = cx.face_attributes.get<std::int32_t>("label_high");
      const auto& lo = cx.face_attributes.get<std::int32_t>("label_low");
      for (std::size_t f = 0; f < cx.triangle_count(); ++f) {
        auto& e = ifaces[{hi[f], lo[f]}];
        ++e.first;
        e.second += triangle_area(cx, f);
        const bool in_hi = wanted.count(hi[f]) != 0, in_lo = wanted.count(lo[f]) != 0;
        if (in_hi == in_lo) continue; // inside the union
        const auto& tr = cx.triangles[f];
        const double v = cx.points[static_cast<std::size_t>(tr[0])].dot(
                             cx.points[static_cast<std::size_t>(tr[1])].cross(
                                 cx.points[static_cast<std::size_t>(tr[2])])) / 6.0;
        union_volume += in_hi ? v : -v; // oriented out of label_high
      }
    }
    nlohmann::json params = {{"method", "cuberille"},
                             {"labels", want},
                             {"connectivity", connectivity_},
                             {"merge_faces", merge_faces_},
                             {"split", split_}};
    const auto voxel_faces = interface_face_counts(lab);
    nlohmann::json iface_json = nlohmann::json::array();
    std::int64_t faces_before = 0;
    for (const auto& [k, e] : ifaces) {
      const std::int64_t vf = voxel_faces.count(k) ? voxel_faces.at(k) : 0;
      faces_before += vf;
      iface_json.push_back({{"labels", {k.first, k.second}},
                            {"voxel_faces", vf},
                            {"triangles", e.first},
                            {"area_mm2", e.second}});
    }
    nlohmann::json label_json = nlohmann::json::array();
    double volume_sum = 0;
    bool all_enclose = true; // no sum once one label's surface is open
    for (std::size_t i = 0; i < r.surfaces.size(); ++i) {
      ctx.progress().report(double(i) / double(r.surfaces.size()), "measuring label surfaces");
      nlohmann::json m = mesh_metrics(r.surfaces[i]);
      const auto l = static_cast<std::int32_t>(r.labels[i]);
      for (const auto& w :
           mesh_check_warnings(m["check"], "the surface of label " + std::to_string(l), true))
        ctx.warn(w);
      m["label"] = l;
      m["voxels"] = present.at(l);
      m["voxel_volume_mm3"] = static_cast<double>(present.at(l)) * g.voxel_volume();
      if (!files.empty()) m["file"] = files[i].string();
      if (m["volume_mm3"].is_null())
        all_enclose = false;
      else
        volume_sum += m["volume_mm3"].get<double>();
      label_json.push_back(std::move(m));
    }
    ctx.progress().report(1.0, "measuring label surfaces");
    nlohmann::json metrics = mesh_metrics(cx);
    metrics.erase("volume_mm3"); // not an enclosed volume: interior interfaces count once
    metrics.erase("genus");
    metrics["interfaces"] = iface_json;
    metrics["labels"] = label_json;
    metrics["union_volume_mm3"] = union_volume;
    metrics["label_volume_sum_mm3"] =
        all_enclose ? nlohmann::json(volume_sum) : nlohmann::json(nullptr);
    if (merge_faces_) {
      const auto& poly = cx.face_attributes.get<std::int32_t>("polygon");
      metrics["face_merge"] = {
          {"voxel_faces", faces_before},
          {"polygons", static_cast<std::int64_t>(std::set<std::int32_t>(poly.begin(), poly.end()).size())},
          {"triangles_before", 2 * faces_before},
          {"triangles_after", static_cast<std::int64_t>(cx.triangle_count())}};
    }

    {
      auto t = ctx.time(Phase::write);
      write_mesh(cx, out_, {.force = ctx.force()});
      ctx.write_sidecar(out_, {fs::path(in_)}, params, metrics);
      if (!files.empty()) {
        fs::create_directories(split_);
        for (std::size_t i = 0; i < files.size(); ++i) {
          ctx.progress().report(double(i) / double(files.size()), "writing label surfaces");
          write_mesh(r.surfaces[i], files[i], {.force = ctx.force()});
          nlohmann::json p = params;
          p["label"] = r.labels[i];
          ctx.write_sidecar(files[i], {fs::path(in_)}, p, label_json[i]);
        }
        ctx.progress().report(1.0, "writing label surfaces");
      }
    }
    nlohmann::json j = ctx.summary();
    j["input"] = in_;
    j["output"] = out_;
    j["sidecar"] = out_ + ".json";
    j["parameters"] = params;
    j["metrics"] = metrics;
    j["labels_extracted"] = want;
    if (!ctx.json()) {
      std::cout << fmt::format("wrote {}: interface complex of {} label(s), {} interface(s), {} "
                               "triangles, area {:.6g} mm2\n",
                               out_, want.size(), ifaces.size(), cx.triangle_count(),
                               mesh_area(cx));
      if (merge_faces_)
        std::cout << fmt::format("merged faces: {} voxel faces ({} triangles) -> {} polygons ({} "
                                 "triangles)\n",
                                 faces_before, 2 * faces_before,
                                 metrics["face_merge"]["polygons"].get<std::int64_t>(),
                                 cx.triangle_count());
      for (const auto& m : label_json)
        std::cout << fmt::format("  label {}: area {:.6g} mm2, volume {}, {}{}\n",
                                 m["label"].get<int>(), m["area_mm2"].get<double>(),
                                 volume_text(m["volume_mm3"]),
                                 m["closed"].get<bool>() ? "closed" : "NOT closed",
                                 m.contains("file") ? " -> " + m["file"].get<std::string>() : "");
      for (const auto& [k, e] : ifaces)
        std::cout << fmt::format("  interface {}|{}: {} triangles, area {:.6g} mm2\n", k.first,
                                 k.second, e.first, e.second);
    }
    ctx.finish(j);
  }

  /// The labels of --labels: 'all' (every nonzero label present) or distinct present labels.
  std::vector<std::int32_t> parse_labels(const std::map<std::int32_t, std::int64_t>& present) const {
    std::vector<std::int32_t> want;
    const std::string& text = *labels_;
    if (text == "all") {
      for (const auto& [l, c] : present) want.push_back(l);
      return want;
    }
    if (text.empty()) throw ParameterError("--labels: empty list (use 'all' or L1,L2,...)");
    std::stringstream ss(text);
    std::string item;
    std::size_t items = 0;
    while (std::getline(ss, item, ',')) {
      ++items;
      long long v = 0;
      try {
        std::size_t used = 0;
        v = std::stoll(item, &used);
        if (used != item.size() || item.empty() || item.front() == '+' || item.front() == ' ')
          throw std::invalid_argument(item);
      } catch (const std::exception&) {
        throw ParameterError("--labels: '" + item + "' is not a label (use 'all' or L1,L2,... "
                             "with integers in 1..2147483647)");
      }
      if (v == 0) throw ParameterError("--labels: 0 is the background, not a label");
      if (v < 0 || v > 2147483647LL)
        throw ParameterError("--labels: " + item + " is outside 1..2147483647");
      const auto l = static_cast<std::int32_t>(v);
      if (std::find(want.begin(), want.end(), l) != want.end())
        throw ParameterError("--labels: label " + item + " is listed twice");
      if (!present.count(l))
        throw InputError(fmt::format("--labels: label {} is not in '{}' (labels present: {})", l,
                                     in_, list_labels(present)));
      want.push_back(l);
    }
    if (text.back() == ',' || items == 0)
      throw ParameterError("--labels: empty entry in '" + text + "' (use 'all' or L1,L2,...)");
    std::sort(want.begin(), want.end());
    return want;
  }

  std::string in_, out_, split_;
  bool allow_external_data_ = false; ///< --allow-external-data
  std::optional<std::string> labels_, method_;
  std::optional<double> iso_;
  std::optional<int> label_;
  int mt_split_ = 6, connectivity_ = 6;
  CLI::Option *mt_split_opt_ = nullptr, *connectivity_opt_ = nullptr;
  bool largest_ = false, cap_ = false, no_normals_ = false, merge_faces_ = false;
  std::string iso_note_; ///< set when the iso extracted differs from the one asked for
  std::optional<double> label_voxel_volume_; ///< --label: voxel count × voxel volume (mm³)
};

const Registrar reg{{
    .name = "surface",
    .synopsis = "extract a surface mesh from an image: iso-surface, label surface or the "
                "interface complex of a label map",
    .description =
        "Marching cubes (--method mc, default) resolves face and interior ambiguities so that the "
        "surface has the topology of the trilinear interpolant (MC33); every crossed grid edge "
        "gives one shared vertex and surfaces that do not reach the border are closed, oriented "
        "2-manifolds. Marching tetrahedra (--method mt) splits each cell into 5 or 6 tetrahedra. "
        "Cuberille (--method cuberille) emits the voxel faces of a label, edge and corner "
        "contacts resolved by --connectivity so that the result is a 2-manifold; --merge-faces "
        "merges its coplanar faces into planar polygons (exact block geometry, far fewer "
        "triangles). Dual (--method dual) places one vertex per boundary cell (surface nets), "
        "relaxes the vertices within their cells (10 steps) and then moves each connected "
        "piece back to the volume of its voxels (metrics.voxel_volume_mm3): without that step "
        "the relaxation shrank small objects (-14 % for a sphere of radius 5 voxels, -39 % for "
        "radius 3); a piece that touches itself or another one along a voxel edge or corner "
        "keeps its relaxed, smaller volume. On phantom spheres of radius 3-30 voxels the dual "
        "volume is then within the voxel count's own error of the true volume (-6 % at radius "
        "3, under 0.6 % from radius 14); marching cubes at 0.5 is off by -11.5 % at radius 3 and "
        "by -2 % to +1.4 % from radius 5. "
        "Output is in world millimetres (LPS), normals point towards lower values (outwards for "
        "bright objects and labels). With --iso V, samples >= V are inside (as in VTK). When "
        "samples equal V, the surface is extracted just off V, so that no vertex falls on a "
        "sample and no triangle has zero area: at V - 0.5 on an integer image (half-way between "
        "sample values), at V minus half a float step on a float image (the triangles next to "
        "the samples equal to V are then slivers: an iso between sample values avoids them). "
        "The value used is printed and stored with the count of such samples as "
        "parameters.iso_used and parameters.samples_equal_iso in --json and the sidecar; this "
        "holds for --method mc and mt. With --label the image is thresholded at the label and --cap is implied.\n\n"
        "Multi-label (--labels all|L1,L2,...): OUT is the interface complex of the label map: "
        "every voxel face between two different labels (one of them requested; 0 = background, "
        "also outside the image) appears once, as two triangles carrying the face attributes "
        "'label_high' and 'label_low' (high > low, normal from label_high into label_low). The "
        "complex is non-manifold where three labels meet, as an interface complex is. --split "
        "DIR writes each label's closed, oriented, manifold surface (DIR/<stem>_<L><ext>, face "
        "attribute 'neighbour') made of the complex's own triangles: two neighbouring labels "
        "share identical triangles (reversed), never overlap and never leave a gap, and the "
        "label volumes add up to the union's. (One rare exception to identical triangles: where "
        "a label touches itself along a voxel edge and cuberille must add edge midpoints, that "
        "label's faces at the edge are fans of the same squares.) --json reports per label its area, volume, voxel "
        "volume and whether it is closed and manifold, and per interface its voxel faces, "
        "triangles and area. With --merge-faces the complex's coplanar faces of one label pair "
        "are merged into planar polygons first; the per-label surfaces are still made of the "
        "complex's (merged) triangles.",
    .examples = {"anatomesh surface t1.nii.gz skin.vtp --iso 50.5",
                 "anatomesh surface seg.nii.gz brain.stl --label 1 --largest",
                 "anatomesh surface seg.nii.gz blocks.vtp --label 1 --merge-faces --json",
                 "anatomesh surface seg.nii.gz complex.vtp --labels all --split labels/ --json"},
    .references = {"W. E. Lorensen, H. E. Cline. Marching cubes. SIGGRAPH 1987.",
                   "E. V. Chernyaev. Marching cubes 33. CERN CN/95-17, 1995.",
                   "T. Lewiner et al. Efficient implementation of marching cubes' cases with "
                   "topological guarantees. J. Graphics Tools 8(2), 2003.",
                   "G. M. Nielson, B. Hamann. The asymptotic decider. IEEE Vis 1991.",
                   "A. D. Kalvin, C. B. Cutting, B. Haddad, M. E. Noz. Constructing topologically "
                   "connected surfaces for the comprehensive analysis of 3D medical structures. "
                   "SPIE Medical Imaging 1991.",
                   "S. F. F. Gibson. Constrained elastic surface nets. MICCAI 1998."},
    .make = [] { return std::make_unique<Surface>(); },
}};

} // namespace
} // namespace anatomesh::cli
