// Mesh checks end to end: `info` on meshes with a known number of self-intersecting pairs
// (constructed here, written as plain OBJ text), the check in the --json summaries of the
// commands that write meshes, and `segment simplex` refusing or preventing self-intersection on
// the T1 head scan of insighttoolkit5-examples.
#include "support/paths.hpp"

#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

/// Appends a tetrahedron (outward faces: the vertices are swapped when negatively oriented).
void add_tet(TriMesh& m, Vec3d a, Vec3d b, Vec3d c, Vec3d d) {
  if ((b - a).cross(c - a).dot(d - a) < 0) std::swap(b, c);
  const auto o = static_cast<std::int32_t>(m.points.size());
  m.points.insert(m.points.end(), {a, b, c, d});
  for (const Tri& t : {Tri{0, 2, 1}, Tri{0, 1, 3}, Tri{0, 3, 2}, Tri{1, 2, 3}})
    m.triangles.push_back({o + t[0], o + t[1], o + t[2]});
}

void write_obj(const TriMesh& m, const fs::path& p) {
  std::ofstream f(p);
  f.precision(17);
  for (const auto& v : m.points) f << "v " << v[0] << " " << v[1] << " " << v[2] << "\n";
  for (const auto& t : m.triangles) f << "f " << t[0] + 1 << " " << t[1] + 1 << " " << t[2] + 1 << "\n";
}

nlohmann::json json_of(const test::RunResult& r) {
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return nlohmann::json::parse(r.out);
}

fs::path t1() { return test::itk_examples_dir() / "KmeansTest_T1UCharRaw.nii.gz"; }
// A 20 mm sphere inside the brain of the T1 scan (world LPS mm).
const std::string kBrainSphere = "--init sphere:128,161,128,20 ";

} // namespace

TEST(MeshCheckCli, InfoOnTwoPiercingTetrahedra) {
  const auto dir = test::scratch_dir("MeshCheckCli_Info");
  // Tetrahedron B's apex pokes through the bottom face of A: its three side faces each cross
  // that face and nothing else, so exactly 3 pairs, all crossing; both are closed and oriented.
  TriMesh m;
  add_tet(m, {0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {0, 0, 4});
  add_tet(m, {1, 1, 0.5}, {0.5, 0.5, -1}, {2, 0.8, -1}, {0.8, 2, -1});
  write_obj(m, dir / "t.obj");
  const auto r = test::run_cli("info --json " + q(dir / "t.obj"));
  const auto j = json_of(r);
  EXPECT_EQ(j["self_intersections"], 3);
  EXPECT_EQ(j["self_intersecting_triangles"], 4);
  EXPECT_EQ(j["check"]["intersection_kinds"]["crossing"], 3);
  EXPECT_EQ(j["check"]["first_pairs"].size(), 3u);
  EXPECT_EQ(j["closed"], true);
  EXPECT_EQ(j["oriented"], true);
  EXPECT_EQ(j["components"], 2);
  EXPECT_TRUE(j["volume_mm3"].is_null()); // closed and oriented, but intersecting
  EXPECT_EQ(j["check"]["volume_defined"], false);
  EXPECT_NE(r.err.find("intersects itself: 3 triangle pairs"), std::string::npos) << r.err;
  const auto text = test::run_cli("info " + q(dir / "t.obj"));
  EXPECT_EQ(text.exit_code, 0);
  EXPECT_NE(text.out.find("volume:      undefined (the mesh intersects itself)"), std::string::npos)
      << text.out;
  EXPECT_NE(text.out.find("self-intersections: 3 triangle pairs"), std::string::npos) << text.out;
  EXPECT_NE(text.out.find("closed:      yes (as connectivity only"), std::string::npos) << text.out;

  // Separated (B moved down by 2 mm): clean, and the volume is the two tetrahedra's.
  for (std::size_t v = 4; v < 8; ++v) m.points[v].z() -= 2;
  write_obj(m, dir / "apart.obj");
  const auto a = json_of(test::run_cli("info --json " + q(dir / "apart.obj")));
  EXPECT_EQ(a["self_intersections"], 0);
  auto tet_volume = [](const Vec3d& p, const Vec3d& b, const Vec3d& c, const Vec3d& d) {
    return std::abs((b - p).cross(c - p).dot(d - p)) / 6;
  };
  const double vol = tet_volume({0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {0, 0, 4}) +
                     tet_volume({1, 1, -1.5}, {0.5, 0.5, -3}, {2, 0.8, -3}, {0.8, 2, -3});
  ASSERT_TRUE(a["volume_mm3"].is_number());
  EXPECT_NEAR(a["volume_mm3"].get<double>(), vol, 1e-9 * vol);
  EXPECT_EQ(a["check"]["volume_defined"], true);
}

TEST(MeshCheckCli, InfoCountsDefects) {
  const auto dir = test::scratch_dir("MeshCheckCli_Defects");
  TriMesh m = make_icosphere({0, 0, 0}, 10.0, 1);
  const Tri t0 = m.triangles[0];
  m.triangles.push_back({t0[2], t0[1], t0[0]});       // a duplicate triangle
  m.points.push_back(m.points[3]);                     // a duplicate vertex (unreferenced)
  const auto n = static_cast<std::int32_t>(m.points.size());
  m.points.insert(m.points.end(), {{20, 0, 0}, {21, 1, 1}, {23, 3, 3}});
  m.triangles.push_back({n, n + 1, n + 2});            // collinear: degenerate
  write_obj(m, dir / "d.obj");
  const auto r = test::run_cli("info --json " + q(dir / "d.obj"));
  const auto j = json_of(r);
  EXPECT_EQ(j["duplicate_triangles"], 1);
  EXPECT_EQ(j["duplicate_vertices"], 1);
  EXPECT_EQ(j["degenerate_triangles"], 1);
  EXPECT_EQ(j["check"]["first_degenerate"], nlohmann::json::array({static_cast<int>(m.triangles.size()) - 1}));
  EXPECT_EQ(j["self_intersections"], 1); // the duplicate overlaps triangle 0
  EXPECT_EQ(j["check"]["first_pairs"][0][2], "coplanar_overlap");
  EXPECT_EQ(j["nonmanifold_edges"], 3);
  for (const char* w : {"1 degenerate", "1 duplicate vertices", "1 duplicate triangles", "not manifold"})
    EXPECT_NE(r.err.find(w), std::string::npos) << w << ": " << r.err;
}

TEST(MeshCheckCli, SummariesOfMeshWritersCarryTheCheck) {
  const auto dir = test::scratch_dir("MeshCheckCli_Summaries");
  ASSERT_EQ(test::run_cli("phantom sphere --quiet --size 24 " + q(dir / "p.nrrd")).exit_code, 0);
  const auto s = json_of(test::run_cli("surface --quiet --json --iso 50 " + q(dir / "p.nrrd") + " " +
                                       q(dir / "s.vtp")));
  const auto& c = s["metrics"]["check"];
  // the reference: the library's exact search (tested against CGAL) on the written file
  const TriMesh written = read_mesh(dir / "s.vtp");
  EXPECT_EQ(c["self_intersections"], self_intersections(written).count);
  EXPECT_EQ(c["self_intersections"], 0);
  for (const char* key : {"degenerate_triangles", "duplicate_vertices", "nonmanifold_edges",
                          "nonmanifold_vertices"})
    EXPECT_TRUE(c.contains(key)) << key;
  EXPECT_TRUE(s["metrics"]["volume_mm3"].is_number());
  const auto v = json_of(test::run_cli("convert --quiet --json " + q(dir / "s.vtp") + " " +
                                       q(dir / "s.obj")));
  EXPECT_EQ(v["check"]["self_intersections"], 0);
  EXPECT_EQ(v["check"]["volume_defined"], true);
}

TEST(MeshCheckCli, SimplexRefusesASelfIntersectingSurface) {
  if (!fs::exists(t1())) GTEST_SKIP() << "missing " << t1();
  const auto dir = test::scratch_dir("MeshCheckCli_SimplexRefuse");
  const std::string opts = kBrainSphere +
                           "--external-force region --alpha 0.4 --beta 0.4 --balloon 0.2 ";
  const auto r = test::run_cli("segment simplex --quiet " + opts +
                               "--self-intersection refuse --check-every 1 " + q(t1()) + " " +
                               q(dir / "m.vtp"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("the surface began to intersect itself at iteration "), std::string::npos)
      << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err; // one line
  EXPECT_FALSE(fs::exists(dir / "m.vtp"));
  EXPECT_FALSE(fs::exists(dir / "m.vtp.json"));
  // bad values are refused naming the option
  const auto bad = test::run_cli("segment simplex --quiet " + kBrainSphere +
                                 "--self-intersection maybe " + q(t1()) + " " + q(dir / "m.vtp"));
  EXPECT_NE(bad.exit_code, 0); // a usage error (1 or 2)
  EXPECT_NE(bad.err.find("--self-intersection"), std::string::npos) << bad.err;
  const auto bad2 = test::run_cli("segment simplex --quiet " + kBrainSphere + "--check-every -1 " +
                                  q(t1()) + " " + q(dir / "m.vtp"));
  EXPECT_NE(bad2.exit_code, 0);
  EXPECT_NE(bad2.err.find("--check-every"), std::string::npos) << bad2.err;
}

TEST(MeshCheckCli, SimplexPreventsSelfIntersection) {
  if (!fs::exists(t1())) GTEST_SKIP() << "missing " << t1();
  const auto dir = test::scratch_dir("MeshCheckCli_SimplexPrevent");
  const std::string opts = kBrainSphere +
                           "--external-force region --alpha 0.4 --beta 0.4 --balloon 0.2 ";
  const auto j = json_of(test::run_cli("segment simplex --quiet --json " + opts + q(t1()) + " " +
                                       q(dir / "m.vtp")));
  EXPECT_EQ(j["check"]["self_intersections"], 0);
  EXPECT_GT(j["self_intersection"]["frozen_vertex_moves"].get<std::int64_t>(), 0);
  const TriMesh written = read_mesh(dir / "m.vtp");
  EXPECT_EQ(self_intersections(written).count, 0);
  EXPECT_TRUE(j["volume_mm3"].is_number());
  // Not crumpled: a sphere of the same volume has (36 pi V^2)^(1/3); with prevention the
  // surface measured 2.3 times that, left alone it crumples to 478,471 mm^2 (20 times; see
  // docs/algorithms/mesh-checks.md).
  const double v = j["volume_mm3"].get<double>();
  const double sphere_area = std::cbrt(36 * 3.141592653589793 * v * v);
  EXPECT_LT(j["area_mm2"].get<double>(), 4 * sphere_area);
}
