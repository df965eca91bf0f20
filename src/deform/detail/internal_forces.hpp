#pragma once
// The per-vertex kernels of simplex_mesh.cpp (geometry), simplex_forces.cpp (internal force)
// and simplex_deformer.cpp (explicit update) over a range of vertices, so that the deformer can
// run them inside its own passes (geometry with a per-vertex external force, the internal force
// with the update) instead of one sweep over the vertices each. Each has an SSE2 form that
// takes two vertices at a time and a scalar reference it equals bit for bit.

#include "anatomesh/deform/simplex_forces.hpp"

#include <cstdint>

namespace anatomesh::detail {

/// The geometry of the vertices [b, e) into g (already sized), as compute_geometry() does: two
/// vertices at a time in SSE2 packed doubles (where the target has SSE2), bit-identical to
/// geometry_range_scalar(), to which a vertex with collinear neighbours or with a simplex angle
/// outside the series of simplex_atan2 (|φ| > atan(1/8) or the foot outside the circumcircle)
/// falls back, as does the last vertex of an odd range.
void geometry_range(const SimplexMesh& mesh, SimplexGeometry& g, std::int64_t b, std::int64_t e);

/// The same geometry one vertex at a time in scalar Eigen code: the reference of geometry_range().
void geometry_range_scalar(const SimplexMesh& mesh, SimplexGeometry& g, std::int64_t b,
                           std::int64_t e);

/// The option checks of internal_forces(); throws ParameterError.
void check_internal_options(const SimplexMesh& mesh, const InternalForceOptions& opt,
                            const SimplexReference* reference);

/// f_int of the vertices [b, e) into f[b], …, f[e − 1] (what internal_forces() computes for
/// them; the options must have passed check_internal_options). With C1 or C2 continuity and the
/// uniform metric (no shape memory, no curvature adaptation) two vertices at a time in SSE2
/// packed doubles, bit-identical to internal_forces_range_scalar(), to which a vertex falls
/// back where r ≤ 0, |φ*| > 1/2 (sin and cos from libm) or the height's square root or quotient
/// is irregular, as does the last vertex of an odd range.
void internal_forces_range(const SimplexMesh& mesh, const SimplexGeometry& g,
                           const Neighborhoods& nbh, const InternalForceOptions& opt,
                           const SimplexReference* reference, std::int64_t b, std::int64_t e,
                           Vec3d* f);

/// The same one vertex at a time in scalar Eigen code (every continuity and metric): the
/// reference of internal_forces_range().
void internal_forces_range_scalar(const SimplexMesh& mesh, const SimplexGeometry& g,
                                  const Neighborhoods& nbh, const InternalForceOptions& opt,
                                  const SimplexReference* reference, std::int64_t b, std::int64_t e,
                                  Vec3d* f);

/// The sum and the largest of the step lengths of an update (mm), summed in vertex order.
struct StepLengths {
  double sum = 0, max = 0;
};

/// One explicit Newtonian step of the vertices [b, e) under local forces only (no global
/// transform): next[i] = p + (1 − damping)(p − prev[i]) + α f_int[i] + β f_ext[i] with
/// p = points[i], the displacement clamped to `max_step` (mm). Two vertices at a time in SSE2
/// packed doubles, bit-identical to explicit_update_range_scalar(), which is the deformer's
/// scalar update; the last vertex of an odd range takes the scalar code.
StepLengths explicit_update_range(const Vec3d* points, const Vec3d* prev, const Vec3d* f_int,
                                  const Vec3d* f_ext, double damping, double alpha, double beta,
                                  double max_step, std::int64_t b, std::int64_t e, Vec3d* next);

/// The same one vertex at a time in scalar Eigen code: the reference of explicit_update_range().
StepLengths explicit_update_range_scalar(const Vec3d* points, const Vec3d* prev, const Vec3d* f_int,
                                         const Vec3d* f_ext, double damping, double alpha,
                                         double beta, double max_step, std::int64_t b,
                                         std::int64_t e, Vec3d* next);

} // namespace anatomesh::detail
