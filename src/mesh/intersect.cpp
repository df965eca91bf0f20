#include "anatomesh/mesh/intersect.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/distance.hpp" // Box3

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <string>

namespace anatomesh {
namespace {

int sgn(double x) { return (x > 0) - (x < 0); }

// ---- Exact orientation predicates (floating-point filter, then expansion arithmetic) ----------
// An expansion is a sum of doubles of increasing magnitude whose binary digits do not overlap
// (Shewchuk 1997, "Adaptive precision floating-point arithmetic and fast robust geometric
// predicates"); its sign is the sign of its largest non-zero component.

/// x + y = s + e exactly (Knuth's two-sum).
inline void two_sum(double x, double y, double& s, double& e) {
  s = x + y;
  const double bv = s - x;
  e = (x - (s - bv)) + (y - bv);
}

/// x · y = p + e exactly (fused multiply-add).
inline void two_prod(double x, double y, double& p, double& e) {
  p = x * y;
  e = std::fma(x, y, -p);
}

/// Exact running sum of doubles as a zero-free non-overlapping expansion (Grow-Expansion).
struct Expansion {
  std::vector<double> h;
  void add(double b) {
    if (b == 0) return;
    std::size_t k = 0;
    double q = b;
    for (double hi : h) {
      double s, e;
      two_sum(q, hi, s, e);
      q = s;
      if (e != 0) h[k++] = e;
    }
    h.resize(k);
    if (q != 0) h.push_back(q);
  }
  /// Adds the exact product x · y · z (four doubles).
  void add_product(double x, double y, double z, int sign) {
    double p, e, p1, e1, p2, e2;
    two_prod(x, y, p, e);
    two_prod(p, z, p1, e1);
    two_prod(e, z, p2, e2);
    add(sign * e2);
    add(sign * e1);
    add(sign * p2);
    add(sign * p1);
  }
  int sign() const { return h.empty() ? 0 : sgn(h.back()); }
};

/// Exact sign of det[b − a; c − a; d − a] = ((b − a) × (c − a)) · (d − a), from the exact
/// differences (two doubles each) expanded into 6 × 8 triple products.
int orient3_exact(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
  double u[3][2], v[3][2], w[3][2]; // [axis][hi, lo]
  for (int k = 0; k < 3; ++k) {
    two_sum(b[k], -a[k], u[k][0], u[k][1]);
    two_sum(c[k], -a[k], v[k][0], v[k][1]);
    two_sum(d[k], -a[k], w[k][0], w[k][1]);
  }
  // det = Σ over permutations (i, j, k) of (0, 1, 2): sign · u_i · v_j · w_k
  static constexpr int perm[6][4] = {{0, 1, 2, 1}, {1, 2, 0, 1}, {2, 0, 1, 1},
                                     {0, 2, 1, -1}, {1, 0, 2, -1}, {2, 1, 0, -1}};
  Expansion sum;
  sum.h.reserve(64);
  for (const auto& p : perm)
    for (int x = 0; x < 2; ++x)
      for (int y = 0; y < 2; ++y)
        for (int z = 0; z < 2; ++z)
          sum.add_product(u[p[0]][x], v[p[1]][y], w[p[2]][z], p[3]);
  return sum.sign();
}

/// Sign of ((b − a) × (c − a)) · (d − a), exact: the double evaluation is trusted when its
/// magnitude exceeds a forward error bound (Shewchuk's orient3d bound, with margin), else the
/// expansion evaluation decides.
int orient3(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
  const double ux = b[0] - a[0], uy = b[1] - a[1], uz = b[2] - a[2];
  const double vx = c[0] - a[0], vy = c[1] - a[1], vz = c[2] - a[2];
  const double wx = d[0] - a[0], wy = d[1] - a[1], wz = d[2] - a[2];
  const double m1 = vy * wz - vz * wy, m2 = vz * wx - vx * wz, m3 = vx * wy - vy * wx;
  const double det = ux * m1 + uy * m2 + uz * m3;
  const double perm = std::abs(ux) * (std::abs(vy * wz) + std::abs(vz * wy)) +
                      std::abs(uy) * (std::abs(vz * wx) + std::abs(vx * wz)) +
                      std::abs(uz) * (std::abs(vx * wy) + std::abs(vy * wx));
  const double bound = 1e-15 * perm; // Shewchuk: (7 + 56ε)ε ≈ 7.8e-16
  if (det > bound) return 1;
  if (det < -bound) return -1;
  if (perm == 0) return 0;
  return orient3_exact(a, b, c, d);
}

/// Projection to 2D dropping the dominant axis of `n`.
struct Plane2 {
  int u = 0, v = 1;
  explicit Plane2(const Vec3d& n) {
    const Vec3d a = n.cwiseAbs();
    int drop = 0;
    if (a[1] > a[drop]) drop = 1;
    if (a[2] > a[drop]) drop = 2;
    u = (drop + 1) % 3;
    v = (drop + 2) % 3;
  }
  Vec2d operator()(const Vec3d& p) const { return {p[u], p[v]}; }
};

/// Exact sign of (b − a) × (c − a) (filter, then the exact differences' 2 × 8 products).
int orient2(const Vec2d& a, const Vec2d& b, const Vec2d& c) {
  const double ux = b.x() - a.x(), uy = b.y() - a.y(), vx = c.x() - a.x(), vy = c.y() - a.y();
  const double l = ux * vy, r = uy * vx, det = l - r;
  const double bound = 4e-16 * (std::abs(l) + std::abs(r)); // Shewchuk: (3 + 16ε)ε ≈ 3.3e-16
  if (det > bound) return 1;
  if (det < -bound) return -1;
  if (l == 0 && r == 0) return 0;
  double u[2][2], v[2][2];
  two_sum(b.x(), -a.x(), u[0][0], u[0][1]);
  two_sum(b.y(), -a.y(), u[1][0], u[1][1]);
  two_sum(c.x(), -a.x(), v[0][0], v[0][1]);
  two_sum(c.y(), -a.y(), v[1][0], v[1][1]);
  Expansion sum;
  for (int x = 0; x < 2; ++x)
    for (int y = 0; y < 2; ++y) {
      sum.add_product(u[0][x], v[1][y], 1.0, 1);
      sum.add_product(u[1][x], v[0][y], 1.0, -1);
    }
  return sum.sign();
}


bool on_segment2(const Vec2d& p, const Vec2d& a, const Vec2d& b) {
  return std::min(a.x(), b.x()) <= p.x() && p.x() <= std::max(a.x(), b.x()) &&
         std::min(a.y(), b.y()) <= p.y() && p.y() <= std::max(a.y(), b.y());
}

bool segments2_intersect(const Vec2d& p, const Vec2d& q, const Vec2d& a, const Vec2d& b,
                         bool strict) {
  const int o1 = orient2(p, q, a), o2 = orient2(p, q, b), o3 = orient2(a, b, p),
            o4 = orient2(a, b, q);
  if (strict) return o1 * o2 < 0 && o3 * o4 < 0;
  if (o1 * o2 < 0 && o3 * o4 < 0) return true;
  return (o1 == 0 && on_segment2(a, p, q)) || (o2 == 0 && on_segment2(b, p, q)) ||
         (o3 == 0 && on_segment2(p, a, b)) || (o4 == 0 && on_segment2(q, a, b));
}

/// Point in closed (strict: open) 2D triangle.
bool in_triangle2(const Vec2d& p, const Vec2d& a, const Vec2d& b, const Vec2d& c, bool strict) {
  const int s = orient2(a, b, c);
  if (s == 0) return false;
  const int o1 = orient2(a, b, p) * s, o2 = orient2(b, c, p) * s, o3 = orient2(c, a, p) * s;
  return strict ? (o1 > 0 && o2 > 0 && o3 > 0) : (o1 >= 0 && o2 >= 0 && o3 >= 0);
}

/// Closed segment pq against closed triangle abc (not coplanar, or coplanar handled in 2D).
bool segment_triangle(const Vec3d& p, const Vec3d& q, const Vec3d& a, const Vec3d& b,
                      const Vec3d& c, bool strict) {
  const int o1 = orient3(a, b, c, p), o2 = orient3(a, b, c, q);
  if (strict) {
    if (o1 * o2 >= 0) return false;
    const int s1 = orient3(p, q, a, b), s2 = orient3(p, q, b, c), s3 = orient3(p, q, c, a);
    return (s1 > 0 && s2 > 0 && s3 > 0) || (s1 < 0 && s2 < 0 && s3 < 0);
  }
  if (o1 == o2 && o1 != 0) return false;
  if (o1 == 0 && o2 == 0) {
    const Vec3d n = (b - a).cross(c - a);
    if (n.squaredNorm() == 0) return false;
    const Plane2 pr(n);
    const Vec2d P = pr(p), Q = pr(q), A = pr(a), B = pr(b), C = pr(c);
    return in_triangle2(P, A, B, C, false) || in_triangle2(Q, A, B, C, false) ||
           segments2_intersect(P, Q, A, B, false) || segments2_intersect(P, Q, B, C, false) ||
           segments2_intersect(P, Q, C, A, false);
  }
  const int s1 = orient3(p, q, a, b), s2 = orient3(p, q, b, c), s3 = orient3(p, q, c, a);
  const bool has_pos = s1 > 0 || s2 > 0 || s3 > 0, has_neg = s1 < 0 || s2 < 0 || s3 < 0;
  if (s1 == 0 && s2 == 0 && s3 == 0) return false; // degenerate triangle
  return !(has_pos && has_neg);
}

bool coplanar(const Vec3d* A, const Vec3d* B) {
  return orient3(A[0], A[1], A[2], B[0]) == 0 && orient3(A[0], A[1], A[2], B[1]) == 0 &&
         orient3(A[0], A[1], A[2], B[2]) == 0;
}

/// Coplanar triangles overlapping in area (strict) — vertices strictly inside, edges properly
/// crossing, or the same triangle.
bool coplanar_overlap_strict(const Vec3d* A, const Vec3d* B) {
  const Vec3d n = (A[1] - A[0]).cross(A[2] - A[0]);
  if (n.squaredNorm() == 0) return false;
  const Plane2 pr(n);
  Vec2d a[3], b[3];
  for (int i = 0; i < 3; ++i) {
    a[i] = pr(A[i]);
    b[i] = pr(B[i]);
  }
  for (int i = 0; i < 3; ++i)
    if (in_triangle2(a[i], b[0], b[1], b[2], true) || in_triangle2(b[i], a[0], a[1], a[2], true))
      return true;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (segments2_intersect(a[i], a[(i + 1) % 3], b[j], b[(j + 1) % 3], true)) return true;
  // Same triangle (all vertices coincide).
  int same = 0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) same += a[i] == b[j];
  return same >= 3;
}

/// True when the points q0..q2 lie strictly on one side of the plane of (p0, p1, p2).
bool one_side(const Vec3d* P, const Vec3d* Q) {
  const int s0 = orient3(P[0], P[1], P[2], Q[0]);
  if (s0 == 0) return false;
  return orient3(P[0], P[1], P[2], Q[1]) == s0 && orient3(P[0], P[1], P[2], Q[2]) == s0;
}

bool tri_tri(const Vec3d* A, const Vec3d* B, bool strict) {
  // plane-separation early exit (Möller): no contact when one triangle is strictly on one side
  if (one_side(A, B) || one_side(B, A)) return false;
  if (strict && coplanar(A, B)) return coplanar_overlap_strict(A, B);
  for (int i = 0; i < 3; ++i) {
    if (segment_triangle(A[i], A[(i + 1) % 3], B[0], B[1], B[2], strict)) return true;
    if (segment_triangle(B[i], B[(i + 1) % 3], A[0], A[1], A[2], strict)) return true;
  }
  return false;
}

/// Does the edge from shared vertex v to a run into triangle (v, c, d) beyond v? (non-strict)
bool edge_into_wedge(const Vec3d& v, const Vec3d& a, const Vec3d& c, const Vec3d& d,
                     bool strict) {
  if (orient3(v, c, d, a) != 0) return false;
  const Vec3d n = (c - v).cross(d - v);
  if (n.squaredNorm() == 0) return false;
  const Plane2 pr(n);
  const Vec2d V = pr(v), A = pr(a), C = pr(c), D = pr(d);
  const int s = orient2(V, C, D);
  const int o1 = s * orient2(V, C, A), o2 = s * orient2(V, A, D);
  return strict ? (o1 > 0 && o2 > 0) : (o1 >= 0 && o2 >= 0);
}

/// Pair test given shared vertex indices.
bool pair_intersects(const TriMesh& m, const Tri& t1, const Tri& t2, bool strict) {
  int shared = 0, i1[3] = {-1, -1, -1};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (t1[static_cast<std::size_t>(i)] == t2[static_cast<std::size_t>(j)]) {
        i1[i] = j;
        ++shared;
      }
  auto P = [&](std::int32_t v) -> const Vec3d& { return m.points[static_cast<std::size_t>(v)]; };
  const Vec3d A[3] = {P(t1[0]), P(t1[1]), P(t1[2])};
  const Vec3d B[3] = {P(t2[0]), P(t2[1]), P(t2[2])};
  if (shared == 0) return tri_tri(A, B, strict);
  if (shared == 3) return true;
  if (shared == 2) {
    int c = 0;
    while (i1[c] >= 0) ++c; // T1's vertex not shared
    int d = 0;
    while (d < 3 && (t2[static_cast<std::size_t>(d)] == t1[0] || t2[static_cast<std::size_t>(d)] == t1[1] ||
                     t2[static_cast<std::size_t>(d)] == t1[2]))
      ++d;
    const Vec3d& u = A[(c + 1) % 3];
    const Vec3d& w = A[(c + 2) % 3];
    if (orient3(u, w, A[c], B[d]) != 0) return false;
    const Vec3d n = (w - u).cross(A[c] - u);
    if (n.squaredNorm() == 0) return false;
    const Plane2 pr(n);
    return orient2(pr(u), pr(w), pr(A[c])) * orient2(pr(u), pr(w), pr(B[d])) > 0;
  }
  // One shared vertex: T1 = (v, a, b), T2 = (v, c, d).
  int s1 = 0;
  while (i1[s1] < 0) ++s1;
  const int s2 = i1[s1];
  const Vec3d& v = A[s1];
  const Vec3d& a = A[(s1 + 1) % 3];
  const Vec3d& b = A[(s1 + 2) % 3];
  const Vec3d& c = B[(s2 + 1) % 3];
  const Vec3d& d = B[(s2 + 2) % 3];
  // Early exit: when a and b lie strictly on one side of the plane (v, c, d), T1 meets that plane
  // only at the shared vertex (and symmetrically).
  {
    const int sa = orient3(v, c, d, a);
    if (sa != 0 && orient3(v, c, d, b) == sa) return false;
    const int sc = orient3(v, a, b, c);
    if (sc != 0 && orient3(v, a, b, d) == sc) return false;
  }
  if (segment_triangle(a, b, v, c, d, strict) || segment_triangle(c, d, v, a, b, strict))
    return true;
  if (strict) {
    const bool cop = orient3(v, c, d, a) == 0 && orient3(v, c, d, b) == 0;
    if (!cop) return false;
    if (edge_into_wedge(v, a, c, d, true) || edge_into_wedge(v, b, c, d, true) ||
        edge_into_wedge(v, c, a, b, true) || edge_into_wedge(v, d, a, b, true))
      return true;
    // Identical wedges.
    const Vec3d n = (c - v).cross(d - v);
    if (n.squaredNorm() == 0) return false;
    const Plane2 pr(n);
    auto par = [&](const Vec3d& x, const Vec3d& y) {
      const Vec2d X = pr(x) - pr(v), Y = pr(y) - pr(v);
      return orient2(pr(v), pr(x), pr(y)) == 0 && X.dot(Y) > 0;
    };
    return (par(a, c) && par(b, d)) || (par(a, d) && par(b, c));
  }
  return edge_into_wedge(v, a, c, d, false) || edge_into_wedge(v, b, c, d, false) ||
         edge_into_wedge(v, c, a, b, false) || edge_into_wedge(v, d, a, b, false);
}

} // namespace

bool triangles_intersect(const Vec3d& a0, const Vec3d& a1, const Vec3d& a2, const Vec3d& b0,
                         const Vec3d& b1, const Vec3d& b2, bool strict) {
  const Vec3d A[3] = {a0, a1, a2}, B[3] = {b0, b1, b2};
  return tri_tri(A, B, strict);
}

SelfIntersections self_intersections(const TriMesh& mesh, const IntersectOptions& options) {
  if (options.max_listed < 0)
    throw ParameterError("max_listed " + std::to_string(options.max_listed) + " is below 0");
  SelfIntersections out;
  if (mesh.triangles.empty()) return out;
  for (const auto& p : mesh.points)
    if (!p.allFinite()) throw InputError("mesh has a non-finite point");
  const auto nv = static_cast<std::int32_t>(mesh.points.size());
  for (const auto& t : mesh.triangles)
    for (auto v : t)
      if (v < 0 || v >= nv)
        throw InputError("mesh has a triangle with vertex index " + std::to_string(v) +
                         " outside [0, " + std::to_string(nv - 1) + "]");
  const auto n = static_cast<std::int64_t>(mesh.triangles.size());
  const bool strict = options.ignore_touching;
  // Triangle boxes and the grid: cell edge 1.5 × the mean largest box extent.
  std::vector<Box3> box(static_cast<std::size_t>(n));
  Vec3d lo = mesh.points[static_cast<std::size_t>(mesh.triangles[0][0])], hi = lo;
  double mean_extent = 0;
  for (std::int64_t i = 0; i < n; ++i) {
    const Tri& t = mesh.triangles[static_cast<std::size_t>(i)];
    Box3& b = box[static_cast<std::size_t>(i)];
    b.min = b.max = mesh.points[static_cast<std::size_t>(t[0])];
    for (auto v : t) {
      b.min = b.min.cwiseMin(mesh.points[static_cast<std::size_t>(v)]);
      b.max = b.max.cwiseMax(mesh.points[static_cast<std::size_t>(v)]);
    }
    lo = lo.cwiseMin(b.min);
    hi = hi.cwiseMax(b.max);
    mean_extent += (b.max - b.min).maxCoeff();
  }
  mean_extent /= double(n);
  const double diag = (hi - lo).maxCoeff();
  double h = 1.5 * mean_extent;
  if (!(h > 0)) h = diag > 0 ? diag : 1.0;
  h = std::max(h, diag / 1024.0); // at most 1024 cells per axis
  const double inv = 1.0 / h;
  auto cell_of = [&](const Vec3d& p, int k) {
    return static_cast<std::int64_t>(std::floor((p[k] - lo[k]) * inv));
  };
  const std::int64_t dim = static_cast<std::int64_t>(std::floor(diag * inv)) + 2;
  auto key = [&](std::int64_t x, std::int64_t y, std::int64_t z) { return (z * dim + y) * dim + x; };
  auto overlap = [&](const Box3& a, const Box3& b) {
    return a.min.x() <= b.max.x() && b.min.x() <= a.max.x() && a.min.y() <= b.max.y() &&
           b.min.y() <= a.max.y() && a.min.z() <= b.max.z() && b.min.z() <= a.max.z();
  };
  // (cell, triangle) entries; a triangle covering more than 64 cells is "big" and is tested
  // against every other triangle instead.
  std::vector<std::pair<std::int64_t, std::int32_t>> entries;
  entries.reserve(static_cast<std::size_t>(2 * n));
  std::vector<std::int32_t> big;
  for (std::int64_t i = 0; i < n; ++i) {
    const Box3& b = box[static_cast<std::size_t>(i)];
    std::int64_t c0[3], c1[3], cells = 1;
    for (int k = 0; k < 3; ++k) {
      c0[k] = cell_of(b.min, k);
      c1[k] = cell_of(b.max, k);
      cells *= c1[k] - c0[k] + 1;
    }
    if (cells > 64) {
      big.push_back(static_cast<std::int32_t>(i));
      continue;
    }
    for (std::int64_t z = c0[2]; z <= c1[2]; ++z)
      for (std::int64_t y = c0[1]; y <= c1[1]; ++y)
        for (std::int64_t x = c0[0]; x <= c1[0]; ++x)
          entries.push_back({key(x, y, z), static_cast<std::int32_t>(i)});
  }
  std::sort(entries.begin(), entries.end());
  std::vector<std::int64_t> runs; // start of each cell's run
  for (std::size_t e = 0; e < entries.size(); ++e)
    if (e == 0 || entries[e].first != entries[e - 1].first) runs.push_back(static_cast<std::int64_t>(e));
  runs.push_back(static_cast<std::int64_t>(entries.size()));
  using Pairs = std::vector<std::array<std::int32_t, 2>>;
  auto test = [&](std::int32_t i, std::int32_t j, Pairs& found) {
    const std::int32_t a = std::min(i, j), b = std::max(i, j);
    if (pair_intersects(mesh, mesh.triangles[static_cast<std::size_t>(a)],
                        mesh.triangles[static_cast<std::size_t>(b)], strict))
      found.push_back({a, b});
  };
  const auto nruns = static_cast<std::int64_t>(runs.size()) - 1;
  auto parts = parallel_map_chunks<Pairs>(0, nruns, 64, [&](std::int64_t rb, std::int64_t re) {
    Pairs found;
    for (std::int64_t r = rb; r < re; ++r) {
      const auto b0 = static_cast<std::size_t>(runs[static_cast<std::size_t>(r)]);
      const auto b1 = static_cast<std::size_t>(runs[static_cast<std::size_t>(r) + 1]);
      const std::int64_t cell = entries[b0].first;
      for (std::size_t x = b0; x < b1; ++x)
        for (std::size_t y = x + 1; y < b1; ++y) {
          const std::int32_t i = entries[x].second, j = entries[y].second;
          const Box3 &bi = box[static_cast<std::size_t>(i)], &bj = box[static_cast<std::size_t>(j)];
          if (!overlap(bi, bj)) continue;
          // the pair is tested once: in the cell holding the lower corner of the boxes' overlap
          const Vec3d m = bi.min.cwiseMax(bj.min);
          if (key(cell_of(m, 0), cell_of(m, 1), cell_of(m, 2)) != cell) continue;
          test(i, j, found);
        }
    }
    return found;
  });
  Pairs all;
  for (auto& p : parts) all.insert(all.end(), p.begin(), p.end());
  for (std::size_t bi = 0; bi < big.size(); ++bi) {
    const std::int32_t i = big[bi];
    for (std::int32_t j = 0; j < static_cast<std::int32_t>(n); ++j) {
      if (j == i) continue;
      const bool j_big = std::binary_search(big.begin(), big.end(), j);
      if (j_big && j < i) continue;
      if (overlap(box[static_cast<std::size_t>(i)], box[static_cast<std::size_t>(j)])) test(i, j, all);
    }
  }
  std::sort(all.begin(), all.end());
  out.count = static_cast<std::int64_t>(all.size());
  if (static_cast<std::int64_t>(all.size()) > options.max_listed)
    all.resize(static_cast<std::size_t>(options.max_listed));
  out.pairs = std::move(all);
  return out;
}

} // namespace anatomesh
