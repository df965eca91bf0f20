#include "anatomesh/deform/simplex_segment.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/deform/simplex_collision.hpp"
#include "anatomesh/image/filters.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>

namespace anatomesh {
namespace {

void check_adapt(const SimplexSegmentAdapt& a) {
  if (!(a.target_edge_mm >= 0) || !std::isfinite(a.target_edge_mm))
    throw ParameterError("--target-edge: must be > 0 mm (0 = no adaptation)");
  if (a.every < 0 || a.every > 100000)
    throw ParameterError("--adapt-every: must be in [0, 100000] iterations (0 = only between levels)");
  if (a.rounds < 0 || a.rounds > 1000) throw ParameterError("--adapt-rounds: must be in [0, 1000]");
  if (!(a.curvature_angle >= 0 && a.curvature_angle <= std::numbers::pi))
    throw ParameterError("--adapt-curvature: must be in [0, pi] rad (0 = off)");
  if (!(a.max_elongation == 0 || (a.max_elongation > 1 && std::isfinite(a.max_elongation))))
    throw ParameterError("--adapt-elongation: must be 0 (off) or a finite value > 1");
  if (a.passes < 1 || a.passes > 1000) throw ParameterError("adapt passes: must be in [1, 1000]");
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

} // namespace

SimplexSegmentResult simplex_segment(const Image<float>& image, SimplexMesh mesh,
                                     const SimplexSegmentOptions& o, Progress& progress) {
  if (o.levels < 1 || o.levels > 4) throw ParameterError("--levels: must be in [1, 4]");
  if (!(o.sigma_mm > 0) || !std::isfinite(o.sigma_mm)) throw ParameterError("--sigma: must be > 0 mm");
  check_adapt(o.adapt);
  if (o.intersection_check_every < 0 || o.intersection_check_every > 1000000)
    throw ParameterError("--check-every: must be in [0, 1000000] iterations");
  if (image.geometry().dimension < 3 || image.size(2) < 2)
    throw InputError("simplex segmentation needs a 3D image");
  const bool adapting = o.adapt.target_edge_mm > 0;
  const bool during = adapting && o.adapt.every > 0 && o.adapt.rounds > 0;
  SimplexSegmentResult res;
  // Exact self-intersection checks: true (and the result says where) when the surface of `m`
  // intersects itself.
  std::size_t last_clean = 0;
  auto intersects = [&](const SimplexMesh& m, int level) {
    if (!o.check_self_intersection) return false;
    const SelfIntersections si = simplex_self_intersections(m, 0);
    if (si.count == 0) {
      last_clean = res.trace.size();
      return false;
    }
    res.self_intersection = {.found = true,
                             .initial = res.trace.empty() && level == o.levels - 1,
                             .level = level,
                             .iteration = res.trace.size(),
                             .last_clean = last_clean,
                             .pairs = si.count,
                             .triangles = si.faces};
    return true;
  };
  for (int l = o.levels - 1; l >= 0; --l) {
    progress.check();
    const double scale = std::pow(2.0, l);
    SimplexLevelSummary ls;
    ls.level = l;
    SimplexAdaptOptions ao;
    if (adapting) {
      ao = adapt_options_for_edge(o.adapt.target_edge_mm * scale, o.adapt.curvature_angle,
                                  o.adapt.max_elongation);
      ao.passes = o.adapt.passes;
    }
    // Reference positions of shape memory: the mesh at the start of the level (the deformer's
    // default reference), carried through every later adaptation of the level.
    std::vector<Vec3d> ref;
    auto adapt_now = [&](bool level_start) {
      const std::size_t before = mesh.vertex_count();
      std::vector<Vec3d>* carried[1] = {&ref};
      const SimplexAdaptResult r =
          adapt_simplex_mesh(mesh, ao, std::span<std::vector<Vec3d>* const>(carried, level_start ? 0 : 1));
      if (r.splits + r.merges + r.exchanges == 0) return false;
      res.topology.push_back({.level = l,
                              .trace_index = res.trace.size(),
                              .level_start = level_start,
                              .vertices_before = before,
                              .vertices_after = mesh.vertex_count(),
                              .ops = r,
                              .target_edge_mm = o.adapt.target_edge_mm * scale,
                              .edges = edge_length_stats(mesh)});
      if (o.on_topology) o.on_topology(mesh, res.topology.back());
      ++ls.adaptations;
      ls.splits += r.splits;
      ls.merges += r.merges;
      ls.exchanges += r.exchanges;
      return true;
    };
    auto t0 = std::chrono::steady_clock::now();
    if (adapting && o.adapt.at_levels) adapt_now(true);
    res.deform_seconds += seconds_since(t0);
    ls.vertices_start = mesh.vertex_count();
    if (intersects(mesh, l)) {
      res.mesh = std::move(mesh);
      return res;
    }

    GradientSearchOptions so = o.search;
    so.range_mm *= scale;
    if (so.step_mm > 0) so.step_mm *= scale;
    const auto force = make_external_force(image, mesh,
                                           {.kind = o.force,
                                            .sigma_mm = o.sigma_mm * scale,
                                            .search = so,
                                            .region = o.region,
                                            .distance = o.distance});
    SimplexDeformOptions d = o.deform;
    d.rigidity = o.deform.rigidity + l;
    d.max_step_mm = o.deform.max_step_mm * scale;
    if (l != o.levels - 1) d.schedule = {{std::nullopt, 1.0}};
    t0 = std::chrono::steady_clock::now();
    ref = mesh.points;
    auto def = std::make_unique<SimplexDeformer>(mesh, force.get(), d);
    const int last = static_cast<int>(d.schedule.size()) - 1;
    int final_iters = 0, since = 0, rounds = 0, level_iters = 0;
    bool local_only = false; // the deformer was rebuilt with the final stage alone
    auto rebuild = [&] {
      SimplexDeformOptions dl = d;
      dl.schedule = {d.schedule.back()};
      dl.iterations = std::max(1, d.iterations - final_iters);
      // The new deformer starts from rest. Carrying the previous positions through the
      // adaptation as well (new vertices taking their parents' mean velocity) was measured in
      // the tests: adaptive brain Dice 0.9097 → 0.9075, prolate 0.9439 → 0.9433,
      // curvature-driven 0.9405 → 0.9379, area-driven 0.9204 → 0.9242; not kept.
      def = std::make_unique<SimplexDeformer>(mesh, force.get(), dl);
      SimplexMesh rm = mesh;
      rm.points = ref;
      def->set_reference(SimplexReference::of(compute_geometry(rm)));
      local_only = true;
    };
    auto try_adapt = [&] {
      mesh = def->mesh();
      ++rounds;
      since = 0;
      if (!adapt_now(false)) return false;
      rebuild();
      return true;
    };
    const double level_share = 1.0 / o.levels;
    const double level_base = (o.levels - 1 - l) * level_share;
    for (;;) {
      if (def->converged()) {
        if (during && rounds < o.adapt.rounds && try_adapt()) continue;
        break;
      }
      if (final_iters >= d.iterations) break;
      DeformIteration rec = def->step();
      const bool fin = local_only || rec.stage == last;
      if (local_only) rec.stage = last;
      rec.iteration = level_iters++;
      res.collisions_frozen += rec.collisions_frozen;
      res.trace.push_back(rec);
      res.trace_level.push_back(l);
      if (o.check_self_intersection && o.intersection_check_every > 0 &&
          res.trace.size() % static_cast<std::size_t>(o.intersection_check_every) == 0 &&
          intersects(def->mesh(), l))
        break;
      if (fin) {
        ++final_iters;
        ++since;
      }
      progress.report(level_base + level_share * std::min(1.0, double(final_iters) / d.iterations),
                      "deform");
      if (during && fin && since >= o.adapt.every && rounds < o.adapt.rounds &&
          final_iters < d.iterations && !def->converged())
        try_adapt();
    }
    res.iterations += level_iters;
    res.converged = def->converged();
    mesh = def->mesh();
    def.reset();
    if (res.self_intersection.found || intersects(mesh, l)) {
      res.deform_seconds += seconds_since(t0);
      res.converged = false;
      res.mesh = std::move(mesh);
      return res;
    }
    res.deform_seconds += seconds_since(t0);
    ls.vertices_end = mesh.vertex_count();
    ls.iterations = level_iters;
    ls.converged = res.converged;
    ls.edges = edge_length_stats(mesh);
    res.levels.push_back(ls);
    if (l > 0 && o.target_vertices > 0 && mesh.vertex_count() * 2 <= o.target_vertices) {
      const std::size_t before = mesh.vertex_count();
      mesh = mesh.refined();
      res.topology.push_back({.level = l - 1,
                              .trace_index = res.trace.size(),
                              .level_start = true,
                              .global_refinement = true,
                              .vertices_before = before,
                              .vertices_after = mesh.vertex_count(),
                              .edges = edge_length_stats(mesh)});
      if (o.on_topology) o.on_topology(mesh, res.topology.back());
    }
  }
  res.mesh = std::move(mesh);
  return res;
}

} // namespace anatomesh
