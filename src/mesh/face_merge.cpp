#include "anatomesh/mesh/face_merge.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "anatomesh/mesh/multilabel.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <numeric>
#include <set>
#include <unordered_map>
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

// ---- Multi-label: merging the interface complex ------------------------------------------------

namespace anatomesh {
namespace {

/// Union-find over indices.
struct Dsu {
  std::vector<std::size_t> parent;
  explicit Dsu(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  std::size_t find(std::size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::size_t a, std::size_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

struct CxQuad {
  std::array<std::int32_t, 4> v{};        ///< complex vertices (lattice points), any order
  int axis = 0, side = 0;                 ///< normal ∝ side · e_axis in index space
  std::int64_t plane = 0;                 ///< lattice coordinate along `axis`
  std::int32_t high = 0, low = 0;         ///< the two labels
};

} // namespace

template <class T>
MergedMultiLabel merged_multilabel_surfaces(ImageView<const T> labels,
                                            const MultiLabelOptions& options) {
  if (options.connectivity != 6)
    throw ParameterError("merged multi-label surfaces: connectivity " +
                         std::to_string(options.connectivity) +
                         " is not supported (only 6 keeps the per-label surfaces conforming)");
  MultiLabelSurfaces base = multilabel_surfaces(labels, options);
  const ImageGeometry& g = labels.geometry;
  const Mat3d to_index = g.index_to_world_matrix().inverse();
  const TriMesh& cx = base.complex;
  const std::size_t ncv = cx.points.size(), nq = cx.triangles.size() / 2;

  // Lattice coordinates (voxel corners: index + 0.5) of the complex's vertices.
  std::vector<std::array<std::int64_t, 3>> latc(ncv);
  for (std::size_t v = 0; v < ncv; ++v) {
    const Vec3d x = to_index * (cx.points[v] - g.origin);
    latc[v] = {lat(x[0]), lat(x[1]), lat(x[2])};
  }
  const std::int64_t sx = g.size[0] + 3, sy = g.size[1] + 3;
  auto lat_key = [&](const std::array<std::int64_t, 3>& p) {
    return (p[0] + 1) + sx * ((p[1] + 1) + sy * (p[2] + 1));
  };
  std::unordered_map<std::int64_t, std::int32_t> vertex_at;
  vertex_at.reserve(ncv);
  for (std::size_t v = 0; v < ncv; ++v)
    vertex_at.emplace(lat_key(latc[v]), static_cast<std::int32_t>(v));

  // Quads of the complex (triangles 2q, 2q + 1).
  const auto& pair = cx.face_attributes.get<std::int32_t>("labels");
  std::vector<CxQuad> quads(nq);
  for (std::size_t q = 0; q < nq; ++q) {
    CxQuad& Q = quads[q];
    const Tri& t0 = cx.triangles[2 * q];
    const Tri& t1 = cx.triangles[2 * q + 1];
    std::size_t n = 0;
    for (auto v : t0) Q.v[n++] = v;
    for (auto v : t1)
      if (std::find(t0.begin(), t0.end(), v) == t0.end()) Q.v[n++] = v;
    Vec3d p[3];
    for (int c = 0; c < 3; ++c) {
      const auto& l = latc[static_cast<std::size_t>(t0[static_cast<std::size_t>(c)])];
      p[c] = Vec3d(double(l[0]), double(l[1]), double(l[2]));
    }
    const Vec3d nrm = (p[1] - p[0]).cross(p[2] - p[0]);
    nrm.cwiseAbs().maxCoeff(&Q.axis);
    Q.side = nrm[Q.axis] > 0 ? 1 : -1;
    Q.plane = latc[static_cast<std::size_t>(Q.v[0])][static_cast<std::size_t>(Q.axis)];
    Q.high = pair[4 * q];
    Q.low = pair[4 * q + 1];
  }

  // Each per-label surface's vertex copy at each (quad, corner), and copies per lattice point.
  const std::size_t nl = base.surfaces.size();
  std::map<std::int32_t, std::size_t> surface_of;
  for (std::size_t i = 0; i < nl; ++i) surface_of[static_cast<std::int32_t>(base.labels[i])] = i;
  // Quads that cuberille fanned around their centre in a label's surface (midpoints on an edge
  // where the label touches itself) keep that label's own triangles and are never merged.
  std::vector<std::unordered_map<std::size_t, std::array<std::int32_t, 4>>> copy(nl);
  std::vector<std::unordered_map<std::size_t, std::vector<std::size_t>>> fanned(nl);
  std::vector<char> fanned_quad(nq, 0);
  std::vector<char> split_point(ncv, 0); // a lattice point with several copies in some surface
  for (std::size_t i = 0; i < nl; ++i) {
    const TriMesh& s = base.surfaces[i];
    const auto& ifc = s.face_attributes.get<std::int32_t>("interface");
    std::unordered_map<std::size_t, int> count;
    for (auto q : ifc) ++count[static_cast<std::size_t>(q)];
    for (std::size_t f = 0; f < s.triangles.size(); ++f) {
      const auto q = static_cast<std::size_t>(ifc[f]);
      if (count[q] != 2) {
        fanned[i][q].push_back(f);
        fanned_quad[q] = 1;
        continue;
      }
      auto [it, fresh] = copy[i].try_emplace(q);
      if (fresh) it->second.fill(-1);
      for (auto v : s.triangles[f]) {
        const Vec3d x = to_index * (s.points[static_cast<std::size_t>(v)] - g.origin);
        const std::int32_t c = vertex_at.at(lat_key({lat(x[0]), lat(x[1]), lat(x[2])}));
        const auto k = static_cast<std::size_t>(
            std::find(quads[q].v.begin(), quads[q].v.end(), c) - quads[q].v.begin());
        it->second[k] = v;
      }
    }
    std::vector<std::int32_t> first(ncv, -1);
    for (const auto& [q, cs] : copy[i])
      for (std::size_t k = 0; k < 4; ++k) {
        const auto c = static_cast<std::size_t>(quads[q].v[k]);
        if (first[c] < 0) first[c] = cs[k];
        else if (first[c] != cs[k]) split_point[c] = 1;
      }
  }
  auto surfaces_of = [&](const CxQuad& Q) {
    std::vector<std::size_t> r;
    for (std::int32_t l : {Q.high, Q.low}) {
      auto it = surface_of.find(l);
      if (l != 0 && it != surface_of.end()) r.push_back(it->second);
    }
    return r;
  };

  // 1. Regions: quads of one plane, side and label pair that share an edge.
  Dsu dsu(nq);
  {
    std::vector<std::pair<std::pair<std::int32_t, std::int32_t>, std::size_t>> edges;
    edges.reserve(4 * nq);
    for (std::size_t q = 0; q < nq; ++q) {
      const Tri& t0 = cx.triangles[2 * q];
      const Tri& t1 = cx.triangles[2 * q + 1];
      std::vector<std::pair<std::int32_t, std::int32_t>> e;
      for (const Tri* t : {&t0, &t1})
        for (std::size_t c = 0; c < 3; ++c) {
          const std::int32_t a = (*t)[c], b = (*t)[(c + 1) % 3];
          e.push_back({std::min(a, b), std::max(a, b)});
        }
      for (const auto& x : e)
        if (std::count(e.begin(), e.end(), x) == 1) edges.push_back({x, q}); // not the diagonal
    }
    std::sort(edges.begin(), edges.end());
    for (std::size_t i = 0; i < edges.size();) {
      std::size_t e = i;
      while (e < edges.size() && edges[e].first == edges[i].first) ++e;
      for (std::size_t a = i; a < e; ++a)
        for (std::size_t b = a + 1; b < e; ++b) {
          const CxQuad &A = quads[edges[a].second], &B = quads[edges[b].second];
          if (A.axis == B.axis && A.side == B.side && A.plane == B.plane && A.high == B.high &&
              A.low == B.low)
            dsu.unite(edges[a].second, edges[b].second);
        }
      i = e;
    }
  }
  std::map<std::size_t, std::vector<std::size_t>> regions;
  for (std::size_t q = 0; q < nq; ++q) regions[dsu.find(q)].push_back(q);

  // A region merges when, in each per-label surface on its sides, every lattice point of the
  // region has one vertex copy (not pinched where a label touches itself).
  std::map<std::size_t, std::vector<std::unordered_map<std::int32_t, std::int32_t>>> region_copy;
  std::vector<char> mergeable(nq, 0);
  for (const auto& [root, qs] : regions) {
    const auto sfs = surfaces_of(quads[root]);
    std::vector<std::unordered_map<std::int32_t, std::int32_t>> rc(sfs.size());
    bool ok = true;
    for (std::size_t q : qs) ok = ok && !fanned_quad[q];
    for (std::size_t si = 0; si < sfs.size() && ok; ++si)
      for (std::size_t q : qs) {
        const auto& cs = copy[sfs[si]].at(q);
        for (std::size_t k = 0; k < 4 && ok; ++k) {
          auto [it, fresh] = rc[si].try_emplace(quads[q].v[k], cs[k]);
          ok = fresh || it->second == cs[k];
        }
      }
    mergeable[root] = ok;
    if (ok) region_copy.emplace(root, std::move(rc));
  }

  // 2. Vertices kept: all but flat interior points and points inside a straight crease.
  std::vector<int> vquads(ncv, 0);
  std::vector<std::vector<std::size_t>> vregions(ncv);
  for (std::size_t q = 0; q < nq; ++q) {
    const std::size_t r = dsu.find(q);
    for (auto v : quads[q].v) {
      ++vquads[static_cast<std::size_t>(v)];
      auto& l = vregions[static_cast<std::size_t>(v)];
      if (std::find(l.begin(), l.end(), r) == l.end()) l.push_back(r);
    }
  }
  std::vector<char> keep(ncv, 1);
  for (std::size_t v = 0; v < ncv; ++v) {
    const auto& l = vregions[v];
    bool ok = vquads[v] == 4 && !split_point[v];
    for (auto r : l) ok = ok && mergeable[r];
    if (ok && (l.size() == 1 || (l.size() == 2 && quads[l[0]].axis != quads[l[1]].axis)))
      keep[v] = 0;
  }

  // 3. Maximal rectangles per mergeable region; their corners are kept.
  struct Rect {
    std::size_t region;
    std::int64_t s0, s1, t0, t1;
  };
  std::vector<Rect> rects;
  std::map<std::size_t, std::map<std::pair<std::int64_t, std::int64_t>, std::int32_t>> points_of;
  for (const auto& [root, qs] : regions) {
    if (!mergeable[root]) continue;
    const int u = (quads[root].axis + 1) % 3, w = (quads[root].axis + 2) % 3;
    auto& pts = points_of[root];
    std::set<std::pair<std::int64_t, std::int64_t>> cells;
    for (std::size_t q : qs) {
      std::int64_t smin = INT64_MAX, tmin = INT64_MAX;
      for (auto v : quads[q].v) {
        const auto& l = latc[static_cast<std::size_t>(v)];
        pts[{l[static_cast<std::size_t>(u)], l[static_cast<std::size_t>(w)]}] = v;
        smin = std::min(smin, l[static_cast<std::size_t>(u)]);
        tmin = std::min(tmin, l[static_cast<std::size_t>(w)]);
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
        for (std::int64_t x = s; x < s1 && row; ++x)
          row = cells.count({t1, x}) && !used.count({t1, x});
        if (!row) break;
      }
      for (std::int64_t y = t; y < t1; ++y)
        for (std::int64_t x = s; x < s1; ++x) used.insert({y, x});
      rects.push_back({root, s, s1, t, t1});
      for (auto c : {std::pair{s, t}, std::pair{s1, t}, std::pair{s1, t1}, std::pair{s, t1}})
        keep[static_cast<std::size_t>(pts.at(c))] = 1;
    }
  }

  // 4. The merged complex. Vertices ≥ ncv are rectangle centres. Each triangle remembers where
  //    its per-label copies come from: a merged region, or one unmerged quad.
  struct Face {
    Tri v;
    std::size_t region;  ///< region root (merged) …
    std::int64_t quad;   ///< … or the unmerged quad (−1 when merged)
    std::int32_t polygon;
  };
  std::vector<Face> faces;
  std::vector<Vec3d> centres;
  std::map<std::size_t, std::int32_t> polygon_id;
  auto pid = [&](std::size_t key) {
    return polygon_id.try_emplace(key, static_cast<std::int32_t>(polygon_id.size())).first->second;
  };
  for (const Rect& r : rects) {
    const CxQuad& q0 = quads[r.region];
    const int u = (q0.axis + 1) % 3, w = (q0.axis + 2) % 3;
    const auto& pts = points_of[r.region];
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
      faces.push_back({{ring[0], ring[1], ring[2]}, r.region, -1, id});
      faces.push_back({{ring[0], ring[2], ring[3]}, r.region, -1, id});
      continue;
    }
    Vec3d c;
    c[q0.axis] = double(q0.plane) - 0.5;
    c[u] = 0.5 * double(r.s0 + r.s1) - 0.5;
    c[w] = 0.5 * double(r.t0 + r.t1) - 0.5;
    const auto ci = static_cast<std::int32_t>(ncv + centres.size());
    centres.push_back(g.index_to_world(c));
    for (std::size_t i = 0; i < ring.size(); ++i)
      faces.push_back({{ci, ring[i], ring[(i + 1) % ring.size()]}, r.region, -1, id});
  }
  for (const auto& [root, qs] : regions) {
    if (mergeable[root]) continue;
    for (std::size_t q : qs) {
      const std::int32_t id = pid(nq + q);
      for (std::size_t t : {2 * q, 2 * q + 1})
        faces.push_back({cx.triangles[t], root, static_cast<std::int64_t>(q), id});
    }
  }

  MergedMultiLabel out;
  out.faces_before = static_cast<std::int64_t>(nq);
  out.triangles_before = static_cast<std::int64_t>(cx.triangles.size());
  out.polygons = static_cast<std::int64_t>(polygon_id.size());
  out.triangles_after = static_cast<std::int64_t>(faces.size());
  auto point = [&](std::int32_t v) -> const Vec3d& {
    const auto i = static_cast<std::size_t>(v);
    return i < ncv ? cx.points[i] : centres[i - ncv];
  };
  {
    TriMesh m;
    std::vector<std::int32_t> remap(ncv + centres.size(), -1);
    auto& lab = m.face_attributes.add<std::int32_t>("labels", 2, 0);
    auto& poly = m.face_attributes.add<std::int32_t>("polygon", 1, 0);
    for (const Face& f : faces) {
      Tri t;
      for (std::size_t k = 0; k < 3; ++k) {
        auto& r = remap[static_cast<std::size_t>(f.v[k])];
        if (r < 0) {
          r = static_cast<std::int32_t>(m.points.size());
          m.points.push_back(point(f.v[k]));
        }
        t[k] = r;
      }
      m.triangles.push_back(t);
      lab.push_back(quads[f.region].high);
      lab.push_back(quads[f.region].low);
      poly.push_back(f.polygon);
    }
    out.surfaces.complex = std::move(m);
  }

  // 5. Per-label surfaces from the merged complex's triangles, with each label's vertex copies.
  out.surfaces.labels = base.labels;
  for (std::size_t i = 0; i < nl; ++i) {
    const auto L = static_cast<std::int32_t>(base.labels[i]);
    const TriMesh& src = base.surfaces[i];
    TriMesh m;
    std::vector<std::int32_t> remap(src.points.size(), -1);
    std::unordered_map<std::int32_t, std::int32_t> centre_remap;
    auto& lab = m.face_attributes.add<std::int32_t>("labels", 2, 0);
    auto& poly = m.face_attributes.add<std::int32_t>("polygon", 1, 0);
    auto add_point = [&](std::int32_t src_v) {
      auto& r = remap[static_cast<std::size_t>(src_v)];
      if (r < 0) {
        r = static_cast<std::int32_t>(m.points.size());
        m.points.push_back(src.points[static_cast<std::size_t>(src_v)]);
      }
      return r;
    };
    for (const Face& f : faces) {
      const CxQuad& Q = quads[f.region];
      if (Q.high != L && Q.low != L) continue;
      if (f.quad >= 0 && fanned[i].count(static_cast<std::size_t>(f.quad))) {
        // This label's own fan, once (at the quad's first complex triangle).
        const auto q = static_cast<std::size_t>(f.quad);
        if (&f != &faces.front() && (&f - 1)->quad == f.quad) continue;
        for (std::size_t st : fanned[i].at(q)) {
          Tri t;
          for (std::size_t k = 0; k < 3; ++k) t[k] = add_point(src.triangles[st][k]);
          m.triangles.push_back(t);
          lab.push_back(L);
          lab.push_back(Q.high == L ? Q.low : Q.high);
          poly.push_back(f.polygon);
        }
        continue;
      }
      Tri t;
      for (std::size_t k = 0; k < 3; ++k) {
        const std::int32_t v = f.v[k];
        if (static_cast<std::size_t>(v) >= ncv) {
          auto [it, fresh] = centre_remap.try_emplace(v, static_cast<std::int32_t>(m.points.size()));
          if (fresh) m.points.push_back(point(v));
          t[k] = it->second;
        } else if (f.quad >= 0) {
          const auto q = static_cast<std::size_t>(f.quad);
          const auto c = static_cast<std::size_t>(
              std::find(quads[q].v.begin(), quads[q].v.end(), v) - quads[q].v.begin());
          t[k] = add_point(copy[i].at(q)[c]);
        } else {
          const auto sfs = surfaces_of(Q);
          const std::size_t si = static_cast<std::size_t>(
              std::find(sfs.begin(), sfs.end(), i) - sfs.begin());
          t[k] = add_point(region_copy.at(f.region)[si].at(v));
        }
      }
      if (Q.low == L) std::swap(t[1], t[2]); // out of L: the complex points from high into low
      m.triangles.push_back(t);
      lab.push_back(L);
      lab.push_back(Q.high == L ? Q.low : Q.high);
      poly.push_back(f.polygon);
    }
    out.surfaces.surfaces.push_back(std::move(m));
  }
  return out;
}

template MergedMultiLabel merged_multilabel_surfaces<std::uint8_t>(ImageView<const std::uint8_t>,
                                                                   const MultiLabelOptions&);
template MergedMultiLabel merged_multilabel_surfaces<std::int16_t>(ImageView<const std::int16_t>,
                                                                   const MultiLabelOptions&);
template MergedMultiLabel merged_multilabel_surfaces<std::uint16_t>(
    ImageView<const std::uint16_t>, const MultiLabelOptions&);
template MergedMultiLabel merged_multilabel_surfaces<std::int32_t>(ImageView<const std::int32_t>,
                                                                   const MultiLabelOptions&);

} // namespace anatomesh
