#include "anatomesh/deform/simplex_segment.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/image/filters.hpp"

#include <chrono>
#include <cmath>

namespace anatomesh {

SimplexSegmentResult simplex_segment(const Image<float>& image, SimplexMesh mesh,
                                     const SimplexSegmentOptions& o, Progress& progress) {
  if (o.levels < 1 || o.levels > 4) throw ParameterError("--levels: must be in [1, 4]");
  if (!(o.sigma_mm > 0) || !std::isfinite(o.sigma_mm)) throw ParameterError("--sigma: must be > 0 mm");
  if (image.geometry().dimension < 3 || image.size(2) < 2)
    throw InputError("simplex segmentation needs a 3D image");
  SimplexSegmentResult res;
  for (int l = o.levels - 1; l >= 0; --l) {
    progress.check();
    const double scale = std::pow(2.0, l);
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
    const auto t0 = std::chrono::steady_clock::now();
    SimplexDeformer def(std::move(mesh), force.get(), d);
    def.run(progress);
    res.deform_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (const auto& r : def.trace()) {
      res.trace.push_back(r);
      res.trace_level.push_back(l);
    }
    res.iterations += def.iterations_done();
    res.converged = def.converged();
    mesh = def.mesh();
    if (l > 0 && o.target_vertices > 0 && mesh.vertex_count() * 2 <= o.target_vertices)
      mesh = mesh.refined();
  }
  res.mesh = std::move(mesh);
  return res;
}

} // namespace anatomesh
