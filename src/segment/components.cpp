#include "anatomesh/segment/components.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/segment/connectivity.hpp"

#include <algorithm>
#include <numeric>

namespace anatomesh {

namespace {

std::int64_t find_root(std::vector<std::int64_t>& parent, std::int64_t x) {
  while (parent[static_cast<std::size_t>(x)] != x) {
    auto& p = parent[static_cast<std::size_t>(x)];
    p = parent[static_cast<std::size_t>(p)];
    x = p;
  }
  return x;
}

/// Raw labelling of {fg(value)} (labels in order of first appearance), returns count.
template <class Fg>
std::int32_t label_raw(const ImageGeometry& g, int connectivity, Fg&& fg,
                       std::vector<std::int32_t>& out) {
  const bool planar = g.size[2] == 1;
  // Only the neighbours that precede a voxel in raster order.
  std::vector<std::array<int, 3>> prev;
  for (const auto& d : neighbour_offsets(connectivity, planar))
    if (d[2] < 0 || (d[2] == 0 && (d[1] < 0 || (d[1] == 0 && d[0] < 0)))) prev.push_back(d);
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  out.assign(static_cast<std::size_t>(nx * ny * nz), 0);
  std::vector<std::int64_t> parent{0};
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::int64_t o = (k * ny + j) * nx + i;
        if (!fg(o)) continue;
        std::int64_t lab = 0;
        for (const auto& d : prev) {
          const std::int64_t a = i + d[0], b = j + d[1], c = k + d[2];
          if (a < 0 || b < 0 || c < 0 || a >= nx || b >= ny) continue;
          const std::int32_t l = out[static_cast<std::size_t>((c * ny + b) * nx + a)];
          if (!l) continue;
          if (!lab) {
            lab = find_root(parent, l);
          } else {
            const std::int64_t r = find_root(parent, l);
            if (r != lab) {
              const std::int64_t lo = std::min(r, lab), hi = std::max(r, lab);
              parent[static_cast<std::size_t>(hi)] = lo;
              lab = lo;
            }
          }
        }
        if (!lab) {
          lab = static_cast<std::int64_t>(parent.size());
          parent.push_back(lab);
        }
        out[static_cast<std::size_t>(o)] = static_cast<std::int32_t>(lab);
      }
  // Flatten to consecutive labels in order of first appearance (roots are the smallest labels).
  std::vector<std::int32_t> final_label(parent.size(), 0);
  std::int32_t n = 0;
  for (std::size_t l = 1; l < parent.size(); ++l) {
    const auto r = static_cast<std::size_t>(find_root(parent, static_cast<std::int64_t>(l)));
    if (r == l) final_label[l] = ++n;
    else final_label[l] = final_label[r];
  }
  for (auto& v : out) v = final_label[static_cast<std::size_t>(v)];
  return n;
}

int complementary(int c) { return c == 6 ? 26 : 6; }

} // namespace

Components connected_components(ImageView<const std::uint8_t> mask, int connectivity) {
  connectivity = check_connectivity(connectivity);
  const ImageGeometry& g = mask.geometry;
  ImageGeometry g3 = g;
  Components res;
  std::vector<std::int32_t> raw;
  const std::int32_t n =
      label_raw(g3, connectivity, [&](std::int64_t o) { return mask[o] != 0; }, raw);
  std::vector<ComponentInfo> info(static_cast<std::size_t>(n));
  std::vector<Vec3d> sum(static_cast<std::size_t>(n), Vec3d::Zero());
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::int32_t l = raw[static_cast<std::size_t>((k * ny + j) * nx + i)];
        if (!l) continue;
        auto& c = info[static_cast<std::size_t>(l - 1)];
        if (c.voxels == 0) {
          c.bbox_min = {i, j, k};
          c.bbox_max = {i, j, k};
        }
        ++c.voxels;
        c.bbox_min = {std::min(c.bbox_min[0], i), std::min(c.bbox_min[1], j),
                      std::min(c.bbox_min[2], k)};
        c.bbox_max = {std::max(c.bbox_max[0], i), std::max(c.bbox_max[1], j),
                      std::max(c.bbox_max[2], k)};
        sum[static_cast<std::size_t>(l - 1)] += Vec3d(double(i), double(j), double(k));
      }
  std::vector<std::int32_t> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](std::int32_t a, std::int32_t b) {
    return info[static_cast<std::size_t>(a)].voxels > info[static_cast<std::size_t>(b)].voxels;
  });
  std::vector<std::int32_t> relabel(static_cast<std::size_t>(n) + 1, 0);
  const double vv = g.voxel_volume();
  for (std::int32_t r = 0; r < n; ++r) {
    const auto old = static_cast<std::size_t>(order[static_cast<std::size_t>(r)]);
    relabel[old + 1] = r + 1;
    ComponentInfo c = info[old];
    c.label = r + 1;
    c.volume_mm3 = double(c.voxels) * vv;
    c.centroid_mm = g.index_to_world(sum[old] / double(c.voxels));
    res.table.push_back(c);
  }
  res.labels = Image<std::int32_t>(g, 0);
  for (std::size_t o = 0; o < raw.size(); ++o)
    res.labels[static_cast<std::int64_t>(o)] = relabel[static_cast<std::size_t>(raw[o])];
  return res;
}

Image<std::uint8_t> largest_component(ImageView<const std::uint8_t> mask, int connectivity) {
  const Components c = connected_components(mask, connectivity);
  if (c.table.empty()) throw InputError("largest component: the mask is empty");
  Image<std::uint8_t> out(mask.geometry, 0);
  for (std::int64_t i = 0; i < out.count(); ++i) out[i] = c.labels[i] == 1;
  return out;
}

Image<std::uint8_t> fill_holes(ImageView<const std::uint8_t> mask, int connectivity) {
  connectivity = check_connectivity(connectivity);
  const ImageGeometry& g = mask.geometry;
  std::vector<std::int32_t> raw;
  const std::int32_t n = label_raw(g, complementary(connectivity),
                                   [&](std::int64_t o) { return mask[o] == 0; }, raw);
  std::vector<char> touches(static_cast<std::size_t>(n) + 1, 0);
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const bool planar = nz == 1;
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const bool border = i == 0 || j == 0 || i == nx - 1 || j == ny - 1 ||
                            (!planar && (k == 0 || k == nz - 1));
        if (border) touches[static_cast<std::size_t>(raw[static_cast<std::size_t>((k * ny + j) * nx + i)])] = 1;
      }
  Image<std::uint8_t> out(g, 0);
  for (std::int64_t o = 0; o < out.count(); ++o) {
    const std::int32_t l = raw[static_cast<std::size_t>(o)];
    out[o] = mask[o] != 0 || (l && !touches[static_cast<std::size_t>(l)]) ? 1 : 0;
  }
  return out;
}

} // namespace anatomesh
