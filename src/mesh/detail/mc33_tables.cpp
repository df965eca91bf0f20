// Generation of the MC33 tables from the topology of the trilinear interpolant, and the exact
// interior test. See include/anatomesh/mesh/marching.hpp for the method.
#include "mesh/detail/mc33_tables.hpp"

#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/marching.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <map>
#include <numeric>

namespace anatomesh::detail::mc33 {
namespace {
std::atomic<bool> g_zipper_pretest{true}; // set_zipper_pretest

/// Union–find over a handful of nodes (no allocation).
template <int N> struct SmallSets {
  std::int8_t parent[N];
  SmallSets() {
    for (int i = 0; i < N; ++i) parent[i] = static_cast<std::int8_t>(i);
  }
  int find(int x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[std::max(a, b)] = static_cast<std::int8_t>(std::min(a, b));
  }
};

int edge_of(int a, int b) {
  for (int e = 0; e < 12; ++e) {
    if ((edge_corners[e][0] == a && edge_corners[e][1] == b) ||
        (edge_corners[e][0] == b && edge_corners[e][1] == a))
      return e;
  }
  return -1;
}

bool is_ambiguous_face(int cube_case, int f) {
  bool s[4];
  for (int i = 0; i < 4; ++i) s[i] = (cube_case >> face_corners[f][i]) & 1;
  return s[0] == s[2] && s[1] == s[3] && s[0] != s[1];
}

struct Point3 {
  double x, y, z;
};
Point3 derived_point[kMaxDerived];
Point3 edge_midpoint(int e) {
  if (e >= 12) return derived_point[e - 12];
  const int a = edge_corners[e][0], b = edge_corners[e][1];
  return {0.5 * (corner_x[a] + corner_x[b]), 0.5 * (corner_y[a] + corner_y[b]),
          0.5 * (corner_z[a] + corner_z[b])};
}
double dist2(const Point3& p, const Point3& q) {
  return (p.x - q.x) * (p.x - q.x) + (p.y - q.y) * (p.y - q.y) + (p.z - q.z) * (p.z - q.z);
}

/// True when cube edges a and b lie on a common face. A chord between two such vertices could be
/// chosen by the neighbouring cell too, giving an edge with four triangles, so chords never join
/// them (only loop segments do).
bool share_face_slow(int a, int b) {
  for (const auto& c : face_corners) {
    bool ha = false, hb = false;
    for (int i = 0; i < 4; ++i) {
      const int e = edge_of(c[i], c[(i + 1) % 4]);
      ha = ha || e == a;
      hb = hb || e == b;
    }
    if (ha && hb) return true;
  }
  return false;
}

bool share_face(int a, int b) {
  if (a >= 12 || b >= 12) return false; // interior vertices are private to the cell
  static const auto table = [] {
    std::array<std::array<bool, 12>, 12> t{};
    for (int x = 0; x < 12; ++x)
      for (int y = 0; y < 12; ++y) t[static_cast<std::size_t>(x)][static_cast<std::size_t>(y)] = share_face_slow(x, y);
    return t;
  }();
  return table[static_cast<std::size_t>(a)][static_cast<std::size_t>(b)];
}

/// Disc over a loop: a fan from the first vertex whose chords join no two vertices of a common
/// face; around the centre (id 12) when there is none or the loop has 7 or more vertices.
std::vector<LocalTri> disc(const std::vector<std::int8_t>& loop, std::int8_t centre_id,
                           bool& centre) {
  std::vector<LocalTri> tris;
  const int n = static_cast<int>(loop.size());
  auto at = [&](int i) { return loop[static_cast<std::size_t>(((i % n) + n) % n)]; };
  centre = true;
  if (n <= 6) {
    for (int k = 0; k < n && centre; ++k) {
      bool ok = true;
      for (int i = 2; i <= n - 2 && ok; ++i) ok = !share_face(at(k), at(k + i));
      if (!ok) continue;
      centre = false;
      for (int i = 1; i + 1 < n; ++i) tris.push_back({at(k), at(k + i), at(k + i + 1)});
    }
  }
  if (centre) {
    for (int i = 0; i < n; ++i) tris.push_back({centre_id, at(i), at(i + 1)});
  }
  return tris;
}

/// Triangulated annulus between loops a and b, both in their own boundary orientation: a is
/// walked forwards and b backwards. Of all zipper paths (every start offset, every order of
/// steps) the one with the shortest total diagonal length whose diagonals join no two vertices of
/// a common face is taken.
std::vector<LocalTri> band_search(const std::vector<std::int8_t>& a,
                                  const std::vector<std::int8_t>& b) {
  const int p = static_cast<int>(a.size()), q = static_cast<int>(b.size());
  const std::vector<std::int8_t> br(b.rbegin(), b.rend());
  auto A = [&](int i) { return a[static_cast<std::size_t>(i % p)]; };
  double best_cost = 1e300;
  int best_off = 0;
  std::uint32_t best_path = 0; // bit s set: step s advances a
  bool best_valid = false;
  for (int off = 0; off < q; ++off) {
    auto B = [&](int j) { return br[static_cast<std::size_t>((j + off) % q)]; };
    for (std::uint32_t path = 0; path < (1u << (p + q)); ++path) {
      if (std::popcount(path) != p) continue;
      int i = 0, j = 0;
      bool valid = !share_face(A(0), B(0));
      double cost = dist2(edge_midpoint(A(0)), edge_midpoint(B(0)));
      // each diagonal (i mod p, j mod q) may occur once, or the tube pinches
      std::array<bool, 16 * 16> seen{};
      seen[0] = true;
      bool simple = true;
      for (int s = 0; s < p + q; ++s) {
        if ((path >> s) & 1) ++i;
        else ++j;
        if (i < p || j < q) {
          valid = valid && !share_face(A(i), B(j));
          cost += dist2(edge_midpoint(A(i)), edge_midpoint(B(j)));
          bool& d = seen[static_cast<std::size_t>((i % p) * 16 + (j % q))];
          if (d) simple = false;
          d = true;
        }
      }
      if (!simple) continue;
      if ((valid && !best_valid) || (valid == best_valid && cost < best_cost)) {
        best_valid = valid;
        best_cost = cost;
        best_off = off;
        best_path = path;
      }
    }
  }
  auto B = [&](int j) { return br[static_cast<std::size_t>((j + best_off) % q)]; };
  std::vector<LocalTri> tris;
  int i = 0, j = 0;
  for (int s = 0; s < p + q; ++s) {
    if ((best_path >> s) & 1) {
      tris.push_back({A(i), A(i + 1), B(j)});
      ++i;
    } else {
      tris.push_back({B(j + 1), B(j), A(i)});
      ++j;
    }
  }
  return tris;
}

std::vector<LocalTri> band_memo(const std::vector<std::int8_t>& a,
                                const std::vector<std::int8_t>& b) {
  static std::map<std::pair<std::vector<std::int8_t>, std::vector<std::int8_t>>,
                  std::vector<LocalTri>>
      memo; // only used while the tables are built (under the static initialisation lock)
  auto key = std::make_pair(a, b);
  auto it = memo.find(key);
  if (it == memo.end()) it = memo.emplace(key, band_search(a, b)).first;
  return it->second;
}

bool band_valid(const std::vector<LocalTri>& tris, const std::vector<std::int8_t>& a) {
  auto in_a = [&](int v) { return std::find(a.begin(), a.end(), v) != a.end(); };
  for (const auto& t : tris)
    for (int k = 0; k < 3; ++k) {
      const int x = t[static_cast<std::size_t>(k)], y = t[static_cast<std::size_t>((k + 1) % 3)];
      if (in_a(x) != in_a(y) && share_face(x, y)) return false;
    }
  return true;
}

/// Tube between loops a and b. When every direct zipper would join two vertices of a common
/// face, the tube goes through a ring of three interior vertices (ids first_id .. first_id + 2,
/// each half-way between a vertex of a and one of b), as two bands.
std::vector<LocalTri> band(const std::vector<std::int8_t>& a, const std::vector<std::int8_t>& b,
                           std::int8_t first_id, Derived& derived) {
  std::vector<LocalTri> direct = band_memo(a, b);
  if (band_valid(direct, a)) return direct;
  const int p = static_cast<int>(a.size()), q = static_cast<int>(b.size());
  const std::vector<std::int8_t> br(b.rbegin(), b.rend());
  // alignment of b (reversed) against a with the smallest midpoint distances
  int best_off = 0;
  double best = 1e300;
  for (int off = 0; off < q; ++off) {
    double c = 0;
    for (int k = 0; k < 3; ++k)
      c += dist2(edge_midpoint(a[static_cast<std::size_t>(k * p / 3)]),
                 edge_midpoint(br[static_cast<std::size_t>((k * q / 3 + off) % q)]));
    if (c < best) {
      best = c;
      best_off = off;
    }
  }
  std::vector<std::int8_t> ring;
  for (int k = 0; k < 3; ++k) {
    const int ea = a[static_cast<std::size_t>(k * p / 3)];
    const int eb = br[static_cast<std::size_t>((k * q / 3 + best_off) % q)];
    const auto id = static_cast<std::int8_t>(first_id + k);
    derived[static_cast<std::size_t>(id - 12)] = static_cast<std::uint16_t>((1u << ea) | (1u << eb));
    const Point3 pa = edge_midpoint(ea), pb = edge_midpoint(eb);
    derived_point[id - 12] = {0.5 * (pa.x + pb.x), 0.5 * (pa.y + pb.y), 0.5 * (pa.z + pb.z)};
    ring.push_back(id);
  }
  // the ring runs along b's direction: a → ring is one band, reversed ring → b the other
  std::vector<std::int8_t> ring_as_b(ring.rbegin(), ring.rend());
  std::vector<LocalTri> tris = band_search(a, ring_as_b);
  const std::vector<std::int8_t> ring_fwd(ring_as_b.rbegin(), ring_as_b.rend());
  std::vector<LocalTri> second = band_search(ring_fwd, b);
  tris.insert(tris.end(), second.begin(), second.end());
  return tris;
}

bool share_lower_face(int x, int y);

/// Is there a zipper between loops a (forwards, from its first vertex) and b (backwards, any
/// start) whose diagonals all pass `allowed`? Lattice reachability, ignoring geometry.
template <class Allowed>
bool zipper_possible(const std::vector<std::int8_t>& a, const std::vector<std::int8_t>& b,
                     Allowed allowed) {
  const int p = static_cast<int>(a.size()), q = static_cast<int>(b.size());
  if (p > 12 || q > 12) return false;
  const std::vector<std::int8_t> br(b.rbegin(), b.rend());
  for (int off = 0; off < q; ++off) {
    bool reach[13][13] = {};
    for (int i = 0; i <= p; ++i)
      for (int j = 0; j <= q; ++j) {
        const int x = a[static_cast<std::size_t>(i % p)];
        const int y = br[static_cast<std::size_t>((j + off) % q)];
        const bool ok = (i == p && j == q) || allowed(x, y);
        if (i == 0 && j == 0) reach[0][0] = ok;
        else reach[i][j] = ok && ((i > 0 && reach[i - 1][j]) || (j > 0 && reach[i][j - 1]));
      }
    if (reach[p][q]) return true;
  }
  return false;
}

Entry build_entry(int cube_case, int mask) {
  Entry entry;
  auto pos = [&](int c) { return ((cube_case >> c) & 1) != 0; };
  // 1. segments per face: succ[enter edge] = exit edge (positive on the right seen from outside)
  int succ[12];
  std::fill(succ, succ + 12, -1);
  SmallSets<8> patches;
  for (int f = 0; f < 6; ++f) {
    const int* c = face_corners[f];
    const bool amb = is_ambiguous_face(cube_case, f);
    const bool join_pos = amb && ((mask >> f) & 1);
    for (int i = 0; i < 4; ++i) {
      const int a = c[i], b = c[(i + 1) % 4];
      if (pos(a) == pos(b)) patches.unite(a, b);
    }
    if (amb) {
      if (pos(c[0]) == join_pos) patches.unite(c[0], c[2]);
      else patches.unite(c[1], c[3]);
    }
    auto e = [&](int i, int j) { return edge_of(c[(i + 4) % 4], c[(j + 4) % 4]); };
    if (!amb) {
      int enter = -1, exit = -1;
      for (int i = 0; i < 4; ++i) {
        const bool sa = pos(c[i]), sb = pos(c[(i + 1) % 4]);
        if (!sa && sb) enter = e(i, i + 1);
        if (sa && !sb) exit = e(i, i + 1);
      }
      if (enter >= 0) succ[enter] = exit;
    } else {
      for (int i = 0; i < 4; ++i) {
        if (pos(c[i]) && !join_pos) succ[e(i - 1, i)] = e(i, i + 1); // cut off positive corner i
        if (!pos(c[i]) && join_pos) succ[e(i, i + 1)] = e(i - 1, i); // cut off negative corner i
      }
    }
  }
  // 2. loops
  bool used[12] = {};
  for (int e0 = 0; e0 < 12; ++e0) {
    if (succ[e0] < 0 || used[e0]) continue;
    std::vector<std::int8_t> loop;
    for (int e = e0; !used[e]; e = succ[e]) {
      used[e] = true;
      loop.push_back(static_cast<std::int8_t>(e));
    }
    entry.loops.push_back(std::move(loop));
  }
  for (std::size_t l = 0; l < entry.loops.size(); ++l) {
    bool centre = false;
    const auto id = static_cast<std::int8_t>(12 + l);
    entry.discs.push_back(disc(entry.loops[l], id, centre));
    entry.disc_uses_centre.push_back(centre ? 1 : 0);
    if (centre) {
      std::uint16_t mask = 0;
      for (auto e : entry.loops[l]) mask = static_cast<std::uint16_t>(mask | (1u << e));
      entry.derived[l] = mask;
    }
  }
  // 3. tube candidates: two loops bordering the same patch of one sign and different patches of
  // the other sign.
  const int nl = static_cast<int>(entry.loops.size());
  auto pos_corner = [&](int l) {
    const int e = entry.loops[static_cast<std::size_t>(l)][0];
    return pos(edge_corners[e][0]) ? edge_corners[e][0] : edge_corners[e][1];
  };
  auto neg_corner = [&](int l) {
    const int e = entry.loops[static_cast<std::size_t>(l)][0];
    return pos(edge_corners[e][0]) ? edge_corners[e][1] : edge_corners[e][0];
  };
  for (int la = 0; la < nl; ++la) {
    for (int lb = la + 1; lb < nl; ++lb) {
      const int pa = patches.find(pos_corner(la)), pb = patches.find(pos_corner(lb));
      const int na = patches.find(neg_corner(la)), nb = patches.find(neg_corner(lb));
      Tube t;
      t.loop_a = static_cast<std::int8_t>(la);
      t.loop_b = static_cast<std::int8_t>(lb);
      if (pa != pb && na == nb) {
        t.positive = true;
        t.corner_a = static_cast<std::int8_t>(pos_corner(la));
        t.corner_b = static_cast<std::int8_t>(pos_corner(lb));
      } else if (na != nb && pa == pb) {
        t.positive = false;
        t.corner_a = static_cast<std::int8_t>(neg_corner(la));
        t.corner_b = static_cast<std::int8_t>(neg_corner(lb));
      } else {
        continue;
      }
      const auto first = static_cast<std::int8_t>(16 + 3 * entry.tubes.size());
      if (first + 2 >= 12 + kMaxDerived) continue; // never reached: at most 6 candidates
      const auto& A = entry.loops[static_cast<std::size_t>(la)];
      const auto& B = entry.loops[static_cast<std::size_t>(lb)];
      t.tris = band(A, B, first, t.derived);
      if (zipper_possible(A, B, [](int x, int y) { return !share_face(x, y); })) t.direct |= 1;
      if (zipper_possible(A, B, [](int x, int y) { return !share_lower_face(x, y); }))
        t.direct |= 2;
      entry.tubes.push_back(std::move(t));
    }
  }
  return entry;
}

Tables build_tables() {
  Tables t;
  t.entries.resize(256 * 64);
  t.flat_begin.assign(256 * 64 + 1, 0);
  for (int c = 0; c < 256; ++c) {
    std::uint8_t amb = 0;
    for (int f = 0; f < 6; ++f)
      if (is_ambiguous_face(c, f)) amb = static_cast<std::uint8_t>(amb | (1u << f));
    t.ambiguous_faces[c] = amb;
  }
  for (int c = 0; c < 256; ++c) {
    bool any_tube = false;
    for (int m = 0; m < 64; ++m) {
      const int idx = c * 64 + m;
      t.flat_begin[static_cast<std::size_t>(idx)] = static_cast<std::uint32_t>(t.flat.size());
      if ((m & ~t.ambiguous_faces[c]) != 0) continue; // never looked up
      Entry e = build_entry(c, m);
      if (!e.tubes.empty()) any_tube = true;
      for (auto d : e.derived)
        if (d) any_tube = true; // interior vertices: handled by the general path
      for (std::size_t l = 0; l < e.discs.size(); ++l) {
        t.flat.insert(t.flat.end(), e.discs[l].begin(), e.discs[l].end());
        if (e.disc_uses_centre[l]) t.uses_centre[idx] = 1;
      }
      t.entries[static_cast<std::size_t>(idx)] = std::move(e);
    }
    t.needs_test[c] = (t.ambiguous_faces[c] != 0 || any_tube) ? 1 : 0;
  }
  t.flat_begin[256 * 64] = static_cast<std::uint32_t>(t.flat.size());
  return t;
}

} // namespace

const Tables& tables() {
  static const Tables t = build_tables();
  return t;
}

int face_mask(const double b[8], int cube_case) {
  const int amb = tables().ambiguous_faces[cube_case];
  int mask = 0;
  for (int f = 0; f < 6; ++f) {
    if (!((amb >> f) & 1)) continue;
    const int* c = face_corners[f];
    // asymptotic decider: the saddle value is above iso iff the product of the positive diagonal
    // exceeds that of the negative diagonal (the same expression for both cells of the face).
    const double d02 = b[c[0]] * b[c[2]], d13 = b[c[1]] * b[c[3]];
    const bool join_pos = b[c[0]] > 0 ? d02 > d13 : d13 > d02;
    if (join_pos) mask |= 1 << f;
  }
  return mask;
}

namespace {
/// The coefficients (A, B, C) of the slice's saddle discriminant D(t) = q0 q2 − q1 q3 = A t² +
/// B t + C, where q_c = b[c] + (b[c + 4] − b[c]) t is slice corner c at height t.
std::array<double, 3> saddle_discriminant(const double b[8]) {
  double al[4], be[4];
  for (int c = 0; c < 4; ++c) {
    al[c] = b[c];
    be[c] = b[c + 4] - b[c];
  }
  return {be[0] * be[2] - be[1] * be[3],
          al[0] * be[2] + al[2] * be[0] - al[1] * be[3] - al[3] * be[1],
          al[0] * al[2] - al[1] * al[3]};
}

/// The z-sweep's events in [0, 1], sorted: 0, the crossings of the four vertical edges, the
/// roots of the slice's saddle discriminant D(t) = q0 q2 − q1 q3 (q_c = b[c] + (b[c + 4] −
/// b[c]) t), and 1. Between two events neither the signs of the slice's corners nor the saddle
/// decision change. Returns their count (at most 8).
int sweep_events(const double b[8], double events[16]) {
  // Sweep in z: slice corners 0..3 (bottom order) interpolate b[c] and b[c + 4].
  int ne = 0;
  events[ne++] = 0.0;
  for (int c = 0; c < 4; ++c) {
    const double lo = b[c], hi = b[c + 4];
    if ((lo > 0) != (hi > 0)) {
      const double t = lo / (lo - hi);
      if (t > 0 && t < 1) events[ne++] = t;
    }
  }
  {
    const auto [A, B, C] = saddle_discriminant(b);
    auto add = [&](double t) {
      if (t > 0 && t < 1 && std::isfinite(t)) events[ne++] = t;
    };
    if (A == 0) {
      if (B != 0) add(-C / B);
    } else {
      const double disc = B * B - 4 * A * C;
      if (disc >= 0) {
        const double s = std::sqrt(disc);
        const double qv = -0.5 * (B + (B >= 0 ? s : -s));
        if (qv != 0) {
          add(qv / A);
          add(C / qv);
        } else {
          add(-B / (2 * A));
        }
      }
    }
  }
  events[ne++] = 1.0;
  std::sort(events, events + ne);
  return ne;
}

/// Calls f(s, d) for each interval between consecutive events, bottom to top, with the signs
/// s[c] (±1) of the slice's corners in it (taken at its middle) and, where they alternate
/// (s[0] = s[2] ≠ s[1] = s[3]), the diagonal its saddle joins: d = 0 for corners 0–2, 1 for 1–3
/// (the asymptotic decider: the positive corners are joined iff the product of their values
/// exceeds that of the negative ones); d = −1 elsewhere.
template <class F> void for_each_slice(const double b[8], F&& f) {
  double events[16];
  const int ne = sweep_events(b, events);
  for (int k = 0; k + 1 < ne; ++k) {
    if (!(events[k + 1] > events[k])) continue;
    const double t = 0.5 * (events[k] + events[k + 1]);
    double q[4];
    int s[4];
    for (int c = 0; c < 4; ++c) {
      q[c] = b[c] + (b[c + 4] - b[c]) * t;
      s[c] = q[c] > 0 ? 1 : -1;
    }
    int d = -1;
    if (s[0] == s[2] && s[1] == s[3] && s[0] != s[1]) {
      const double d02 = q[0] * q[2], d13 = q[1] * q[3];
      const bool join_pos = s[0] > 0 ? d02 > d13 : d13 > d02;
      d = (s[0] > 0) == join_pos ? 0 : 1;
    }
    f(s, d);
  }
}
} // namespace

void interior_components(const double b[8], int comp[8]) {
  // The reference's graph (interior_components_reference) has a node per slice corner and
  // interval; a corner's nodes of equal sign in consecutive intervals are joined. q_c is
  // linear in t and its rounded value monotone, so along a vertical edge the sign changes at
  // most once: the edge's nodes form at most two runs, each joined in itself. Here each run is
  // one node (corner c, run r: id c + 4 r; r = 1 once the sign differs from the first
  // interval's) and only the slice's own links are made, between the runs alive in that
  // interval. The bottom corner c is run 0 of edge c, the top corner c + 4 the run of the last
  // interval: the same partition of the eight corners as the reference, in a fifth of the
  // nodes and unions. comp holds component labels 0..7.
  // The eight run nodes' component labels, one byte each in a register (node x: byte x), so
  // that a union relabels with a few word operations instead of chasing parents in memory.
  constexpr std::uint64_t kOnes = 0x0101010101010101ull, kLow7 = 0x7f7f7f7f7f7f7f7full;
  std::uint64_t label = 0x0706050403020100ull;
  const auto of = [&](int x) { return (label >> (8 * x)) & 0xff; };
  const auto unite = [&](int x, int y) {
    const std::uint64_t lx = of(x), ly = of(y);
    if (lx == ly) return;
    const std::uint64_t d = label ^ (ly * kOnes); // zero bytes: the nodes labelled ly
    const std::uint64_t zero = ~(((d & kLow7) + kLow7) | d | kLow7); // 0x80 in each zero byte
    const std::uint64_t bytes = (zero >> 7) * 0xff;
    label = (label & ~bytes) | ((lx * kOnes) & bytes);
  };
  int first[4] = {0, 0, 0, 0}, run[4] = {0, 1, 2, 3};
  bool any = false;
  for_each_slice(b, [&](const int s[4], int d) {
    if (!any) std::copy(s, s + 4, first);
    any = true;
    for (int c = 0; c < 4; ++c)
      run[c] = c + (s[c] != first[c] ? 4 : 0);
    for (int c = 0; c < 4; ++c)
      if (s[c] == s[(c + 1) % 4]) unite(run[c], run[(c + 1) % 4]);
    if (d >= 0) unite(run[d], run[d + 2]);
  });
  for (int c = 0; c < 4; ++c) {
    comp[c] = static_cast<int>(of(c));
    comp[c + 4] = static_cast<int>(of(run[c]));
  }
}

void set_zipper_pretest(bool on) {
  g_zipper_pretest.store(on);
}

unsigned interior_joins(const double b[8]) {
  // The z-sweep's links between slice corners of one sign that are neighbours in the slice lie
  // on a side face, and so do the runs along the vertical edges: only a slice whose corners
  // alternate in sign (s0 = s2 ≠ s1 = s3), where the saddle joins one diagonal, can join
  // corners through the interior. Slice corner c's sign flips once, at the crossing t_c of its
  // edge, so the slices pass through an alternating pattern P iff the corners where the bottom
  // pattern differs from P all cross, and all of them before any other corner crosses; P then
  // holds on (lo, hi), between those two crossings (or an end of the cell). There the saddle
  // joins corners 0 and 2 iff D(t) = q0 q2 − q1 q3 > 0 (q_c, the slice corners' values, are
  // linear in t, so D is quadratic). At each end of (lo, hi) the joined diagonal continues a
  // face connection: at a crossing of corner c, q_c = 0 and D joins the diagonal without c,
  // whose corners c's side faces joined just beyond; at t = 0 or 1 it is the face's own saddle.
  // So a join that no face makes needs D to leave the sign it has at both ends and come back
  // (two roots inside), and joins the diagonal of D's sign at its vertex. Near ties (and
  // crossings that round to an end of the edge) count as both signs, so that the sweep decides.
  constexpr unsigned kBoth = kJoinPositive | kJoinNegative;
  constexpr double kTie = 1e-9;
  unsigned bottom = 0, crossing = 0;
  double t[4] = {0, 0, 0, 0};
  for (int c = 0; c < 4; ++c) {
    const bool lo = b[c] > 0, hi = b[c + 4] > 0;
    bottom |= unsigned(lo) << c;
    if (lo != hi) {
      t[c] = b[c] / (b[c] - b[c + 4]);
      if (!(t[c] > kTie && t[c] < 1 - kTie)) return kBoth;
      crossing |= 1u << c;
    }
  }
  const auto [A, B, C] = saddle_discriminant(b);
  const double tie = kTie * (std::abs(A) + std::abs(B) + std::abs(C));
  const auto D = [&](double x) { return (A * x + B) * x + C; };
  unsigned joins = 0;
  for (const unsigned pattern : {0b0101u, 0b1010u}) {
    const unsigned first = bottom ^ pattern; // the corners that must cross to reach it
    if ((first & ~crossing) != 0) continue;
    double lo = 0, hi = 1;
    for (int c = 0; c < 4; ++c) {
      if ((first >> c) & 1)
        lo = std::max(lo, t[c]);
      else if ((crossing >> c) & 1)
        hi = std::min(hi, t[c]);
    }
    if (lo >= hi - kTie) {
      if (lo < hi + kTie) return kBoth;
      continue;
    }
    const double dl = D(lo), dh = D(hi);
    if (std::abs(dl) <= tie || std::abs(dh) <= tie) return kBoth;
    if ((dl > 0) != (dh > 0) || A == 0) continue; // at most one root inside
    const double v = -B / (2 * A);
    if (!(v > lo && v < hi)) continue; // monotone on (lo, hi): no root
    const double dv = D(v);
    if (std::abs(dv) <= tie) return kBoth;
    if ((dv > 0) == (dl > 0)) continue; // no root
    // corners 0 and 2 are positive in pattern 0101: D > 0 joins the positive diagonal there
    const bool positive_02 = pattern == 0b0101u;
    joins |= (dv > 0) == positive_02 ? kJoinPositive : kJoinNegative;
  }
  return joins;
}

void interior_components_reference(const double b[8], int comp[8]) {
  // Sweep in z: slice corners 0..3 (bottom order) interpolate b[c] and b[c + 4].
  // nodes: 8 cube corners + 4 per interval (at most 7 intervals)
  SmallSets<8 + 4 * 8> sets;
  int prev_sign[4] = {0, 0, 0, 0};
  int intervals = 0;
  for_each_slice(b, [&](const int s[4], int d) {
    const int base = 8 + 4 * intervals;
    for (int c = 0; c < 4; ++c) {
      if (s[c] == s[(c + 1) % 4]) sets.unite(base + c, base + (c + 1) % 4);
    }
    if (d >= 0) sets.unite(base + d, base + d + 2);
    if (intervals == 0) {
      for (int c = 0; c < 4; ++c)
        sets.unite(c, base + c);
    } else {
      for (int c = 0; c < 4; ++c)
        if (s[c] == prev_sign[c]) sets.unite(base - 4 + c, base + c);
    }
    for (int c = 0; c < 4; ++c)
      prev_sign[c] = s[c];
    ++intervals;
  });
  const int last = 8 + 4 * (intervals - 1);
  for (int c = 0; c < 4; ++c) sets.unite(c + 4, last + c);
  for (int c = 0; c < 8; ++c) comp[c] = sets.find(c);
}

namespace {

struct P3 {
  double x, y, z;
};
P3 operator+(const P3& a, const P3& b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
P3 operator-(const P3& a, const P3& b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
P3 operator*(double s, const P3& a) { return {s * a.x, s * a.y, s * a.z}; }
double norm2(const P3& a) { return a.x * a.x + a.y * a.y + a.z * a.z; }

constexpr int kIds = 12 + kMaxDerived; // local ids: 12 cube edges, then interior vertices

/// Crossing of edge e in local cell coordinates (b = value − iso at the corners), clamped off the
/// corners as the extractors' edge vertices are (kMinEdgeT).
P3 edge_point(const double b[8], int e) {
  const int c0 = edge_corners[e][0], c1 = edge_corners[e][1];
  const double t = std::clamp(b[c0] / (b[c0] - b[c1]), kMinEdgeT, 1.0 - kMinEdgeT);
  return {corner_x[c0] + t * (corner_x[c1] - corner_x[c0]),
          corner_y[c0] + t * (corner_y[c1] - corner_y[c0]),
          corner_z[c0] + t * (corner_z[c1] - corner_z[c0])};
}

/// The trilinear interpolant of the corner values b at local point p.
double trilinear(const double b[8], const P3& p) {
  double v = 0;
  for (int c = 0; c < 8; ++c)
    v += b[c] * (corner_x[c] ? p.x : 1 - p.x) * (corner_y[c] ? p.y : 1 - p.y) *
         (corner_z[c] ? p.z : 1 - p.z);
  return v;
}

/// Do the crossings on edges x and y lie on a common face that is not one of the cell's upper
/// faces (+z, +y, +x)? A tube may run a chord along an upper face only: the neighbour across
/// that face sees it as a lower face, so two cells never put chords on the same face (which
/// could duplicate an edge or cross). Interior vertices lie on no face.
bool share_lower_face(int x, int y) {
  if (x >= 12 || y >= 12) return false;
  static const auto table = [] {
    auto on = [](int e, int f) {
      int hits = 0;
      for (int k = 0; k < 4; ++k)
        hits += (face_corners[f][k] == edge_corners[e][0]) + (face_corners[f][k] == edge_corners[e][1]);
      return hits == 2;
    };
    std::array<std::array<bool, 12>, 12> t{};
    for (int e = 0; e < 12; ++e)
      for (int g = 0; g < 12; ++g)
        for (int f : {0, 2, 4})
          if (on(e, f) && on(g, f)) t[static_cast<std::size_t>(e)][static_cast<std::size_t>(g)] = true;
    return t;
  }();
  return table[static_cast<std::size_t>(x)][static_cast<std::size_t>(y)];
}

/// Sign of ((q − p) × (r − p)) · (c − p).
int side(const P3& p, const P3& q, const P3& r, const P3& c) {
  const double ux = q.x - p.x, uy = q.y - p.y, uz = q.z - p.z;
  const double vx = r.x - p.x, vy = r.y - p.y, vz = r.z - p.z;
  const double wx = c.x - p.x, wy = c.y - p.y, wz = c.z - p.z;
  const double d = (uy * vz - uz * vy) * wx + (uz * vx - ux * vz) * wy + (ux * vy - uy * vx) * wz;
  return (d > 1e-12) - (d < -1e-12);
}

/// Which chords a zipper may use between two vertices on one cube face (never a non-contour
/// chord on a lower face, see `share_lower_face`).
enum class Chords { none, upper };

/// A zipper between loops a and b (a forwards, b backwards, as `band_search`) over the vertex
/// positions `pos` (by local id): a dynamic programme over the (i, j) lattice, every start
/// offset of b, minimising the sum of diagonal lengths. With a viewpoint, all triangles must
/// face the same way (`want`) as seen from it: each triangle then projects radially from the
/// viewpoint onto the cell boundary, where the two loops are disjoint simple curves, so the band
/// cannot fold through itself. Diagonals joining two vertices of a common face are refused (with
/// `Chords::upper`: only on the lower faces). False when there is no admissible zipper.
bool zipper_from(const P3* pos, const std::vector<std::int8_t>& a,
                 const std::vector<std::int8_t>& bl, const P3* view, int want, Chords chords,
                 std::vector<LocalTri>& out) {
  const int p = static_cast<int>(a.size()), q = static_cast<int>(bl.size());
  if (p > 12 || q > 12) return false;
  // Fixed-size buffers and no integer division in the programme: this runs for every viewpoint
  // and ring that choose_tube tries (hundreds of times for a cell with a tunnel). Every start
  // offset of b meets the same vertex pairs and triangles again, so the diagonal lengths,
  // refusals and facing tests are memoised by loop position (ai into a, bj into br), each
  // computed once, when first needed, by the same expression.
  std::array<std::int8_t, 12> br{};
  std::copy(bl.rbegin(), bl.rend(), br.begin());
  int ai_of[13], bj_of[13]; // loop positions of A(i) = a[i mod p] and B(j) = br[(j + off) mod q]
  for (int i = 0; i <= p; ++i)
    ai_of[i] = i % p;
  double len_m[12][12];
  std::int8_t refused_m[12][12], a_step_m[12][12], b_step_m[12][12]; // -1: not yet known
  for (int i = 0; i < p; ++i) {
    std::fill(len_m[i], len_m[i] + q, -1.0);
    std::fill(refused_m[i], refused_m[i] + q, std::int8_t{-1});
    std::fill(a_step_m[i], a_step_m[i] + q, std::int8_t{-1});
    std::fill(b_step_m[i], b_step_m[i] + q, std::int8_t{-1});
  }
  const auto id_a = [&](int ai) { return static_cast<int>(a[static_cast<std::size_t>(ai)]); };
  const auto id_b = [&](int bj) { return static_cast<int>(br[static_cast<std::size_t>(bj)]); };
  const auto memo = [](std::int8_t& m, auto&& f) {
    if (m < 0) m = f() ? 1 : 0;
    return m != 0;
  };
  const auto len = [&](int ai, int bj) {
    double& m = len_m[ai][bj];
    if (m < 0) m = std::sqrt(norm2(pos[id_a(ai)] - pos[id_b(bj)]));
    return m;
  };
  const auto refused = [&](int ai, int bj) {
    return memo(refused_m[ai][bj], [&] {
      return chords == Chords::upper ? share_lower_face(id_a(ai), id_b(bj))
                                     : share_face(id_a(ai), id_b(bj));
    });
  };
  // the a-step triangle (a[ai − 1], a[ai], br[bj]) and the b-step one (br[bj], br[bj − 1], a[ai])
  // face `want` as seen from the viewpoint
  const auto a_step_ok = [&](int ai, int bj) {
    return view == nullptr || memo(a_step_m[ai][bj], [&] {
             return side(pos[id_a(ai == 0 ? p - 1 : ai - 1)], pos[id_a(ai)], pos[id_b(bj)],
                         *view) == want;
           });
  };
  const auto b_step_ok = [&](int ai, int bj) {
    return view == nullptr || memo(b_step_m[ai][bj], [&] {
             return side(pos[id_b(bj)], pos[id_b(bj == 0 ? q - 1 : bj - 1)], pos[id_a(ai)],
                         *view) == want;
           });
  };
  if (g_zipper_pretest.load(std::memory_order_relaxed)) {
    // Every zipper has one a-step triangle per edge of a and one b-step triangle per edge of b,
    // each ending on a diagonal that is not refused (the last one closes on the first, which is
    // not refused either): an edge without such a partner in the other loop rules out every
    // start offset. The tests are the programme's own, memoised; most viewpoints that choose_tube
    // tries in vain end here.
    for (int ai = 0; ai < p; ++ai) {
      bool any = false;
      for (int bj = 0; bj < q && !any; ++bj)
        any = !refused(ai, bj) && a_step_ok(ai, bj);
      if (!any) return false;
    }
    for (int bj = 0; bj < q; ++bj) {
      bool any = false;
      for (int ai = 0; ai < p && !any; ++ai)
        any = !refused(ai, bj) && b_step_ok(ai, bj);
      if (!any) return false;
    }
  }
  double best = 1e300;
  std::array<LocalTri, 24> best_tris{}, tris{}; // a zipper has p + q ≤ 24 triangles
  int best_n = 0;
  constexpr double kInf = 1e300;
  for (int off = 0; off < q; ++off) {
    for (int j = 0; j <= q; ++j)
      bj_of[j] = (j + off) % q;
    if (refused(0, bj_of[0])) continue;
    double cost[13][13];
    std::int8_t from[13][13]; // 1: reached by an a-step, 2: by a b-step
    for (int i = 0; i <= p; ++i)
      std::fill(cost[i], cost[i] + q + 1, kInf);
    cost[0][0] = len(0, bj_of[0]);
    bool alive = true; // some state of the previous row is reachable
    for (int i = 0; i <= p && alive; ++i) {
      alive = i == 0;
      const int ai = ai_of[i];
      for (int j = 0; j <= q; ++j) {
        if (i == 0 && j == 0) continue;
        const int bj = bj_of[j];
        const bool diag_ok = (i == p && j == q) || !refused(ai, bj);
        double c1 = kInf, c2 = kInf;
        if (i > 0 && cost[i - 1][j] < kInf && a_step_ok(ai, bj)) c1 = cost[i - 1][j];
        if (j > 0 && cost[i][j - 1] < kInf && b_step_ok(ai, bj)) c2 = cost[i][j - 1];
        if (!diag_ok || (c1 == kInf && c2 == kInf)) continue;
        const double d = (i == p && j == q) ? 0.0 : len(ai, bj);
        if (c1 <= c2) {
          cost[i][j] = c1 + d;
          from[i][j] = 1;
        } else {
          cost[i][j] = c2 + d;
          from[i][j] = 2;
        }
        alive = true;
      }
    }
    if (!(cost[p][q] < best)) continue;
    // walk back; reject paths that repeat a diagonal (the tube would pinch)
    int n = 0;
    std::array<bool, 13 * 13> seen{};
    bool simple = true;
    int i = p, j = q;
    const auto A = [&](int k) { return static_cast<std::int8_t>(id_a(ai_of[k])); };
    const auto B = [&](int k) { return static_cast<std::int8_t>(id_b(bj_of[k])); };
    while (i > 0 || j > 0) {
      if (i < p || j < q) {
        bool& d = seen[static_cast<std::size_t>(ai_of[i] * 13 + (j == q ? 0 : j))];
        if (d) simple = false;
        d = true;
      }
      if (from[i][j] == 1) {
        tris[static_cast<std::size_t>(n++)] = {A(i - 1), A(i), B(j)};
        --i;
      } else {
        tris[static_cast<std::size_t>(n++)] = {B(j), B(j - 1), A(i)};
        --j;
      }
    }
    if (seen[0]) simple = false;
    if (!simple) continue;
    best = cost[p][q];
    best_tris = tris;
    best_n = n;
  }
  if (best_n == 0) return false;
  out.insert(out.end(), std::make_reverse_iterator(best_tris.begin() + best_n), best_tris.rend());
  return true;
}

/// `zipper_from` starting at a's first vertex; without a viewpoint, when every start offset of b
/// only gives a path that repeats a diagonal, the other start vertices of a are tried too.
bool zipper(const P3* pos, const std::vector<std::int8_t>& a, const std::vector<std::int8_t>& bl,
            const P3* view, int want, Chords chords, std::vector<LocalTri>& out) {
  if (zipper_from(pos, a, bl, view, want, chords, out)) return true;
  if (view != nullptr) return false;
  std::vector<std::int8_t> rot = a;
  for (std::size_t k = 1; k < a.size(); ++k) {
    std::rotate(rot.begin(), rot.begin() + 1, rot.end());
    if (zipper_from(pos, rot, bl, view, want, chords, out)) return true;
  }
  return false;
}

P3 cross(const P3& a, const P3& b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
double dot(const P3& a, const P3& b) { return a.x * b.x + a.y * b.y + a.z * b.z; }

/// Sign of the orientation of (a, b, c, d), or 0 when it is too small to be sure of (local
/// coordinates are in [0, 1], so the rounding error of the double evaluation is ~1e-15).
int orient_sure(const P3& a, const P3& b, const P3& c, const P3& d) {
  const double v = dot(cross(b - a, c - a), d - a);
  return (v > 1e-11) - (v < -1e-11);
}

enum class Verdict { no, yes, unsure };

/// Does the closed segment pq meet the closed triangle abc? Unsure in near-degenerate positions.
Verdict segment_triangle(const P3& p, const P3& q, const P3& a, const P3& b, const P3& c) {
  const int sp = orient_sure(a, b, c, p), sq = orient_sure(a, b, c, q);
  if (sp != 0 && sp == sq) return Verdict::no;
  if (sp == 0 || sq == 0) return Verdict::unsure;
  const int s1 = orient_sure(p, q, a, b), s2 = orient_sure(p, q, b, c), s3 = orient_sure(p, q, c, a);
  if (s1 == 0 || s2 == 0 || s3 == 0) {
    const bool apart = (s1 > 0 || s2 > 0 || s3 > 0) && (s1 < 0 || s2 < 0 || s3 < 0);
    return apart ? Verdict::no : Verdict::unsure;
  }
  return s1 == s2 && s2 == s3 ? Verdict::yes : Verdict::no;
}

/// Do two triangles of one cell (local ids) meet beyond what they share (the semantics of
/// `self_intersections`: sharing an edge, only a coplanar fold counts; sharing a vertex, only an
/// opposite edge meeting the other triangle)? A fast double test that says `unsure` in
/// near-degenerate positions.
Verdict pair_verdict(const P3* pos, const LocalTri& t1, const LocalTri& t2) {
  int shared = 0, i1[3] = {-1, -1, -1};
  for (int k = 0; k < 3; ++k)
    for (int l = 0; l < 3; ++l)
      if (t1[static_cast<std::size_t>(k)] == t2[static_cast<std::size_t>(l)]) {
        ++shared;
        i1[k] = l;
      }
  auto P = [&](const LocalTri& t, int k) { return pos[t[static_cast<std::size_t>(k)]]; };
  if (shared == 3) return Verdict::yes;
  auto merge = [](Verdict& acc, Verdict v) {
    if (v == Verdict::yes) acc = Verdict::yes;
    else if (v == Verdict::unsure && acc == Verdict::no) acc = Verdict::unsure;
  };
  if (shared == 2) {
    int a = 0, b = 0;
    for (int k = 0; k < 3; ++k)
      if (i1[k] < 0) a = k;
    for (int l = 0; l < 3; ++l) {
      bool in1 = false;
      for (int k = 0; k < 3; ++k) in1 = in1 || i1[k] == l;
      if (!in1) b = l;
    }
    const int k0 = (a + 1) % 3, k1 = (a + 2) % 3;
    return orient_sure(P(t1, k0), P(t1, k1), P(t1, a), P(t2, b)) != 0 ? Verdict::no
                                                                     : Verdict::unsure;
  }
  if (shared == 1) {
    int k = 0, l = 0;
    for (int x = 0; x < 3; ++x)
      if (i1[x] >= 0) {
        k = x;
        l = i1[x];
      }
    const P3 s = P(t1, k), a1 = P(t1, (k + 1) % 3), a2 = P(t1, (k + 2) % 3);
    const P3 b1 = P(t2, (l + 1) % 3), b2 = P(t2, (l + 2) % 3);
    Verdict v = Verdict::no;
    merge(v, segment_triangle(a1, a2, s, b1, b2));
    merge(v, segment_triangle(b1, b2, s, a1, a2));
    return v;
  }
  // disjoint vertex sets: non-coplanar triangles meet iff an edge of one meets the other
  Verdict v = Verdict::no;
  for (int k = 0; k < 3 && v != Verdict::yes; ++k) {
    merge(v, segment_triangle(P(t1, k), P(t1, (k + 1) % 3), P(t2, 0), P(t2, 1), P(t2, 2)));
    merge(v, segment_triangle(P(t2, k), P(t2, (k + 1) % 3), P(t1, 0), P(t1, 1), P(t1, 2)));
  }
  return v;
}

/// Intersecting pairs among the triangles `tris` over the local positions `pos`: the fast test
/// above, and where it is unsure the exact test of intersect.hpp (every contact counts).
std::int64_t crossing_pairs(const P3* pos, const std::vector<LocalTri>& tris) {
  std::int64_t n = 0;
  bool unsure = false;
  for (std::size_t x = 0; x < tris.size(); ++x)
    for (std::size_t y = x + 1; y < tris.size(); ++y) {
      const Verdict v = pair_verdict(pos, tris[x], tris[y]);
      n += v == Verdict::yes;
      unsure = unsure || v == Verdict::unsure;
    }
  if (!unsure) return n;
  TriMesh m;
  m.points.resize(kIds, Vec3d::Zero());
  for (int k = 0; k < kIds; ++k) m.points[static_cast<std::size_t>(k)] = Vec3d(pos[k].x, pos[k].y, pos[k].z);
  m.triangles.reserve(tris.size());
  for (const auto& t : tris) m.triangles.push_back({t[0], t[1], t[2]});
  return self_intersections(m, {.max_listed = 0}).count;
}

/// A tube candidate: its triangles and the interior ids it places (bits of id − 12).
struct TubeChoice {
  std::vector<LocalTri> tris;
  std::uint64_t used = 0;
};

/// Ring tube between loops a and b: r interior vertices (ids first .. first + r − 1), vertex k
/// derived from the midpoint M of a vertex of a and one of b (the pairs spread evenly over both
/// loops, aligned for the shortest distances), moved towards the point Q (the centroid of both
/// loops' crossings, or the cell centre): onto the trilinear iso-surface when the interpolant
/// changes sign between M and Q (bisection), else a fraction `pull` of the way. Every ring
/// vertex is strictly inside the cell, so no tube triangle lies on a cell face. The two bands
/// (a → ring, ring → b) are the shortest zippers over the actual positions.
bool ring_tube(const double b[8], P3* pos, const std::vector<std::int8_t>& a,
               const std::vector<std::int8_t>& bl, int r, bool to_centre, double pull,
               bool to_surface, bool facing, int want, int first, TubeChoice& out) {
  const int p = static_cast<int>(a.size()), q = static_cast<int>(bl.size());
  if (first + r > kIds) return false;
  const std::vector<std::int8_t> br(bl.rbegin(), bl.rend());
  P3 Q{0.5, 0.5, 0.5};
  if (!to_centre) {
    Q = {0, 0, 0};
    for (auto e : a) Q = Q + (1.0 / (p + q)) * pos[e];
    for (auto e : bl) Q = Q + (1.0 / (p + q)) * pos[e];
  }
  int best_off = 0;
  double best = 1e300;
  for (int off = 0; off < q; ++off) {
    double c = 0;
    for (int k = 0; k < r; ++k)
      c += norm2(pos[a[static_cast<std::size_t>(k * p / r)]] -
                 pos[br[static_cast<std::size_t>((k * q / r + off) % q)]]);
    if (c < best) {
      best = c;
      best_off = off;
    }
  }
  const double fq = trilinear(b, Q);
  std::vector<std::int8_t> ring;
  for (int k = 0; k < r; ++k) {
    const P3 pa = pos[a[static_cast<std::size_t>(k * p / r)]];
    const P3 pb = pos[br[static_cast<std::size_t>((k * q / r + best_off) % q)]];
    const P3 m = 0.5 * (pa + pb);
    const double fm = trilinear(b, m);
    double t = pull;
    if (to_surface && ((fm > 0) != (fq > 0)) && fm != 0) {
      double lo = 0, hi = 1; // f(m + lo (Q − m)) has the sign of fm
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (lo + hi);
        if ((trilinear(b, m + mid * (Q - m)) > 0) == (fm > 0)) lo = mid;
        else hi = mid;
      }
      t = std::clamp(0.5 * (lo + hi), 1e-3, 1.0 - 1e-3);
    }
    const int id = first + k;
    pos[id] = m + t * (Q - m);
    out.used |= std::uint64_t{1} << (id - 12);
    ring.push_back(static_cast<std::int8_t>(id));
  }
  // the ring runs along b's direction: a → ring is one band, reversed ring → b the other
  const std::vector<std::int8_t> ring_as_b(ring.rbegin(), ring.rend());
  out.tris.clear();
  // with `facing`, the triangles of both bands face the ring's centroid (inside the tunnel)
  P3 view{0, 0, 0};
  for (auto id : ring) view = view + (1.0 / r) * pos[id];
  const P3* v = facing ? &view : nullptr;
  if (!zipper(pos, a, ring_as_b, v, want, Chords::none, out.tris)) return false;
  return zipper(pos, ring, bl, v, want, Chords::none, out.tris);
}

/// The tube between loops a and b of a cell whose other triangles are `others`: the first
/// candidate that crosses neither itself nor `others` (exact test over the actual positions),
/// else the candidate with the fewest crossing pairs. Candidates, in order: direct zippers
/// facing a viewpoint in the tunnel (see `zipper`; the midpoint of the loop centroids or a point
/// of a 3×3×3 lattice; first without face chords, then with chords on the upper faces), the
/// tabled band when it joins no two vertices of a common face, then ring tubes (3 to 6 ring
/// vertices, see `ring_tube`). Seen from inside the tunnel, a direct band faces the viewpoint
/// when the tube encloses negative values (normals point towards lower values) and faces away
/// when it encloses positive ones.
TubeChoice choose_tube(const double b[8], P3* pos, const Tube& tube,
                       const std::vector<std::int8_t>& a, const std::vector<std::int8_t>& bl,
                       const std::vector<LocalTri>& others, int first) {
  TubeChoice best;
  std::int64_t best_pairs = -1;
  std::vector<LocalTri> all;
  std::vector<std::vector<LocalTri>> tried;
  auto consider = [&](TubeChoice& c, bool direct) {
    if (direct) { // the same zipper is often found from several viewpoints
      if (std::find(tried.begin(), tried.end(), c.tris) != tried.end()) return false;
      tried.push_back(c.tris);
    }
    all = others;
    all.insert(all.end(), c.tris.begin(), c.tris.end());
    const std::int64_t n = crossing_pairs(pos, all);
    if (best_pairs < 0 || n < best_pairs) {
      best_pairs = n;
      best = c;
    }
    return n == 0;
  };
  const int want = tube.positive ? -1 : 1;
  const int p = static_cast<int>(a.size()), q = static_cast<int>(bl.size());
  P3 ca{0, 0, 0}, cb{0, 0, 0};
  for (auto e : a) ca = ca + (1.0 / p) * pos[e];
  for (auto e : bl) cb = cb + (1.0 / q) * pos[e];
  for (Chords chords : {Chords::none, Chords::upper})
    for (int view = 0; view <= 27; ++view) {
      if (!((tube.direct >> (chords == Chords::none ? 0 : 1)) & 1)) break;
      P3 c = 0.5 * (ca + cb);
      if (view > 0) {
        const int k = view - 1;
        c = {0.2 + 0.3 * (k % 3), 0.2 + 0.3 * (k / 3 % 3), 0.2 + 0.3 * (k / 9)};
      }
      TubeChoice t;
      if (zipper(pos, a, bl, &c, want, chords, t.tris) && consider(t, true)) return best;
    }
  bool tabled_ring = false;
  for (auto d : tube.derived) tabled_ring = tabled_ring || d != 0;
  if (!tabled_ring && band_valid(tube.tris, a)) {
    TubeChoice t{tube.tris, 0};
    if (consider(t, true)) return best;
  }
  P3 saved[kIds];
  std::copy(pos, pos + kIds, saved);
  P3 best_pos[kIds];
  std::copy(pos, pos + kIds, best_pos);
  for (int r = 3; r <= std::min(std::max(p, q), 6); ++r)
    for (bool facing : {false, true})
    for (bool to_centre : {false, true})
      for (int place = 0; place < 4; ++place) {
        TubeChoice t;
        std::copy(saved, saved + kIds, pos);
        const double pull = place == 0 ? 0.25 : 0.25 * place;
        if (!ring_tube(b, pos, a, bl, r, to_centre, pull, place == 0, facing, want, first, t))
          continue;
        const std::int64_t before = best_pairs;
        const bool clean = consider(t, false);
        if (best_pairs != before || clean) std::copy(pos, pos + kIds, best_pos);
        if (clean) return best;
      }
  std::copy(best_pos, best_pos + kIds, pos);
  if (best.tris.empty()) { // never seen: the tabled tube, its ring at the means of crossings
    best = TubeChoice{tube.tris, 0};
    for (int k = 0; k < kMaxDerived; ++k) {
      const std::uint16_t m = tube.derived[static_cast<std::size_t>(k)];
      if (m == 0) continue;
      P3 s{0, 0, 0};
      for (int e = 0; e < 12; ++e)
        if ((m >> e) & 1) s = s + 0.5 * edge_point(b, e);
      pos[12 + k] = s;
      best.used |= std::uint64_t{1} << k;
    }
  }
  return best;
}

} // namespace

bool cell_triangles(const double b[8], int cube_case, std::vector<LocalTri>& out,
                    Interior& interior) {
  const Tables& t = tables();
  const int mask = face_mask(b, cube_case);
  const int idx = cube_case * 64 + mask;
  const Entry& e = t.entries[static_cast<std::size_t>(idx)];
  interior.used = 0;
  // centres of the tabled discs: the mean of the crossings on their loops
  auto place_centre = [&](std::size_t l) {
    P3 s{0, 0, 0};
    int n = 0;
    for (int k = 0; k < 12; ++k)
      if ((e.derived[l] >> k) & 1) {
        s = s + edge_point(b, k);
        ++n;
      }
    s = (1.0 / std::max(n, 1)) * s;
    interior.at[l] = {s.x, s.y, s.z};
    interior.used |= std::uint64_t{1} << l;
    return s;
  };
  // the tabled discs of every loop
  auto tabled_discs = [&] {
    out.insert(out.end(), t.flat.begin() + t.flat_begin[static_cast<std::size_t>(idx)],
               t.flat.begin() + t.flat_begin[static_cast<std::size_t>(idx) + 1]);
    if (t.uses_centre[idx])
      for (std::size_t l = 0; l < e.loops.size(); ++l)
        if (e.disc_uses_centre[l]) place_centre(l);
    return interior.used != 0;
  };
  if (e.tubes.empty()) return tabled_discs();
  // tube corners lie in different patches of the faces: only the interior can join them
  const unsigned joins = interior_joins(b);
  bool possible = false;
  for (const Tube& tube : e.tubes)
    possible = possible || (joins & (tube.positive ? kJoinPositive : kJoinNegative)) != 0;
  if (!possible) return tabled_discs();
  int comp[8];
  interior_components(b, comp);
  std::uint32_t consumed = 0;
  const Tube* chosen[6];
  int tubes = 0;
  for (const Tube& tube : e.tubes) {
    if (comp[tube.corner_a] != comp[tube.corner_b]) continue;
    if ((consumed >> tube.loop_a) & 1 || (consumed >> tube.loop_b) & 1) continue;
    consumed |= (1u << tube.loop_a) | (1u << tube.loop_b);
    if (tubes < 6) chosen[tubes++] = &tube;
  }
  if (tubes == 0) return tabled_discs(); // the interior joins no patches (the common case)
  P3 pos[kIds] = {};
  for (const auto& loop : e.loops)
    for (auto v : loop) pos[v] = edge_point(b, v);
  std::vector<LocalTri> discs;
  for (std::size_t l = 0; l < e.loops.size(); ++l) {
    if ((consumed >> l) & 1) continue;
    discs.insert(discs.end(), e.discs[l].begin(), e.discs[l].end());
    if (e.disc_uses_centre[l]) pos[12 + l] = place_centre(l);
  }
  std::vector<LocalTri> others = discs;
  int first = 16; // ids 12..15: disc centres (at most four loops)
  for (int k = 0; k < tubes; ++k) {
    const Tube& tube = *chosen[k];
    const TubeChoice c =
        choose_tube(b, pos, tube, e.loops[static_cast<std::size_t>(tube.loop_a)],
                    e.loops[static_cast<std::size_t>(tube.loop_b)], others, first);
    out.insert(out.end(), c.tris.begin(), c.tris.end());
    others.insert(others.end(), c.tris.begin(), c.tris.end());
    for (int id = 12; id < kIds; ++id)
      if ((c.used >> (id - 12)) & 1) {
        interior.at[static_cast<std::size_t>(id - 12)] = {pos[id].x, pos[id].y, pos[id].z};
        interior.used |= std::uint64_t{1} << (id - 12);
        first = std::max(first, id + 1);
      }
  }
  out.insert(out.end(), discs.begin(), discs.end());
  return interior.used != 0;
}

} // namespace anatomesh::detail::mc33
