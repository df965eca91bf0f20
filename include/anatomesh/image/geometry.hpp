#pragma once
/// \file
/// Physical geometry of a sampled image, in LPS millimetres (ITK / DICOM convention).
///
/// A voxel with continuous index (i, j, k) lies at  world = origin + D · diag(spacing) · (i, j, k),
/// where D is the 3×3 direction-cosine matrix (columns = the world directions of the i, j, k axes).
/// D may be oblique and may have det(D) = −1 (left-handed); algorithms must never assume D = I,
/// unit spacing or isotropy. 2D images have size[2] = 1, 4D images have size[3] = number of frames,
/// sampled every `time_step` seconds from `time_origin`.

#include "anatomesh/core/types.hpp"

#include <array>
#include <cstdint>
#include <string>

namespace anatomesh {

struct ImageGeometry {
  /// 2, 3 or 4: the number of meaningful axes (size of trailing axes is 1 below `dimension`).
  int dimension = 3;
  /// Samples along x (fastest), y, z, t.
  std::array<std::int64_t, 4> size{1, 1, 1, 1};
  /// Sample spacing in mm (x, y, z); every entry > 0.
  Vec3d spacing{1.0, 1.0, 1.0};
  /// World position (mm, LPS) of voxel (0, 0, 0).
  Vec3d origin{0.0, 0.0, 0.0};
  /// Direction cosines: column c is the world direction of index axis c. Orthonormal.
  Mat3d direction = Mat3d::Identity();
  /// Seconds between frames of a 4D image, and time of frame 0.
  double time_step = 1.0;
  double time_origin = 0.0;

  /// Voxels in one 3D frame (size[0]·size[1]·size[2]).
  std::int64_t frame_voxels() const { return size[0] * size[1] * size[2]; }
  /// All samples (frames included).
  std::int64_t voxel_count() const { return frame_voxels() * size[3]; }
  /// Linear offset of (i, j, k, t), x fastest.
  std::int64_t offset(std::int64_t i, std::int64_t j, std::int64_t k, std::int64_t t = 0) const {
    return ((t * size[2] + k) * size[1] + j) * size[0] + i;
  }
  bool contains(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return i >= 0 && j >= 0 && k >= 0 && i < size[0] && j < size[1] && k < size[2];
  }

  /// index → world matrix D·diag(spacing).
  Mat3d index_to_world_matrix() const { return direction * spacing.asDiagonal(); }
  /// Continuous index → world point (mm).
  Vec3d index_to_world(const Vec3d& ijk) const { return origin + index_to_world_matrix() * ijk; }
  /// World point (mm) → continuous index.
  Vec3d world_to_index(const Vec3d& p) const;
  /// Homogeneous 4×4 index → world transform.
  Mat4d index_to_world_4x4() const;

  /// True when spacing > 0, sizes ≥ 1 and the direction is orthonormal (to 1e-4).
  bool valid(std::string* why = nullptr) const;
  /// Same sampling grid (size, spacing, origin, direction) to `tol` (mm / cosines).
  bool same_grid(const ImageGeometry& other, double tol = 1e-6) const;
  /// Volume of one voxel in mm³ (area in mm² for 2D images).
  double voxel_volume() const;
  /// det(direction): +1 right-handed, −1 left-handed.
  double handedness() const { return direction.determinant(); }
};

} // namespace anatomesh
