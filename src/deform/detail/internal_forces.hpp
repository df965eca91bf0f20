#pragma once
// The internal-force kernel of simplex_forces.cpp over a range of vertices, so that the deformer
// can run it inside its own update pass (one sweep over the vertices instead of two).

#include "anatomesh/deform/simplex_forces.hpp"

#include <cstdint>

namespace anatomesh::detail {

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
