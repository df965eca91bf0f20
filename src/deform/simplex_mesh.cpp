#include "anatomesh/deform/simplex_mesh.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include "deform/detail/internal_forces.hpp"
#include "deform/detail/simd2.hpp"
#include "deform/detail/simplex_math.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>

namespace anatomesh {
namespace {

std::uint64_t edge_key(std::int32_t u, std::int32_t v) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(u)) << 32) |
         static_cast<std::uint32_t>(v);
}

} // namespace

SimplexMesh SimplexMesh::dual_of(const TriMesh& tri) {
  if (tri.triangles.empty()) throw TopologyError("simplex mesh: the triangle mesh is empty");
  tri.validate("simplex mesh input");
  const auto nt = static_cast<std::int32_t>(tri.triangles.size());
  const auto nv = static_cast<std::int32_t>(tri.points.size());

  // Directed edge → owning triangle, by sorting (u, v) keys.
  std::vector<std::pair<std::uint64_t, std::int32_t>> dir;
  dir.reserve(static_cast<std::size_t>(nt) * 3);
  for (std::int32_t t = 0; t < nt; ++t) {
    const auto& f = tri.triangles[static_cast<std::size_t>(t)];
    for (int k = 0; k < 3; ++k) dir.emplace_back(edge_key(f[k], f[(k + 1) % 3]), t);
  }
  std::sort(dir.begin(), dir.end());
  for (std::size_t i = 1; i < dir.size(); ++i)
    if (dir[i].first == dir[i - 1].first)
      throw TopologyError("simplex mesh: the triangle mesh is non-manifold or inconsistently "
                          "oriented (a directed edge is used twice)");
  auto owner = [&](std::int32_t u, std::int32_t v) -> std::int32_t {
    auto it = std::lower_bound(dir.begin(), dir.end(), std::make_pair(edge_key(u, v), INT32_MIN));
    if (it == dir.end() || it->first != edge_key(u, v))
      throw TopologyError("simplex mesh: the triangle mesh is not closed (edge " +
                          std::to_string(u) + "-" + std::to_string(v) + " has one triangle)");
    return it->second;
  };

  SimplexMesh s;
  s.points.resize(static_cast<std::size_t>(nt));
  s.neighbors.resize(static_cast<std::size_t>(nt));
  s.face_of.resize(static_cast<std::size_t>(nt));
  for (std::int32_t t = 0; t < nt; ++t) {
    const auto& f = tri.triangles[static_cast<std::size_t>(t)];
    s.points[static_cast<std::size_t>(t)] =
        (tri.points[static_cast<std::size_t>(f[0])] + tri.points[static_cast<std::size_t>(f[1])] +
         tri.points[static_cast<std::size_t>(f[2])]) /
        3.0;
    // Neighbour across edge (a, b) owns the directed edge (b, a).
    s.neighbors[static_cast<std::size_t>(t)] = {owner(f[1], f[0]), owner(f[2], f[1]),
                                                owner(f[0], f[2])};
  }

  // Faces: one per referenced triangle vertex, the CCW ring of triangles around it.
  std::vector<std::int32_t> incidence(static_cast<std::size_t>(nv), 0);
  std::vector<std::int32_t> some_triangle(static_cast<std::size_t>(nv), -1);
  for (std::int32_t t = 0; t < nt; ++t)
    for (auto v : tri.triangles[static_cast<std::size_t>(t)]) {
      ++incidence[static_cast<std::size_t>(v)];
      some_triangle[static_cast<std::size_t>(v)] = t;
    }
  std::vector<std::int32_t> face_id(static_cast<std::size_t>(nv), -1);
  s.face_offsets.push_back(0);
  auto corner_of = [&](std::int32_t t, std::int32_t v) {
    const auto& f = tri.triangles[static_cast<std::size_t>(t)];
    return f[0] == v ? 0 : (f[1] == v ? 1 : 2);
  };
  for (std::int32_t v = 0; v < nv; ++v) {
    const std::int32_t start = some_triangle[static_cast<std::size_t>(v)];
    if (start < 0) continue; // unreferenced vertex
    face_id[static_cast<std::size_t>(v)] = static_cast<std::int32_t>(s.face_offsets.size() - 1);
    std::int32_t t = start;
    std::int32_t count = 0;
    do {
      s.face_vertices.push_back(t);
      ++count;
      if (count > incidence[static_cast<std::size_t>(v)]) break;
      const auto& f = tri.triangles[static_cast<std::size_t>(t)];
      const int j = corner_of(t, v);
      t = owner(v, f[static_cast<std::size_t>((j + 2) % 3)]);
    } while (t != start);
    if (count != incidence[static_cast<std::size_t>(v)])
      throw TopologyError("simplex mesh: triangle vertex " + std::to_string(v) +
                          " is non-manifold (its triangles form more than one fan)");
    if (count < 3)
      throw TopologyError("simplex mesh: triangle vertex " + std::to_string(v) +
                          " has fewer than 3 triangles");
    s.face_offsets.push_back(static_cast<std::int32_t>(s.face_vertices.size()));
  }
  for (std::int32_t t = 0; t < nt; ++t) {
    const auto& f = tri.triangles[static_cast<std::size_t>(t)];
    s.face_of[static_cast<std::size_t>(t)] = {face_id[static_cast<std::size_t>(f[1])],
                                              face_id[static_cast<std::size_t>(f[2])],
                                              face_id[static_cast<std::size_t>(f[0])]};
  }
  return s;
}

void SimplexMesh::validate() const {
  const auto n = static_cast<std::int32_t>(points.size());
  if (neighbors.size() != points.size() || face_of.size() != points.size())
    throw TopologyError("simplex mesh: array sizes differ");
  if (face_offsets.empty() || face_offsets.front() != 0 ||
      face_offsets.back() != static_cast<std::int32_t>(face_vertices.size()))
    throw TopologyError("simplex mesh: face offsets are inconsistent");
  for (std::int32_t i = 0; i < n; ++i) {
    const auto& nb = neighbors[static_cast<std::size_t>(i)];
    for (int k = 0; k < 3; ++k) {
      const auto j = nb[static_cast<std::size_t>(k)];
      if (j < 0 || j >= n || j == i)
        throw TopologyError("simplex mesh: vertex " + std::to_string(i) + " has a bad neighbour");
      const auto& nbj = neighbors[static_cast<std::size_t>(j)];
      if (std::count(nbj.begin(), nbj.end(), i) != 1)
        throw TopologyError("simplex mesh: neighbour relation of vertex " + std::to_string(i) +
                            " is not symmetric");
    }
    if (nb[0] == nb[1] || nb[1] == nb[2] || nb[0] == nb[2])
      throw TopologyError("simplex mesh: vertex " + std::to_string(i) + " repeats a neighbour");
    for (int k = 0; k < 3; ++k) {
      const auto fidx = face_of[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)];
      if (fidx < 0 || static_cast<std::size_t>(fidx) >= face_count())
        throw TopologyError("simplex mesh: vertex " + std::to_string(i) + " has a bad face");
      auto cyc = face(static_cast<std::size_t>(fidx));
      auto it = std::find(cyc.begin(), cyc.end(), i);
      if (it == cyc.end())
        throw TopologyError("simplex mesh: face " + std::to_string(fidx) + " misses vertex " +
                            std::to_string(i));
      const std::size_t p = static_cast<std::size_t>(it - cyc.begin());
      const auto succ = cyc[(p + 1) % cyc.size()];
      const auto pred = cyc[(p + cyc.size() - 1) % cyc.size()];
      if (succ != nb[static_cast<std::size_t>(k)] || pred != nb[static_cast<std::size_t>((k + 1) % 3)])
        throw TopologyError("simplex mesh: face " + std::to_string(fidx) +
                            " is not consistent with the neighbour order of vertex " +
                            std::to_string(i));
    }
  }
  if (2 * edge_count() != 3 * vertex_count())
    throw TopologyError("simplex mesh: 2E != 3V");
}

TriMesh SimplexMesh::to_triangles() const {
  TriMesh out;
  out.points = points;
  out.points.reserve(points.size() + face_count());
  for (std::size_t f = 0; f < face_count(); ++f) {
    auto cyc = face(f);
    Vec3d c = Vec3d::Zero();
    for (auto v : cyc) c += points[static_cast<std::size_t>(v)];
    c /= static_cast<double>(cyc.size());
    const auto ci = static_cast<std::int32_t>(out.points.size());
    out.points.push_back(c);
    for (std::size_t k = 0; k < cyc.size(); ++k)
      out.triangles.push_back({ci, cyc[k], cyc[(k + 1) % cyc.size()]});
  }
  return out;
}

SimplexMesh SimplexMesh::permuted(std::span<const std::int32_t> order) const {
  const std::size_t n = vertex_count();
  if (order.size() != n)
    throw ParameterError("vertex order: " + std::to_string(order.size()) + " entries for " +
                         std::to_string(n) + " vertices");
  std::vector<std::int32_t> rank(n, -1); // old number -> new
  for (std::size_t j = 0; j < n; ++j) {
    const std::int32_t o = order[j];
    if (o < 0 || static_cast<std::size_t>(o) >= n || rank[static_cast<std::size_t>(o)] >= 0)
      throw ParameterError("vertex order: not a permutation of the vertices (entry " +
                           std::to_string(j) + " is " + std::to_string(o) + ")");
    rank[static_cast<std::size_t>(o)] = static_cast<std::int32_t>(j);
  }
  const auto renumber = [&](std::int32_t v) {
    if (v < 0 || static_cast<std::size_t>(v) >= n)
      throw TopologyError("simplex mesh: vertex index " + std::to_string(v) + " out of range");
    return rank[static_cast<std::size_t>(v)];
  };
  if (neighbors.size() != n || face_of.size() != n)
    throw TopologyError("simplex mesh: neighbour or face tables do not match the vertex count");
  SimplexMesh r;
  r.points.resize(n);
  r.neighbors.resize(n);
  r.face_of.resize(n);
  for (std::size_t j = 0; j < n; ++j) {
    const auto o = static_cast<std::size_t>(order[j]);
    r.points[j] = points[o];
    for (std::size_t k = 0; k < 3; ++k)
      r.neighbors[j][k] = renumber(neighbors[o][k]);
    r.face_of[j] = face_of[o];
  }
  r.face_offsets = face_offsets;
  r.face_vertices.resize(face_vertices.size());
  for (std::size_t k = 0; k < face_vertices.size(); ++k)
    r.face_vertices[k] = renumber(face_vertices[k]);
  return r;
}

std::vector<std::int32_t> order_along(const SimplexMesh& mesh, const Vec3d& axis) {
  const std::size_t n = mesh.vertex_count();
  std::vector<double> key(n);
  for (std::size_t i = 0; i < n; ++i)
    key[i] = mesh.points[i].dot(axis);
  std::vector<std::int32_t> order(n);
  for (std::size_t i = 0; i < n; ++i)
    order[i] = static_cast<std::int32_t>(i);
  // NaN keys (a point with NaN coordinates) sort last, so that the order stays strict and weak
  const auto less = [&](std::int32_t a, std::int32_t b) {
    const double ka = key[static_cast<std::size_t>(a)], kb = key[static_cast<std::size_t>(b)];
    const bool na = std::isnan(ka), nb = std::isnan(kb);
    if (na || nb) return !na && nb;
    return ka < kb;
  };
  std::stable_sort(order.begin(), order.end(), less);
  return order;
}

TriMesh SimplexMesh::dual_triangles() const {
  TriMesh out;
  out.points.resize(face_count());
  for (std::size_t f = 0; f < face_count(); ++f) {
    auto cyc = face(f);
    Vec3d c = Vec3d::Zero();
    for (auto v : cyc) c += points[static_cast<std::size_t>(v)];
    out.points[f] = c / static_cast<double>(cyc.size());
  }
  out.triangles.reserve(points.size());
  for (const auto& fo : face_of) out.triangles.push_back({fo[2], fo[0], fo[1]});
  return out;
}

SimplexMesh SimplexMesh::refined() const {
  const TriMesh t = dual_triangles();
  TriMesh out;
  out.points = t.points;
  std::vector<std::pair<std::uint64_t, std::int32_t>> mids; // sorted edge key → midpoint id
  mids.reserve(t.triangles.size() * 3);
  for (const auto& f : t.triangles)
    for (int k = 0; k < 3; ++k) {
      const auto a = std::min(f[k], f[(k + 1) % 3]), b = std::max(f[k], f[(k + 1) % 3]);
      mids.emplace_back(edge_key(a, b), -1);
    }
  std::sort(mids.begin(), mids.end());
  mids.erase(std::unique(mids.begin(), mids.end()), mids.end());
  for (auto& [key, id] : mids) {
    id = static_cast<std::int32_t>(out.points.size());
    const auto a = static_cast<std::size_t>(key >> 32), b = static_cast<std::size_t>(key & 0xffffffffu);
    out.points.push_back(0.5 * (t.points[a] + t.points[b]));
  }
  auto mid = [&](std::int32_t u, std::int32_t v) {
    const auto key = edge_key(std::min(u, v), std::max(u, v));
    return std::lower_bound(mids.begin(), mids.end(), std::make_pair(key, INT32_MIN))->second;
  };
  out.triangles.reserve(t.triangles.size() * 4);
  for (const auto& f : t.triangles) {
    const auto ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
    out.triangles.push_back({f[0], ab, ca});
    out.triangles.push_back({f[1], bc, ab});
    out.triangles.push_back({f[2], ca, bc});
    out.triangles.push_back({ab, bc, ca});
  }
  return dual_of(out);
}

void SimplexGeometry::resize(std::size_t n) {
  normal.resize(n);
  eps.resize(n);
  center.resize(n);
  foot.resize(n);
  r.resize(n);
  h.resize(n);
  d.resize(n);
  phi.resize(n);
  H.resize(n);
}

namespace detail {
void geometry_range_scalar(const SimplexMesh& m, SimplexGeometry& g, std::int64_t b,
                           std::int64_t e) {
  for (std::int64_t ii = b; ii < e; ++ii) {
    const auto i = static_cast<std::size_t>(ii);
    const auto& nb = m.neighbors[i];
    const Vec3d& P = m.points[i];
    const Vec3d& a = m.points[static_cast<std::size_t>(nb[0])];
    const Vec3d& bb = m.points[static_cast<std::size_t>(nb[1])];
    const Vec3d& c = m.points[static_cast<std::size_t>(nb[2])];
    const Vec3d u = bb - a, v = c - a, w = u.cross(v);
    const double w2 = w.squaredNorm();
    const double scale2 = std::max(u.squaredNorm(), v.squaredNorm());
    if (!(w2 > 1e-24 * scale2 * scale2)) { // collinear neighbours
      g.normal[i] = Vec3d::Zero();
      g.eps[i] = Vec3d::Constant(1.0 / 3.0);
      g.center[i] = (a + bb + c) / 3.0;
      g.foot[i] = g.center[i];
      g.r[i] = g.h[i] = g.d[i] = g.phi[i] = g.H[i] = 0.0;
      continue;
    }
    // The circumcentre and the metric parameters from cross products (signed areas). The
    // cheaper Gram system of (u, v) was tried: it rounds differently (it cancels on skinny
    // neighbour triangles), and the adaptive segmentation of the real T1 then took other
    // refinement decisions (Dice 0.900 instead of 0.910), so the robust form stays.
    // Reciprocals taken once and multiplied (4 divisions a vertex instead of 15: the pass is
    // bound by the divider).
    const double wn = std::sqrt(w2);
    const double inv_wn = 1.0 / wn, inv_2w2 = 0.5 / w2;
    const Vec3d nrm = w * inv_wn;
    const Vec3d C = a + (u.squaredNorm() * v.cross(w) + v.squaredNorm() * w.cross(u)) * inv_2w2;
    const double r = (C - a).norm();
    const double h = (P - a).dot(nrm);
    const Vec3d F = P - h * nrm;
    const double d = (F - C).norm();
    const double e1 = nrm.dot((c - bb).cross(F - bb)) * inv_wn;
    const double e2 = nrm.dot((a - c).cross(F - c)) * inv_wn;
    const double e3 = 1.0 - e1 - e2;
    const double Y = 2.0 * r * h, X = r * r - d * d - h * h;
    const double phi = detail::simplex_atan2(Y, X); // series for small angles
    const double len = std::sqrt(X * X + Y * Y); // sin φ = Y / len: no sin() call
    g.normal[i] = nrm;
    g.center[i] = C;
    g.foot[i] = F;
    g.eps[i] = Vec3d(e1, e2, e3);
    g.r[i] = r;
    g.h[i] = h;
    g.d[i] = d;
    g.phi[i] = phi;
    g.H[i] = len > 0 ? Y / (len * r) : 0.0;
  }
}

#if defined(__SSE2__)
namespace {
using namespace simd2;

/// The results of one pair of vertices, lane k for vertex i + k.
struct Geometry2 {
  V2 normal, center, foot, eps;
  D2 r, h, d, phi, H;
  int ok; // bit k set: lane k is valid (not degenerate, φ from the series)
};

template <int k> inline void store_vertex(SimplexGeometry& g, std::size_t i, const Geometry2& q) {
  store_lane<k>(g.normal[i], q.normal);
  store_lane<k>(g.center[i], q.center);
  store_lane<k>(g.foot[i], q.foot);
  store_lane<k>(g.eps[i], q.eps);
  store_lane<k>(g.r[i], q.r);
  store_lane<k>(g.h[i], q.h);
  store_lane<k>(g.d[i], q.d);
  store_lane<k>(g.phi[i], q.phi);
  store_lane<k>(g.H[i], q.H);
}

/// simplex_atan2's series t·p(t²), t = y/x, in the same operation order; valid where the
/// caller's mask (x > 0 and |y| ≤ x/8) holds.
inline D2 atan_series(D2 y, D2 x) {
  const D2 t = _mm_div_pd(y, x), z = _mm_mul_pd(t, t), z2 = _mm_mul_pd(z, z),
           z4 = _mm_mul_pd(z2, z2);
  const D2 p01 = _mm_sub_pd(splat(1.0), _mm_mul_pd(z, splat(1.0 / 3.0)));
  const D2 p23 = _mm_sub_pd(splat(1.0 / 5.0), _mm_mul_pd(z, splat(1.0 / 7.0)));
  const D2 p45 = _mm_sub_pd(splat(1.0 / 9.0), _mm_mul_pd(z, splat(1.0 / 11.0)));
  const D2 p67 = _mm_sub_pd(splat(1.0 / 13.0), _mm_mul_pd(z, splat(1.0 / 15.0)));
  const D2 lo = _mm_add_pd(p01, _mm_mul_pd(z2, p23));
  const D2 hi = _mm_add_pd(_mm_add_pd(p45, _mm_mul_pd(z2, p67)), _mm_mul_pd(z4, splat(1.0 / 17.0)));
  return _mm_mul_pd(t, _mm_add_pd(lo, _mm_mul_pd(z4, hi)));
}

/// geometry_range_scalar's non-degenerate branch for the vertices i and i + 1.
inline Geometry2 geometry_pair(const SimplexMesh& m, std::size_t i) {
  const auto& n0 = m.neighbors[i];
  const auto& n1 = m.neighbors[i + 1];
  auto pt = [&](std::int32_t j) -> const Vec3d& { return m.points[static_cast<std::size_t>(j)]; };
  const V2 P = load2(m.points[i], m.points[i + 1]);
  const V2 a = load2(pt(n0[0]), pt(n1[0]));
  const V2 b = load2(pt(n0[1]), pt(n1[1]));
  const V2 c = load2(pt(n0[2]), pt(n1[2]));
  const V2 u = b - a, v = c - a, w = cross(u, v);
  const D2 w2 = squared_norm(w), u2 = squared_norm(u), v2 = squared_norm(v);
  // std::max(u2, v2) is (u2 < v2 ? v2 : u2), which is maxpd(v2, u2), NaN included.
  const D2 scale2 = _mm_max_pd(v2, u2);
  const D2 regular = _mm_cmpgt_pd(w2, _mm_mul_pd(_mm_mul_pd(splat(1e-24), scale2), scale2));

  Geometry2 q;
  const D2 wn = _mm_sqrt_pd(w2);
  const D2 inv_wn = _mm_div_pd(splat(1.0), wn), inv_2w2 = _mm_div_pd(splat(0.5), w2);
  q.normal = inv_wn * w;
  const V2& nrm = q.normal;
  q.center = a + inv_2w2 * (u2 * cross(v, w) + v2 * cross(w, u));
  const V2& C = q.center;
  q.r = _mm_sqrt_pd(squared_norm(C - a));
  q.h = dot(P - a, nrm);
  q.foot = P - q.h * nrm;
  const V2& F = q.foot;
  q.d = _mm_sqrt_pd(squared_norm(F - C));
  const D2 e1 = _mm_mul_pd(dot(nrm, cross(c - b, F - b)), inv_wn);
  const D2 e2 = _mm_mul_pd(dot(nrm, cross(a - c, F - c)), inv_wn);
  q.eps = {e1, e2, _mm_sub_pd(_mm_sub_pd(splat(1.0), e1), e2)};
  const D2 Y = _mm_mul_pd(_mm_mul_pd(splat(2.0), q.r), q.h);
  const D2 X = _mm_sub_pd(_mm_sub_pd(_mm_mul_pd(q.r, q.r), _mm_mul_pd(q.d, q.d)),
                          _mm_mul_pd(q.h, q.h));
  const D2 abs_y = _mm_andnot_pd(splat(-0.0), Y);
  const D2 series = _mm_and_pd(_mm_cmpgt_pd(X, _mm_setzero_pd()),
                               _mm_cmple_pd(abs_y, _mm_mul_pd(splat(0.125), X)));
  q.phi = atan_series(Y, X);
  const D2 len = _mm_sqrt_pd(_mm_add_pd(_mm_mul_pd(X, X), _mm_mul_pd(Y, Y)));
  q.H = _mm_and_pd(_mm_cmpgt_pd(len, _mm_setzero_pd()), _mm_div_pd(Y, _mm_mul_pd(len, q.r)));
  q.ok = _mm_movemask_pd(_mm_and_pd(regular, series));
  return q;
}
} // namespace

void geometry_range(const SimplexMesh& m, SimplexGeometry& g, std::int64_t b, std::int64_t e) {
  std::int64_t ii = b;
  for (; ii + 1 < e; ii += 2) {
    const auto i = static_cast<std::size_t>(ii);
    const Geometry2 q = geometry_pair(m, i);
    // A lane whose neighbours are collinear or whose angle needs libm's atan2 takes the scalar
    // code, which computes the same values as the lane wherever the lane is valid. A NaN or
    // infinite coordinate turns w2 or X into a NaN or ±∞ that fails these tests too, so NaNs
    // (whose payloads could depend on operand order) always come from the scalar code.
    if (q.ok & 1) store_vertex<0>(g, i, q);
    else geometry_range_scalar(m, g, ii, ii + 1);
    if (q.ok & 2) store_vertex<1>(g, i + 1, q);
    else geometry_range_scalar(m, g, ii + 1, ii + 2);
  }
  if (ii < e) geometry_range_scalar(m, g, ii, e); // odd tail
}
#else
void geometry_range(const SimplexMesh& m, SimplexGeometry& g, std::int64_t b, std::int64_t e) {
  geometry_range_scalar(m, g, b, e);
}
#endif
} // namespace detail

void compute_geometry(const SimplexMesh& m, SimplexGeometry& g) {
  const auto n = static_cast<std::int64_t>(m.vertex_count());
  g.resize(static_cast<std::size_t>(n));
  parallel_for(0, n, 1024, [&](std::int64_t b, std::int64_t e) { detail::geometry_range(m, g, b, e); });
}

SimplexGeometry compute_geometry(const SimplexMesh& mesh) {
  SimplexGeometry g;
  compute_geometry(mesh, g);
  return g;
}

double simplex_height(double r, double d, double phi) {
  double s = 0, c = 0;
  detail::simplex_sincos(phi, s, c);
  return detail::simplex_height_sc(r, d, s, c);
}

Vec3d simplex_reconstruct(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& eps,
                          double phi) {
  const Vec3d u = b - a, v = c - a, w = u.cross(v);
  const double w2 = w.squaredNorm();
  const Vec3d nrm = w / std::sqrt(w2);
  const Vec3d C = a + (u.squaredNorm() * v.cross(w) + v.squaredNorm() * w.cross(u)) / (2.0 * w2);
  const double r = (C - a).norm();
  const Vec3d F = eps[0] * a + eps[1] * b + eps[2] * c;
  const double d = (F - C).norm();
  return F + simplex_height(r, d, phi) * nrm;
}

} // namespace anatomesh
