#pragma once
/// \file
/// Analytic triangle meshes with known area, volume and topology, for tests and as initial
/// meshes (the deformable models start from an icosphere). All shapes are closed or have the
/// stated boundary, are manifold, and are oriented counter-clockwise seen from outside (outward
/// normals, positive `mesh_volume`). Lengths in mm.
///
/// - icosahedron: 12 vertices, 30 edges, 20 faces; circumradius R gives edge
///   a = 4R / sqrt(10 + 2 sqrt 5), area 5 sqrt(3) a², volume 5 (3 + sqrt 5) a³ / 12.
/// - icosphere: the icosahedron with every triangle split into 4 (edge midpoints shared, so the
///   mesh stays watertight) `subdivisions` times, each new vertex projected onto the sphere:
///   10·4^s + 2 vertices, 20·4^s triangles. Area and volume approach 4πR² and 4πR³/3 from below
///   with an error that falls about 4× per subdivision (O(h²)).
/// - torus: `nu` × `nv` grid on the surface ((R + r cos v) cos u, (R + r cos v) sin u, r sin v)
///   around the z axis; genus 1, χ = 0. Area → 4π²Rr, volume → 2π²Rr².
/// - cylinder: axis z, `n_around` × (`n_along` + 1) vertices, from z = −height/2 to +height/2
///   around `center`; open (2 boundary loops, χ = 0) or capped with a fan around a centre vertex
///   at each end (closed, genus 0).
/// - box: 8 corners, 12 triangles, exact area and volume.

#include "anatomesh/mesh/trimesh.hpp"

namespace anatomesh {

/// Regular icosahedron with all vertices at distance `radius` (> 0, mm) from `center`.
/// \throw ParameterError when radius is not finite and positive.
TriMesh make_icosahedron(const Vec3d& center = Vec3d::Zero(), double radius = 1.0);

/// Subdivided icosahedron with all vertices on the sphere (to rounding).
/// \param subdivisions 0..9 (9 gives 5.2 million triangles).
/// \throw ParameterError outside those ranges.
TriMesh make_icosphere(const Vec3d& center, double radius, int subdivisions);

/// Torus around the z axis through `center`, major radius `R` > minor radius `r` > 0 (mm),
/// `nu` ≥ 3 segments around the axis, `nv` ≥ 3 around the tube.
TriMesh make_torus(double R, double r, int nu, int nv, const Vec3d& center = Vec3d::Zero());

/// Cylinder along z centred at `center`: `n_around` ≥ 3 segments around, `n_along` ≥ 1 rings of
/// quads along the axis; open unless `capped`.
TriMesh make_cylinder(double radius, double height, int n_around, int n_along, bool capped = false,
                      const Vec3d& center = Vec3d::Zero());

/// Axis-aligned box between corners `min` and `max` (each coordinate of max > min): 12 triangles.
TriMesh make_box(const Vec3d& min, const Vec3d& max);

} // namespace anatomesh
