#include "anatomesh/mesh/label_marching.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "mesh/detail/block_surface.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <string>
#include <utility>
#include <vector>

namespace anatomesh {
namespace {

/// Key of a vertex on a slab's bottom or top slice from its exact index coordinates (x, y are
/// multiples of ½ in [0, gx − 1] × [0, gy − 1]).
std::int64_t plane_key(const Vec3d& p, std::int64_t gx) {
  const auto x2 = static_cast<std::int64_t>(2 * p[0]), y2 = static_cast<std::int64_t>(2 * p[1]);
  return x2 + 2 * gx * y2;
}

} // namespace

TriMesh label_marching_cubes(ImageView<const std::uint8_t> labels,
                             const LabelMarchingOptions& options) {
  if (!labels.data || labels.count() == 0)
    throw InputError("label marching cubes: the label image is empty");
  if (labels.geometry.size[3] != 1)
    throw InputError("label marching cubes: the label image has " +
                     std::to_string(labels.geometry.size[3]) +
                     " frames; a 2D or 3D image is required");
  const int label = options.label;
  if (label < 0 || label > 255)
    throw ParameterError("label marching cubes: label " + std::to_string(label) +
                         " is outside [0, 255]");
  if (options.slab_slices < 1)
    throw ParameterError("label marching cubes: slab_slices " +
                         std::to_string(options.slab_slices) + " is below 1");
  const ImageGeometry& g = labels.geometry;

  // 1. Membership bits of the whole image and the label's bounding box.
  const std::int64_t zero[3] = {0, 0, 0}, size[3] = {g.size[0], g.size[1], g.size[2]};
  const detail::VoxelBits bits = detail::make_voxel_bits(
      labels, zero, size, static_cast<std::uint8_t>(label), label == 0);
  std::int64_t lo[3] = {size[0], size[1], size[2]}, hi[3] = {-1, -1, -1};
  for (std::int64_t k = 0; k < size[2]; ++k)
    for (std::int64_t j = 0; j < size[1]; ++j) {
      const std::uint64_t* r = bits.row(j + 1, k + 1);
      for (std::int64_t w = 0; w < bits.words; ++w) {
        if (!r[w]) continue;
        const std::int64_t first = w * 64 + std::countr_zero(r[w]) - 1;
        const std::int64_t last = w * 64 + 63 - std::countl_zero(r[w]) - 1;
        lo[0] = std::min(lo[0], first);
        hi[0] = std::max(hi[0], last);
        lo[1] = std::min(lo[1], j);
        hi[1] = std::max(hi[1], j);
        lo[2] = std::min(lo[2], k);
        hi[2] = std::max(hi[2], k);
      }
    }
  if (hi[0] < 0)
    throw InputError(label == 0
                         ? std::string("label marching cubes: the image has no nonzero voxel")
                         : "label marching cubes: the image has no voxel with label " +
                               std::to_string(label));

  // 2. The extraction grid: the box grown by one empty voxel on every side (image voxels without
  //    the label, or the virtual pad outside the image). Grid sample (x, y, z) is image voxel
  //    (x, y, z) + base.
  const std::int64_t base[3] = {lo[0] - 1, lo[1] - 1, lo[2] - 1};
  const std::int64_t gx = hi[0] - lo[0] + 3, gy = hi[1] - lo[1] + 3, gz = hi[2] - lo[2] + 3;
  const std::int64_t layers = gz - 1, per = options.slab_slices;
  const std::int64_t slabs = (layers + per - 1) / per;
  const int threads = std::max(1, thread_count());
  const std::int64_t per_task = threads == 1 ? slabs : std::max<std::int64_t>(1, slabs / (2 * threads));

  // 3. Each task: its slabs in order into one reused float buffer; index-space meshes.
  auto parts = parallel_map_chunks<std::vector<TriMesh>>(
      0, slabs, per_task, [&](std::int64_t s0, std::int64_t s1) {
        std::vector<TriMesh> out;
        std::vector<float> buf;
        for (std::int64_t s = s0; s < s1; ++s) {
          const std::int64_t c0 = s * per, c1 = std::min(layers, c0 + per); // cell layers
          const std::int64_t nzs = c1 - c0 + 1;                               // sample slices
          buf.assign(static_cast<std::size_t>(gx * gy * nzs), 0.0f);
          for (std::int64_t t = 0; t < nzs; ++t) {
            const std::int64_t kp = c0 + t + base[2] + 1; // padded bit row of the image slice
            if (kp < 1 || kp > size[2]) continue;
            for (std::int64_t y = 0; y < gy; ++y) {
              const std::int64_t jp = y + base[1] + 1;
              if (jp < 1 || jp > size[1]) continue;
              const std::uint64_t* r = bits.row(jp, kp);
              float* dst = buf.data() + (t * gy + y) * gx;
              // Grid x ↔ padded bit x + base[0] + 1 (bit 0 and nx + 1 are the empty pad).
              const std::int64_t p0 = base[0] + 1, p1 = p0 + gx; // bits [p0, p1)
              for (std::int64_t w = p0 >> 6; w <= (p1 - 1) >> 6 && w < bits.words; ++w) {
                std::uint64_t m = r[w];
                while (m) {
                  const std::int64_t p = w * 64 + std::countr_zero(m);
                  m &= m - 1;
                  if (p >= p0 && p < p1) dst[p - p0] = 1.0f;
                }
              }
            }
          }
          ImageView<const float> view{buf.data(), {}};
          view.geometry.size = {gx, gy, nzs, 1};
          TriMesh m = marching_cubes(view, 0.5f, {.compute_normals = false, .cap = false});
          for (Vec3d& p : m.points) p[2] += static_cast<double>(c0);
          out.push_back(std::move(m));
        }
        return out;
      });

  // 4. Join the slabs in order, welding the vertices of each shared slice.
  std::vector<const TriMesh*> meshes;
  std::size_t npts = 0, ntri = 0;
  for (const auto& part : parts)
    for (const TriMesh& m : part) {
      meshes.push_back(&m);
      npts += m.points.size();
      ntri += m.triangles.size();
    }
  TriMesh mesh;
  huge_reserve(mesh.points, npts);
  huge_reserve(mesh.triangles, ntri);
  std::vector<std::pair<std::int64_t, std::int32_t>> top; // previous slab's top slice: key → id
  std::vector<std::int32_t> id;
  for (std::size_t s = 0; s < meshes.size(); ++s) {
    const TriMesh& m = *meshes[s];
    const auto c0 = static_cast<double>(static_cast<std::int64_t>(s) * per);
    const auto c1 = static_cast<double>(std::min(layers, static_cast<std::int64_t>(s + 1) * per));
    id.assign(m.points.size(), -1);
    std::vector<std::pair<std::int64_t, std::int32_t>> next_top;
    for (std::size_t v = 0; v < m.points.size(); ++v) {
      const Vec3d& p = m.points[v];
      if (s > 0 && p[2] == c0) {
        const std::int64_t key = plane_key(p, gx);
        const auto it = std::lower_bound(
            top.begin(), top.end(), key,
            [](const std::pair<std::int64_t, std::int32_t>& e, std::int64_t k) { return e.first < k; });
        if (it != top.end() && it->first == key) {
          id[v] = it->second;
          continue;
        }
      }
      id[v] = static_cast<std::int32_t>(mesh.points.size());
      mesh.points.push_back(p);
    }
    for (std::size_t v = 0; v < m.points.size(); ++v)
      if (m.points[v][2] == c1) next_top.emplace_back(plane_key(m.points[v], gx), id[v]);
    std::sort(next_top.begin(), next_top.end());
    top = std::move(next_top);
    for (const Tri& t : m.triangles)
      mesh.triangles.push_back({id[static_cast<std::size_t>(t[0])], id[static_cast<std::size_t>(t[1])],
                                id[static_cast<std::size_t>(t[2])]});
  }

  // 5. World coordinates; reversed winding for a left-handed index → world map.
  const Mat3d to_world = g.index_to_world_matrix();
  const Vec3d origin = g.index_to_world(Vec3d(double(base[0]), double(base[1]), double(base[2])));
  parallel_for(0, static_cast<std::int64_t>(mesh.points.size()), 1 << 14,
               [&](std::int64_t b, std::int64_t e) {
                 for (std::int64_t v = b; v < e; ++v) {
                   Vec3d& p = mesh.points[static_cast<std::size_t>(v)];
                   p = origin + to_world * p;
                 }
               });
  if (to_world.determinant() < 0)
    for (Tri& t : mesh.triangles) std::swap(t[1], t[2]);
  return mesh;
}

} // namespace anatomesh
