// `anatomesh surface IN OUT`: iso-surface of an image (MC33 marching cubes, marching tetrahedra)
// or block surface of a label (cuberille), in world coordinates with outward normals.
#include "command.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/dual.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "anatomesh/mesh/measures.hpp"

#include <fmt/format.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <optional>
#include <set>
#include <sstream>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

/// Keeps the component with the largest area; drops unreferenced vertices (attributes follow).
TriMesh largest_component(const TriMesh& m) {
  const auto comp = triangle_components(m);
  if (comp.empty()) return m;
  const auto nc = static_cast<std::size_t>(*std::max_element(comp.begin(), comp.end()) + 1);
  std::vector<double> area(nc, 0.0);
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const auto& tr = m.triangles[t];
    const Vec3d& a = m.points[static_cast<std::size_t>(tr[0])];
    area[static_cast<std::size_t>(comp[t])] +=
        0.5 * (m.points[static_cast<std::size_t>(tr[1])] - a)
                  .cross(m.points[static_cast<std::size_t>(tr[2])] - a)
                  .norm();
  }
  const auto keep = static_cast<std::int32_t>(std::max_element(area.begin(), area.end()) - area.begin());
  TriMesh out;
  std::vector<std::int32_t> map(m.points.size(), -1);
  std::vector<std::size_t> kept;
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    if (comp[t] != keep) continue;
    Tri r;
    for (int k = 0; k < 3; ++k) {
      auto& id = map[static_cast<std::size_t>(m.triangles[t][static_cast<std::size_t>(k)])];
      if (id < 0) {
        id = static_cast<std::int32_t>(out.points.size());
        out.points.push_back(m.points[static_cast<std::size_t>(m.triangles[t][static_cast<std::size_t>(k)])]);
        kept.push_back(static_cast<std::size_t>(m.triangles[t][static_cast<std::size_t>(k)]));
      }
      r[static_cast<std::size_t>(k)] = id;
    }
    out.triangles.push_back(r);
  }
  if (const MeshAttribute* n = m.vertex_attributes.find("normals");
      n && std::holds_alternative<std::vector<float>>(n->values)) {
    const auto& src = std::get<std::vector<float>>(n->values);
    auto& dst = out.vertex_attributes.add<float>("normals", 3, kept.size());
    for (std::size_t v = 0; v < kept.size(); ++v)
      for (int c = 0; c < 3; ++c) dst[3 * v + static_cast<std::size_t>(c)] = src[3 * kept[v] + static_cast<std::size_t>(c)];
  }
  return out;
}

/// Appends `b` to `a`, tagging b's faces with `label` in the "labels" face attribute.
void append(TriMesh& a, const TriMesh& b, int label) {
  const auto off = static_cast<std::int32_t>(a.points.size());
  const bool normals = b.vertex_attributes.has("normals") &&
                       (a.points.empty() || a.vertex_attributes.has("normals"));
  a.points.insert(a.points.end(), b.points.begin(), b.points.end());
  std::vector<std::int32_t> labels;
  if (a.face_attributes.has("labels")) labels = a.face_attributes.get<std::int32_t>("labels");
  labels.resize(a.triangles.size(), 0);
  for (const Tri& t : b.triangles) {
    a.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
    labels.push_back(label);
  }
  a.face_attributes.add<std::int32_t>("labels", 1, 0) = std::move(labels);
  if (normals) {
    std::vector<float> n;
    if (a.vertex_attributes.has("normals")) n = a.vertex_attributes.get<float>("normals");
    const auto& bn = b.vertex_attributes.get<float>("normals");
    n.insert(n.end(), bn.begin(), bn.end());
    a.vertex_attributes.add<float>("normals", 3, 0) = std::move(n);
  } else {
    a.vertex_attributes.erase("normals");
  }
}

class Surface final : public Command {
public:
  void add_options(CLI::App& app) override {
    app.add_option("IN", in_, "input image (any format read_image accepts)")->required();
    app.add_option("OUT", out_, "output mesh (.vtp .vtk .stl .ply .obj .off)")->required();
    auto* g = app.add_option_group("level", "what to extract (one of)");
    g->add_option("--iso", iso_, "iso-value in image units (default: mid-range of the image)");
    g->add_option("--label", label_, "extract the voxels equal to this label (0..2^31-1)")
        ->check(CLI::NonNegativeNumber);
    g->add_option("--labels", labels_,
                  "'all' or a comma-separated list: one closed surface per label, faces tagged "
                  "with the label in the 'labels' face attribute");
    g->require_option(0, 1);
    app.add_option("--method", method_, "mc (MC33 marching cubes, default), mt (marching "
                                         "tetrahedra), cuberille (voxel faces; labels only), dual "
                                         "(surface nets on the voxel faces; labels only)")
        ->check(CLI::IsMember({"mc", "mt", "cuberille", "dual"}));
    app.add_option("--mt-split", mt_split_, "tetrahedra per cell for --method mt: 5 or 6")
        ->check(CLI::IsMember({5, 6}));
    app.add_option("--connectivity", connectivity_,
                   "foreground connectivity for --method cuberille: 6, 18 or 26")
        ->check(CLI::IsMember({6, 18, 26}));
    app.add_flag("--largest", largest_, "keep only the largest connected component (by area)");
    app.add_flag("--cap", cap_, "close surfaces at the image border (default on for labels)");
    app.add_flag("--no-normals", no_normals_, "do not write gradient vertex normals");
  }

  void run(Context& ctx) override {
    ctx.check_output(out_);
    AnyImage img;
    {
      auto t = ctx.time(Phase::read);
      img = read_image(in_);
    }
    const ImageGeometry& g = geometry(img);
    if (g.size[3] != 1)
      throw InputError("'" + in_ + "' is 4D (" + std::to_string(g.size[3]) +
                       " frames); extract a frame first");
    const bool label_input = label_.has_value() || !labels_.empty();
    if ((method_ == "cuberille" || method_ == "dual") && !label_input)
      throw ParameterError("--method " + method_ + " needs --label or --labels");
    const bool cap = cap_ || label_input;

    TriMesh mesh;
    std::vector<int> extracted;
    nlohmann::json params = {{"method", method_}, {"cap", cap}, {"largest", largest_}};
    {
      auto t = ctx.time(Phase::compute);
      if (!label_input) {
        const Image<float> f = to_float(img);
        float iso;
        if (iso_) {
          iso = static_cast<float>(*iso_);
        } else {
          const ImageStats s = image_stats(img);
          iso = static_cast<float>(0.5 * (s.min + s.max));
          ctx.info(fmt::format("iso-value {} (mid-range)", iso));
        }
        if (!std::isfinite(iso)) throw ParameterError("--iso must be finite");
        params["iso"] = iso;
        mesh = extract(f, iso, cap, ctx);
      } else {
        const Image<std::int32_t> lab = std::get<Image<std::int32_t>>(cast_image(img, PixelType::i32));
        std::vector<int> want;
        if (label_) {
          want.push_back(*label_);
        } else {
          want = parse_labels(lab);
        }
        params["labels"] = want;
        for (int l : want) {
          TriMesh part = extract_label(lab, l, cap, ctx);
          if (part.empty()) {
            ctx.warn(fmt::format("label {} has no voxels in '{}'", l, in_));
            continue;
          }
          extracted.push_back(l);
          if (want.size() == 1) mesh = std::move(part);
          else append(mesh, part, l);
        }
      }
      if (largest_ && !mesh.empty()) mesh = largest_component(mesh);
    }
    if (mesh.empty())
      throw InputError("'" + in_ + "': the surface is empty (level outside the value range, or "
                       "no voxels with the label)");
    {
      auto t = ctx.time(Phase::write);
      write_mesh(mesh, out_, {.force = ctx.force()});
    }
    const MeshTopology topo = mesh_topology(mesh);
    nlohmann::json metrics = {{"vertices", topo.vertices},
                              {"triangles", topo.triangles},
                              {"area_mm2", mesh_area(mesh)},
                              {"volume_mm3", mesh_volume(mesh)},
                              {"components", topo.components},
                              {"euler", topo.euler},
                              {"genus", topo.genus},
                              {"closed", topo.closed},
                              {"boundary_edges", topo.boundary_edges}};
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
    if (!extracted.empty()) j["labels_extracted"] = extracted;
    if (!ctx.json())
      std::cout << fmt::format("wrote {}: {} vertices, {} triangles, area {:.6g} mm2, volume "
                               "{:.6g} mm3, {} component(s), genus {}{}\n",
                               out_, topo.vertices, topo.triangles, mesh_area(mesh),
                               mesh_volume(mesh), topo.components, topo.genus,
                               topo.closed ? "" : " (open at the border; use --cap)");
    ctx.finish(j);
  }

private:
  TriMesh extract(const Image<float>& f, float iso, bool cap, Context& ctx) {
    if (method_ == "mt")
      return marching_tetrahedra(f.cview(), iso,
                                 {.split = mt_split_, .compute_normals = !no_normals_,
                                  .cap = cap, .progress = &ctx.progress()});
    return marching_cubes(f.cview(), iso,
                          {.compute_normals = !no_normals_, .cap = cap, .progress = &ctx.progress()});
  }

  TriMesh extract_label(const Image<std::int32_t>& lab, int l, bool cap, Context& ctx) {
    Image<std::uint8_t> mask(lab.geometry(), 0);
    std::int64_t n = 0;
    for (std::int64_t v = 0; v < lab.count(); ++v) {
      mask[v] = lab[v] == l ? 1 : 0;
      n += mask[v];
    }
    if (n == 0) return {};
    if (method_ == "cuberille")
      return cuberille(mask.cview(), {.connectivity = connectivity_, .label = 1});
    if (method_ == "dual")
      return dual_surface(mask.cview(), {.connectivity = connectivity_, .label = 1});
    Image<float> f(lab.geometry(), 0.0f);
    for (std::int64_t v = 0; v < lab.count(); ++v) f[v] = mask[v];
    return extract(f, 0.5f, cap, ctx);
  }

  std::vector<int> parse_labels(const Image<std::int32_t>& lab) const {
    std::vector<int> want;
    if (labels_ == "all") {
      std::set<int> present;
      for (std::int64_t v = 0; v < lab.count(); ++v)
        if (lab[v] != 0) present.insert(lab[v]);
      if (present.empty()) throw InputError("'" + in_ + "' has no nonzero labels");
      want.assign(present.begin(), present.end());
      return want;
    }
    std::stringstream ss(labels_);
    std::string item;
    while (std::getline(ss, item, ',')) {
      try {
        std::size_t used = 0;
        const int v = std::stoi(item, &used);
        if (used != item.size() || v < 0) throw std::invalid_argument(item);
        want.push_back(v);
      } catch (const std::exception&) {
        throw ParameterError("--labels: '" + item + "' is not a label (use 'all' or L1,L2,... " +
                             "with non-negative integers)");
      }
    }
    if (want.empty()) throw ParameterError("--labels: empty list (use 'all' or L1,L2,...)");
    return want;
  }

  std::string in_, out_, labels_, method_ = "mc";
  std::optional<double> iso_;
  std::optional<int> label_;
  int mt_split_ = 6, connectivity_ = 6;
  bool largest_ = false, cap_ = false, no_normals_ = false;
};

const Registrar reg{{
    .name = "surface",
    .synopsis = "extract a surface mesh from an image: iso-surface or label surface",
    .description =
        "Marching cubes (--method mc, default) resolves face and interior ambiguities so that the "
        "surface has the topology of the trilinear interpolant (MC33); every crossed grid edge "
        "gives one shared vertex and surfaces that do not reach the border are closed, oriented "
        "2-manifolds. Marching tetrahedra (--method mt) splits each cell into 5 or 6 tetrahedra. "
        "Cuberille (--method cuberille) emits the voxel faces of a label. Output is in world "
        "millimetres (LPS), normals point towards lower values (outwards for bright objects and "
        "labels). Values equal to the iso-value count as outside. With --label/--labels the image "
        "is thresholded per label and --cap is implied.",
    .examples = {"anatomesh surface t1.nii.gz skin.vtp --iso 50.5",
                 "anatomesh surface seg.nii.gz brain.stl --label 1 --largest",
                 "anatomesh surface seg.nii.gz all.vtp --labels all --json"},
    .references = {"W. E. Lorensen, H. E. Cline. Marching cubes. SIGGRAPH 1987.",
                   "E. V. Chernyaev. Marching cubes 33. CERN CN/95-17, 1995.",
                   "T. Lewiner et al. Efficient implementation of marching cubes' cases with "
                   "topological guarantees. J. Graphics Tools 8(2), 2003.",
                   "G. M. Nielson, B. Hamann. The asymptotic decider. IEEE Vis 1991."},
    .make = [] { return std::make_unique<Surface>(); },
}};

} // namespace
} // namespace anatomesh::cli
