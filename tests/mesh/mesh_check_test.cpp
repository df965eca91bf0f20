// Mesh checks (mesh_check.hpp, intersect.hpp): exact predicates against integer arithmetic done in
// the test, CGAL's documented pair counts on constructed cases, the broad phase against all-pairs
// brute force, and the report's counts against meshes built with known defects.
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/mesh_check.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

using namespace anatomesh;

namespace {

constexpr double u = 0x1p-53;

__extension__ typedef __int128 Int128; // GCC/Clang 128-bit integers (no ISO C++ type)

/// Shewchuk's orient3dfast: the plain double evaluation of det[a − d; b − d; c − d].
double naive_orient3d(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
  const double adx = a[0] - d[0], bdx = b[0] - d[0], cdx = c[0] - d[0];
  const double ady = a[1] - d[1], bdy = b[1] - d[1], cdy = c[1] - d[1];
  const double adz = a[2] - d[2], bdz = b[2] - d[2], cdz = c[2] - d[2];
  return adx * (bdy * cdz - bdz * cdy) + bdx * (cdy * adz - cdz * ady) +
         cdx * (ady * bdz - adz * bdy);
}

/// Exact sign of det[a − d; b − d; c − d] for points whose x and y are multiples of 2⁻⁵³ below
/// 32 and whose z are small integers: the x and y columns scaled by 2⁵³ become integers below
/// 2⁵⁸, so every product of the cofactor expansion fits in 128 bits.
int exact_orient3d_grid(const Vec3d& a, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
  auto xy = [](double v) {
    const double s = std::ldexp(v, 53);
    EXPECT_EQ(s, std::floor(s));
    EXPECT_LT(std::abs(s), 0x1p58);
    return static_cast<Int128>(static_cast<long long>(s));
  };
  auto z = [](double v) {
    EXPECT_EQ(v, std::floor(v));
    EXPECT_LT(std::abs(v), 4.0);
    return static_cast<Int128>(static_cast<long long>(v));
  };
  const Int128 m[3][3] = {{xy(a[0]) - xy(d[0]), xy(a[1]) - xy(d[1]), z(a[2]) - z(d[2])},
                            {xy(b[0]) - xy(d[0]), xy(b[1]) - xy(d[1]), z(b[2]) - z(d[2])},
                            {xy(c[0]) - xy(d[0]), xy(c[1]) - xy(d[1]), z(c[2]) - z(d[2])}};
  // Expansion along the z column (small) first: each term is (xy · xy) · z.
  const Int128 det = m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]) -
                       m[1][2] * (m[0][0] * m[2][1] - m[0][1] * m[2][0]) +
                       m[2][2] * (m[0][0] * m[1][1] - m[0][1] * m[1][0]);
  return (det > 0) - (det < 0);
}

TriMesh soup(const std::vector<std::array<Vec3d, 3>>& tris) {
  TriMesh m;
  for (const auto& t : tris) {
    const auto b = static_cast<std::int32_t>(m.points.size());
    for (const auto& p : t) m.points.push_back(p);
    m.triangles.push_back({b, b + 1, b + 2});
  }
  return m;
}

} // namespace

// ---- B1.1 / B1.2: exact predicates -----------------------------------------------------------

TEST(MeshCheckPredicates, Orient3dNearDegenerateCase) {
  const Vec3d a(0.5 + 10 * u, 0.5 + 9 * u, 0), b(12, 12, 0), c(24, 24, 0), d(0, 0, 1);
  // The plain evaluation gets the sign wrong by a wide margin...
  EXPECT_EQ(naive_orient3d(a, b, c, d), -5.684341886080802e-14);
  // ...the exact value is +12u: det = −((b − a) × (c − a))_z = 12 · 2⁻⁵³.
  EXPECT_EQ(exact_orient3d_grid(a, b, c, d), 1);
  EXPECT_EQ(orient3d(a, b, c, d), 1);
  // Orientation conventions: d above the counter-clockwise triangle (seen from above) is negative.
  EXPECT_EQ(orient3d({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}), -1);
  EXPECT_EQ(orient3d({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}), 1);
  EXPECT_EQ(orient3d({0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {3, 7, 0}), 0);
}

TEST(MeshCheckPredicates, Orient3dGridAgreesWithIntegerArithmetic) {
  const Vec3d b(12, 12, 0), c(24, 24, 0), d(0, 0, 1);
  int naive_wrong = 0, exact_wrong = 0, zeros = 0;
  for (int i = 0; i < 64; ++i)
    for (int j = 0; j < 64; ++j) {
      const Vec3d a(0.5 + i * u, 0.5 + j * u, 0);
      const int ref = exact_orient3d_grid(a, b, c, d);
      const double nv = naive_orient3d(a, b, c, d);
      naive_wrong += ((nv > 0) - (nv < 0)) != ref;
      exact_wrong += orient3d(a, b, c, d) != ref;
      zeros += ref == 0;
    }
  EXPECT_EQ(naive_wrong, 2506); // the documented count of the plain evaluation's sign errors
  EXPECT_EQ(exact_wrong, 0);
  EXPECT_GT(zeros, 0); // the grid crosses the line: the exact zeros are hit too
}

TEST(MeshCheckPredicates, CollinearIsExact) {
  const Vec3d b(12, 12, 0), c(24, 24, 0);
  EXPECT_TRUE(collinear({0.5 + 10 * u, 0.5 + 10 * u, 0}, b, c));
  EXPECT_FALSE(collinear({0.5 + 10 * u, 0.5 + 9 * u, 0}, b, c));
  EXPECT_TRUE(collinear(b, b, c));                  // coincident points
  EXPECT_FALSE(collinear({0, 0, u}, {1, 0, 0}, {2, 0, 0})); // off the line by one ulp-scale step
  EXPECT_TRUE(collinear({1, 2, 3}, {2, 4, 6}, {-1, -2, -3}));
}

// ---- B1.3: CGAL's pair counts on constructed cases ------------------------------------------

namespace {
struct PairCase {
  const char* name;
  std::vector<Vec3d> points;
  std::vector<Tri> triangles;
  std::int64_t pairs;
  std::vector<std::array<std::int32_t, 2>> listed;
  std::vector<IntersectionKind> kinds;
  std::vector<std::int32_t> degenerate;
};

std::vector<PairCase> cgal_cases() {
  using K = IntersectionKind;
  const Vec3d o(0, 0, 0), x(1, 0, 0), y(0, 1, 0);
  std::vector<PairCase> c;
  c.push_back({"shared edge bent", {o, x, y, {0.3, -0.7, 0.4}}, {{0, 1, 2}, {1, 0, 3}}, 0, {}, {}, {}});
  c.push_back({"coplanar fold", {o, x, y, {0.3, 0.2, 0}}, {{0, 1, 2}, {1, 0, 3}}, 1, {{0, 1}}, {K::fold}, {}});
  c.push_back({"coplanar flat", {o, x, y, {0.3, -0.7, 0}}, {{0, 1, 2}, {1, 0, 3}}, 0, {}, {}, {}});
  c.push_back({"fan", {o, x, y, {-1, 0, 0}, {0, -1, 0}}, {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}}, 0, {}, {}, {}});
  c.push_back({"fan pierced",
               {o, x, y, {0.3, 0.3, -1}, {0.3, 0.3, 1}},
               {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}},
               1,
               {{0, 2}},
               {K::via_vertex},
               {}});
  c.push_back({"disjoint crossing",
               {o, {2, 0, 0}, {0, 2, 0}, {0.5, 0.5, -1}, {0.5, 0.5, 1}, {1.5, 0.2, 0}},
               {{0, 1, 2}, {3, 4, 5}},
               1,
               {{0, 1}},
               {K::crossing},
               {}});
  c.push_back({"vertex touching interior",
               {o, {2, 0, 0}, {0, 2, 0}, {0.5, 0.5, 0}, {0.5, 0.5, 1}, {1, 0.5, 1}},
               {{0, 1, 2}, {3, 4, 5}},
               1,
               {{0, 1}},
               {K::crossing},
               {}});
  c.push_back({"coplanar overlap",
               {o, {2, 0, 0}, {0, 2, 0}, {0.2, 0.2, 0}, {3, 0.2, 0}, {0.2, 3, 0}},
               {{0, 1, 2}, {3, 4, 5}},
               1,
               {{0, 1}},
               {K::coplanar},
               {}});
  c.push_back({"collinear face",
               {o, x, y, {5, 5, 5}, {6, 6, 6}, {7, 7, 7}},
               {{0, 1, 2}, {3, 4, 5}},
               0,
               {},
               {},
               {1}});
  return c;
}
} // namespace

TEST(MeshCheckPairs, CgalDocumentedCounts) {
  for (const auto& pc : cgal_cases()) {
    TriMesh m;
    m.points = pc.points;
    m.triangles = pc.triangles;
    const MeshCheck r = check_mesh(m);
    EXPECT_EQ(r.intersections.count, pc.pairs) << pc.name;
    EXPECT_EQ(r.intersections.pairs, pc.listed) << pc.name;
    EXPECT_EQ(r.intersections.kinds, pc.kinds) << pc.name;
    EXPECT_EQ(r.degenerate, pc.degenerate) << pc.name;
    EXPECT_EQ(r.degenerate_triangles, static_cast<std::int64_t>(pc.degenerate.size())) << pc.name;
    std::int64_t by_kind = 0;
    for (auto k : r.intersections.by_kind) by_kind += k;
    EXPECT_EQ(by_kind, r.intersections.count) << pc.name;
  }
}

// ---- B1.4: closed shapes and real data ------------------------------------------------------

TEST(MeshCheckPairs, ClosedIcosphereHasNone) {
  const TriMesh m = make_icosphere({1, -2, 3}, 50.0, 5);
  ASSERT_EQ(m.triangles.size(), 20480u);
  const MeshCheck r = check_mesh(m);
  EXPECT_EQ(r.intersections.count, 0);
  EXPECT_TRUE(r.clean());
  EXPECT_TRUE(r.volume_defined());
  EXPECT_EQ(r.topology.genus, 0);
}

namespace {

/// A minimal OBJ reader (v and triangular f lines), independent of the library's reader.
bool read_obj(const std::filesystem::path& path, TriMesh& m) {
  std::ifstream in(path);
  if (!in) return false;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream s(line);
    std::string tag;
    s >> tag;
    if (tag == "v") {
      Vec3d p;
      s >> p[0] >> p[1] >> p[2];
      m.points.push_back(p);
    } else if (tag == "f") {
      Tri t;
      for (auto& v : t) {
        std::string w;
        s >> w;
        v = std::stoi(w.substr(0, w.find('/'))) - 1;
      }
      m.triangles.push_back(t);
    }
  }
  return true;
}

/// Reference pair count by all pairs (box prefilter only), with CGAL's neighbour rules written
/// out here through the public exact tests: sharing an edge → coplanar with both third vertices
/// on one side; sharing one vertex → an opposite edge meets the other triangle; else the
/// closed triangle–triangle test. Triangles that repeat an index are skipped.
std::set<std::pair<std::int32_t, std::int32_t>> brute_force_pairs(const TriMesh& m) {
  std::set<std::pair<std::int32_t, std::int32_t>> out;
  const auto n = static_cast<std::int32_t>(m.triangles.size());
  std::vector<Vec3d> lo(static_cast<std::size_t>(n)), hi(static_cast<std::size_t>(n));
  auto P = [&](std::int32_t v) -> const Vec3d& { return m.points[static_cast<std::size_t>(v)]; };
  for (std::int32_t i = 0; i < n; ++i) {
    const Tri& t = m.triangles[static_cast<std::size_t>(i)];
    lo[std::size_t(i)] = P(t[0]).cwiseMin(P(t[1])).cwiseMin(P(t[2]));
    hi[std::size_t(i)] = P(t[0]).cwiseMax(P(t[1])).cwiseMax(P(t[2]));
  }
  for (std::int32_t i = 0; i < n; ++i) {
    const Tri& a = m.triangles[static_cast<std::size_t>(i)];
    if (a[0] == a[1] || a[1] == a[2] || a[0] == a[2]) continue;
    for (std::int32_t j = i + 1; j < n; ++j) {
      const Tri& b = m.triangles[static_cast<std::size_t>(j)];
      if (b[0] == b[1] || b[1] == b[2] || b[0] == b[2]) continue;
      if ((lo[std::size_t(i)].array() > hi[std::size_t(j)].array()).any() ||
          (lo[std::size_t(j)].array() > hi[std::size_t(i)].array()).any())
        continue;
      std::vector<int> sa, sb; // corners of the shared vertices
      for (int p = 0; p < 3; ++p)
        for (int q = 0; q < 3; ++q)
          if (a[std::size_t(p)] == b[std::size_t(q)]) {
            sa.push_back(p);
            sb.push_back(q);
          }
      bool hit = false;
      if (sa.empty()) {
        hit = triangles_intersect(P(a[0]), P(a[1]), P(a[2]), P(b[0]), P(b[1]), P(b[2]));
      } else if (sa.size() == 1) {
        const Vec3d& a1 = P(a[std::size_t((sa[0] + 1) % 3)]);
        const Vec3d& a2 = P(a[std::size_t((sa[0] + 2) % 3)]);
        const Vec3d& b1 = P(b[std::size_t((sb[0] + 1) % 3)]);
        const Vec3d& b2 = P(b[std::size_t((sb[0] + 2) % 3)]);
        // a segment is the degenerate triangle (p, q, q)
        hit = triangles_intersect(a1, a2, a2, P(b[0]), P(b[1]), P(b[2])) ||
              triangles_intersect(b1, b2, b2, P(a[0]), P(a[1]), P(a[2]));
      } else if (sa.size() == 2) {
        const Vec3d& e0 = P(a[std::size_t(sa[0])]);
        const Vec3d& e1 = P(a[std::size_t(sa[1])]);
        const Vec3d& c = P(a[std::size_t(3 - sa[0] - sa[1])]);
        const Vec3d& d = P(b[std::size_t(3 - sb[0] - sb[1])]);
        if (orient3d(e0, e1, c, d) == 0 && !collinear(e0, e1, c)) {
          // c and d on the same side of the line e0–e1 in their plane: on the same side of a
          // plane through that line and a point off their plane
          const Vec3d up = e0 + (e1 - e0).cross(c - e0);
          const int sc = orient3d(e0, e1, up, c), sd = orient3d(e0, e1, up, d);
          hit = sc != 0 && sc == sd;
        }
      } else {
        hit = true;
      }
      if (hit) out.insert({i, j});
    }
  }
  return out;
}

} // namespace

TEST(MeshCheckPairs, MixedSizeSoupMatchesAllPairs) {
  // Small triangles scattered in a box and a few large ones across it: the large ones cover many
  // grid cells of the fine level and go to the coarser levels of the broad phase.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pos(0, 20), off(-0.6, 0.6), big(-12, 12);
  std::vector<std::array<Vec3d, 3>> tris;
  for (int i = 0; i < 3000; ++i) {
    const Vec3d c(pos(rng), pos(rng), pos(rng));
    tris.push_back({c + Vec3d(off(rng), off(rng), off(rng)), c + Vec3d(off(rng), off(rng), off(rng)),
                    c + Vec3d(off(rng), off(rng), off(rng))});
  }
  for (int i = 0; i < 60; ++i) {
    const Vec3d c(pos(rng), pos(rng), pos(rng));
    const double s = i < 40 ? 0.3 : 1.0; // 40 medium, 20 large
    tris.push_back({c + s * Vec3d(big(rng), big(rng), big(rng)), c + s * Vec3d(big(rng), big(rng), big(rng)),
                    c + s * Vec3d(big(rng), big(rng), big(rng))});
  }
  const TriMesh m = soup(tris);
  const auto ref = brute_force_pairs(m);
  const SelfIntersections r = self_intersections(m, {.max_listed = 1 << 30});
  ASSERT_GT(ref.size(), 100u);
  EXPECT_EQ(r.count, static_cast<std::int64_t>(ref.size()));
  std::set<std::pair<std::int32_t, std::int32_t>> got;
  for (const auto& p : r.pairs) got.insert({p[0], p[1]});
  EXPECT_TRUE(got == ref);
  EXPECT_TRUE(std::is_sorted(r.pairs.begin(), r.pairs.end()));
  std::set<std::int32_t> faces;
  for (const auto& p : ref) faces.insert({p.first, p.second});
  EXPECT_EQ(r.faces, static_cast<std::int64_t>(faces.size()));
}

TEST(MeshCheckPairs, RealBrainMeshMatchesAllPairs) {
  const auto path = test::shared_data_dir() / "niivue-misc" / "simplify_brain.obj";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "real data absent: " << path;
  TriMesh m;
  ASSERT_TRUE(read_obj(path, m));
  ASSERT_EQ(m.points.size(), 4553u);
  ASSERT_EQ(m.triangles.size(), 9064u);
  const auto ref = brute_force_pairs(m);
  const MeshCheck r = check_mesh(m, {.max_listed = 1 << 30});
  EXPECT_EQ(r.intersections.count, static_cast<std::int64_t>(ref.size()));
  std::set<std::pair<std::int32_t, std::int32_t>> got;
  for (const auto& p : r.intersections.pairs) got.insert({p[0], p[1]});
  EXPECT_TRUE(got == ref);
  // 16 triangles repeat an earlier one (the faces CGAL's read_polygon_mesh drops): their edges
  // are the 64 edges with four triangles.
  EXPECT_EQ(r.duplicate_triangles, 16);
  EXPECT_EQ(r.topology.nonmanifold_edges, 64);
  EXPECT_EQ(r.duplicate_vertices, 0);
  EXPECT_FALSE(r.volume_defined());
}

// ---- the report's other counts --------------------------------------------------------------

TEST(MeshCheckReport, DefectsAreCounted) {
  TriMesh m = make_icosphere({0, 0, 0}, 10.0, 2);
  const auto nv = static_cast<std::int32_t>(m.points.size());
  const auto nt = static_cast<std::int64_t>(m.triangles.size());
  // a duplicate vertex (same coordinates as vertex 0, -0 for +0 where it applies), unreferenced
  m.points.push_back(m.points[0] * 1.0);
  // a duplicate triangle (reversed order)
  const Tri t0 = m.triangles[0];
  m.triangles.push_back({t0[2], t0[1], t0[0]});
  // a degenerate triangle with distinct indices: three collinear new points
  m.points.push_back({30, 0, 0});
  m.points.push_back({31, 1, 2});
  m.points.push_back({33, 3, 6});
  m.triangles.push_back({nv + 1, nv + 2, nv + 3});
  const MeshCheck r = check_mesh(m);
  EXPECT_EQ(r.duplicate_vertices, 1);
  EXPECT_EQ(r.duplicate_triangles, 1);
  EXPECT_EQ(r.degenerate_triangles, 1);
  EXPECT_EQ(r.degenerate, std::vector<std::int32_t>{static_cast<std::int32_t>(nt + 1)});
  // the duplicate of triangle 0 overlaps it; nothing else does
  EXPECT_EQ(r.intersections.count, 1);
  EXPECT_EQ(r.intersections.pairs, (std::vector<std::array<std::int32_t, 2>>{{0, static_cast<std::int32_t>(nt)}}));
  EXPECT_EQ(r.topology.nonmanifold_edges, 3);
  EXPECT_FALSE(r.volume_defined());
  EXPECT_FALSE(r.clean());
}

TEST(MeshCheckReport, NonManifoldVertexOfTwoTetrahedraSharingATip) {
  // Two closed tetrahedra sharing vertex 0: every edge has two triangles, but vertex 0 has two fans.
  TriMesh m;
  m.points = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {-1, 0, 0}, {0, -1, 0}, {0, 0, -1}};
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3},
                 {0, 4, 5}, {0, 6, 4}, {0, 5, 6}, {4, 6, 5}};
  const MeshCheck r = check_mesh(m);
  EXPECT_EQ(r.topology.nonmanifold_edges, 0);
  EXPECT_EQ(r.topology.nonmanifold_vertices, 1);
  EXPECT_EQ(r.topology.boundary_edges, 0);
  EXPECT_EQ(r.topology.components, 1);
  EXPECT_EQ(r.intersections.count, 0);
  EXPECT_FALSE(r.manifold());
}

TEST(MeshCheckReport, UnweldedSoupIsWeldedForTheSearch) {
  const TriMesh ico = make_icosphere({0, 0, 0}, 5.0, 2);
  std::vector<std::array<Vec3d, 3>> tris;
  for (const auto& t : ico.triangles)
    tris.push_back({ico.points[std::size_t(t[0])], ico.points[std::size_t(t[1])], ico.points[std::size_t(t[2])]});
  const TriMesh m = soup(tris);
  const MeshCheck r = check_mesh(m);
  EXPECT_EQ(r.duplicate_vertices, static_cast<std::int64_t>(m.points.size() - ico.points.size()));
  EXPECT_EQ(r.intersections.count, 0);
  EXPECT_EQ(r.topology.boundary_edges, static_cast<std::int64_t>(3 * m.triangles.size()));
  // Without welding every pair of neighbours touches: 3 edge neighbours and, at 5- and
  // 6-valent vertices, the vertex neighbours; count them from the welded mesh's vertex degrees.
  std::int64_t touching = 0;
  {
    std::vector<std::set<std::int32_t>> around(ico.points.size());
    for (std::size_t t = 0; t < ico.triangles.size(); ++t)
      for (auto v : ico.triangles[t]) around[std::size_t(v)].insert(static_cast<std::int32_t>(t));
    std::set<std::pair<std::int32_t, std::int32_t>> pairs;
    for (const auto& s : around)
      for (auto a : s)
        for (auto b : s)
          if (a < b) pairs.insert({a, b});
    touching = static_cast<std::int64_t>(pairs.size());
  }
  EXPECT_EQ(check_mesh(m, {.weld = false}).intersections.count, touching);
}

TEST(MeshCheckReport, SameForAnyThreadCount) {
  TriMesh a = make_icosphere({0, 0, 0}, 5.0, 4);
  const auto first_b = static_cast<std::int32_t>(a.triangles.size());
  const TriMesh b = make_icosphere({3.1, 0.2, -0.1}, 5.0, 4);
  const auto off = static_cast<std::int32_t>(a.points.size());
  a.points.insert(a.points.end(), b.points.begin(), b.points.end());
  for (auto t : b.triangles) a.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
  const int before = thread_count();
  set_threads(1);
  const MeshCheck r1 = check_mesh(a, {.max_listed = 100000});
  set_threads(4);
  const MeshCheck r4 = check_mesh(a, {.max_listed = 100000});
  set_threads(before);
  EXPECT_GT(r1.intersections.count, 100);
  EXPECT_EQ(r1.intersections.count, r4.intersections.count);
  EXPECT_EQ(r1.intersections.faces, r4.intersections.faces);
  EXPECT_EQ(r1.intersections.pairs, r4.intersections.pairs);
  EXPECT_EQ(r1.intersections.kinds, r4.intersections.kinds);
  EXPECT_EQ(r1.intersections.by_kind, r4.intersections.by_kind);
  // every pair has one triangle of each sphere, and crosses
  for (const auto& p : r1.intersections.pairs) EXPECT_TRUE((p[0] < first_b) != (p[1] < first_b));
  EXPECT_EQ(r1.intersections.by_kind[0], r1.intersections.count);
}

TEST(MeshCheckReport, BadInputIsRefused) {
  TriMesh m = make_icosphere({0, 0, 0}, 1.0, 0);
  m.triangles.push_back({0, 1, 99});
  EXPECT_THROW(check_mesh(m), TopologyError);
  m.triangles.pop_back();
  m.points[0][1] = std::nan("");
  EXPECT_THROW(check_mesh(m), InputError);
  EXPECT_THROW(check_mesh(make_icosphere({0, 0, 0}, 1.0, 0), {.max_listed = -1}), ParameterError);
  EXPECT_EQ(check_mesh(TriMesh{}).intersections.count, 0);
}
