#pragma once
// The per-vertex kernels of simplex_mesh.cpp (geometry) and simplex_forces.cpp (internal force)
// over a range of vertices, so that the deformer can run them inside its own passes (geometry
// with a per-vertex external force, the internal force with the update) instead of one sweep
// over the vertices each.

#include "anatomesh/deform/simplex_forces.hpp"

#include <cstdint>

namespace anatomesh::detail {

/// The geometry of the vertices [b, e) into g (already sized), as compute_geometry() does.
void geometry_range(const SimplexMesh& mesh, SimplexGeometry& g, std::int64_t b, std::int64_t e);

/// The option checks of internal_forces(); throws ParameterError.
void check_internal_options(const SimplexMesh& mesh, const InternalForceOptions& opt,
                            const SimplexReference* reference);

/// f_int of the vertices [b, e) into f[b], …, f[e − 1] (what internal_forces() computes for
/// them; the options must have passed check_internal_options).
void internal_forces_range(const SimplexMesh& mesh, const SimplexGeometry& g,
                           const Neighborhoods& nbh, const InternalForceOptions& opt,
                           const SimplexReference* reference, std::int64_t b, std::int64_t e,
                           Vec3d* f);

} // namespace anatomesh::detail
