#include "anatomesh/mesh/distance.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/cuberille.hpp"

#include <Eigen/Geometry>
#include <nanoflann.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <string>

namespace anatomesh {

Vec3d closest_point_on_triangle(const Vec3d& p, const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  const Vec3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return a;
  const Vec3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return b;
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) {
    const double den = d1 - d3;
    return den > 0 ? Vec3d(a + (d1 / den) * ab) : a;
  }
  const Vec3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return c;
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) {
    const double den = d2 - d6;
    return den > 0 ? Vec3d(a + (d2 / den) * ac) : a;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    const double den = (d4 - d3) + (d5 - d6);
    return den > 0 ? Vec3d(b + ((d4 - d3) / den) * (c - b)) : b;
  }
  const double sum = va + vb + vc;
  if (!(sum > 0)) {
    // Degenerate (collinear) triangle: closest point on its three edges.
    auto seg = [&](const Vec3d& u, const Vec3d& v) {
      const Vec3d d = v - u;
      const double l2 = d.squaredNorm();
      const double t = l2 > 0 ? std::clamp((p - u).dot(d) / l2, 0.0, 1.0) : 0.0;
      return Vec3d(u + t * d);
    };
    Vec3d best = seg(a, b);
    for (const Vec3d& q : {seg(b, c), seg(c, a)})
      if ((q - p).squaredNorm() < (best - p).squaredNorm()) best = q;
    return best;
  }
  const double v = vb / sum, w = vc / sum;
  return a + v * ab + w * ac;
}

namespace {

Box3 empty_box() {
  const double inf = std::numeric_limits<double>::infinity();
  return {Vec3d::Constant(inf), Vec3d::Constant(-inf)};
}
void grow(Box3& b, const Box3& o) {
  b.min = b.min.cwiseMin(o.min);
  b.max = b.max.cwiseMax(o.max);
}
double box_sq_distance(const Box3& b, const Vec3d& p) {
  const Vec3d d = (b.min - p).cwiseMax(p - b.max).cwiseMax(Vec3d::Zero());
  return d.squaredNorm();
}
bool boxes_overlap(const Box3& a, const Box3& b) {
  return (a.min.array() <= b.max.array()).all() && (b.min.array() <= a.max.array()).all();
}

void check_mesh(const TriMesh& m, const char* what) {
  if (m.triangles.empty()) throw InputError(std::string(what) + " has no triangles");
  for (const auto& p : m.points)
    if (!p.allFinite()) throw InputError(std::string(what) + " has a non-finite point");
  const auto nv = static_cast<std::int32_t>(m.points.size());
  for (const auto& t : m.triangles)
    for (auto v : t)
      if (v < 0 || v >= nv)
        throw InputError(std::string(what) + " has a triangle with vertex index " +
                         std::to_string(v) + " outside [0, " + std::to_string(nv - 1) + "]");
}

} // namespace

TriangleTree::TriangleTree(const TriMesh& mesh) : mesh_(&mesh) {
  check_mesh(mesh, "mesh");
  const auto n = static_cast<std::int32_t>(mesh.triangles.size());
  order_.resize(static_cast<std::size_t>(n));
  std::iota(order_.begin(), order_.end(), 0);
  tri_box_.resize(static_cast<std::size_t>(n));
  std::vector<Vec3d> centroids(static_cast<std::size_t>(n));
  for (std::int32_t t = 0; t < n; ++t) {
    const auto& f = mesh.triangles[static_cast<std::size_t>(t)];
    Box3 b = empty_box();
    Vec3d c = Vec3d::Zero();
    for (auto v : f) {
      const Vec3d& p = mesh.points[static_cast<std::size_t>(v)];
      grow(b, {p, p});
      c += p;
    }
    tri_box_[static_cast<std::size_t>(t)] = b;
    centroids[static_cast<std::size_t>(t)] = c / 3.0;
  }
  nodes_.reserve(static_cast<std::size_t>(2 * n / 4 + 2));
  build(0, n, centroids);
}

std::int32_t TriangleTree::build(std::int32_t begin, std::int32_t end,
                                 std::vector<Vec3d>& centroids) {
  const auto id = static_cast<std::int32_t>(nodes_.size());
  nodes_.push_back({});
  Box3 box = empty_box(), cbox = empty_box();
  for (std::int32_t i = begin; i < end; ++i) {
    const auto t = static_cast<std::size_t>(order_[static_cast<std::size_t>(i)]);
    grow(box, tri_box_[t]);
    grow(cbox, {centroids[t], centroids[t]});
  }
  nodes_[static_cast<std::size_t>(id)].box = box;
  if (end - begin <= 8) {
    nodes_[static_cast<std::size_t>(id)].begin = begin;
    nodes_[static_cast<std::size_t>(id)].end = end;
    return id;
  }
  int axis = 0;
  const Vec3d ext = cbox.max - cbox.min;
  if (ext[1] > ext[axis]) axis = 1;
  if (ext[2] > ext[axis]) axis = 2;
  const std::int32_t mid = begin + (end - begin) / 2;
  std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                   [&](std::int32_t x, std::int32_t y) {
                     const double cx = centroids[static_cast<std::size_t>(x)][axis];
                     const double cy = centroids[static_cast<std::size_t>(y)][axis];
                     return cx < cy || (cx == cy && x < y);
                   });
  const std::int32_t l = build(begin, mid, centroids);
  const std::int32_t r = build(mid, end, centroids);
  nodes_[static_cast<std::size_t>(id)].left = l;
  nodes_[static_cast<std::size_t>(id)].right = r;
  return id;
}

TriangleTree::Closest TriangleTree::closest(const Vec3d& p) const {
  Closest best;
  double best_sq = std::numeric_limits<double>::infinity();
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& nd = nodes_[static_cast<std::size_t>(stack[--top])];
    if (box_sq_distance(nd.box, p) > best_sq) continue;
    if (nd.left < 0) {
      for (std::int32_t i = nd.begin; i < nd.end; ++i) {
        const std::int32_t t = order_[static_cast<std::size_t>(i)];
        const auto& f = mesh_->triangles[static_cast<std::size_t>(t)];
        const Vec3d q = closest_point_on_triangle(p, mesh_->points[static_cast<std::size_t>(f[0])],
                                                  mesh_->points[static_cast<std::size_t>(f[1])],
                                                  mesh_->points[static_cast<std::size_t>(f[2])]);
        const double d = (q - p).squaredNorm();
        if (d < best_sq || (d == best_sq && t < best.triangle)) {
          best_sq = d;
          best.point = q;
          best.triangle = t;
        }
      }
      continue;
    }
    const double dl = box_sq_distance(nodes_[static_cast<std::size_t>(nd.left)].box, p);
    const double dr = box_sq_distance(nodes_[static_cast<std::size_t>(nd.right)].box, p);
    // Push the farther child first so that the nearer one is searched first.
    if (dl <= dr) {
      stack[top++] = nd.right;
      stack[top++] = nd.left;
    } else {
      stack[top++] = nd.left;
      stack[top++] = nd.right;
    }
  }
  best.distance = std::sqrt(best_sq);
  return best;
}

std::vector<std::int32_t> TriangleTree::overlapping(const Box3& box) const {
  std::vector<std::int32_t> out;
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& nd = nodes_[static_cast<std::size_t>(stack[--top])];
    if (!boxes_overlap(nd.box, box)) continue;
    if (nd.left < 0) {
      for (std::int32_t i = nd.begin; i < nd.end; ++i) {
        const std::int32_t t = order_[static_cast<std::size_t>(i)];
        if (boxes_overlap(tri_box_[static_cast<std::size_t>(t)], box)) out.push_back(t);
      }
      continue;
    }
    stack[top++] = nd.left;
    stack[top++] = nd.right;
  }
  std::sort(out.begin(), out.end());
  return out;
}

DistanceStats distance_stats(std::vector<double>& d) {
  DistanceStats s;
  s.samples = static_cast<std::int64_t>(d.size());
  if (d.empty()) return s;
  std::sort(d.begin(), d.end());
  double sum = 0, sq = 0;
  for (double x : d) {
    sum += x;
    sq += x * x;
  }
  const double n = static_cast<double>(d.size());
  s.mean = sum / n;
  s.rms = std::sqrt(sq / n);
  const auto rank = static_cast<std::size_t>(std::ceil(0.95 * n));
  s.p95 = d[std::max<std::size_t>(rank, 1) - 1];
  s.max = d.back();
  return s;
}

namespace {

std::vector<Vec3d> surface_samples(const TriMesh& m, int k) {
  std::vector<char> used(m.points.size(), 0);
  for (const auto& t : m.triangles)
    for (auto v : t) used[static_cast<std::size_t>(v)] = 1;
  std::vector<Vec3d> s;
  s.reserve(m.points.size() + m.triangles.size() * static_cast<std::size_t>(k * k));
  for (std::size_t v = 0; v < m.points.size(); ++v)
    if (used[v]) s.push_back(m.points[v]);
  if (k == 0) return s;
  const double h = 1.0 / k;
  for (const auto& t : m.triangles) {
    const Vec3d& a = m.points[static_cast<std::size_t>(t[0])];
    const Vec3d& b = m.points[static_cast<std::size_t>(t[1])];
    const Vec3d& c = m.points[static_cast<std::size_t>(t[2])];
    // Centroids of the k² sub-triangles: upward (i, j) and downward ones.
    for (int i = 0; i < k; ++i)
      for (int j = 0; i + j < k; ++j) {
        const double u = (i + 1.0 / 3.0) * h, v = (j + 1.0 / 3.0) * h;
        s.push_back(a + u * (b - a) + v * (c - a));
        if (i + j + 1 < k) {
          const double u2 = (i + 2.0 / 3.0) * h, v2 = (j + 2.0 / 3.0) * h;
          s.push_back(a + u2 * (b - a) + v2 * (c - a));
        }
      }
  }
  return s;
}

std::vector<double> distances_to(const std::vector<Vec3d>& pts, const TriangleTree& tree) {
  std::vector<double> d(pts.size());
  parallel_for(0, static_cast<std::int64_t>(pts.size()), 1024,
               [&](std::int64_t b, std::int64_t e) {
                 for (std::int64_t i = b; i < e; ++i)
                   d[static_cast<std::size_t>(i)] =
                       tree.closest(pts[static_cast<std::size_t>(i)]).distance;
               });
  return d;
}

} // namespace

SurfaceDistance surface_distance(const TriMesh& a, const TriMesh& b,
                                 const SurfaceDistanceOptions& options) {
  const int k = options.triangle_subdivision;
  if (k < 0 || k > 16)
    throw ParameterError("triangle_subdivision " + std::to_string(k) + " is outside [0, 16]");
  check_mesh(a, "first mesh");
  check_mesh(b, "second mesh");
  const TriangleTree ta(a), tb(b);
  auto dab = distances_to(surface_samples(a, k), tb);
  auto dba = distances_to(surface_samples(b, k), ta);
  SurfaceDistance r;
  r.a_to_b = distance_stats(dab);
  r.b_to_a = distance_stats(dba);
  r.hausdorff = std::max(r.a_to_b.max, r.b_to_a.max);
  r.mean = (r.a_to_b.mean * static_cast<double>(r.a_to_b.samples) +
            r.b_to_a.mean * static_cast<double>(r.b_to_a.samples)) /
           static_cast<double>(r.a_to_b.samples + r.b_to_a.samples);
  return r;
}

namespace {

struct PointCloud {
  std::vector<Vec3d> pts;
  std::size_t kdtree_get_point_count() const { return pts.size(); }
  double kdtree_get_pt(std::size_t i, std::size_t d) const { return pts[i][static_cast<int>(d)]; }
  template <class B> bool kdtree_get_bbox(B&) const { return false; }
};
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<
    nanoflann::L2_Simple_Adaptor<double, PointCloud>, PointCloud, 3, std::uint32_t>;

std::vector<double> nearest_distances(const std::vector<Vec3d>& from, const PointCloud& to) {
  KdTree tree(3, to, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  std::vector<double> d(from.size());
  parallel_for(0, static_cast<std::int64_t>(from.size()), 1024,
               [&](std::int64_t b, std::int64_t e) {
                 for (std::int64_t i = b; i < e; ++i) {
                   std::uint32_t idx = 0;
                   double sq = 0;
                   tree.knnSearch(from[static_cast<std::size_t>(i)].data(), 1, &idx, &sq);
                   d[static_cast<std::size_t>(i)] = std::sqrt(sq);
                 }
               });
  return d;
}

} // namespace

template <class T>
std::vector<LabelComparison> compare_labels(ImageView<const T> a, ImageView<const T> b) {
  if (!a.data || !b.data || a.count() == 0 || b.count() == 0)
    throw InputError("compare_labels: a label image is empty");
  if (!a.geometry.same_grid(b.geometry, 1e-4))
    throw InputError("compare_labels: the label images are on different grids (size, spacing, "
                     "origin or direction differ); resample one onto the other first");
  const auto& g = a.geometry;
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const double vv = g.voxel_volume();
  std::map<std::int64_t, LabelComparison> per;
  std::map<std::int64_t, PointCloud> bound_a, bound_b;
  auto is_boundary = [&](const ImageView<const T>& im, std::int64_t i, std::int64_t j,
                         std::int64_t k) {
    const T v = im(i, j, k);
    const std::int64_t nb[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k},
                                   {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
    for (const auto& n : nb) {
      if (!g.contains(n[0], n[1], n[2])) {
        // Only axes that exist count as borders (a 2D image has no z neighbours).
        if ((n[2] < 0 || n[2] >= nz) && nz == 1) continue;
        return true;
      }
      if (im(n[0], n[1], n[2]) != v) return true;
    }
    return false;
  };
  for (std::int64_t k = 0; k < nz; ++k)
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const T va = a(i, j, k), vb = b(i, j, k);
        const Vec3d w = g.index_to_world(Vec3d(double(i), double(j), double(k)));
        if (va != T{}) {
          auto& c = per[static_cast<std::int64_t>(va)];
          ++c.voxels_a;
          if (va == vb) ++c.intersection;
          if (is_boundary(a, i, j, k)) bound_a[static_cast<std::int64_t>(va)].pts.push_back(w);
        }
        if (vb != T{}) {
          ++per[static_cast<std::int64_t>(vb)].voxels_b;
          if (is_boundary(b, i, j, k)) bound_b[static_cast<std::int64_t>(vb)].pts.push_back(w);
        }
      }
  if (per.empty()) throw InputError("compare_labels: neither image has a nonzero label");
  std::vector<LabelComparison> out;
  const double inf = std::numeric_limits<double>::infinity();
  for (auto& [label, c] : per) {
    c.label = label;
    c.dice = 2.0 * double(c.intersection) / double(c.voxels_a + c.voxels_b);
    c.jaccard = double(c.intersection) / double(c.voxels_a + c.voxels_b - c.intersection);
    c.volume_a_mm3 = double(c.voxels_a) * vv;
    c.volume_b_mm3 = double(c.voxels_b) * vv;
    c.volume_difference_mm3 = c.volume_b_mm3 - c.volume_a_mm3;
    if (c.voxels_a == 0 || c.voxels_b == 0) {
      c.hausdorff_mm = c.hd95_mm = c.mean_surface_mm = inf;
    } else {
      auto dab = nearest_distances(bound_a[label].pts, bound_b[label]);
      auto dba = nearest_distances(bound_b[label].pts, bound_a[label]);
      const auto sa = distance_stats(dab), sb = distance_stats(dba);
      c.hausdorff_mm = std::max(sa.max, sb.max);
      c.hd95_mm = std::max(sa.p95, sb.p95);
      c.mean_surface_mm = (sa.mean * double(sa.samples) + sb.mean * double(sb.samples)) /
                          double(sa.samples + sb.samples);
    }
    out.push_back(c);
  }
  return out;
}

template std::vector<LabelComparison> compare_labels<std::uint8_t>(ImageView<const std::uint8_t>,
                                                                   ImageView<const std::uint8_t>);
template std::vector<LabelComparison>
compare_labels<std::int16_t>(ImageView<const std::int16_t>, ImageView<const std::int16_t>);
template std::vector<LabelComparison>
compare_labels<std::uint16_t>(ImageView<const std::uint16_t>, ImageView<const std::uint16_t>);
template std::vector<LabelComparison>
compare_labels<std::int32_t>(ImageView<const std::int32_t>, ImageView<const std::int32_t>);

SurfaceDistance mesh_label_distance(const TriMesh& mesh, ImageView<const std::uint8_t> labels,
                                    int label, const SurfaceDistanceOptions& options) {
  check_mesh(mesh, "mesh");
  const TriMesh boundary = cuberille(labels, {.connectivity = 6, .label = label});
  return surface_distance(mesh, boundary, options);
}

} // namespace anatomesh
