#pragma once
/// \file
/// Iso-surfaces of scalar images: topology-correct marching cubes (MC33) and marching tetrahedra.
///
/// **Marching cubes, faithful to the trilinear interpolant** (Lorensen & Cline 1987; the case set
/// of Chernyaev 1995, MC33, as implemented by Lewiner, Lopes, Vieira & Tavares 2003). Each cell of
/// 2×2×2 samples is classified by the signs of its corners (`value > iso` is inside; a value equal
/// to iso counts as *below*). Instead of a hand-written 33-case table, the triangulation of every
/// configuration is *derived* from the trilinear interpolant when the library starts:
///  1. faces: on each cell face the iso-line segments join the crossed edges; on an ambiguous face
///     (diagonal corners of equal sign) the asymptotic decider (Nielson & Hamann 1991) chooses the
///     pairing from the sign of the bilinear saddle value. Both cells sharing a face evaluate the
///     same expression on the same four values, so the surface is watertight by construction;
///  2. chaining: the oriented segments form closed loops on the cell boundary (each crossed edge
///     belongs to two faces of the cell);
///  3. interior: a loop is closed by a disc, unless the trilinear interpolant connects two
///     same-sign boundary patches through the cell interior (the "tunnel" cases 4.1.2, 6.1.2,
///     7.4.2, 10.1.2, 12.1.2, 13.5.2 of MC33). That test is exact: the cell is swept in z, the
///     topology of each bilinear slice changes only at the roots of the corner lines and of the
///     slice's saddle quadratic, and a union–find over (interval, slice component) gives the
///     3D components of {F > iso} and {F < iso}. When two patches are joined the two loops that
///     border them are replaced by a triangulated tube.
///  4. no self-intersections. Every triangle lies in its (convex) cell, so triangles of two cells
///     can only meet on their shared face, and a triangle meets a face only along a segment
///     between two of its vertices there. Discs never join two vertices of one face except by a
///     contour segment (which both cells share); tube chords along a face are allowed on the
///     cell's own upper faces (+x, +y, +z) only, where the neighbour puts contour segments alone;
///     interior vertices lie strictly inside the cell. So neighbouring cells cannot cross. Inside
///     a tube cell, the tube is chosen per cell from the actual crossings: the first candidate
///     whose triangles cross neither each other nor the cell's discs (a double-precision pair
///     test, exact predicates where it is unsure) is taken, else the one with the fewest pairs.
///     Candidates, in order: direct zippers between the two loops whose triangles all face one
///     viewpoint inside the tunnel (they then project radially onto the cell boundary without
///     overlap, so the band cannot fold; viewpoints: the midpoint of the loop centroids, then a
///     3×3×3 lattice), the tabled band, then tubes through a ring of 3–6 interior vertices, each
///     derived from the midpoint of a vertex pair of the two loops and moved towards the tube
///     centroid or the cell centre (onto the trilinear iso-surface by bisection where the
///     interpolant changes sign on the way, else a quarter to three quarters of the way), joined
///     to both loops by the shortest zippers (optionally facing the ring's centroid). On 1,000
///     random fields of 16³ and 2,000 of 8³ no pair is left (before: 42 of 200 random 8³ fields
///     had intersecting pairs, 605 pairs, 170 of them between neighbouring cells). The search
///     costs nothing outside tube cells (a few per 10⁴ surface cells in smooth or MR data).
/// The disc and tube triangulations of all 256 × 2^6 (case, face decision) combinations are tabled
/// once; the hot loop does only the face tests (ambiguous faces only) and, rarely, the interior
/// sweep. Loops of 7 or more vertices get one extra vertex at their centroid (as Lewiner's vertex
/// 12), so every crossed grid edge gives exactly one shared vertex and a few cells add one more.
///
/// **Passes** (flying-edges style, parallel over slabs of z with `parallel_for`): per voxel slice,
/// one vectorised sweep turns every row into sign bits (64 samples a word, SSE2 compare +
/// movemask; NaN detected on the way); the crossed x-, y- and z-edges are then the set bits of
/// the XOR of neighbouring bits or rows, and their vertices are created in scan order. Per cell
/// layer only the cells whose corners are not all of one sign are visited (set bits of the OR of
/// the sign differences of the four sample rows); the case index comes from the sign bits and the
/// samples are read again only for the face and interior tests of ambiguous cases. Vertex ids
/// live in per-slice edge caches (no hash map). Slabs of `slab_layers` cell layers fix the
/// vertex order (a slab's first slice gets its vertices at the slab's start). Each thread gets
/// one part, extracted into one output: part 0 straight into the arrays that become the mesh's
/// (reserved for the whole surface; before each slab it faults in the room behind it for what
/// the others have made so far), the others copied behind it in parallel pieces. With two
/// threads the parts take slabs from both ends (part 0 upwards, part 1 downwards) until they
/// meet, so a slower thread does less; with more, each part is a run of whole slabs of about
/// equal estimated cost (a cost per voxel plus one per vertex, the vertices estimated from the
/// crossings of about 33 sampled slices). So the output is identical for every thread count, and
/// one thread copies nothing. The work arrays (edge caches, sign bits, the cap ring) are one
/// 2 MiB-aligned block on transparent huge pages, cached per thread between calls, and the
/// outputs are reserved on huge pages (detail/marching_common.hpp): on the machines measured in docs/performance.md a 4 KiB
/// page fault costs about 12 µs of CPU, more than the extraction does on that page. The arrays
/// of the parts that are copied come from, and go back to, a small pool. Cost O(N / 64) word
/// operations plus O(surface cells) for N voxels; memory: input + output + about 5 slices per
/// thread, + (threads − 1) / threads of the output while the parts are copied (kept in the pool
/// afterwards), + at most one partly used 2 MiB page per output array.
///
/// **Geometry.** Vertices are in world millimetres (index → world through spacing, origin and
/// direction); when det(direction) < 0 triangle order is flipped so that normals stay outward, i.e.
/// pointing towards *lower* values (outward for an object brighter than iso). Optional vertex
/// normals come from central-difference gradients in world space, interpolated along the edge.
///
/// **Degenerate cases.** iso is a double and every float sample is compared with it exactly
/// (`value > iso` is inside). A sample equal to iso counts as below (a symbolic perturbation
/// iso + ε, so never a hole), and the crossing parameter t of an edge is clamped to
/// [kMinEdgeT, 1 − kMinEdgeT] (10⁻⁶ of the edge): no vertex lies on a sample and no two vertices
/// of a cell coincide, so no triangle has zero area. Where samples equal iso the triangles around
/// them are still slivers (a vertex 10⁻⁶ voxel from the sample), which float32 mesh formats (STL)
/// may round to zero area. To avoid them, extract at a value that no sample takes:
/// `iso_between_samples` gives, for "samples ≥ V are inside" (VTK's convention), V − 0.5 for
/// integer samples when V is an integer (the surface then lies half-way between sample values),
/// and V minus half the gap to the next float below V for float samples (the same topology; the
/// slivers stay). Measured on a 0/1 sphere mask (r < 6 voxels in 20³): at iso 1 VTK's
/// vtkFlyingEdges3D gives 672 zero-area triangles of 1,340; ours at iso_between_samples(1) gives
/// none: for an integer mask VTK's 1,340 triangles at 0.5 on the same vertices (MC33 triangulates
/// some loops differently: 898.83 mm³ against 900.33), for a float mask 1,340 triangles with
/// the inside set {value ≥ 1}. On a real int16 CT at 226 HU (31 samples equal to 226), VTK gives
/// 202 zero-area triangles, ours at 225.5 none and no triangle below 10⁻¹⁰ voxel².
/// A level set that reaches the image border is open there; `cap` closes it by treating the
/// outside of the image as below iso (virtual padding: the cap lies half a voxel outside the
/// border samples). NaN samples are refused (InputError).
///
/// **Parameter advice.** Pick iso half-way between object and background intensities; for a
/// binary mask use 0.5 with `cap = true`. Use marching tetrahedra only when a result that does not
/// depend on case tables is wanted: it makes about twice as many triangles, and its topology
/// depends on the chosen diagonals (it is exact for the piecewise-linear interpolant on the tets).
///
/// **Marching tetrahedra** (Payne & Toga 1990; Hall & Warren; Nielson). Each cell is split into
/// 6 tetrahedra around the main diagonal v0–v6 (all face diagonals point in +direction, so the
/// split conforms between cells), or into 5 tetrahedra with the mirrored split in cells with odd
/// i + j + k (so face diagonals match). One triangle per 1-vs-3 tetrahedron, two per 2-vs-2.

#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

namespace anatomesh {

struct MarchingCubesOptions {
  /// Add a "normals" vertex attribute (3 × f32, unit, pointing towards lower values) from the
  /// central-difference image gradient in world space. Default on.
  bool compute_normals = true;
  /// Close surfaces that reach the image border (outside of the image counts as below iso).
  bool cap = false;
  /// Cell layers per slab (≥ 1; default 8); the threads get runs of whole slabs. The surface
  /// does not depend on it (the vertex order does); the result never depends on the thread count.
  int slab_layers = 8;
  /// Progress and cancellation (checked once per slab).
  Progress* progress = nullptr;
};

/// Iso-surface of a 3D image at `iso` with MC33 topology (see the file comment).
/// \param image  3D scalar image (size ≥ 2 along each axis unless `cap`); world geometry honoured.
/// \param iso    iso-value in image units; must be finite.
/// \return       an indexed mesh in world mm; empty when the level set misses the image.
/// \throw ParameterError when iso is not finite, the image is not 3D or too small, or
///        `slab_layers` < 1; InputError when the image holds NaN.
TriMesh marching_cubes(ImageView<const float> image, double iso,
                       const MarchingCubesOptions& options = {});
/// The same for a double image: the samples are converted to float once (a float copy of the
/// image) and compared with iso exactly.
TriMesh marching_cubes(ImageView<const double> image, double iso,
                       const MarchingCubesOptions& options = {});

struct MarchingTetrahedraOptions {
  /// 5 (alternating parity) or 6 (around the main diagonal v0–v6) tetrahedra per cell.
  int split = 6;
  /// As MarchingCubesOptions.
  bool compute_normals = true;
  bool cap = false;
  Progress* progress = nullptr;
};

/// Iso-surface by marching tetrahedra; watertight, oriented like `marching_cubes`.
/// \throw ParameterError when split ∉ {5, 6} or as for `marching_cubes`.
TriMesh marching_tetrahedra(ImageView<const float> image, double iso,
                            const MarchingTetrahedraOptions& options = {.split = 6});

/// Smallest crossing parameter t on an edge (and 1 − it the largest): see "Degenerate cases".
inline constexpr double kMinEdgeT = 1e-6;

/// The iso-value at which `marching_cubes` / `marching_tetrahedra` extract the set
/// {sample ≥ `iso`} (VTK's convention) with no sample equal to the value used, so that no vertex
/// falls near a sample and no triangle degenerates:
///  - integer samples (`integer_samples`): `iso` − 0.5 when `iso` is an integer, else `iso`
///    (no integer sample equals it);
///  - float samples: when `iso` is a float value, `iso` minus half the gap between it and the
///    next float below (exact in double, strictly between two floats), else `iso` itself (no
///    float sample equals it; it is not rounded to float).
/// For double images that `marching_cubes` converts to float, pass `integer_samples = false`.
/// \throw ParameterError when `iso` is not finite.
double iso_between_samples(double iso, bool integer_samples);

namespace detail {
/// Test hook: the triangulation the MC33 tables give one cell with corner values `v` (corner
/// order v0 = (0,0,0), v1 = (1,0,0), v2 = (1,1,0), v3 = (0,1,0), v4..v7 the same at z = 1),
/// as triangles over local ids 0..11 (the cube edges) and 12 (centre vertex).
std::vector<std::array<int, 3>> mc33_cell_triangles(const std::array<float, 8>& v, float iso);
} // namespace detail

} // namespace anatomesh
