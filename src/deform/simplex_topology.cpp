#include "anatomesh/deform/simplex_topology.hpp"

#include "anatomesh/core/error.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <tuple>

namespace anatomesh {
namespace {

using Nb = std::array<std::int32_t, 3>;
/// Per-vertex attributes edited like the positions (see adapt_simplex_mesh).
using Carried = std::span<std::vector<Vec3d>* const>;

int slot_of(const Nb& nb, std::int32_t v) {
  for (int k = 0; k < 3; ++k)
    if (nb[static_cast<std::size_t>(k)] == v) return k;
  return -1;
}

std::int32_t at(const Nb& nb, int k) { return nb[static_cast<std::size_t>(((k % 3) + 3) % 3)]; }

bool adjacent(const SimplexMesh& m, std::int32_t u, std::int32_t v) {
  return slot_of(m.neighbors[static_cast<std::size_t>(u)], v) >= 0;
}

std::int32_t face_size(const SimplexMesh& m, std::int32_t f) {
  return m.face_offsets[static_cast<std::size_t>(f) + 1] - m.face_offsets[static_cast<std::size_t>(f)];
}

void replace(SimplexMesh& m, std::int32_t w, std::int32_t from, std::int32_t to) {
  auto& nb = m.neighbors[static_cast<std::size_t>(w)];
  const int k = slot_of(nb, from);
  nb[static_cast<std::size_t>(k)] = to;
}

/// The local configuration of the edge u–v: nb_u = (v, a, b), nb_v = (u, c, d) cyclically;
/// F1 = face a→u→v→d, F2 = face c→v→u→b, Gu = face b→u→a, Gv = face d→v→c.
struct EdgeConf {
  std::int32_t u, v, a, b, c, d, F1, F2, Gu, Gv;
};

bool edge_conf(const SimplexMesh& m, std::int32_t u, std::int32_t v, EdgeConf& e) {
  const auto n = static_cast<std::int32_t>(m.vertex_count());
  if (u < 0 || v < 0 || u >= n || v >= n || u == v) return false;
  const auto& nu = m.neighbors[static_cast<std::size_t>(u)];
  const auto& nv = m.neighbors[static_cast<std::size_t>(v)];
  const int ku = slot_of(nu, v), kv = slot_of(nv, u);
  if (ku < 0 || kv < 0) return false;
  const auto& fu = m.face_of[static_cast<std::size_t>(u)];
  const auto& fv = m.face_of[static_cast<std::size_t>(v)];
  e = {u, v, at(nu, ku + 1), at(nu, ku + 2), at(nv, kv + 1), at(nv, kv + 2),
       at(fu, ku), at(fu, ku + 2), at(fu, ku + 1), at(fv, kv + 1)};
  return true;
}

bool contains(std::span<const std::int32_t> c, std::int32_t v) {
  return std::find(c.begin(), c.end(), v) != c.end();
}

bool distinct3(const Nb& nb, std::int32_t self) {
  return nb[0] != nb[1] && nb[1] != nb[2] && nb[0] != nb[2] && nb[0] != self && nb[1] != self &&
         nb[2] != self;
}

// ---- legality checks on the current faces (no edit) -------------------------------------------

bool can_split(const SimplexMesh& m, std::int32_t f, int ea, int eb, int max_degree) {
  if (f < 0 || static_cast<std::size_t>(f) >= m.face_count()) return false;
  const auto cyc = m.face(static_cast<std::size_t>(f));
  const int n = static_cast<int>(cyc.size());
  if (ea < 0 || eb < 0 || ea >= n || eb >= n || ea == eb) return false;
  const int gap = ((eb - ea) % n + n) % n; // vertices q1..p2
  if (gap + 2 > max_degree || n - gap + 2 > max_degree) return false;
  const auto p1 = cyc[static_cast<std::size_t>(ea)], q1 = cyc[static_cast<std::size_t>((ea + 1) % n)];
  const auto p2 = cyc[static_cast<std::size_t>(eb)], q2 = cyc[static_cast<std::size_t>((eb + 1) % n)];
  EdgeConf e1{}, e2{};
  if (!edge_conf(m, q1, p1, e1) || !edge_conf(m, q2, p2, e2)) return false;
  // The faces on the other side of the two edges gain a vertex each.
  const std::int32_t o1 = e1.F1 == f ? e1.F2 : e1.F1;
  const std::int32_t o2 = e2.F1 == f ? e2.F2 : e2.F1;
  if (o1 == f || o2 == f) return false;
  const int add1 = o1 == o2 ? 2 : 1;
  if (face_size(m, o1) + add1 > max_degree || face_size(m, o2) + add1 > max_degree) return false;
  return true;
}

bool can_merge(const SimplexMesh& m, const EdgeConf& e, int max_degree) {
  if (e.F1 == e.F2 || e.Gu == e.F1 || e.Gu == e.F2 || e.Gv == e.F1 || e.Gv == e.F2) return false;
  const int merged = face_size(m, e.F1) + face_size(m, e.F2) - 4;
  if (merged < 3 || merged > max_degree) return false;
  if (e.Gu == e.Gv) {
    if (face_size(m, e.Gu) < 5) return false;
  } else if (face_size(m, e.Gu) < 4 || face_size(m, e.Gv) < 4) {
    return false;
  }
  if (adjacent(m, e.a, e.b) || adjacent(m, e.c, e.d)) return false;
  // F1 and F2 may share only u and v, or the merged face would visit a vertex twice.
  for (auto w : m.face(static_cast<std::size_t>(e.F1)))
    if (w != e.u && w != e.v && contains(m.face(static_cast<std::size_t>(e.F2)), w)) return false;
  if ((e.a == e.c && e.b == e.d) || (e.a == e.d && e.b == e.c)) return false;
  // Simulate the new neighbour lists of a, b, c, d.
  std::array<std::pair<std::int32_t, Nb>, 4> touched{};
  int nt = 0;
  auto get = [&](std::int32_t w) -> Nb& {
    for (int k = 0; k < nt; ++k)
      if (touched[static_cast<std::size_t>(k)].first == w) return touched[static_cast<std::size_t>(k)].second;
    touched[static_cast<std::size_t>(nt)] = {w, m.neighbors[static_cast<std::size_t>(w)]};
    return touched[static_cast<std::size_t>(nt++)].second;
  };
  auto rep = [&](std::int32_t w, std::int32_t from, std::int32_t to) {
    Nb& nb = get(w);
    const int k = slot_of(nb, from);
    if (k < 0) return false;
    nb[static_cast<std::size_t>(k)] = to;
    return true;
  };
  if (!rep(e.a, e.u, e.b) || !rep(e.b, e.u, e.a) || !rep(e.c, e.v, e.d) || !rep(e.d, e.v, e.c))
    return false;
  for (int k = 0; k < nt; ++k) {
    const auto& [w, nb] = touched[static_cast<std::size_t>(k)];
    if (!distinct3(nb, w)) return false;
    for (auto x : nb)
      if (x == e.u || x == e.v) return false;
  }
  return true;
}

bool can_exchange(const SimplexMesh& m, const EdgeConf& e, int max_degree) {
  if (e.F1 == e.F2 || e.Gu == e.Gv || e.Gu == e.F1 || e.Gu == e.F2 || e.Gv == e.F1 ||
      e.Gv == e.F2)
    return false;
  if (face_size(m, e.F1) < 4 || face_size(m, e.F2) < 4) return false;
  if (face_size(m, e.Gu) + 1 > max_degree || face_size(m, e.Gv) + 1 > max_degree) return false;
  // New lists: u = (v, d, a), v = (u, b, c); b: u → v; d: v → u.
  if (adjacent(m, e.u, e.d) || adjacent(m, e.v, e.b)) return false;
  // Gu gains v and Gv gains u: neither may hold it already.
  if (contains(m.face(static_cast<std::size_t>(e.Gu)), e.v) ||
      contains(m.face(static_cast<std::size_t>(e.Gv)), e.u))
    return false;
  const Nb nu{e.v, e.d, e.a}, nv{e.u, e.b, e.c};
  return distinct3(nu, e.u) && distinct3(nv, e.v) && e.b != e.d;
}

// ---- raw edits (neighbours and points only) -----------------------------------------------------

void split_raw(SimplexMesh& m, std::int32_t f, int ea, int eb, Carried carried = {}) {
  const auto cyc = m.face(static_cast<std::size_t>(f));
  const int n = static_cast<int>(cyc.size());
  const auto p1 = cyc[static_cast<std::size_t>(ea)], q1 = cyc[static_cast<std::size_t>((ea + 1) % n)];
  const auto p2 = cyc[static_cast<std::size_t>(eb)], q2 = cyc[static_cast<std::size_t>((eb + 1) % n)];
  const auto x = static_cast<std::int32_t>(m.points.size()), y = x + 1;
  const Vec3d px = 0.5 * (m.points[static_cast<std::size_t>(p1)] + m.points[static_cast<std::size_t>(q1)]);
  const Vec3d py = 0.5 * (m.points[static_cast<std::size_t>(p2)] + m.points[static_cast<std::size_t>(q2)]);
  m.points.push_back(px);
  m.points.push_back(py);
  for (auto* a : carried) {
    auto& A = *a;
    const Vec3d ax = 0.5 * (A[static_cast<std::size_t>(p1)] + A[static_cast<std::size_t>(q1)]);
    const Vec3d ay = 0.5 * (A[static_cast<std::size_t>(p2)] + A[static_cast<std::size_t>(q2)]);
    A.push_back(ax);
    A.push_back(ay);
  }
  m.neighbors.push_back({q1, y, p1});
  m.neighbors.push_back({x, p2, q2});
  m.face_of.push_back({-1, -1, -1});
  m.face_of.push_back({-1, -1, -1});
  replace(m, p1, q1, x);
  replace(m, q1, p1, x);
  replace(m, p2, q2, y);
  replace(m, q2, p2, y);
}

void merge_raw(SimplexMesh& m, const EdgeConf& e) {
  replace(m, e.a, e.u, e.b);
  replace(m, e.b, e.u, e.a);
  replace(m, e.c, e.v, e.d);
  replace(m, e.d, e.v, e.c);
  m.neighbors[static_cast<std::size_t>(e.u)] = {-1, -1, -1};
  m.neighbors[static_cast<std::size_t>(e.v)] = {-1, -1, -1};
}

/// Moves u and v of an exchange to the centroids of their new neighbourhoods, in `x`.
void exchange_move(std::vector<Vec3d>& x, const EdgeConf& e) {
  auto P = [&](std::int32_t i) -> Vec3d& { return x[static_cast<std::size_t>(i)]; };
  const Vec3d mid = 0.5 * (P(e.u) + P(e.v));
  const Vec3d pu = (mid + P(e.a) + P(e.d)) / 3.0, pv = (mid + P(e.b) + P(e.c)) / 3.0;
  P(e.u) = pu;
  P(e.v) = pv;
}

void exchange_raw(SimplexMesh& m, const EdgeConf& e, Carried carried = {}) {
  exchange_move(m.points, e);
  for (auto* a : carried) exchange_move(*a, e);
  m.neighbors[static_cast<std::size_t>(e.u)] = {e.v, e.d, e.a};
  m.neighbors[static_cast<std::size_t>(e.v)] = {e.u, e.b, e.c};
  replace(m, e.b, e.u, e.v);
  replace(m, e.d, e.v, e.u);
}

/// Removes vertices whose neighbour list is {-1, -1, -1}; keeps the relative order of the others.
void compact(SimplexMesh& m, Carried carried = {}) {
  const auto n = m.vertex_count();
  std::vector<std::int32_t> map(n, -1);
  std::int32_t k = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (m.neighbors[i][0] >= 0) map[i] = k++;
  if (static_cast<std::size_t>(k) == n) return;
  for (std::size_t i = 0; i < n; ++i) {
    if (map[i] < 0) continue;
    const auto j = static_cast<std::size_t>(map[i]);
    m.points[j] = m.points[i];
    for (auto* a : carried) (*a)[j] = (*a)[i];
    Nb nb = m.neighbors[i];
    for (auto& w : nb) w = map[static_cast<std::size_t>(w)];
    m.neighbors[j] = nb;
  }
  m.points.resize(static_cast<std::size_t>(k));
  for (auto* a : carried) a->resize(static_cast<std::size_t>(k));
  m.neighbors.resize(static_cast<std::size_t>(k));
  m.face_of.resize(static_cast<std::size_t>(k));
}

double degree_cost(int d) { return static_cast<double>((d - 6) * (d - 6)); }

} // namespace

void rebuild_faces(SimplexMesh& m) {
  const auto n = static_cast<std::int32_t>(m.vertex_count());
  for (std::int32_t i = 0; i < n; ++i)
    for (auto w : m.neighbors[static_cast<std::size_t>(i)])
      if (w < 0 || w >= n || w == i)
        throw TopologyError("simplex mesh: vertex " + std::to_string(i) + " has a bad neighbour");
  m.face_of.assign(static_cast<std::size_t>(n), {-1, -1, -1});
  m.face_offsets.assign(1, 0);
  m.face_vertices.clear();
  std::int32_t nf = 0;
  for (std::int32_t i0 = 0; i0 < n; ++i0)
    for (int k0 = 0; k0 < 3; ++k0) {
      if (m.face_of[static_cast<std::size_t>(i0)][static_cast<std::size_t>(k0)] >= 0) continue;
      std::int32_t i = i0;
      int k = k0;
      std::int64_t len = 0;
      do {
        auto& fo = m.face_of[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)];
        if (fo >= 0)
          throw TopologyError("simplex mesh: inconsistent neighbour orientation at vertex " +
                              std::to_string(i));
        fo = nf;
        m.face_vertices.push_back(i);
        const std::int32_t j = m.neighbors[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)];
        const int pos = slot_of(m.neighbors[static_cast<std::size_t>(j)], i);
        if (pos < 0)
          throw TopologyError("simplex mesh: neighbour relation of vertex " + std::to_string(i) +
                              " is not symmetric");
        i = j;
        k = (pos + 2) % 3;
        if (++len > 3 * static_cast<std::int64_t>(n))
          throw TopologyError("simplex mesh: a face cycle does not close");
      } while (!(i == i0 && k == k0));
      if (len < 3)
        throw TopologyError("simplex mesh: a face has fewer than 3 vertices");
      m.face_offsets.push_back(static_cast<std::int32_t>(m.face_vertices.size()));
      ++nf;
    }
}

bool split_face(SimplexMesh& m, std::int32_t f, int ea, int eb) {
  if (!can_split(m, f, ea, eb, std::numeric_limits<int>::max())) return false;
  split_raw(m, f, ea, eb);
  rebuild_faces(m);
  return true;
}

bool merge_faces(SimplexMesh& m, std::int32_t u, std::int32_t v) {
  EdgeConf e{};
  if (!edge_conf(m, u, v, e) || !can_merge(m, e, std::numeric_limits<int>::max())) return false;
  merge_raw(m, e);
  compact(m);
  rebuild_faces(m);
  return true;
}

bool exchange_edge(SimplexMesh& m, std::int32_t u, std::int32_t v) {
  EdgeConf e{};
  if (!edge_conf(m, u, v, e) || !can_exchange(m, e, std::numeric_limits<int>::max())) return false;
  exchange_raw(m, e);
  rebuild_faces(m);
  return true;
}

double face_area(const SimplexMesh& m, std::size_t f) {
  const auto c = m.face(f);
  Vec3d s = Vec3d::Zero();
  const Vec3d& o = m.points[static_cast<std::size_t>(c[0])];
  for (std::size_t k = 0; k < c.size(); ++k)
    s += (m.points[static_cast<std::size_t>(c[k])] - o)
             .cross(m.points[static_cast<std::size_t>(c[(k + 1) % c.size()])] - o);
  return 0.5 * s.norm();
}

double face_elongation(const SimplexMesh& m, std::size_t f) {
  const auto c = m.face(f);
  const std::size_t n = c.size(), h = n / 2;
  double lo = std::numeric_limits<double>::infinity(), hi = 0;
  for (std::size_t k = 0; k < (n % 2 == 0 ? h : n); ++k) {
    const double d = (m.points[static_cast<std::size_t>(c[k])] -
                      m.points[static_cast<std::size_t>(c[(k + h) % n])])
                         .norm();
    lo = std::min(lo, d);
    hi = std::max(hi, d);
  }
  return lo > 0 ? hi / lo : std::numeric_limits<double>::infinity();
}

namespace {

/// The split of face f across its shortest chord between (nearly) opposite edges.
std::pair<int, int> best_chord(const SimplexMesh& m, std::size_t f) {
  const auto c = m.face(f);
  const int n = static_cast<int>(c.size());
  auto mid = [&](int k) {
    return 0.5 * (m.points[static_cast<std::size_t>(c[static_cast<std::size_t>(k % n)])] +
                  m.points[static_cast<std::size_t>(c[static_cast<std::size_t>((k + 1) % n)])]);
  };
  double best = std::numeric_limits<double>::infinity();
  std::pair<int, int> out{0, n / 2};
  for (int k = 0; k < n; ++k) {
    const int j = (k + n / 2) % n;
    const double d = (mid(k) - mid(j)).norm();
    if (d < best) {
      best = d;
      out = {k, j};
    }
  }
  return out;
}

} // namespace

SimplexAdaptResult adapt_simplex_mesh(SimplexMesh& m, const SimplexAdaptOptions& o) {
  return adapt_simplex_mesh(m, o, {});
}

SimplexAdaptResult adapt_simplex_mesh(SimplexMesh& m, const SimplexAdaptOptions& o,
                                      std::span<std::vector<Vec3d>* const> carried) {
  auto bad = [](double v) { return !(v >= 0) || !std::isfinite(v); };
  if (bad(o.max_area_mm2) || bad(o.min_area_mm2))
    throw ParameterError("simplex adapt: areas must be finite and >= 0 (mm^2)");
  if (o.max_area_mm2 > 0 && o.min_area_mm2 >= o.max_area_mm2)
    throw ParameterError("simplex adapt: min_area_mm2 must be below max_area_mm2");
  if (bad(o.max_elongation) || (o.max_elongation > 0 && o.max_elongation <= 1))
    throw ParameterError("simplex adapt: max_elongation must be 0 (off) or > 1");
  if (bad(o.max_curvature_angle))
    throw ParameterError("simplex adapt: max_curvature_angle must be finite and >= 0 (rad)");
  if (o.max_face_degree < 6 || o.max_face_degree > 30)
    throw ParameterError("simplex adapt: max_face_degree must be in [6, 30]");
  if (o.passes < 1 || o.passes > 1000) throw ParameterError("simplex adapt: passes must be in [1, 1000]");
  m.validate();
  for (auto* a : carried)
    if (a == nullptr || a->size() != m.vertex_count())
      throw ParameterError("simplex adapt: a carried attribute does not have one value per vertex");
  SimplexAdaptResult res;
  SimplexGeometry g;
  for (int pass = 0; pass < o.passes; ++pass) {
    ++res.passes;
    const std::size_t nf = m.face_count();
    const std::size_t nv = m.vertex_count();
    if (o.max_curvature_angle > 0) compute_geometry(m, g);
    std::vector<double> area(nf);
    for (std::size_t f = 0; f < nf; ++f) area[f] = face_area(m, f);
    // Split candidates, most urgent first (score = the largest criterion ratio).
    std::vector<std::pair<double, std::int32_t>> cand;
    for (std::size_t f = 0; f < nf; ++f) {
      double score = 0;
      if (o.max_area_mm2 > 0) score = std::max(score, area[f] / o.max_area_mm2);
      if (o.max_elongation > 0) score = std::max(score, face_elongation(m, f) / o.max_elongation);
      if (o.max_curvature_angle > 0) {
        double hmax = 0;
        for (auto v : m.face(f)) hmax = std::max(hmax, std::abs(g.H[static_cast<std::size_t>(v)]));
        score = std::max(score, std::sqrt(area[f]) * hmax / o.max_curvature_angle);
      }
      // Never split a face whose halves would fall below the merge limit (no split/merge
      // oscillation when curvature or elongation asks for more than the area range allows).
      if (score > 1 && area[f] >= 2 * o.min_area_mm2) cand.emplace_back(-score, static_cast<std::int32_t>(f));
    }
    std::sort(cand.begin(), cand.end());
    std::vector<std::uint8_t> face_used(nf, 0), vert_used(nv, 0);
    auto vfree = [&](std::initializer_list<std::int32_t> vs) {
      for (auto v : vs)
        if (vert_used[static_cast<std::size_t>(v)]) return false;
      return true;
    };
    auto ffree = [&](std::initializer_list<std::int32_t> fs) {
      for (auto f : fs)
        if (face_used[static_cast<std::size_t>(f)]) return false;
      return true;
    };
    int changed = 0;
    for (const auto& [neg, f] : cand) {
      (void)neg;
      const auto [ea, eb] = best_chord(m, static_cast<std::size_t>(f));
      if (!can_split(m, f, ea, eb, o.max_face_degree)) continue;
      const auto cyc = m.face(static_cast<std::size_t>(f));
      const auto n = cyc.size();
      const auto p1 = cyc[static_cast<std::size_t>(ea)], q1 = cyc[(static_cast<std::size_t>(ea) + 1) % n];
      const auto p2 = cyc[static_cast<std::size_t>(eb)], q2 = cyc[(static_cast<std::size_t>(eb) + 1) % n];
      EdgeConf e1{}, e2{};
      edge_conf(m, p1, q1, e1);
      edge_conf(m, p2, q2, e2);
      const auto o1 = e1.F1 == f ? e1.F2 : e1.F1, o2 = e2.F1 == f ? e2.F2 : e2.F1;
      if (!ffree({f, o1, o2}) || !vfree({p1, q1, p2, q2})) continue;
      for (auto x : {f, o1, o2}) face_used[static_cast<std::size_t>(x)] = 1;
      for (auto x : {p1, q1, p2, q2}) vert_used[static_cast<std::size_t>(x)] = 1;
      split_raw(m, f, ea, eb, carried);
      vert_used.resize(m.vertex_count(), 1);
      ++res.splits;
      ++changed;
    }
    // Merge candidates: edges between two small faces, smallest pair first.
    if (o.min_area_mm2 > 0) {
      std::vector<std::tuple<double, std::int32_t, std::int32_t>> mc;
      for (std::size_t u = 0; u < nv; ++u)
        for (int k = 0; k < 3; ++k) {
          const auto v = m.neighbors[u][static_cast<std::size_t>(k)];
          if (static_cast<std::size_t>(v) <= u || static_cast<std::size_t>(v) >= nv) continue;
          EdgeConf e{};
          if (!edge_conf(m, static_cast<std::int32_t>(u), v, e)) continue;
          const double a1 = area[static_cast<std::size_t>(e.F1)], a2 = area[static_cast<std::size_t>(e.F2)];
          if (a1 < o.min_area_mm2 && a2 < o.min_area_mm2 &&
              (o.max_area_mm2 <= 0 || a1 + a2 < o.max_area_mm2))
            mc.emplace_back(a1 + a2, static_cast<std::int32_t>(u), v);
        }
      std::sort(mc.begin(), mc.end());
      for (const auto& [s, u, v] : mc) {
        (void)s;
        if (vert_used[static_cast<std::size_t>(u)] || vert_used[static_cast<std::size_t>(v)]) continue;
        EdgeConf e{};
        if (!edge_conf(m, u, v, e)) continue;
        if (!ffree({e.F1, e.F2, e.Gu, e.Gv}) || !vfree({e.u, e.v, e.a, e.b, e.c, e.d})) continue;
        if (!can_merge(m, e, o.max_face_degree)) continue;
        for (auto x : {e.F1, e.F2, e.Gu, e.Gv}) face_used[static_cast<std::size_t>(x)] = 1;
        for (auto x : {e.u, e.v, e.a, e.b, e.c, e.d}) vert_used[static_cast<std::size_t>(x)] = 1;
        merge_raw(m, e);
        ++res.merges;
        ++changed;
      }
    }
    compact(m, carried);
    rebuild_faces(m);
    if (o.exchange) {
      const std::size_t nv2 = m.vertex_count();
      std::vector<std::uint8_t> fu(m.face_count(), 0), vu(nv2, 0);
      for (std::size_t u = 0; u < nv2; ++u)
        for (int k = 0; k < 3; ++k) {
          const auto v = m.neighbors[u][static_cast<std::size_t>(k)];
          if (static_cast<std::size_t>(v) <= u) continue;
          EdgeConf e{};
          if (!edge_conf(m, static_cast<std::int32_t>(u), v, e)) continue;
          bool busy = false;
          for (auto x : {e.F1, e.F2, e.Gu, e.Gv}) busy |= fu[static_cast<std::size_t>(x)] != 0;
          for (auto x : {e.u, e.v, e.a, e.b, e.c, e.d}) busy |= vu[static_cast<std::size_t>(x)] != 0;
          if (busy) continue;
          const int s1 = face_size(m, e.F1), s2 = face_size(m, e.F2);
          const int s3 = face_size(m, e.Gu), s4 = face_size(m, e.Gv);
          const double before = degree_cost(s1) + degree_cost(s2) + degree_cost(s3) + degree_cost(s4);
          const double after =
              degree_cost(s1 - 1) + degree_cost(s2 - 1) + degree_cost(s3 + 1) + degree_cost(s4 + 1);
          if (after >= before || !can_exchange(m, e, o.max_face_degree)) continue;
          for (auto x : {e.F1, e.F2, e.Gu, e.Gv}) fu[static_cast<std::size_t>(x)] = 1;
          for (auto x : {e.u, e.v, e.a, e.b, e.c, e.d}) vu[static_cast<std::size_t>(x)] = 1;
          exchange_raw(m, e, carried);
          ++res.exchanges;
        }
      rebuild_faces(m);
    }
    if (changed == 0) break;
  }
  return res;
}

SimplexAdaptOptions adapt_options_for_edge(double edge_mm, double curvature_angle,
                                           double max_elongation) {
  if (!(edge_mm > 0) || !std::isfinite(edge_mm))
    throw ParameterError("--target-edge: must be > 0 mm");
  const double a = regular_hexagon_area(edge_mm);
  return {.max_area_mm2 = 2.0 * a,
          .min_area_mm2 = 0.5 * a,
          .max_elongation = max_elongation,
          .max_curvature_angle = curvature_angle};
}

std::vector<double> edge_lengths(const SimplexMesh& m) {
  std::vector<double> out;
  out.reserve(m.edge_count());
  for (std::size_t u = 0; u < m.vertex_count(); ++u)
    for (auto v : m.neighbors[u])
      if (static_cast<std::size_t>(v) > u)
        out.push_back((m.points[u] - m.points[static_cast<std::size_t>(v)]).norm());
  return out;
}

EdgeLengthStats edge_length_stats(const SimplexMesh& m) {
  std::vector<double> e = edge_lengths(m);
  EdgeLengthStats s;
  if (e.empty()) return s;
  std::sort(e.begin(), e.end());
  auto q = [&](double p) {
    return e[static_cast<std::size_t>(std::lround(p * static_cast<double>(e.size() - 1)))];
  };
  double sum = 0;
  for (double x : e) sum += x;
  s.min = e.front();
  s.max = e.back();
  s.mean = sum / static_cast<double>(e.size());
  s.p05 = q(0.05);
  s.median = q(0.5);
  s.p95 = q(0.95);
  return s;
}

} // namespace anatomesh
