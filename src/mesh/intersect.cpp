#include "anatomesh/mesh/intersect.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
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

/// Exact running sum of doubles as a zero-free non-overlapping expansion (Grow-Expansion), in a
/// fixed buffer: at most 192 components (48 triple products of four doubles each).
struct Expansion {
  std::array<double, 192> h;
  std::size_t n = 0;
  void add(double b) {
    if (b == 0) return;
    std::size_t k = 0;
    double q = b;
    for (std::size_t i = 0; i < n; ++i) {
      double s, e;
      two_sum(q, h[i], s, e);
      q = s;
      if (e != 0) h[k++] = e;
    }
    n = k;
    if (q != 0) h[n++] = q;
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
  int sign() const { return n == 0 ? 0 : sgn(h[n - 1]); }
};

/// Exact sign of det[b − a; c − a; d − a] = ((b − a) × (c − a)) · (d − a), from the exact
/// differences (two doubles each) expanded into at most 6 × 8 triple products; products with a
/// zero factor are skipped (the differences of grid-aligned points are exact: 6 products).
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
  for (const auto& p : perm)
    for (int x = 0; x < 2; ++x) {
      const double ux = u[p[0]][x];
      if (ux == 0) continue;
      for (int y = 0; y < 2; ++y) {
        const double vy = v[p[1]][y];
        if (vy == 0) continue;
        for (int z = 0; z < 2; ++z) {
          const double wz = w[p[2]][z];
          if (wz != 0) sum.add_product(ux, vy, wz, p[3]);
        }
      }
    }
  return sum.sign();
}

/// The sign of ((b − a) × (c − a)) · (d − a) when the plain double evaluation is exact (every
/// difference, product and sum without rounding: small grid-aligned coordinates, as marching
/// cubes makes on flat regions), else false. Cheaper than the expansion for exact zeros.
bool orient3_if_exact(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d, int& sign) {
  double u[3], v[3], w[3], e;
  for (int k = 0; k < 3; ++k) {
    two_sum(b[k], -a[k], u[k], e);
    if (e != 0) return false;
    two_sum(c[k], -a[k], v[k], e);
    if (e != 0) return false;
    two_sum(d[k], -a[k], w[k], e);
    if (e != 0) return false;
  }
  auto prod = [](double x, double y, double& p) {
    double err;
    two_prod(x, y, p, err);
    return err == 0;
  };
  auto sum = [](double x, double y, double& r) {
    double err;
    two_sum(x, y, r, err);
    return err == 0;
  };
  double p1, p2, m[3];
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    if (!prod(v[i], w[j], p1) || !prod(v[j], w[i], p2) || !sum(p1, -p2, m[k])) return false;
  }
  double t0, t1, t2, s01, det;
  if (!prod(u[0], m[0], t0) || !prod(u[1], m[1], t1) || !prod(u[2], m[2], t2) ||
      !sum(t0, t1, s01) || !sum(s01, t2, det))
    return false;
  sign = sgn(det);
  return true;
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
  int sign = 0;
  if (orient3_if_exact(a, b, c, d, sign)) return sign;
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
  {
    // exact in doubles (small grid-aligned coordinates)? then det is the answer
    double e1, e2, e3, e4, pl, pr, dd, e5;
    double dux, duy, dvx, dvy;
    two_sum(b.x(), -a.x(), dux, e1);
    two_sum(b.y(), -a.y(), duy, e2);
    two_sum(c.x(), -a.x(), dvx, e3);
    two_sum(c.y(), -a.y(), dvy, e4);
    if (e1 == 0 && e2 == 0 && e3 == 0 && e4 == 0) {
      double f1, f2;
      two_prod(dux, dvy, pl, f1);
      two_prod(duy, dvx, pr, f2);
      two_sum(pl, -pr, dd, e5);
      if (f1 == 0 && f2 == 0 && e5 == 0) return sgn(dd);
    }
  }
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

constexpr int kNone = -1;
constexpr int kCrossing = static_cast<int>(IntersectionKind::crossing);
constexpr int kCoplanar = static_cast<int>(IntersectionKind::coplanar);
constexpr int kFold = static_cast<int>(IntersectionKind::fold);
constexpr int kViaVertex = static_cast<int>(IntersectionKind::via_vertex);

/// Two triangles sharing the edge (u, w), with third vertices c (of T1) and d (of T2): they
/// meet beyond the edge only when coplanar with c and d on the same side (a fold).
bool folds(const Vec3d& u, const Vec3d& w, const Vec3d& c, const Vec3d& d) {
  if (orient3(u, w, c, d) != 0) return false;
  const Vec3d n = (w - u).cross(c - u);
  if (n.squaredNorm() == 0) return false;
  const Plane2 pr(n);
  return orient2(pr(u), pr(w), pr(c)) * orient2(pr(u), pr(w), pr(d)) > 0;
}

/// Triangles (v, a, b) and (v, c, d) sharing only vertex v: do they meet elsewhere?
/// Closed: one's opposite edge meets the other triangle (as CGAL decides; this covers the
/// coplanar wedges too). Strict: a proper crossing or an overlap in area.
bool meet_beyond_vertex(const Vec3d& v, const Vec3d& a, const Vec3d& b, const Vec3d& c,
                        const Vec3d& d, bool strict) {
  // Early exit: when a and b lie strictly on one side of the plane (v, c, d), T1 meets that plane
  // only at the shared vertex (and symmetrically).
  const int sa = orient3(v, c, d, a);
  if (sa != 0 && orient3(v, c, d, b) == sa) return false;
  const int sc = orient3(v, a, b, c);
  if (sc != 0 && orient3(v, a, b, d) == sc) return false;
  if (segment_triangle(a, b, v, c, d, strict) || segment_triangle(c, d, v, a, b, strict))
    return true;
  if (!strict) return false;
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

/// The kind of intersection of two triangles judged by their shared vertex indices, or kNone.
int pair_kind(const TriMesh& m, const Tri& t1, const Tri& t2, bool strict) {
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
  if (shared == 0) {
    if (!tri_tri(A, B, strict)) return kNone;
    return coplanar(A, B) ? kCoplanar : kCrossing;
  }
  if (shared == 3) return kCoplanar; // the same triangle twice
  if (shared == 2) {
    int c = 0;
    while (i1[c] >= 0) ++c; // T1's vertex not shared
    int d = 0;
    while (d < 3 && (t2[static_cast<std::size_t>(d)] == t1[0] ||
                     t2[static_cast<std::size_t>(d)] == t1[1] ||
                     t2[static_cast<std::size_t>(d)] == t1[2]))
      ++d;
    return folds(A[(c + 1) % 3], A[(c + 2) % 3], A[c], B[d]) ? kFold : kNone;
  }
  // One shared vertex: T1 = (v, a, b), T2 = (v, c, d).
  int s1 = 0;
  while (i1[s1] < 0) ++s1;
  const int s2 = i1[s1];
  return meet_beyond_vertex(A[s1], A[(s1 + 1) % 3], A[(s1 + 2) % 3], B[(s2 + 1) % 3],
                            B[(s2 + 2) % 3], strict)
             ? kViaVertex
             : kNone;
}

} // namespace

int orient3d(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
  // det[a − d; b − d; c − d] = −((b − a) × (c − a)) · (d − a)
  return -orient3(a, b, c, d);
}

bool collinear(const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  // (b − a) × (c − a) = 0 exactly: its three components are the 2D orientations of the
  // projections on the yz, zx and xy planes.
  for (int drop = 0; drop < 3; ++drop) {
    const int u = (drop + 1) % 3, v = (drop + 2) % 3;
    if (orient2({a[u], a[v]}, {b[u], b[v]}, {c[u], c[v]}) != 0) return false;
  }
  return true;
}

const char* intersection_kind_name(IntersectionKind kind) {
  switch (kind) {
  case IntersectionKind::crossing: return "crossing";
  case IntersectionKind::coplanar: return "coplanar_overlap";
  case IntersectionKind::fold: return "fold";
  case IntersectionKind::via_vertex: return "via_vertex";
  }
  return "crossing";
}

bool triangles_intersect(const Vec3d& a0, const Vec3d& a1, const Vec3d& a2, const Vec3d& b0,
                         const Vec3d& b1, const Vec3d& b2, bool strict) {
  const Vec3d A[3] = {a0, a1, a2}, B[3] = {b0, b1, b2};
  return tri_tri(A, B, strict);
}

namespace {

/// One intersecting pair (a < b) and its kind.
struct Found {
  std::int32_t a, b;
  std::uint8_t kind;
  bool operator<(const Found& o) const { return a != o.a ? a < o.a : b < o.b; }
};
using FoundList = std::vector<Found>;

void check_mesh_input(const TriMesh& mesh) {
  for (const auto& p : mesh.points) {
    if (!p.allFinite()) throw InputError("mesh has a non-finite point");
    if (p.cwiseAbs().maxCoeff() > 1e30) // the broad phase's boxes are floats
      throw InputError("mesh has a point beyond 1e30 mm from the origin");
  }
  const auto nv = static_cast<std::int32_t>(mesh.points.size());
  for (const auto& t : mesh.triangles)
    for (auto v : t)
      if (v < 0 || v >= nv)
        throw InputError("mesh has a triangle with vertex index " + std::to_string(v) +
                         " outside [0, " + std::to_string(nv - 1) + "]");
}

/// A triangle's bounding box in floats, rounded outwards (half the memory of doubles; a
/// larger box only adds candidates, the exact test decides).
struct BoxF {
  std::array<float, 3> lo, hi;
};

float round_down(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) > x) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}
float round_up(double x) {
  float f = static_cast<float>(x);
  if (static_cast<double>(f) < x) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}

bool boxes_overlap(const BoxF& a, const BoxF& b) {
  return a.lo[0] <= b.hi[0] && b.lo[0] <= a.hi[0] && a.lo[1] <= b.hi[1] && b.lo[1] <= a.hi[1] &&
         a.lo[2] <= b.hi[2] && b.lo[2] <= a.hi[2];
}

constexpr std::int64_t kChunk = 1 << 14;
constexpr std::int64_t kMaxCells = 64; ///< cells a triangle may cover at its level

/// A uniform grid of the broad phase, at most 1024 cells per axis, so a key
/// (z·dim + y)·dim + x fits in 32 bits.
struct Grid {
  std::array<double, 3> lo{};
  double h = 1, inv = 1;
  std::int64_t dim = 1;
  std::int64_t cell(float p, int k) const {
    return static_cast<std::int64_t>(std::floor((double(p) - lo[std::size_t(k)]) * inv));
  }
  std::uint32_t key(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return static_cast<std::uint32_t>((z * dim + y) * dim + x);
  }
  std::int64_t cells(const BoxF& b) const {
    std::int64_t c = 1;
    for (int k = 0; k < 3; ++k) c *= cell(b.hi[std::size_t(k)], k) - cell(b.lo[std::size_t(k)], k) + 1;
    return c;
  }
};

/// Stable LSD radix sort of (key << 32 | triangle) entries by the 32-bit key (two 16-bit passes).
void radix_sort_by_key(std::vector<std::uint64_t>& v) {
  std::vector<std::uint64_t> tmp(v.size());
  for (int pass = 0; pass < 2; ++pass) {
    const int shift = 32 + 16 * pass;
    std::vector<std::size_t> count((1u << 16) + 1, 0);
    for (const auto x : v) ++count[((x >> shift) & 0xffffu) + 1];
    for (std::size_t i = 1; i < count.size(); ++i) count[i] += count[i - 1];
    for (const auto x : v) tmp[count[(x >> shift) & 0xffffu]++] = x;
    v.swap(tmp);
  }
}

/// The (cell, triangle) entries of `tris` in grid `g`, sorted by cell (triangle order inside).
std::vector<std::uint64_t> grid_entries(const Grid& g, const std::vector<BoxF>& box,
                                        const std::vector<std::int32_t>& tris) {
  const auto n = static_cast<std::int64_t>(tris.size());
  std::vector<std::uint64_t> offset(static_cast<std::size_t>(n) + 1, 0);
  for (std::int64_t i = 0; i < n; ++i)
    offset[static_cast<std::size_t>(i) + 1] =
        offset[static_cast<std::size_t>(i)] +
        static_cast<std::uint64_t>(g.cells(box[static_cast<std::size_t>(tris[static_cast<std::size_t>(i)])]));
  std::vector<std::uint64_t> entries(offset.back());
  parallel_for(0, n, kChunk, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const std::int32_t t = tris[static_cast<std::size_t>(i)];
      const BoxF& x = box[static_cast<std::size_t>(t)];
      std::size_t at = offset[static_cast<std::size_t>(i)];
      for (std::int64_t z = g.cell(x.lo[2], 2); z <= g.cell(x.hi[2], 2); ++z)
        for (std::int64_t y = g.cell(x.lo[1], 1); y <= g.cell(x.hi[1], 1); ++y)
          for (std::int64_t w = g.cell(x.lo[0], 0); w <= g.cell(x.hi[0], 0); ++w)
            entries[at++] = (std::uint64_t(g.key(w, y, z)) << 32) | std::uint64_t(std::uint32_t(t));
    }
  });
  radix_sort_by_key(entries);
  return entries;
}

/// Tests the candidate pairs of one grid level: boxes overlapping, at least one of them a
/// `member` of the level, each pair once (in the cell holding the lower corner of the overlap).
template <class Test>
FoundList level_pairs(const Test& test, const Grid& g, const std::vector<BoxF>& box,
                      const std::vector<std::uint64_t>& entries,
                      const std::vector<std::uint8_t>& member) {
  std::vector<std::int64_t> runs; // start of each cell's run
  for (std::size_t e = 0; e < entries.size(); ++e)
    if (e == 0 || (entries[e] >> 32) != (entries[e - 1] >> 32))
      runs.push_back(static_cast<std::int64_t>(e));
  runs.push_back(static_cast<std::int64_t>(entries.size()));
  const auto nruns = static_cast<std::int64_t>(runs.size()) - 1;
  auto parts = parallel_map_chunks<FoundList>(0, nruns, 256, [&](std::int64_t rb, std::int64_t re) {
    FoundList found;
    std::vector<std::int32_t> cell_tris;
    for (std::int64_t r = rb; r < re; ++r) {
      const auto b0 = static_cast<std::size_t>(runs[static_cast<std::size_t>(r)]);
      const auto b1 = static_cast<std::size_t>(runs[static_cast<std::size_t>(r) + 1]);
      const auto cell = static_cast<std::uint32_t>(entries[b0] >> 32);
      // The cell's triangles sorted by the lower x of their boxes: a sweep along x tests only
      // the boxes whose x ranges overlap (crowded cells would be quadratic otherwise).
      cell_tris.clear();
      for (std::size_t x = b0; x < b1; ++x)
        cell_tris.push_back(static_cast<std::int32_t>(entries[x] & 0xffffffffu));
      std::sort(cell_tris.begin(), cell_tris.end(), [&](std::int32_t a, std::int32_t b) {
        const float la = box[static_cast<std::size_t>(a)].lo[0], lb = box[static_cast<std::size_t>(b)].lo[0];
        return la != lb ? la < lb : a < b;
      });
      for (std::size_t x = 0; x < cell_tris.size(); ++x) {
        const std::int32_t i = cell_tris[x];
        const BoxF& bi = box[static_cast<std::size_t>(i)];
        const bool mi = member[static_cast<std::size_t>(i)] != 0;
        for (std::size_t y = x + 1; y < cell_tris.size(); ++y) {
          const std::int32_t j = cell_tris[y];
          const BoxF& bj = box[static_cast<std::size_t>(j)];
          if (bj.lo[0] > bi.hi[0]) break; // sorted by lo[0]: no later box overlaps in x
          if (!mi && !member[static_cast<std::size_t>(j)]) continue;
          if (!boxes_overlap(bi, bj)) continue;
          // the pair is tested once: in the cell holding the lower corner of the boxes' overlap
          if (g.key(g.cell(std::max(bi.lo[0], bj.lo[0]), 0), g.cell(std::max(bi.lo[1], bj.lo[1]), 1),
                    g.cell(std::max(bi.lo[2], bj.lo[2]), 2)) != cell)
            continue;
          const int k = test(i, j);
          if (k != kNone)
            found.push_back({std::min(i, j), std::max(i, j), static_cast<std::uint8_t>(k)});
        }
      }
    }
    return found;
  });
  FoundList all;
  for (auto& p : parts) all.insert(all.end(), p.begin(), p.end());
  return all;
}

/// Each of the few triangles in `big` against every other non-skipped triangle.
template <class Test>
FoundList brute_pairs(const Test& test, const std::vector<BoxF>& box,
                      const std::vector<std::uint8_t>& skip, const std::vector<std::int32_t>& big) {
  FoundList all;
  const auto n = static_cast<std::int64_t>(box.size());
  for (const std::int32_t i : big) {
    auto parts = parallel_map_chunks<FoundList>(0, n, kChunk, [&](std::int64_t b, std::int64_t e) {
      FoundList found;
      for (std::int64_t jj = b; jj < e; ++jj) {
        const auto j = static_cast<std::int32_t>(jj);
        if (j == i || skip[static_cast<std::size_t>(j)]) continue;
        if (j < i && std::binary_search(big.begin(), big.end(), j)) continue; // tested already
        if (!boxes_overlap(box[static_cast<std::size_t>(i)], box[static_cast<std::size_t>(j)]))
          continue;
        const int k = test(i, j);
        if (k != kNone)
          found.push_back({std::min(i, j), std::max(i, j), static_cast<std::uint8_t>(k)});
      }
      return found;
    });
    for (auto& p : parts) all.insert(all.end(), p.begin(), p.end());
  }
  return all;
}

/// Hierarchical grid: level 0 has cells of 1.5 × the mean box extent; the triangles covering more
/// than kMaxCells cells there move to level 1 (cells of 1.5 × their mean extent, at least twice
/// as large), and so on. Each level holds its members plus every triangle placed at a finer
/// level, and tests only pairs with a member: every pair is tested once, at the level of the
/// later-placed triangle. The few triangles left when the grid is down to a handful of cells, or
/// when at most 16 remain, are tested against all.
template <class Test>
FoundList broad_phase(const Test& test, const std::vector<BoxF>& box,
                      const std::vector<std::uint8_t>& skip) {
  const auto n = static_cast<std::int64_t>(box.size());
  std::array<double, 3> lo{}, hi{};
  bool any = false;
  std::vector<std::int32_t> todo, done;
  for (std::int64_t i = 0; i < n; ++i) {
    if (skip[static_cast<std::size_t>(i)]) continue;
    todo.push_back(static_cast<std::int32_t>(i));
    const BoxF& b = box[static_cast<std::size_t>(i)];
    for (std::size_t k = 0; k < 3; ++k) {
      lo[k] = any ? std::min(lo[k], double(b.lo[k])) : double(b.lo[k]);
      hi[k] = any ? std::max(hi[k], double(b.hi[k])) : double(b.hi[k]);
    }
    any = true;
  }
  FoundList all;
  const double diag = std::max({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
  double h_prev = 0;
  std::vector<std::uint8_t> member(static_cast<std::size_t>(n), 0);
  while (!todo.empty()) {
    double extent = 0;
    for (const auto t : todo) {
      const BoxF& b = box[static_cast<std::size_t>(t)];
      extent += std::max({double(b.hi[0]) - b.lo[0], double(b.hi[1]) - b.lo[1], double(b.hi[2]) - b.lo[2]});
    }
    Grid g;
    g.lo = lo;
    g.h = std::max({1.5 * extent / double(todo.size()), 2 * h_prev, diag / 1024.0});
    if (!(g.h > 0)) g.h = diag > 0 ? diag : 1.0;
    g.inv = 1.0 / g.h;
    g.dim = static_cast<std::int64_t>(std::floor(diag * g.inv)) + 2;
    h_prev = g.h;
    std::vector<std::int32_t> placed = done, next;
    for (const auto t : todo) {
      if (g.cells(box[static_cast<std::size_t>(t)]) > kMaxCells && g.dim > 4) {
        next.push_back(t);
      } else {
        member[static_cast<std::size_t>(t)] = 1;
        placed.push_back(t);
      }
    }
    if (placed.size() > done.size()) {
      const auto entries = grid_entries(g, box, placed);
      const FoundList f = level_pairs(test, g, box, entries, member);
      all.insert(all.end(), f.begin(), f.end());
    }
    for (std::size_t k = done.size(); k < placed.size(); ++k)
      member[static_cast<std::size_t>(placed[k])] = 0;
    done = std::move(placed);
    if (next.size() <= 16) {
      std::sort(next.begin(), next.end());
      const FoundList f = brute_pairs(test, box, skip, next);
      all.insert(all.end(), f.begin(), f.end());
      break;
    }
    todo = std::move(next);
  }
  return all;
}

/// Sorts the pairs and fills the counts and the listing of `out`.
void summarize(FoundList& all, std::int64_t max_listed, SelfIntersections& out) {
  std::sort(all.begin(), all.end());
  out.count = static_cast<std::int64_t>(all.size());
  std::vector<std::int32_t> faces;
  faces.reserve(2 * all.size());
  for (const Found& f : all) {
    ++out.by_kind[f.kind];
    faces.push_back(f.a);
    faces.push_back(f.b);
  }
  std::sort(faces.begin(), faces.end());
  out.faces = std::unique(faces.begin(), faces.end()) - faces.begin();
  const auto listed = static_cast<std::size_t>(std::min<std::int64_t>(out.count, max_listed));
  out.pairs.reserve(listed);
  out.kinds.reserve(listed);
  for (std::size_t k = 0; k < listed; ++k) {
    out.pairs.push_back({all[k].a, all[k].b});
    out.kinds.push_back(static_cast<IntersectionKind>(all[k].kind));
  }
}

/// Triangle boxes (rounded outwards) and the triangles to skip (a repeated vertex index).
void triangle_boxes(const TriMesh& mesh, std::vector<BoxF>& box, std::vector<std::uint8_t>& skip) {
  const auto n = static_cast<std::int64_t>(mesh.triangles.size());
  box.resize(static_cast<std::size_t>(n));
  skip.assign(static_cast<std::size_t>(n), 0);
  parallel_for(0, n, kChunk, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const Tri& t = mesh.triangles[static_cast<std::size_t>(i)];
      const Vec3d& p0 = mesh.points[static_cast<std::size_t>(t[0])];
      const Vec3d& p1 = mesh.points[static_cast<std::size_t>(t[1])];
      const Vec3d& p2 = mesh.points[static_cast<std::size_t>(t[2])];
      BoxF& x = box[static_cast<std::size_t>(i)];
      for (int k = 0; k < 3; ++k) {
        x.lo[std::size_t(k)] = round_down(std::min({p0[k], p1[k], p2[k]}));
        x.hi[std::size_t(k)] = round_up(std::max({p0[k], p1[k], p2[k]}));
      }
      skip[static_cast<std::size_t>(i)] = t[0] == t[1] || t[1] == t[2] || t[0] == t[2];
    }
  });
}

} // namespace

SelfIntersections self_intersections(const TriMesh& mesh, const IntersectOptions& options) {
  if (options.max_listed < 0)
    throw ParameterError("max_listed " + std::to_string(options.max_listed) + " is below 0");
  SelfIntersections out;
  if (mesh.triangles.empty()) return out;
  check_mesh_input(mesh);
  if (mesh.triangles.size() > std::size_t(0x7fffffff))
    throw InputError("mesh has more than 2^31 - 1 triangles");
  // Triangle boxes; triangles that repeat a vertex index are skipped.
  std::vector<BoxF> box;
  std::vector<std::uint8_t> skip;
  triangle_boxes(mesh, box, skip);
  const bool strict = options.ignore_touching;
  FoundList all = broad_phase(
      [&](std::int32_t i, std::int32_t j) {
        return pair_kind(mesh, mesh.triangles[static_cast<std::size_t>(i)],
                         mesh.triangles[static_cast<std::size_t>(j)], strict);
      },
      box, skip);
  summarize(all, options.max_listed, out);
  return out;
}

SelfIntersections self_intersections_of(const TriMesh& mesh, std::span<const std::int32_t> subset,
                                        const IntersectOptions& options) {
  if (options.max_listed < 0)
    throw ParameterError("max_listed " + std::to_string(options.max_listed) + " is below 0");
  SelfIntersections out;
  if (mesh.triangles.empty() || subset.empty()) return out;
  check_mesh_input(mesh);
  const auto n = static_cast<std::int64_t>(mesh.triangles.size());
  std::vector<std::int32_t> sub(subset.begin(), subset.end());
  std::sort(sub.begin(), sub.end());
  sub.erase(std::unique(sub.begin(), sub.end()), sub.end());
  if (sub.front() < 0 || sub.back() >= n)
    throw InputError("triangle subset: index outside [0, " + std::to_string(n - 1) + "]");
  std::vector<BoxF> box;
  std::vector<std::uint8_t> skip;
  triangle_boxes(mesh, box, skip);
  std::vector<std::uint8_t> in_sub(static_cast<std::size_t>(n), 0);
  for (const auto t : sub) in_sub[static_cast<std::size_t>(t)] = 1;
  const auto ns = static_cast<std::int64_t>(sub.size());
  auto parts = parallel_map_chunks<FoundList>(0, ns, 16, [&](std::int64_t b, std::int64_t e) {
    FoundList found;
    for (std::int64_t s = b; s < e; ++s) {
      const std::int32_t i = sub[static_cast<std::size_t>(s)];
      if (skip[static_cast<std::size_t>(i)]) continue;
      for (std::int32_t j = 0; j < static_cast<std::int32_t>(n); ++j) {
        if (j == i || skip[static_cast<std::size_t>(j)]) continue;
        if (in_sub[static_cast<std::size_t>(j)] && j < i) continue; // once per pair
        if (!boxes_overlap(box[static_cast<std::size_t>(i)], box[static_cast<std::size_t>(j)]))
          continue;
        const int k = pair_kind(mesh, mesh.triangles[static_cast<std::size_t>(i)],
                                mesh.triangles[static_cast<std::size_t>(j)], options.ignore_touching);
        if (k != kNone)
          found.push_back({std::min(i, j), std::max(i, j), static_cast<std::uint8_t>(k)});
      }
    }
    return found;
  });
  FoundList all;
  for (auto& p : parts) all.insert(all.end(), p.begin(), p.end());
  summarize(all, options.max_listed, out);
  return out;
}

std::vector<std::array<std::int32_t, 2>>
overlapping_boxes(std::span<const std::array<Vec3d, 2>> boxes) {
  const auto n = static_cast<std::int64_t>(boxes.size());
  if (n > 0x7fffffff) throw InputError("more than 2^31 - 1 boxes");
  std::vector<BoxF> box(static_cast<std::size_t>(n));
  for (std::int64_t i = 0; i < n; ++i) {
    const auto& b = boxes[static_cast<std::size_t>(i)];
    if (!b[0].allFinite() || !b[1].allFinite() || b[0].cwiseAbs().maxCoeff() > 1e30 ||
        b[1].cwiseAbs().maxCoeff() > 1e30)
      throw InputError("box " + std::to_string(i) + " is not finite or beyond 1e30 mm");
    for (std::size_t k = 0; k < 3; ++k) {
      box[static_cast<std::size_t>(i)].lo[k] = round_down(std::min(b[0][int(k)], b[1][int(k)]));
      box[static_cast<std::size_t>(i)].hi[k] = round_up(std::max(b[0][int(k)], b[1][int(k)]));
    }
  }
  const std::vector<std::uint8_t> skip(static_cast<std::size_t>(n), 0);
  FoundList all = broad_phase(
      [&](std::int32_t i, std::int32_t j) {
        // the float boxes are rounded outwards: confirm with the exact ones
        const auto& x = boxes[static_cast<std::size_t>(i)];
        const auto& y = boxes[static_cast<std::size_t>(j)];
        for (int k = 0; k < 3; ++k)
          if (std::min(x[0][k], x[1][k]) > std::max(y[0][k], y[1][k]) ||
              std::min(y[0][k], y[1][k]) > std::max(x[0][k], x[1][k]))
            return kNone;
        return 0;
      },
      box, skip);
  std::sort(all.begin(), all.end());
  std::vector<std::array<std::int32_t, 2>> out(all.size());
  for (std::size_t k = 0; k < all.size(); ++k) out[k] = {all[k].a, all[k].b};
  return out;
}

std::optional<IntersectionKind> intersect_pair(const TriMesh& mesh, std::int32_t i, std::int32_t j,
                                               bool strict) {
  const auto n = static_cast<std::int32_t>(mesh.triangles.size());
  if (i < 0 || j < 0 || i >= n || j >= n)
    throw InputError("intersect_pair: triangle index outside [0, " + std::to_string(n - 1) + "]");
  const Tri& a = mesh.triangles[static_cast<std::size_t>(i)];
  const Tri& b = mesh.triangles[static_cast<std::size_t>(j)];
  if (i == j || a[0] == a[1] || a[1] == a[2] || a[0] == a[2] || b[0] == b[1] || b[1] == b[2] ||
      b[0] == b[2])
    return std::nullopt;
  const int k = pair_kind(mesh, i < j ? a : b, i < j ? b : a, strict);
  if (k == kNone) return std::nullopt;
  return static_cast<IntersectionKind>(k);
}

} // namespace anatomesh
