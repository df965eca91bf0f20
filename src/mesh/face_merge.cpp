#include "anatomesh/mesh/face_merge.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/cuberille.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numeric>
#include <set>
#include <utility>
#include <vector>

namespace anatomesh {
namespace {

struct Quad {
  std::int32_t v[4];
  std::size_t first_tri = 0, tri_count = 0;
  int axis = 0, side = 0;    ///< normal = side · e_axis; side 0 = not mergeable (fanned quad)
  std::int64_t plane = 0;    ///< lattice coordinate of the plane
};

std::int64_t lat(double x) { return static_cast<std::int64_t>(std::llround(x + 0.5)); }

} // namespace

MergedSurface merged_block_surface(ImageView<const std::uint8_t> mask,
                                   const FaceMergeOptions& options) {
  ImageView<const std::uint8_t> iv = mask;
  const ImageGeometry g = mask.geometry;
  iv.geometry.spacing = Vec3d::Ones();
  iv.geometry.origin = Vec3d::Zero();
  iv.geometry.direction = Mat3d::Identity();
  TriMesh block = cuberille(iv, {.connectivity = options.connectivity, .label = options.label});
  const auto& quad_attr = block.face_attributes.get<std::int32_t>("quad");

  // Quads from the runs of triangles.
  std::vector<Quad> quads;
  for (std::size_t t = 0; t < block.triangles.size();) {
    std::size_t e = t;
    while (e < block.triangles.size() && quad_attr[e] == quad_attr[t]) ++e;
    Quad q;
    q.first_tri = t;
    q.tri_count = e - t;
    if (q.tri_count == 2) {
      q.v[0] = block.triangles[t][0];
      q.v[1] = block.triangles[t][1];
      q.v[2] = block.triangles[t][2];
      q.v[3] = block.triangles[t + 1][2];
      const Vec3d& p0 = block.points[static_cast<std::size_t>(q.v[0])];
      const Vec3d n = (block.points[static_cast<std::size_t>(q.v[1])] - p0)
                          .cross(block.points[static_cast<std::size_t>(q.v[2])] - p0);
      n.cwiseAbs().maxCoeff(&q.axis);
      q.side = n[q.axis] > 0 ? 1 : -1;
      q.plane = lat(p0[q.axis]);
    }
    quads.push_back(q);
    t = e;
  }
  const std::size_t nq = quads.size();

  // 1. Regions: union of same-plane quads across shared edges.
  std::vector<std::size_t> parent(nq);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](std::size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  {
    std::vector<std::pair<std::pair<std::int32_t, std::int32_t>, std::size_t>> edges;
    for (std::size_t q = 0; q < nq; ++q) {
      if (quads[q].side == 0) continue;
      for (int c = 0; c < 4; ++c) {
        const std::int32_t a = quads[q].v[c], b = quads[q].v[(c + 1) % 4];
        edges.push_back({{std::min(a, b), std::max(a, b)}, q});
      }
    }
    std::sort(edges.begin(), edges.end());
    for (std::size_t i = 0; i + 1 < edges.size(); ++i) {
      if (edges[i].first != edges[i + 1].first) continue;
      const Quad &a = quads[edges[i].second], &b = quads[edges[i + 1].second];
      if (a.axis == b.axis && a.side == b.side && a.plane == b.plane) {
        const std::size_t ra = find(edges[i].second), rb = find(edges[i + 1].second);
        if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
      }
    }
  }
  std::map<std::size_t, std::vector<std::size_t>> regions; // root → quads
  for (std::size_t q = 0; q < nq; ++q) regions[find(q)].push_back(q);

  // Regions pinched at a point (one lattice point, two vertex copies) stay unmerged.
  const std::size_t nv = block.points.size();
  std::vector<char> mergeable_region(nq, 0);
  for (auto& [root, qs] : regions) {
    if (quads[root].side == 0) continue;
    std::map<std::pair<std::int64_t, std::int64_t>, std::int32_t> at;
    bool ok = true;
    const int u = (quads[root].axis + 1) % 3, w = (quads[root].axis + 2) % 3;
    for (std::size_t q : qs)
      for (int c = 0; c < 4 && ok; ++c) {
        const Vec3d& p = block.points[static_cast<std::size_t>(quads[q].v[c])];
        auto [it, fresh] = at.try_emplace({lat(p[u]), lat(p[w])}, quads[q].v[c]);
        ok = fresh || it->second == quads[q].v[c];
      }
    mergeable_region[root] = ok;
  }

  // 2. Which vertices are kept.
  std::vector<std::vector<std::size_t>> vregions(nv);
  std::vector<int> vquads(nv, 0);
  for (std::size_t q = 0; q < nq; ++q) {
    if (quads[q].side != 0)
      for (int c = 0; c < 4; ++c) ++vquads[static_cast<std::size_t>(quads[q].v[c])];
    const std::size_t r = find(q);
    auto add = [&](std::int32_t v) {
      auto& l = vregions[static_cast<std::size_t>(v)];
      if (std::find(l.begin(), l.end(), r) == l.end()) l.push_back(r);
    };
    if (quads[q].side == 0) {
      for (std::size_t t = quads[q].first_tri; t < quads[q].first_tri + quads[q].tri_count; ++t)
        for (auto v : block.triangles[t]) add(v);
    } else {
      for (int c = 0; c < 4; ++c) add(quads[q].v[c]);
    }
  }
  // Split vertices (several copies at one lattice point) are always kept: removing them on both
  // sheets would join the sheets' edges into one edge with four triangles.
  std::map<std::array<std::int64_t, 3>, int> copies;
  for (std::size_t v = 0; v < nv; ++v) {
    const Vec3d& p = block.points[v];
    ++copies[{lat(p[0]), lat(p[1]), lat(p[2])}];
  }
  std::vector<char> keep(nv, 0);
  for (std::size_t v = 0; v < nv; ++v) {
    const auto& l = vregions[v];
    bool removable = false;
    bool all_merge = true;
    for (auto r : l) all_merge = all_merge && mergeable_region[r];
    all_merge = all_merge && vquads[v] == 4; // a flat disc or a straight crease, no pinch
    const Vec3d& p = block.points[v];
    all_merge = all_merge && copies[{lat(p[0]), lat(p[1]), lat(p[2])}] == 1;
    if (all_merge && l.size() == 1) removable = true;
    if (all_merge && l.size() == 2 && quads[l[0]].axis != quads[l[1]].axis) removable = true;
    keep[v] = !removable;
  }

  // 3a. Rectangles per mergeable region; their corners are kept.
  struct Rect {
    std::size_t region;
    std::int64_t s0, s1, t0, t1; // lattice coordinates on the plane
  };
  std::vector<Rect> rects;
  std::map<std::size_t, std::map<std::pair<std::int64_t, std::int64_t>, std::int32_t>> points_of;
  for (auto& [root, qs] : regions) {
    if (!mergeable_region[root]) continue;
    const int u = (quads[root].axis + 1) % 3, w = (quads[root].axis + 2) % 3;
    auto& pts = points_of[root];
    std::set<std::pair<std::int64_t, std::int64_t>> cells; // (t, s) of each unit square
    for (std::size_t q : qs) {
      std::int64_t smin = INT64_MAX, tmin = INT64_MAX;
      for (int c = 0; c < 4; ++c) {
        const Vec3d& p = block.points[static_cast<std::size_t>(quads[q].v[c])];
        pts[{lat(p[u]), lat(p[w])}] = quads[q].v[c];
        smin = std::min(smin, lat(p[u]));
        tmin = std::min(tmin, lat(p[w]));
      }
      cells.insert({tmin, smin});
    }
    std::set<std::pair<std::int64_t, std::int64_t>> used;
    for (const auto& [t, s] : cells) {
      if (used.count({t, s})) continue;
      std::int64_t s1 = s + 1;
      while (cells.count({t, s1}) && !used.count({t, s1})) ++s1;
      std::int64_t t1 = t + 1;
      for (;; ++t1) {
        bool row = true;
        for (std::int64_t x = s; x < s1 && row; ++x) row = cells.count({t1, x}) && !used.count({t1, x});
        if (!row) break;
      }
      for (std::int64_t y = t; y < t1; ++y)
        for (std::int64_t x = s; x < s1; ++x) used.insert({y, x});
      rects.push_back({root, s, s1, t, t1});
      for (auto c : {std::pair{s, t}, std::pair{s1, t}, std::pair{s1, t1}, std::pair{s, t1}})
        keep[static_cast<std::size_t>(pts.at(c))] = 1;
    }
  }

  // 3b. Triangulate.
  MergedSurface out;
  out.faces_before = static_cast<std::int64_t>(nq);
  out.triangles_before = static_cast<std::int64_t>(block.triangles.size());
  TriMesh& m = out.mesh;
  m.points = block.points;
  auto& poly = m.face_attributes.add<std::int32_t>("polygon", 1, 0);
  std::map<std::size_t, std::int32_t> polygon_id;
  auto pid = [&](std::size_t root) {
    auto [it, fresh] = polygon_id.try_emplace(root, static_cast<std::int32_t>(polygon_id.size()));
    return it->second;
  };
  for (const Rect& r : rects) {
    const Quad& q0 = quads[r.region];
    const int u = (q0.axis + 1) % 3, w = (q0.axis + 2) % 3;
    const auto& pts = points_of[r.region];
    // Boundary lattice points counter-clockwise in (s, t), i.e. about +axis.
    std::vector<std::int32_t> ring;
    auto visit = [&](std::int64_t s, std::int64_t t) {
      const std::int32_t v = pts.at({s, t});
      if (keep[static_cast<std::size_t>(v)]) ring.push_back(v);
    };
    for (std::int64_t s = r.s0; s < r.s1; ++s) visit(s, r.t0);
    for (std::int64_t t = r.t0; t < r.t1; ++t) visit(r.s1, t);
    for (std::int64_t s = r.s1; s > r.s0; --s) visit(s, r.t1);
    for (std::int64_t t = r.t1; t > r.t0; --t) visit(r.s0, t);
    if (q0.side < 0) std::reverse(ring.begin(), ring.end());
    const std::int32_t id = pid(r.region);
    if (ring.size() == 4) {
      m.triangles.push_back({ring[0], ring[1], ring[2]});
      m.triangles.push_back({ring[0], ring[2], ring[3]});
      poly.push_back(id);
      poly.push_back(id);
      continue;
    }
    Vec3d c = Vec3d::Zero();
    c[q0.axis] = double(q0.plane) - 0.5;
    c[u] = 0.5 * double(r.s0 + r.s1) - 0.5;
    c[w] = 0.5 * double(r.t0 + r.t1) - 0.5;
    const auto ci = static_cast<std::int32_t>(m.points.size());
    m.points.push_back(c);
    for (std::size_t i = 0; i < ring.size(); ++i) {
      m.triangles.push_back({ci, ring[i], ring[(i + 1) % ring.size()]});
      poly.push_back(id);
    }
  }
  for (auto& [root, qs] : regions) {
    if (mergeable_region[root]) continue;
    for (std::size_t q : qs) {
      const std::int32_t id = pid(root * 0 + nq + q); // each unmerged quad is its own polygon
      for (std::size_t t = quads[q].first_tri; t < quads[q].first_tri + quads[q].tri_count; ++t) {
        m.triangles.push_back(block.triangles[t]);
        poly.push_back(id);
      }
    }
  }
  out.polygons = static_cast<std::int64_t>(polygon_id.size());

  // Drop removed vertices, map to world, keep the orientation outward.
  std::vector<std::int32_t> remap(m.points.size(), -1);
  std::vector<Vec3d> pts;
  for (auto& f : m.triangles)
    for (auto& v : f) {
      auto& r = remap[static_cast<std::size_t>(v)];
      if (r < 0) {
        r = static_cast<std::int32_t>(pts.size());
        pts.push_back(g.index_to_world(m.points[static_cast<std::size_t>(v)]));
      }
      v = r;
    }
  m.points = std::move(pts);
  if (g.index_to_world_matrix().determinant() < 0)
    for (auto& f : m.triangles) std::swap(f[1], f[2]);
  out.triangles_after = static_cast<std::int64_t>(m.triangles.size());
  return out;
}

} // namespace anatomesh
