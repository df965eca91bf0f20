#include "anatomesh/mesh/multilabel.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/cuberille.hpp"

#include <algorithm>
#include <limits>
#include <map>
#include <string>

namespace anatomesh {
namespace {

struct Grid {
  std::int64_t nx, ny, nz;
  std::int64_t padded(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return (i + 1) + (nx + 2) * ((j + 1) + (ny + 2) * (k + 1));
  }
  std::int64_t corner(std::int64_t i, std::int64_t j, std::int64_t k) const {
    return i + (nx + 1) * (j + (ny + 1) * k);
  }
  Vec3d corner_index(std::int64_t c) const {
    const std::int64_t i = c % (nx + 1), j = (c / (nx + 1)) % (ny + 1),
                       k = c / ((nx + 1) * (ny + 1));
    return {double(i) - 0.5, double(j) - 0.5, double(k) - 0.5};
  }
};

} // namespace

template <class T>
MultiLabelSurfaces multilabel_surfaces(ImageView<const T> labels,
                                       const MultiLabelOptions& options) {
  if (!labels.data || labels.count() == 0) throw InputError("multilabel: the label image is empty");
  if (labels.geometry.size[3] != 1)
    throw InputError("multilabel: the label image has " + std::to_string(labels.geometry.size[3]) +
                     " frames; a 2D or 3D image is required");
  const int conn = options.connectivity;
  if (conn != 6 && conn != 18 && conn != 26)
    throw ParameterError("multilabel: connectivity " + std::to_string(conn) +
                         " is not one of 6, 18, 26");
  const ImageGeometry& g = labels.geometry;
  const Grid grid{g.size[0], g.size[1], g.size[2]};
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) -> std::int64_t {
    return g.contains(i, j, k) ? static_cast<std::int64_t>(labels(i, j, k)) : 0;
  };

  // Labels present and their bounding boxes.
  struct BoxI {
    std::int64_t lo[3], hi[3];
  };
  std::map<std::int64_t, BoxI> present;
  std::int64_t last = 0; // labels come in runs: look the box up only when the label changes
  BoxI* box = nullptr;
  for (std::int64_t k = 0; k < grid.nz; ++k)
    for (std::int64_t j = 0; j < grid.ny; ++j)
      for (std::int64_t i = 0; i < grid.nx; ++i) {
        const auto l = static_cast<std::int64_t>(labels(i, j, k));
        if (l == 0) continue;
        if (!box || l != last) {
          box = &present.try_emplace(l, BoxI{{i, j, k}, {i, j, k}}).first->second;
          last = l;
        }
        const std::int64_t p[3] = {i, j, k};
        for (int c = 0; c < 3; ++c) {
          box->lo[c] = std::min(box->lo[c], p[c]);
          box->hi[c] = std::max(box->hi[c], p[c]);
        }
      }
  if (present.empty()) throw InputError("multilabel: the label image has no nonzero label");

  // 1. The complex: every interface face once, keyed by (padded lower voxel, axis).
  MultiLabelSurfaces out;
  std::vector<std::int64_t> keys;
  std::vector<std::array<std::int64_t, 4>> face_corners;
  std::vector<std::array<std::int32_t, 2>> face_labels;
  auto emit = [&](std::int64_t i, std::int64_t j, std::int64_t k, int axis, std::int64_t lp,
                  std::int64_t lq) {
    // Both voxels outside the image never differ (both 0), so the face lies on the lattice.
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    static constexpr int du[4] = {0, 1, 1, 0}, dv[4] = {0, 0, 1, 1};
    const bool plus = lp > lq; // normal +axis points from the larger label into the smaller
    std::array<std::int64_t, 4> cs{};
    for (int c = 0; c < 4; ++c) {
      const int cc = plus ? c : (4 - c) % 4;
      std::int64_t p[3] = {i, j, k};
      p[axis] += 1;
      p[u] += du[cc];
      p[v] += dv[cc];
      cs[static_cast<std::size_t>(c)] = grid.corner(p[0], p[1], p[2]);
    }
    keys.push_back(grid.padded(i, j, k) * 3 + axis);
    face_corners.push_back(cs);
    face_labels.push_back(
        {static_cast<std::int32_t>(std::max(lp, lq)), static_cast<std::int32_t>(std::min(lp, lq))});
  };
  // Rows of the image (nullptr outside): voxel (i, j, k) against its +x, +y and +z neighbours,
  // in scan order and axis order, so `keys` comes out sorted.
  auto row = [&](std::int64_t j, std::int64_t k) -> const T* {
    return j >= 0 && j < grid.ny && k >= 0 && k < grid.nz ? &labels(0, j, k) : nullptr;
  };
  auto value = [&](const T* r, std::int64_t i) -> std::int64_t {
    return r && i >= 0 && i < grid.nx ? static_cast<std::int64_t>(r[i]) : 0;
  };
  for (std::int64_t k = -1; k < grid.nz; ++k)
    for (std::int64_t j = -1; j < grid.ny; ++j) {
      const T *r0 = row(j, k), *ry = row(j + 1, k), *rz = row(j, k + 1);
      if (!r0 && !ry && !rz) continue;
      for (std::int64_t i = -1; i < grid.nx; ++i) {
        const std::int64_t lp = value(r0, i), lx = value(r0, i + 1), ly = value(ry, i),
                           lz = value(rz, i);
        if (lp == lx && lp == ly && lp == lz) continue;
        if (lp != lx) emit(i, j, k, 0, lp, lx);
        if (lp != ly) emit(i, j, k, 1, lp, ly);
        if (lp != lz) emit(i, j, k, 2, lp, lz);
      }
    }
  {
    std::vector<std::int64_t> ids;
    ids.reserve(face_corners.size() * 4);
    for (const auto& cs : face_corners)
      ids.insert(ids.end(), cs.begin(), cs.end());
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    TriMesh& cx = out.complex;
    cx.points.reserve(ids.size());
    for (auto c : ids)
      cx.points.push_back(g.index_to_world(grid.corner_index(c)));
    auto vid = [&](std::int64_t c) {
      return static_cast<std::int32_t>(std::lower_bound(ids.begin(), ids.end(), c) - ids.begin());
    };
    const bool flip = g.index_to_world_matrix().determinant() < 0;
    auto& lab = cx.face_attributes.add<std::int32_t>("labels", 2, 0);
    for (std::size_t f = 0; f < face_corners.size(); ++f) {
      const std::int32_t a = vid(face_corners[f][0]), b = vid(face_corners[f][1]),
                         c = vid(face_corners[f][2]), d = vid(face_corners[f][3]);
      cx.triangles.push_back(flip ? Tri{a, c, b} : Tri{a, b, c});
      cx.triangles.push_back(flip ? Tri{a, d, c} : Tri{a, c, d});
      for (int r = 0; r < 2; ++r) {
        lab.push_back(face_labels[f][0]);
        lab.push_back(face_labels[f][1]);
      }
    }
  }

  // 2. Closed surface of each requested label (cuberille on its bounding box).
  std::vector<std::int64_t> wanted = options.labels;
  if (wanted.empty())
    for (const auto& [l, b] : present)
      wanted.push_back(l);
  std::sort(wanted.begin(), wanted.end());
  wanted.erase(std::unique(wanted.begin(), wanted.end()), wanted.end());
  for (std::int64_t l : wanted)
    if (!present.count(l))
      throw InputError("multilabel: label " + std::to_string(l) + " is not in the label image");
  // Labels are independent: one task each (the result does not depend on the thread count).
  out.labels = wanted;
  out.surfaces.resize(wanted.size());
  parallel_for(
      0, static_cast<std::int64_t>(wanted.size()), 1, [&](std::int64_t w0, std::int64_t w1) {
        for (std::int64_t w = w0; w < w1; ++w) {
          const std::int64_t l = wanted[static_cast<std::size_t>(w)];
          const BoxI& b = present.at(l);
          ImageGeometry cg = g;
          cg.dimension = 3;
          cg.size = {b.hi[0] - b.lo[0] + 1, b.hi[1] - b.lo[1] + 1, b.hi[2] - b.lo[2] + 1, 1};
          cg.origin = g.index_to_world(Vec3d(double(b.lo[0]), double(b.lo[1]), double(b.lo[2])));
          Image<std::uint8_t> crop(cg, 0);
          for (std::int64_t k = 0; k < cg.size[2]; ++k)
            for (std::int64_t j = 0; j < cg.size[1]; ++j) {
              const T* src =
                  &labels(b.lo[0], j + b.lo[1], k + b.lo[2]); // the box is inside the image
              std::uint8_t* dst = &crop(0, j, k);
              for (std::int64_t i = 0; i < cg.size[0]; ++i)
                dst[i] = static_cast<std::int64_t>(src[i]) == l ? 1 : 0;
            }
          TriMesh s = cuberille(crop.cview(), {.connectivity = conn});
          // cuberille's face order: fg voxels in scan order, axis 0..2, side −, +.
          std::vector<std::int32_t> nb_label, iface;
          for (std::int64_t k = 0; k < cg.size[2]; ++k)
            for (std::int64_t j = 0; j < cg.size[1]; ++j)
              for (std::int64_t i = 0; i < cg.size[0]; ++i) {
                if (!crop(i, j, k)) continue;
                for (int axis = 0; axis < 3; ++axis)
                  for (int sd = -1; sd <= 1; sd += 2) {
                    std::int64_t n[3] = {i, j, k};
                    n[axis] += sd;
                    if (cg.contains(n[0], n[1], n[2]) && crop(n[0], n[1], n[2])) continue;
                    const std::int64_t p[3] = {i + b.lo[0], j + b.lo[1], k + b.lo[2]};
                    std::int64_t q[3] = {p[0], p[1], p[2]};
                    q[axis] += sd;
                    nb_label.push_back(static_cast<std::int32_t>(at(q[0], q[1], q[2])));
                    const std::int64_t key =
                        (sd > 0 ? grid.padded(p[0], p[1], p[2]) : grid.padded(q[0], q[1], q[2])) *
                            3 +
                        axis;
                    const auto pos = std::lower_bound(keys.begin(), keys.end(), key) - keys.begin();
                    iface.push_back(static_cast<std::int32_t>(pos));
                  }
              }
          const auto& quad = s.face_attributes.get<std::int32_t>("quad");
          auto& lab = s.face_attributes.add<std::int32_t>("labels", 2, 0);
          auto& ifc = s.face_attributes.add<std::int32_t>("interface", 1, 0);
          for (std::size_t t = 0; t < s.triangles.size(); ++t) {
            const auto f = static_cast<std::size_t>(quad[t]);
            lab.push_back(static_cast<std::int32_t>(l));
            lab.push_back(nb_label[f]);
            ifc.push_back(iface[f]);
          }
          out.surfaces[static_cast<std::size_t>(w)] = std::move(s);
        }
      });
  return out;
}

template MultiLabelSurfaces multilabel_surfaces<std::uint8_t>(ImageView<const std::uint8_t>,
                                                              const MultiLabelOptions&);
template MultiLabelSurfaces multilabel_surfaces<std::int16_t>(ImageView<const std::int16_t>,
                                                              const MultiLabelOptions&);
template MultiLabelSurfaces multilabel_surfaces<std::uint16_t>(ImageView<const std::uint16_t>,
                                                               const MultiLabelOptions&);
template MultiLabelSurfaces multilabel_surfaces<std::int32_t>(ImageView<const std::int32_t>,
                                                              const MultiLabelOptions&);

} // namespace anatomesh
