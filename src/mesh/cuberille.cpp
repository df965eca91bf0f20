#include "anatomesh/mesh/cuberille.hpp"

#include "anatomesh/core/error.hpp"
#include "mesh/detail/block_surface.hpp"

#include <bit>
#include <string>

namespace anatomesh {
namespace {

void check_mask(ImageView<const std::uint8_t> mask, int label) {
  if (!mask.data || mask.count() == 0) throw InputError("cuberille: the mask is empty");
  if (mask.geometry.size[3] != 1)
    throw InputError("cuberille: the mask has " + std::to_string(mask.geometry.size[3]) +
                     " frames; a 2D or 3D mask is required");
  if (label < 0 || label > 255)
    throw ParameterError("cuberille: label " + std::to_string(label) +
                         " is outside [0, 255]");
}

/// The mask's membership bits over the whole image.
detail::VoxelBits mask_bits(ImageView<const std::uint8_t> mask, int label) {
  const auto& g = mask.geometry;
  const std::int64_t lo[3] = {0, 0, 0}, size[3] = {g.size[0], g.size[1], g.size[2]};
  return detail::make_voxel_bits(mask, lo, size, static_cast<std::uint8_t>(label), label == 0);
}

} // namespace

std::int64_t cuberille_face_count(ImageView<const std::uint8_t> mask, int label) {
  check_mask(mask, label);
  const detail::VoxelBits b = mask_bits(mask, label);
  // Faces along x from the XOR of neighbouring bits of a row, along y and z from the XOR of
  // neighbouring rows (padded rows are empty, so faces on the image border count).
  std::int64_t n = 0;
  const std::int64_t W = b.words;
  for (std::int64_t kp = 0; kp <= b.nz + 1; ++kp)
    for (std::int64_t jp = 0; jp <= b.ny + 1; ++jp) {
      const std::uint64_t* r = b.row(jp, kp);
      const std::uint64_t* ry = jp <= b.ny ? b.row(jp + 1, kp) : nullptr;
      const std::uint64_t* rz = kp <= b.nz ? b.row(jp, kp + 1) : nullptr;
      for (std::int64_t w = 0; w < W; ++w) {
        const std::uint64_t next = w + 1 < W ? r[w + 1] << 63 : 0;
        n += detail::popcount64(r[w] ^ ((r[w] >> 1) | next));
        if (ry) n += detail::popcount64(r[w] ^ ry[w]);
        if (rz) n += detail::popcount64(r[w] ^ rz[w]);
      }
    }
  return n;
}

TriMesh cuberille(ImageView<const std::uint8_t> mask, const CuberilleOptions& options) {
  check_mask(mask, options.label);
  const int conn = options.connectivity;
  if (conn != 6 && conn != 18 && conn != 26)
    throw ParameterError("cuberille: connectivity " + std::to_string(conn) +
                         " is not one of 6, 18, 26");
  const auto& g = mask.geometry;
  const detail::VoxelBits bits = mask_bits(mask, options.label);
  // Lattice corner (ic, jc, kc) is the voxel corner at index (ic, jc, kc) − ½.
  const Mat3d m = g.index_to_world_matrix();
  const Vec3d origin = g.origin - m * Vec3d::Constant(0.5);
  TriMesh mesh = detail::block_surface(bits, conn != 6, m, origin, m.determinant() < 0);
  if (mesh.triangles.empty())
    throw InputError(options.label == 0
                         ? std::string("cuberille: the mask has no foreground voxel")
                         : "cuberille: the mask has no voxel with label " +
                               std::to_string(options.label));
  return mesh;
}

} // namespace anatomesh
