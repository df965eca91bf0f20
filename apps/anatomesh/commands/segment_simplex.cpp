#include "segment_simplex.hpp"

#include "anatomesh/mesh/mesh_check.hpp" // mesh checks in the summary
#include "anatomesh/core/error.hpp"
#include "anatomesh/deform/simplex_collision.hpp"
#include "anatomesh/deform/simplex_segment.hpp"
#include "anatomesh/deform/simplex_topology.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/io/provenance.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "anatomesh/mesh/voxelize.hpp"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <sstream>

namespace fs = std::filesystem;

namespace anatomesh::cli {
namespace {

/// Icosphere level whose dual has about `n` vertices (20·4^k).
int level_for_vertices(int n) {
  int k = 0;
  while (k < 7 && 20.0 * std::pow(4.0, k + 1) <= 1.5 * n) ++k;
  return k;
}

SimplexMesh initial_mesh(const SimplexArgs& a, const ImageGeometry& g, int level) {
  const int modes = (!a.init.empty()) + (!a.init_mesh.empty()) + (!a.init_mask.empty());
  if (modes != 1)
    throw UsageError("segment simplex: give exactly one of --init sphere:X,Y,Z,R, "
                         "--init-mesh FILE, --init-mask LABELS");
  if (!a.init.empty()) {
    if (a.init.rfind("sphere:", 0) != 0)
      throw ParameterError("--init: '" + a.init + "' (expected sphere:X,Y,Z,R in world mm)");
    const auto v = parse_numbers(a.init.substr(7), 4, "--init");
    if (!(v[3] > 0))
      throw ParameterError("--init: '" + a.init + "' (expected sphere:X,Y,Z,R with R > 0 mm)");
    const Vec3d c(v[0], v[1], v[2]);
    const Vec3d ci = g.world_to_index(c);
    if (!(ci.minCoeff() >= -0.5) || ci[0] > g.size[0] - 0.5 || ci[1] > g.size[1] - 0.5 ||
        ci[2] > g.size[2] - 0.5)
      throw ParameterError("--init: the sphere centre lies outside the image");
    SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, level));
    for (auto& p : s.points) p = c + v[3] * p.normalized();
    return s;
  }
  TriMesh t;
  if (!a.init_mesh.empty()) {
    t = read_mesh(a.init_mesh, mesh_read_options(a.assume_ras));
  } else {
    const Image<float> m = to_float(read_image(a.init_mask, image_read_options(a.allow_external_data)));
    Image<std::uint8_t> mask(m.geometry(), 0);
    std::int64_t n = 0;
    for (std::int64_t i = 0; i < m.count(); ++i) n += (mask[i] = m[i] != 0 && !std::isnan(m[i]));
    if (n == 0) throw InputError("--init-mask: '" + a.init_mask + "' is empty");
    t = cuberille(mask.cview(), {});
  }
  const std::string from = !a.init_mesh.empty() ? "--init-mesh '" + a.init_mesh + "'"
                                                : "--init-mask '" + a.init_mask + "'";
  if (t.empty()) throw InputError(from + ": the initial mesh is empty");
  try {
    return SimplexMesh::dual_of(t);
  } catch (const TopologyError& e) { // the library cannot name the file
    throw TopologyError(from + ": " + e.what());
  }
}

/// Refuses a result whose surface intersects itself (exit 1, nothing written), naming where the
/// checks found it.
[[noreturn]] void refuse_self_intersection(const SimplexIntersectionFound& f, const SimplexArgs& a) {
  if (f.initial)
    throw InputError("segment simplex: the initial mesh intersects itself (" +
                     std::to_string(f.pairs) + " triangle pairs); nothing written");
  const std::string where =
      f.last_clean + 1 >= f.iteration
          ? "at iteration " + std::to_string(f.iteration)
          : "between iterations " + std::to_string(f.last_clean + 1) + " and " +
                std::to_string(f.iteration) + " (checked " +
                (a.check_every > 0 ? "every " + std::to_string(a.check_every) + " iterations"
                                   : std::string("at the start and end of each level")) +
                "; --check-every 1 finds the first)";
  throw TopologyError("segment simplex: the surface began to intersect itself " + where + ": " +
                      std::to_string(f.pairs) + " triangle pairs, " + std::to_string(f.triangles) +
                      " triangles; nothing written" +
                      (a.self_intersection == "refuse"
                           ? " (--self-intersection prevent avoids it)"
                           : " (lower --balloon or --beta, or raise --alpha)"));
}

} // namespace

void add_simplex_options(CLI::App* s, SimplexArgs& a) {
  s->add_option("IMAGE", a.image, "input image (3D)")->required();
  s->add_option("OUT_MESH", a.out_mesh, "output mesh (.vtp .vtk .stl .ply .obj .off)")->required();
  s->add_option("--init", a.init, "initial sphere sphere:X,Y,Z,R (world LPS mm)");
  s->add_option("--init-mesh", a.init_mesh, "initial closed triangle mesh (its dual is used)");
  add_assume_ras_flag(*s, a.assume_ras);
  add_allow_external_data_flag(*s, a.allow_external_data);
  s->add_option("--init-mask", a.init_mask, "initial label image (its block surface is used)");
  s->add_option("--vertices", a.vertices,
                "vertices of the --init sphere (80..400000): it is the dual of an icosphere, "
                "so it has 20*4^k (80, 320, 1280, 5120, 20480, ...) vertices, the largest such "
                "count up to 1.5 x N; a count that differs is reported")
      ->check(CLI::Range(80, 400000))->default_val(1280);
  s->add_option("--external-force", a.external,
                "external force along the normals: gradient (nearest gradient maximum of the "
                "right polarity), region (where the inside/outside intensity likelihood ratio "
                "changes sign) or distance (closest edge from a distance map); --force is the "
                "standard overwrite flag, hence this name")
      ->default_val("gradient");
  s->add_option("--window", a.window,
                "gradient force: intensity window LO,HI the smoothed image must meet on the "
                "inner side of an accepted edge (image units)");
  s->add_option("--inside", a.inside,
                "region force: inside intensity model MEAN,SD (default: estimated from the "
                "initial mesh's bands)");
  s->add_option("--outside", a.outside, "region force: outside intensity model MEAN,SD");
  s->add_option("--band", a.band,
                "region force: width of the bands the models are estimated from, mm "
                "(0 = the search range)")
      ->default_val(0.0);
  s->add_option("--edges", a.edges,
                "distance force: edge mask (non-zero = edge) on the image's grid (default: "
                "edges detected from the gradient, --threshold)");
  s->add_option("--polarity", a.polarity, "bright or dark object")->default_val("bright");
  s->add_option("--threshold", a.threshold, "minimum gradient magnitude (0 = 10% of max)")
      ->default_val(0.0);
  s->add_option("--range", a.range, "search range along the normal, mm (> 0)")->default_val(10.0);
  s->add_option("--sigma", a.sigma, "Gaussian scale of the gradient, mm (> 0)")->default_val(1.0);
  s->add_option("--balloon", a.balloon, "mm per iteration along n where no edge is found")
      ->default_val(0.0);
  s->add_option("--alpha", a.alpha, "internal force weight")->default_val(0.3);
  s->add_option("--beta", a.beta, "external force weight [0, 1]")->default_val(0.5);
  s->add_option("--damping", a.damping, "damping [0, 1]")->default_val(0.35);
  s->add_option("--scheme", a.scheme, "explicit, implicit-damping or semi-implicit")
      ->default_val("explicit");
  s->add_option("--regularity", a.regularity, "c0, c1, c2, g2 or shape")->default_val("c2");
  s->add_option("--rigidity", a.rigidity, "neighbourhood size for C2/G2 (1..20)")->default_val(1);
  auto* sch = s->add_option("--schedule", a.schedule,
                            "global-to-local schedule, e.g. rigid,similarity,affine,local");
  s->add_option("--locality", a.locality, "constant locality lambda in [0, 1] (affine constraint)")
      ->excludes(sch);
  s->add_option("--levels", a.levels, "coarse-to-fine levels (1..4)")
      ->check(CLI::Range(1, 4))->default_val(1);
  s->add_option("--iterations", a.iterations, "iterations of the local stage per level")
      ->default_val(200);
  s->add_flag("--adapt", a.adapt,
             "adapt the mesh during the deformation (TO1 splits of large, elongated or curved "
             "faces, TO1^-1 merges of small ones, TO2 degree balancing) to --target-edge");
  s->add_option("--target-edge", a.target_edge,
                "wanted edge length at the finest level, mm (> 0; implies --adapt; default with "
                "--adapt: the initial mesh's mean edge at the vertex count of --vertices)");
  s->add_option("--adapt-every", a.adapt_every,
                "adapt after every N iterations of the local stage (0..100000; 0 = only at the "
                "start of each level)")
      ->default_val(20);
  s->add_option("--adapt-rounds", a.adapt_rounds, "adaptations per level at most (0..1000)")
      ->default_val(3);
  s->add_option("--adapt-curvature", a.adapt_curvature,
                "also split faces whose size relative to the curvature radius (sqrt(area)*|H|) "
                "exceeds this angle, rad (0 = off, up to pi; 0.3-0.6 refines tips)")
      ->default_val(0.0);
  s->add_option("--adapt-elongation", a.adapt_elongation,
                "also split faces more elongated than this (0 = off, else > 1)")
      ->default_val(3.0);
  // the region force has its own intensity models: an edge threshold or polarity would be
  // ignored (remembered to be refused)
  for (const char* name : {"--threshold", "--polarity"})
    s->get_option(name)->each([&a, name](const std::string&) { a.edge_option = name; });
  // the tuning of the adaptation is ignored without it: remembered to be refused
  for (const char* name :
       {"--adapt-every", "--adapt-rounds", "--adapt-curvature", "--adapt-elongation"})
    s->get_option(name)->each([&a, name](const std::string&) { a.adapt_tuning = name; });
  s->add_option("--refine-levels", a.refine_levels,
                "mesh levels of coarse-to-fine: global (dual, 1-to-4 subdivision, dual: x4 "
                "vertices per level up to --vertices), adapt (adapt to 2^l x the target edge at "
                "the start of level l) or off; default adapt with --adapt, else global");
  s->add_option("--self-intersection", a.self_intersection,
                "prevent (halve, then cancel, the moves of vertices whose faces would intersect "
                "another part of the surface, after every step) or refuse (only check; exit 1 "
                "without output when the surface intersects itself)")
      ->default_val("prevent");
  s->add_option("--check-every", a.check_every,
                "exact self-intersection check of the whole surface every N iterations "
                "(0..1000000; 0 = at the start and end of each level only); the first check that "
                "finds one stops the command (exit 1, no output) naming the iterations")
      ->default_val(50);
  s->add_option("--labels-out", a.labels_out, "voxelise the result on the image grid");
  s->add_option("--trace", a.trace, "per-iteration trace (JSON)");
}

void run_simplex(Context& ctx, const SimplexArgs& a) {
  ctx.check_mesh_output(a.out_mesh, true);
  if (!a.labels_out.empty()) ctx.check_image_output(a.labels_out);
  if (!a.trace.empty()) ctx.check_output(a.trace);
  const ExternalForceKind force = parse_external_force(a.external);
  if (a.self_intersection != "prevent" && a.self_intersection != "refuse")
    throw ParameterError("--self-intersection: '" + a.self_intersection +
                         "' (allowed: prevent, refuse)");
  if (a.check_every < 0 || a.check_every > 1000000)
    throw ParameterError("--check-every: must be in [0, 1000000] iterations");
  if (a.polarity != "bright" && a.polarity != "dark")
    throw ParameterError("--polarity: '" + a.polarity + "' (allowed: bright, dark)");
  if (!a.window.empty() && force != ExternalForceKind::gradient)
    throw UsageError("--window: only applies to --external-force gradient");
  if ((!a.inside.empty() || !a.outside.empty() || a.band != 0) && force != ExternalForceKind::region)
    throw UsageError("--inside/--outside/--band: only apply to --external-force region");
  if (a.assume_ras && a.init_mesh.empty())
    throw UsageError("--assume-ras applies to the file of --init-mesh only");
  if (!a.edge_option.empty() && force == ExternalForceKind::region)
    throw UsageError(a.edge_option +
                         ": only applies to the gradient and distance forces "
                         "(the region force compares intensities with --inside/--outside)");
  if (!a.edges.empty() && force != ExternalForceKind::distance)
    throw UsageError("--edges: only applies to --external-force distance");
  std::vector<double> window;
  if (!a.window.empty()) {
    window = parse_numbers(a.window, 2, "--window");
    if (!(window[0] <= window[1]))
      throw ParameterError("--window: '" + a.window + "' (expected LO,HI with LO <= HI)");
  }
  auto model = [](const std::string& text, const char* what) -> std::optional<IntensityModel> {
    if (text.empty()) return std::nullopt;
    const auto v = parse_numbers(text, 2, what);
    if (!(v[1] > 0))
      throw ParameterError(std::string(what) + ": '" + text + "' (expected MEAN,SD with SD > 0)");
    return IntensityModel{v[0], v[1]};
  };
  const auto inside = model(a.inside, "--inside"), outside = model(a.outside, "--outside");
  if (!(a.band >= 0) || !std::isfinite(a.band))
    throw ParameterError("--band: must be >= 0 mm");
  const bool adapt = a.adapt || a.target_edge != 0;
  if (!adapt && !a.adapt_tuning.empty())
    throw UsageError(a.adapt_tuning + ": only applies with --adapt or --target-edge");
  if (!(a.target_edge >= 0) || !std::isfinite(a.target_edge))
    throw ParameterError("--target-edge: must be > 0 mm");
  if (a.adapt_every < 0 || a.adapt_every > 100000)
    throw ParameterError("--adapt-every: must be in [0, 100000] iterations");
  if (a.adapt_rounds < 0 || a.adapt_rounds > 1000)
    throw ParameterError("--adapt-rounds: must be in [0, 1000]");
  if (!(a.adapt_curvature >= 0 && a.adapt_curvature <= 3.14159265358979))
    throw ParameterError("--adapt-curvature: must be in [0, pi] rad (0 = off)");
  if (!(a.adapt_elongation == 0 || (a.adapt_elongation > 1 && std::isfinite(a.adapt_elongation))))
    throw ParameterError("--adapt-elongation: must be 0 (off) or > 1");
  const std::string refine = a.refine_levels.empty() ? (adapt ? "adapt" : "global") : a.refine_levels;
  if (refine != "global" && refine != "adapt" && refine != "off")
    throw ParameterError("--refine-levels: '" + a.refine_levels + "' (allowed: global, adapt, off)");
  if (refine == "adapt" && !adapt)
    throw UsageError("--refine-levels: 'adapt' needs --adapt or --target-edge");
  SimplexDeformOptions opt;
  opt.scheme = parse_scheme(a.scheme);
  opt.internal.regularity = parse_regularity(a.regularity);
  opt.alpha = a.alpha;
  opt.beta = a.beta;
  opt.damping = a.damping;
  opt.rigidity = a.rigidity;
  opt.iterations = a.iterations;
  opt.prevent_self_intersection = a.self_intersection == "prevent";
  if (!a.schedule.empty()) opt.schedule = parse_schedule(a.schedule);
  else if (a.locality)
    opt.schedule = {{TransformClass::affine, *a.locality}};
  else opt.schedule = parse_schedule("rigid,similarity,affine,local");

  Image<float> img;
  {
    auto t = ctx.time(Phase::read);
    img = to_float(read_image(a.image, image_read_options(a.allow_external_data)));
  }
  if (img.geometry().size[3] > 1)
    throw InputError("segment simplex: '" + a.image + "' is 4D (" +
                     std::to_string(img.geometry().size[3]) +
                     " frames); segment one frame (a 3D image) at a time");
  if (img.geometry().dimension != 3 || img.size(2) < 2)
    throw InputError("segment simplex: '" + a.image + "' is a single slice (" +
                     std::to_string(img.size(0)) + "x" + std::to_string(img.size(1)) +
                     "); the simplex mesh needs a 3D image of 2 slices or more");
  require_finite(img, a.image, "segment simplex"); // the smoothed gradient would spread them
  Image<std::uint8_t> edges;
  if (!a.edges.empty()) {
    auto t = ctx.time(Phase::read);
    const Image<float> e = to_float(read_image(a.edges, image_read_options(a.allow_external_data)));
    if (!e.geometry().same_grid(img.geometry(), 1e-4))
      throw InputError("--edges: '" + a.edges + "' is not on the grid of '" + a.image + "'");
    edges = Image<std::uint8_t>(img.geometry(), 0);
    std::int64_t n = 0;
    for (std::int64_t i = 0; i < e.count(); ++i) n += (edges[i] = e[i] != 0 && !std::isnan(e[i]));
    if (n == 0) throw InputError("--edges: '" + a.edges + "' has no edge voxel");
  }
  const int fine_level = level_for_vertices(a.vertices);
  const int coarse = std::max(0, fine_level - (a.levels - 1));
  const auto sphere_vertices = static_cast<std::int64_t>(20 * std::pow(4.0, fine_level) + 0.5);
  if (!a.init.empty() && sphere_vertices != a.vertices) // the icosphere has 20·4^k vertices
    ctx.info("--vertices " + std::to_string(a.vertices) + ": the initial sphere has " +
             std::to_string(sphere_vertices) + " vertices (an icosphere dual has 20*4^k)");
  SimplexMesh mesh;
  {
    auto t = ctx.time(Phase::read);
    mesh = initial_mesh(a, img.geometry(), coarse);
  }
  {
    // A model with no vertex over the image finds no boundary anywhere: it would only inflate
    // or shrink under its balloon force, and "converge" to a meaningless surface.
    const ImageGeometry& g = img.geometry();
    std::size_t over = 0;
    for (const Vec3d& p : mesh.points) {
      const Vec3d c = g.world_to_index(p);
      over += c.minCoeff() >= -0.5 && c[0] <= g.size[0] - 0.5 && c[1] <= g.size[1] - 0.5 &&
              c[2] <= g.size[2] - 0.5;
    }
    if (over == 0)
      throw InputError(std::string(!a.init.empty()        ? "--init"
                                   : !a.init_mesh.empty() ? "--init-mesh"
                                                          : "--init-mask") +
                       ": no vertex of the initial model lies over '" + a.image +
                       "' (check its world coordinates, LPS mm, against the image's bounds)");
  }
  // Default target edge: the mean edge of the initial mesh at the vertex count of --vertices
  // (the coarse mesh's edges halve with each icosphere level up to the fine one).
  double target_edge = a.target_edge;
  if (adapt && target_edge == 0) {
    const auto e = edge_lengths(mesh);
    double s = 0;
    for (double x : e) s += x;
    target_edge = (e.empty() ? 1.0 : s / static_cast<double>(e.size())) /
                  std::pow(2.0, a.init.empty() ? 0 : fine_level - coarse);
  }
  const std::size_t vertices_initial = mesh.vertex_count();
  SimplexSegmentResult res;
  {
    auto t = ctx.time(Phase::compute);
    SimplexSegmentOptions so;
    so.levels = a.levels;
    so.sigma_mm = a.sigma;
    so.search = {.range_mm = a.range,
                 .threshold = a.threshold,
                 .polarity = a.polarity == "bright" ? Polarity::bright : Polarity::dark,
                 .balloon_mm = a.balloon};
    if (!window.empty()) {
      so.search.window_low = window[0];
      so.search.window_high = window[1];
    }
    so.force = force;
    so.region = {.inside = inside, .outside = outside, .band_mm = a.band};
    so.distance.edges = a.edges.empty() ? nullptr : &edges;
    so.deform = opt;
    so.check_self_intersection = true;
    so.intersection_check_every = a.check_every;
    so.target_vertices = refine == "global" ? static_cast<std::size_t>(a.vertices) : 0;
    if (adapt)
      so.adapt = {.target_edge_mm = target_edge,
                  .every = a.adapt_every,
                  .rounds = a.adapt_rounds,
                  .at_levels = refine == "adapt",
                  .curvature_angle = a.adapt_curvature,
                  .max_elongation = a.adapt_elongation};
    res = simplex_segment(img, std::move(mesh), so, ctx.progress());
  }
  ctx.progress().finish_line();
  if (res.self_intersection.found) refuse_self_intersection(res.self_intersection, a);
  auto edge_json = [](const EdgeLengthStats& e) {
    return nlohmann::json{{"min", e.min},       {"p05", e.p05}, {"median", e.median},
                          {"mean", e.mean},     {"p95", e.p95}, {"max", e.max}};
  };
  auto event_json = [&](const SimplexTopologyEvent& e) {
    return nlohmann::json{{"level", e.level},
                          {"event", e.global_refinement ? "global-refinement" : "adapt"},
                          {"at_level_start", e.level_start},
                          {"after_trace_records", e.trace_index},
                          {"vertices_before", e.vertices_before},
                          {"vertices_after", e.vertices_after},
                          {"splits", e.ops.splits},
                          {"merges", e.ops.merges},
                          {"exchanges", e.ops.exchanges},
                          {"target_edge_mm", e.target_edge_mm},
                          {"edge_mm", edge_json(e.edges)}};
  };
  nlohmann::json trace = nlohmann::json::array();
  std::size_t next_event = 0;
  for (std::size_t k = 0; k <= res.trace.size(); ++k) {
    // Topology changes appear in the trace where they happened, as {"event": ...} records.
    while (next_event < res.topology.size() && res.topology[next_event].trace_index == k)
      trace.push_back(event_json(res.topology[next_event++]));
    if (k == res.trace.size()) break;
    const auto& r = res.trace[k];
    nlohmann::json T = nlohmann::json::array();
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) T.push_back(r.transform(i, j));
    trace.push_back({{"level", res.trace_level[k]}, {"iteration", r.iteration}, {"stage", r.stage},
                     {"mean_displacement_mm", r.mean_displacement_mm},
                     {"max_displacement_mm", r.max_displacement_mm},
                     {"external_energy_mm2", r.external_energy},
                     {"found_fraction", r.found_fraction}, {"transform", T}});
  }
  mesh = std::move(res.mesh);
  const int iterations = res.iterations;
  const bool converged = res.converged;
  const double deform_seconds = res.deform_seconds;
  ctx.progress().finish_line();
  const TriMesh out = mesh.to_triangles();
  const MeshCheck check = mesh_check(out); // command.hpp
  const MeshTopology& topo = check.topology;
  warn_mesh_check(ctx, check, "the surface");
  nlohmann::json levels = nlohmann::json::array();
  int adaptations = 0, splits = 0, merges = 0, exchanges = 0;
  for (const auto& l : res.levels) {
    levels.push_back({{"level", l.level},
                      {"vertices_start", l.vertices_start},
                      {"vertices_end", l.vertices_end},
                      {"iterations", l.iterations},
                      {"converged", l.converged},
                      {"adaptations", l.adaptations},
                      {"splits", l.splits},
                      {"merges", l.merges},
                      {"exchanges", l.exchanges},
                      {"edge_mm", edge_json(l.edges)}});
    adaptations += l.adaptations;
    splits += l.splits;
    merges += l.merges;
    exchanges += l.exchanges;
  }
  int global_refinements = 0;
  for (const auto& e : res.topology) global_refinements += e.global_refinement;
  nlohmann::json metrics = {{"vertices", mesh.vertex_count()},
                            {"vertices_initial", vertices_initial},
                            {"vertices_requested", a.vertices},
                            {"iterations", iterations},
                            {"converged", converged},
                            {"area_mm2", mesh_area(out)},
                            {"volume_mm3", enclosed_volume(out, check)},
                            {"genus", topo.genus},
                            {"check", mesh_check_json(check)},
                            {"self_intersection",
                             {{"mode", a.self_intersection},
                              {"check_every", a.check_every},
                              {"frozen_vertex_moves", res.collisions_frozen}}},
                            {"mesh_levels", levels},
                            {"adaptation",
                             {{"enabled", adapt},
                              {"target_edge_mm", adapt ? target_edge : 0.0},
                              {"refine_levels", refine},
                              {"adaptations", adaptations},
                              {"splits", splits},
                              {"merges", merges},
                              {"exchanges", exchanges},
                              {"global_refinements", global_refinements}}},
                            {"edge_mm", edge_json(edge_length_stats(mesh))}};
  {
    auto t = ctx.time(Phase::write);
    AnyImage labels;
    if (!a.labels_out.empty()) { // what its format cannot hold stops the mesh too
      labels = AnyImage(voxelize(out, img.geometry()));
      check_image_writable(labels, a.labels_out, {.force = ctx.force()});
    }
    write_mesh(out, a.out_mesh, {.force = ctx.force()});
    if (!a.labels_out.empty()) write_image(labels, a.labels_out, {.force = ctx.force()});
    if (!a.trace.empty()) write_json_file(trace, a.trace, ctx.force());
    nlohmann::json params = {{"scheme", a.scheme},   {"regularity", a.regularity},
                             {"alpha", a.alpha},     {"beta", a.beta},
                             {"damping", a.damping}, {"rigidity", a.rigidity},
                             {"sigma_mm", a.sigma},  {"range_mm", a.range},
                             {"levels", a.levels},   {"iterations", a.iterations},
                             {"polarity", a.polarity}, {"external_force", a.external},
                             {"adapt", adapt},       {"refine_levels", refine},
                             {"self_intersection", a.self_intersection},
                             {"check_every", a.check_every}};
    if (adapt) {
      params["target_edge_mm"] = target_edge;
      params["adapt_every"] = a.adapt_every;
      params["adapt_rounds"] = a.adapt_rounds;
      params["adapt_curvature_rad"] = a.adapt_curvature;
      params["adapt_elongation"] = a.adapt_elongation;
    }
    ctx.write_sidecar(a.out_mesh, {a.image}, params, metrics);
  }
  nlohmann::json j = ctx.summary();
  j.update(metrics);
  j["seconds"]["deform"] = deform_seconds;
  j["output"] = a.out_mesh;
  if (!ctx.json())
    std::cout << "wrote " << a.out_mesh << " (" << mesh.vertex_count() << " vertices, "
              << iterations << " iterations, " << (converged ? "converged" : "not converged")
              << ")\n";
  ctx.finish(j);
}

} // namespace anatomesh::cli
