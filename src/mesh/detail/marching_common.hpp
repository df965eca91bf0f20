#pragma once
// Pieces shared by marching cubes and marching tetrahedra: input checks, slices of the (optionally
// virtually padded) field, index → world map, per-slab partial meshes and their ordered merge.

#include "anatomesh/image/image.hpp"
#include "anatomesh/mesh/trimesh.hpp"

#include <array>
#include <cstdint>
#include <vector>

namespace anatomesh::detail {

/// Throws ParameterError for an invalid geometry, non-finite iso, a 4D image, or (without cap) an
/// axis with fewer than 2 samples.
void check_iso_input(const ImageGeometry& g, double iso, bool cap, const char* what);

/// Slices of the effective grid: the image itself, or (cap) the image with one virtual voxel of
/// padding on every side. A pad sample next to an in-image sample v takes 2·iso − v when v > iso
/// (so the crossing lies half a voxel outside) and iso otherwise; pad samples with no in-image
/// neighbour take iso. Values equal to iso count as below, so the pad is always outside.
/// With cap, slices are materialised in a ring of 4 (s−1 … s+2 may be live at once).
class SliceSource {
public:
  SliceSource(ImageView<const float> image, float iso, bool cap);
  /// Effective slice s (0 ≤ s < nz), nx·ny samples, x fastest.
  const float* slice(std::int64_t s);
  std::int64_t nx = 0, ny = 0, nz = 0;

private:
  float pad_value(float inside_neighbour) const;
  ImageView<const float> image_;
  float iso_;
  int pad_;
  std::int64_t inx_ = 0, iny_ = 0, inz_ = 0;
  std::array<std::vector<float>, 4> ring_;
  std::array<std::int64_t, 4> tag_{-1, -1, -1, -1};
};

/// Effective index → world: world = origin + m · p; gradient (index space) → world gradient.
struct WorldMap {
  WorldMap(const ImageGeometry& g, int pad);
  Mat3d m;
  Vec3d origin;
  Mat3d gradient; ///< D · diag(1/spacing)
  bool flip = false; ///< det(direction) < 0: triangle order reversed
};

/// Partial mesh of one slab. Triangle ids ≥ 0 are this slab's vertices; id −(f+1) is the f-th
/// vertex of the next slab (the shared slice, created there in the same order).
struct SlabMesh {
  std::vector<Vec3d> points;
  std::vector<float> normals; ///< 3 per point when normals are computed
  std::vector<Tri> tris;
};

/// Concatenates slabs in order into `mesh` (ids remapped), adding "normals" when asked.
void merge_slabs(std::vector<SlabMesh>& slabs, bool normals, TriMesh& mesh);

} // namespace anatomesh::detail
