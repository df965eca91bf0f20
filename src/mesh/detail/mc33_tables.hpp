#pragma once
// MC33 case tables derived from the trilinear interpolant (see marching.hpp for the method).
// Cube corners: v0 = (0,0,0), v1 = (1,0,0), v2 = (1,1,0), v3 = (0,1,0), v4..v7 the same at z = 1.
// Cube edges (lower corner first): e0 (0,1) e1 (1,2) e2 (3,2) e3 (0,3) e4 (4,5) e5 (5,6) e6 (7,6)
// e7 (4,7) e8 (0,4) e9 (1,5) e10 (2,6) e11 (3,7). Local vertex ids >= 12 are cell-interior
// vertices: 12 + loop is the centre of a disc that cannot be fanned from a loop vertex (the mean
// of its crossings); ids from 16 on are the ring vertices of tubes, placed per cell by
// `cell_triangles` (the tabled ring, at means of crossings, is only the last resort).
// Triangles are oriented so that their normals point towards lower values (index space,
// right-handed).

#include <array>
#include <cstdint>
#include <vector>

namespace anatomesh::detail::mc33 {

using LocalTri = std::array<std::int8_t, 3>;
/// Interior vertex definitions: derived[id − 12] = bit mask of the cube edges whose crossings
/// are averaged (0 = unused id).
inline constexpr int kMaxDerived = 40;
using Derived = std::array<std::uint16_t, kMaxDerived>;

inline constexpr int corner_x[8] = {0, 1, 1, 0, 0, 1, 1, 0};
inline constexpr int corner_y[8] = {0, 0, 1, 1, 0, 0, 1, 1};
inline constexpr int corner_z[8] = {0, 0, 0, 0, 1, 1, 1, 1};
inline constexpr int edge_corners[12][2] = {{0, 1}, {1, 2}, {3, 2}, {0, 3}, {4, 5}, {5, 6},
                                            {7, 6}, {4, 7}, {0, 4}, {1, 5}, {2, 6}, {3, 7}};
/// Faces with corners counter-clockwise seen from outside: −z, +z, −y, +y, −x, +x.
inline constexpr int face_corners[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                           {3, 7, 6, 2}, {0, 4, 7, 3}, {1, 2, 6, 5}};

/// A tube that may replace the discs of two loops when the interior joins two patches.
struct Tube {
  std::int8_t loop_a = 0, loop_b = 0;
  bool positive = true;                   ///< joins two positive (true) or negative patches
  std::int8_t corner_a = 0, corner_b = 0; ///< one corner of each patch joined
  std::vector<LocalTri> tris;
  Derived derived{}; ///< ring vertices of this tube
  /// Which direct zippers (no interior vertex) the diagonal rules admit at all: bit 0 one whose
  /// diagonals join no two vertices of a common face, bit 1 one with chords on the upper faces
  /// only (a necessary condition; the run-time search skips the impossible kinds).
  std::uint8_t direct = 0;
};

/// Triangulation of one (case, face decisions) combination.
struct Entry {
  std::vector<std::vector<std::int8_t>> loops; ///< edge ids, in loop order
  std::vector<std::vector<LocalTri>> discs;    ///< per loop
  std::vector<std::int8_t> disc_uses_centre;   ///< per loop: 1 when its disc fans around 12 + loop
  Derived derived{};                           ///< centres of the discs
  std::vector<Tube> tubes;                     ///< candidates; empty for most entries
};

struct Tables {
  std::vector<Entry> entries; ///< index case * 64 + face mask (bit f: face f joins positives)
  /// Flattened disc triangulations (fast path): first triangle and count per entry.
  std::vector<LocalTri> flat;
  std::vector<std::uint32_t> flat_begin; ///< 256*64 + 1 offsets
  std::uint8_t ambiguous_faces[256] = {}; ///< bit f: face f ambiguous in this case
  std::uint8_t needs_test[256] = {};      ///< 1 when faces or the interior must be tested
  std::uint8_t uses_centre[256 * 64] = {}; ///< entries whose discs use interior vertices
};

/// Built once (thread-safe static initialisation).
const Tables& tables();

/// Face mask of a cell from its shifted corner values b = value − iso (never 0: a sample equal
/// to iso is passed as a tiny negative number).
int face_mask(const double b[8], int cube_case);

/// Cell-interior vertices of one cell: `at[id − 12]` is the position of interior id `id` in local
/// cell coordinates ([0, 1]³, strictly inside), for the ids whose bit is set in `used`.
struct Interior {
  std::array<std::array<double, 3>, kMaxDerived> at{};
  std::uint64_t used = 0;
};

/// Triangles of a cell (local ids 0..11 and interior ids >= 12) with shifted corner values b
/// (never 0), full MC33 logic (face tests and interior test). Appends to `out` and sets the
/// positions of the interior ids used in `interior`; returns true when any is used.
bool cell_triangles(const double b[8], int cube_case, std::vector<LocalTri>& out,
                    Interior& interior);

/// Connected components of {F > 0} and {F < 0} of the trilinear interpolant with corner values b
/// (never 0) in the closed cell: comp[c] is a representative id; corners of different sign never
/// share an id.
void interior_components(const double b[8], int comp[8]);
/// Which signs of corners the interior may join beyond what the faces join: kJoinPositive when
/// two positive corners may be joined through the interior that no face path joins,
/// kJoinNegative likewise; 0 when interior_components would give the faces' partition. Both
/// where unsure (near ties). A necessary condition read from the slices of alternating sign.
inline constexpr unsigned kJoinPositive = 1, kJoinNegative = 2;
unsigned interior_joins(const double b[8]);

/// Test hook: whether the tube search's zippers first check, per loop edge, that some vertex of
/// the other loop can close a triangle with it (on by default; off gives the plain programme,
/// the reference that the check must not change).
void set_zipper_pretest(bool on);

/// The same partition from the plain graph of the z-sweep (a node per slice corner and
/// interval): the reference that interior_components is tested against.
void interior_components_reference(const double b[8], int comp[8]);

} // namespace anatomesh::detail::mc33
