// The self-intersection search against CGAL's Polygon_mesh_processing::self_intersections and
// CGAL's exact orientation, computed in the test on the same meshes (Debian libcgal-dev; the
// tests skip without it).
#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/mesh_check.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#ifdef ANATOMESH_HAVE_CGAL
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/IO/polygon_mesh_io.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>
#endif

using namespace anatomesh;

#ifndef ANATOMESH_HAVE_CGAL

TEST(MeshCheckCgal, Skipped) { GTEST_SKIP() << "CGAL (Debian libcgal-dev) not found at configure time"; }

#else

namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using SurfaceMesh = CGAL::Surface_mesh<Point>;
using PairSet = std::set<std::pair<std::int32_t, std::int32_t>>;

constexpr double u = 0x1p-53;

/// CGAL's pairs of `m` (faces numbered as in `m`), and its (f, f) entries for collinear faces.
void cgal_pairs(const SurfaceMesh& m, PairSet& pairs, std::set<std::int32_t>& collinear_faces) {
  std::vector<std::pair<SurfaceMesh::Face_index, SurfaceMesh::Face_index>> out;
  CGAL::Polygon_mesh_processing::self_intersections(m, std::back_inserter(out));
  for (const auto& [f, g] : out) {
    const auto a = static_cast<std::int32_t>(f), b = static_cast<std::int32_t>(g);
    if (a == b)
      collinear_faces.insert(a);
    else
      pairs.insert({std::min(a, b), std::max(a, b)});
  }
}

SurfaceMesh to_cgal(const TriMesh& t) {
  SurfaceMesh m;
  for (const auto& p : t.points) m.add_vertex(Point(p[0], p[1], p[2]));
  for (const auto& f : t.triangles) {
    const auto face = m.add_face(SurfaceMesh::Vertex_index(static_cast<std::uint32_t>(f[0])),
                                 SurfaceMesh::Vertex_index(static_cast<std::uint32_t>(f[1])),
                                 SurfaceMesh::Vertex_index(static_cast<std::uint32_t>(f[2])));
    EXPECT_NE(face, SurfaceMesh::null_face()) << "CGAL refused a face";
  }
  return m;
}

TriMesh from_cgal(const SurfaceMesh& m) {
  TriMesh t;
  for (const auto v : m.vertices()) {
    const Point& p = m.point(v);
    EXPECT_EQ(static_cast<std::size_t>(v), t.points.size());
    t.points.emplace_back(p.x(), p.y(), p.z());
  }
  for (const auto f : m.faces()) {
    EXPECT_EQ(static_cast<std::size_t>(f), t.triangles.size());
    Tri tri{};
    int k = 0;
    for (const auto v : m.vertices_around_face(m.halfedge(f))) tri[std::size_t(k++)] = static_cast<std::int32_t>(v);
    EXPECT_EQ(k, 3);
    t.triangles.push_back(tri);
  }
  return t;
}

PairSet ours(const TriMesh& m) {
  PairSet s;
  const auto r = self_intersections(m, {.max_listed = 1 << 30});
  for (const auto& p : r.pairs) s.insert({p[0], p[1]});
  EXPECT_EQ(r.count, static_cast<std::int64_t>(s.size()));
  return s;
}

/// Our pairs that do not involve a collinear face (CGAL does not test those).
PairSet without(const PairSet& s, const std::set<std::int32_t>& faces) {
  PairSet out;
  for (const auto& p : s)
    if (!faces.count(p.first) && !faces.count(p.second)) out.insert(p);
  return out;
}

void expect_same_as_cgal(const TriMesh& m, const char* name) {
  PairSet ref;
  std::set<std::int32_t> coll;
  cgal_pairs(to_cgal(m), ref, coll);
  EXPECT_TRUE(without(ours(m), coll) == ref) << name << ": CGAL " << ref.size();
  const MeshCheck c = check_mesh(m, {.max_listed = 1 << 30});
  EXPECT_EQ(std::set<std::int32_t>(c.degenerate.begin(), c.degenerate.end()), coll) << name;
}

} // namespace

TEST(MeshCheckCgal, OrientationSignIsOppositeToOrient3d) {
  const Point b(12, 12, 0), c(24, 24, 0), d(0, 0, 1);
  EXPECT_EQ(CGAL::orientation(Point(0.5 + 10 * u, 0.5 + 9 * u, 0), b, c, d), CGAL::NEGATIVE);
  for (int i = 0; i < 64; ++i)
    for (int j = 0; j < 64; ++j) {
      const double x = 0.5 + i * u, y = 0.5 + j * u;
      const int cg = static_cast<int>(CGAL::orientation(Point(x, y, 0), b, c, d));
      ASSERT_EQ(orient3d({x, y, 0}, {12, 12, 0}, {24, 24, 0}, {0, 0, 1}), -cg) << i << " " << j;
      ASSERT_EQ(collinear({x, y, 0}, {12, 12, 0}, {24, 24, 0}),
                CGAL::collinear(Point(x, y, 0), b, c))
          << i << " " << j;
    }
}

TEST(MeshCheckCgal, ConstructedCasesMatch) {
  const Vec3d o(0, 0, 0), x(1, 0, 0), y(0, 1, 0);
  struct Case {
    const char* name;
    std::vector<Vec3d> p;
    std::vector<Tri> t;
  };
  const std::vector<Case> cases = {
      {"shared edge bent", {o, x, y, {0.3, -0.7, 0.4}}, {{0, 1, 2}, {1, 0, 3}}},
      {"coplanar fold", {o, x, y, {0.3, 0.2, 0}}, {{0, 1, 2}, {1, 0, 3}}},
      {"coplanar flat", {o, x, y, {0.3, -0.7, 0}}, {{0, 1, 2}, {1, 0, 3}}},
      {"fan", {o, x, y, {-1, 0, 0}, {0, -1, 0}}, {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}}},
      {"fan pierced", {o, x, y, {0.3, 0.3, -1}, {0.3, 0.3, 1}}, {{0, 1, 2}, {0, 2, 3}, {0, 3, 4}}},
      {"coplanar wedges overlapping", {o, x, y, {1, 0.2, 0}, {0.2, 1, 0}}, {{0, 1, 2}, {0, 3, 4}}},
      {"disjoint crossing", {o, {2, 0, 0}, {0, 2, 0}, {0.5, 0.5, -1}, {0.5, 0.5, 1}, {1.5, 0.2, 0}},
       {{0, 1, 2}, {3, 4, 5}}},
      {"vertex touching", {o, {2, 0, 0}, {0, 2, 0}, {0.5, 0.5, 0}, {0.5, 0.5, 1}, {1, 0.5, 1}},
       {{0, 1, 2}, {3, 4, 5}}},
      {"coplanar overlap", {o, {2, 0, 0}, {0, 2, 0}, {0.2, 0.2, 0}, {3, 0.2, 0}, {0.2, 3, 0}},
       {{0, 1, 2}, {3, 4, 5}}},
      {"collinear face", {o, x, y, {0.2, 0.2, 0}, {0.2, 0.2, 1}, {0.2, 0.2, 2}}, {{0, 1, 2}, {3, 4, 5}}},
  };
  for (const auto& c : cases) {
    TriMesh m;
    m.points = c.p;
    m.triangles = c.t;
    expect_same_as_cgal(m, c.name);
  }
}

TEST(MeshCheckCgal, ShapesMatch) {
  expect_same_as_cgal(make_icosphere({1, 2, 3}, 50.0, 5), "icosphere 20480");
  TriMesh a = make_icosphere({0, 0, 0}, 5.0, 3);
  const TriMesh b = make_icosphere({3.1, 0.2, -0.1}, 5.0, 3);
  const auto off = static_cast<std::int32_t>(a.points.size());
  a.points.insert(a.points.end(), b.points.begin(), b.points.end());
  for (auto t : b.triangles) a.triangles.push_back({t[0] + off, t[1] + off, t[2] + off});
  expect_same_as_cgal(a, "two spheres");
  // A torus squashed through itself: folds, vertex contacts and crossings between neighbours.
  TriMesh tor = make_torus(10, 3, 24, 12);
  for (auto& p : tor.points) p[2] *= p[0] > 0 ? -0.05 : 1.0;
  expect_same_as_cgal(tor, "squashed torus");
}

TEST(MeshCheckCgal, RealBrainMeshMatchesOnCgalsMesh) {
  const auto path = test::shared_data_dir() / "niivue-misc" / "simplify_brain.obj";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "real data absent: " << path;
  // read_polygon_mesh repairs the soup (drops the 16 repeated triangles) and orients it,
  // duplicating the vertices of non-manifold edges and vertices.
  SurfaceMesh sm;
  ASSERT_TRUE(CGAL::Polygon_mesh_processing::IO::read_polygon_mesh(path.string(), sm));
  ASSERT_EQ(sm.number_of_faces(), 9048u);
  PairSet ref;
  std::set<std::int32_t> coll;
  cgal_pairs(sm, ref, coll);
  EXPECT_EQ(ref.size(), 7656u);
  EXPECT_TRUE(coll.empty());
  const TriMesh m = from_cgal(sm);
  const PairSet got = ours(m);
  EXPECT_TRUE(got == ref) << "ours " << got.size() << ", CGAL " << ref.size();
  // The vertices CGAL duplicated make neighbours across them touch at points with different
  // indices (every contact counts): welded again, only the pairs that meet beyond their shared
  // vertices or edges remain. Each of those is one of CGAL's pairs.
  const MeshCheck welded = check_mesh(m, {.max_listed = 1 << 30});
  EXPECT_GT(welded.duplicate_vertices, 0);
  EXPECT_LT(welded.intersections.count, static_cast<std::int64_t>(ref.size()));
  for (const auto& p : welded.intersections.pairs) EXPECT_TRUE(ref.count({p[0], p[1]}));
}

#endif
