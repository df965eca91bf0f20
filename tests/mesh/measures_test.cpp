// Measures and analytic shapes: topology, area and volume against closed forms and, for real
// data, against VTK's vtkMassProperties computed in the same test.
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "support/paths.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <vtkCellArray.h>
#include <vtkFeatureEdges.h>
#include <vtkMassProperties.h>
#include <vtkNew.h>
#include <vtkOBJReader.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>

#include <cmath>
#include <numbers>

using namespace anatomesh;

namespace {

constexpr double pi = std::numbers::pi;

/// Oblique, anisotropic affine map x → A x + t with det A > 0 (keeps orientation).
Mat3d oblique_scale() {
  const Eigen::AngleAxisd rot(0.7, Vec3d(1, 2, 3).normalized());
  return rot.toRotationMatrix() * Vec3d(0.8, 1.3, 2.5).asDiagonal();
}

TriMesh transformed(const TriMesh& m, const Mat3d& a, const Vec3d& t) {
  TriMesh out = m;
  for (auto& p : out.points) p = a * p + t;
  return out;
}

TriMesh concatenated(const TriMesh& a, const TriMesh& b) {
  TriMesh out = a;
  const auto off = static_cast<std::int32_t>(a.points.size());
  out.points.insert(out.points.end(), b.points.begin(), b.points.end());
  for (auto f : b.triangles) out.triangles.push_back({f[0] + off, f[1] + off, f[2] + off});
  return out;
}

double vtk_volume(const TriMesh& m, double* area) {
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  for (const auto& p : m.points) pts->InsertNextPoint(p.x(), p.y(), p.z());
  vtkNew<vtkCellArray> cells;
  for (const auto& f : m.triangles) {
    const vtkIdType ids[3] = {f[0], f[1], f[2]};
    cells->InsertNextCell(3, ids);
  }
  vtkNew<vtkPolyData> pd;
  pd->SetPoints(pts);
  pd->SetPolys(cells);
  vtkNew<vtkMassProperties> mp;
  mp->SetInputData(pd);
  mp->Update();
  *area = mp->GetSurfaceArea();
  return mp->GetVolume();
}

} // namespace

TEST(Shapes, IcosahedronClosedForm) {
  const double R = 3.5;
  const TriMesh m = make_icosahedron(Vec3d(1, -2, 3), R);
  ASSERT_EQ(m.vertex_count(), 12u);
  ASSERT_EQ(m.triangle_count(), 20u);
  for (const auto& p : m.points) EXPECT_NEAR((p - Vec3d(1, -2, 3)).norm(), R, 1e-12);
  const double a = 4 * R / std::sqrt(10 + 2 * std::sqrt(5.0));
  EXPECT_NEAR(mesh_area(m), 5 * std::sqrt(3.0) * a * a, 1e-10);
  EXPECT_NEAR(mesh_volume(m), 5 * (3 + std::sqrt(5.0)) * a * a * a / 12, 1e-10);
  const auto t = mesh_topology(m);
  EXPECT_EQ(t.vertices, 12);
  EXPECT_EQ(t.edges, 30);
  EXPECT_EQ(t.euler, 2);
  EXPECT_EQ(t.genus, 0);
  EXPECT_TRUE(t.closed);
  EXPECT_TRUE(t.oriented);
}

TEST(Shapes, IcosphereConvergesToSphere) {
  const double R = 12.0;
  const Vec3d c(-4, 7, 100);
  double prev_area_err = 0, prev_vol_err = 0;
  for (int s = 0; s <= 5; ++s) {
    const TriMesh m = make_icosphere(c, R, s);
    const auto n4 = static_cast<std::size_t>(std::pow(4, s));
    ASSERT_EQ(m.vertex_count(), 10 * n4 + 2);
    ASSERT_EQ(m.triangle_count(), 20 * n4);
    for (const auto& p : m.points) ASSERT_NEAR((p - c).norm(), R, 1e-12 * R);
    const double area_err = 4 * pi * R * R - mesh_area(m);
    const double vol_err = 4 * pi * R * R * R / 3 - mesh_volume(m);
    // Inscribed polyhedron: below the sphere, error O(h²) falls about 4× per level.
    EXPECT_GT(area_err, 0);
    EXPECT_GT(vol_err, 0);
    if (s > 1) {
      EXPECT_GT(prev_area_err / area_err, 3.5) << "level " << s;
      EXPECT_LT(prev_area_err / area_err, 4.5) << "level " << s;
      EXPECT_GT(prev_vol_err / vol_err, 3.5) << "level " << s;
      EXPECT_LT(prev_vol_err / vol_err, 4.5) << "level " << s;
    }
    prev_area_err = area_err;
    prev_vol_err = vol_err;
    const auto t = mesh_topology(m);
    EXPECT_EQ(t.euler, 2);
    EXPECT_EQ(t.genus, 0);
    EXPECT_EQ(t.components, 1);
    EXPECT_EQ(t.boundary_edges, 0);
    EXPECT_EQ(t.nonmanifold_edges, 0);
    EXPECT_EQ(t.nonmanifold_vertices, 0);
    EXPECT_TRUE(t.closed);
    EXPECT_TRUE(t.oriented);
  }
  EXPECT_LT(prev_area_err / (4 * pi * R * R), 1e-3);
}

TEST(Shapes, ObliqueAnisotropicIcosphereIsEllipsoid) {
  // An icosphere mapped by an oblique, anisotropic affine map: volume scales by det A exactly.
  const TriMesh s = make_icosphere(Vec3d::Zero(), 1.0, 3);
  const Mat3d a = oblique_scale();
  const TriMesh e = transformed(s, a, Vec3d(10, -20, 30));
  EXPECT_NEAR(mesh_volume(e), a.determinant() * mesh_volume(s), 1e-10);
  const auto t = mesh_topology(e);
  EXPECT_EQ(t.genus, 0);
  EXPECT_TRUE(t.oriented);
  // A left-handed map (det < 0) turns the orientation inside out: volume changes sign.
  Mat3d mirror = a;
  mirror.col(0) *= -1;
  EXPECT_NEAR(mesh_volume(transformed(s, mirror, Vec3d(1, 2, 3))),
              mirror.determinant() * mesh_volume(s), 1e-10);
}

TEST(Shapes, TorusGenusOne) {
  const double R = 20, r = 6;
  const TriMesh m = make_torus(R, r, 96, 48, Vec3d(3, 4, 5));
  const auto t = mesh_topology(m);
  EXPECT_EQ(t.euler, 0);
  EXPECT_EQ(t.genus, 1);
  EXPECT_EQ(t.components, 1);
  EXPECT_TRUE(t.closed);
  EXPECT_TRUE(t.oriented);
  EXPECT_NEAR(mesh_area(m), 4 * pi * pi * R * r, 4 * pi * pi * R * r * 5e-3);
  EXPECT_NEAR(mesh_volume(m), 2 * pi * pi * R * r * r, 2 * pi * pi * R * r * r * 5e-3);
  EXPECT_GT(mesh_volume(m), 0);
}

TEST(Shapes, OpenAndCappedCylinder) {
  const TriMesh open = make_cylinder(5, 30, 64, 10, false, Vec3d(1, 1, 1));
  const auto t = mesh_topology(open);
  EXPECT_EQ(t.boundary_loops, 2);
  EXPECT_EQ(t.boundary_edges, 128);
  EXPECT_EQ(t.euler, 0);
  EXPECT_EQ(t.genus, 0);
  EXPECT_FALSE(t.closed);
  EXPECT_TRUE(t.oriented);
  // Lateral area of the inscribed prism: n · chord · height.
  EXPECT_NEAR(mesh_area(open), 64 * 2 * 5 * std::sin(pi / 64) * 30, 1e-9);

  const TriMesh capped = make_cylinder(5, 30, 64, 10, true, Vec3d(1, 1, 1));
  const auto tc = mesh_topology(capped);
  EXPECT_EQ(tc.euler, 2);
  EXPECT_EQ(tc.genus, 0);
  EXPECT_TRUE(tc.closed);
  EXPECT_TRUE(tc.oriented);
  // Prism over the inscribed 64-gon: base area n r² sin(2π/n)/2 times height.
  EXPECT_NEAR(mesh_volume(capped), 64 * 25 * std::sin(2 * pi / 64) / 2 * 30, 1e-9);
}

TEST(Shapes, Box) {
  const TriMesh b = make_box(Vec3d(-1, 2, 3), Vec3d(2, 4, 7));
  EXPECT_NEAR(mesh_volume(b), 3 * 2 * 4, 1e-12);
  EXPECT_NEAR(mesh_area(b), 2 * (3 * 2 + 3 * 4 + 2 * 4), 1e-12);
  const auto t = mesh_topology(b);
  EXPECT_EQ(t.euler, 2);
  EXPECT_TRUE(t.closed);
  EXPECT_TRUE(t.oriented);
  const auto bb = mesh_bounds(b);
  EXPECT_FALSE(bb.empty);
  EXPECT_EQ(bb.min, Vec3d(-1, 2, 3));
  EXPECT_EQ(bb.max, Vec3d(2, 4, 7));
}

TEST(Shapes, BadParameters) {
  EXPECT_THROW(make_icosphere(Vec3d::Zero(), -1, 2), ParameterError);
  EXPECT_THROW(make_icosphere(Vec3d::Zero(), std::nan(""), 2), ParameterError);
  EXPECT_THROW(make_icosphere(Vec3d::Zero(), 1, 12), ParameterError);
  EXPECT_THROW(make_torus(1, 2, 10, 10), ParameterError);
  EXPECT_THROW(make_torus(3, 1, 2, 10), ParameterError);
  EXPECT_THROW(make_cylinder(1, 0, 10, 1), ParameterError);
  EXPECT_THROW(make_cylinder(1, 1, 2, 1), ParameterError);
  EXPECT_THROW(make_box(Vec3d(0, 0, 0), Vec3d(1, 0, 1)), ParameterError);
  try {
    make_icosphere(Vec3d::Zero(), 1, -1);
    FAIL();
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("subdivisions"), std::string::npos);
  }
}

TEST(Measures, TwoDisjointSpheres) {
  const TriMesh m = concatenated(make_icosphere(Vec3d(0, 0, 0), 5, 2),
                                 make_icosphere(Vec3d(20, 0, 0), 3, 1));
  const auto t = mesh_topology(m);
  EXPECT_EQ(t.components, 2);
  EXPECT_EQ(t.euler, 4);
  EXPECT_EQ(t.genus, 0);
  EXPECT_TRUE(t.closed);
  const auto labels = triangle_components(m);
  ASSERT_EQ(labels.size(), m.triangle_count());
  EXPECT_EQ(labels.front(), 0);
  EXPECT_EQ(labels.back(), 1);
  EXPECT_EQ(std::count(labels.begin(), labels.end(), 0), 320);
  EXPECT_EQ(std::count(labels.begin(), labels.end(), 1), 80);
}

TEST(Measures, SphereAndTorusGenusSum) {
  const TriMesh m = concatenated(make_torus(10, 3, 24, 12), make_icosphere(Vec3d(50, 0, 0), 4, 1));
  const auto t = mesh_topology(m);
  EXPECT_EQ(t.components, 2);
  EXPECT_EQ(t.euler, 2);
  EXPECT_EQ(t.genus, 1);
}

TEST(Measures, NonManifoldEdge) {
  TriMesh m;
  m.points = {Vec3d(0, 0, 0), Vec3d(1, 0, 0), Vec3d(0, 1, 0), Vec3d(0, -1, 0), Vec3d(0, 0, 1)};
  m.triangles = {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}};
  const auto t = mesh_topology(m);
  EXPECT_EQ(t.nonmanifold_edges, 1);
  EXPECT_EQ(t.nonmanifold_vertices, 2);
  EXPECT_EQ(t.boundary_edges, 6);
  EXPECT_EQ(t.genus, -1);
  EXPECT_FALSE(t.closed);
  EXPECT_FALSE(t.oriented);
  EXPECT_EQ(t.euler, 5 - 7 + 3);
}

TEST(Measures, NonManifoldVertexTwoTetsOnATip) {
  // Two closed tetrahedra sharing one vertex: manifold edges, but a vertex with two fans.
  TriMesh a = make_box(Vec3d(0, 0, 0), Vec3d(1, 1, 1));
  TriMesh b = make_box(Vec3d(1, 1, 1), Vec3d(2, 2, 2));
  TriMesh m = concatenated(a, b);
  // Weld b's corner 0 (1,1,1) onto a's corner 7.
  for (auto& f : m.triangles)
    for (auto& v : f)
      if (v == 8) v = 7;
  const auto t = mesh_topology(m);
  EXPECT_EQ(t.nonmanifold_edges, 0);
  EXPECT_EQ(t.nonmanifold_vertices, 1);
  EXPECT_EQ(t.unreferenced_vertices, 1);
  EXPECT_EQ(t.components, 1);
  EXPECT_EQ(t.genus, -1);
  EXPECT_TRUE(t.closed);
}

TEST(Measures, MoebiusStripIsNotOrientable) {
  // 2n vertices on a twisted band: χ = 0, one boundary loop, so 2 − b − χ is odd: genus −1.
  const int n = 12;
  TriMesh m;
  for (int i = 0; i < n; ++i)
    for (int s = 0; s < 2; ++s) {
      const double u = 2 * pi * i / n, w = s - 0.5, c = std::cos(u / 2), d = std::sin(u / 2);
      m.points.emplace_back((5 + w * c) * std::cos(u), (5 + w * c) * std::sin(u), w * d);
    }
  auto id = [](int i, int s) { return static_cast<std::int32_t>(2 * i + s); };
  for (int i = 0; i < n; ++i) {
    const bool last = i == n - 1;
    const int j = last ? 0 : i + 1;
    const std::int32_t a = id(i, 0), b = id(i, 1);
    const std::int32_t c = last ? id(j, 1) : id(j, 0), d = last ? id(j, 0) : id(j, 1);
    m.triangles.push_back({a, c, d});
    m.triangles.push_back({a, d, b});
  }
  const auto t = mesh_topology(m);
  EXPECT_EQ(t.euler, 0);
  EXPECT_EQ(t.boundary_loops, 1);
  EXPECT_EQ(t.boundary_edges, 2 * n);
  EXPECT_EQ(t.nonmanifold_vertices, 0);
  EXPECT_FALSE(t.oriented);
  EXPECT_EQ(t.genus, -1);
}

TEST(Measures, FlippedTriangleIsNotOriented) {
  TriMesh m = make_icosphere(Vec3d::Zero(), 1, 1);
  std::swap(m.triangles[7][0], m.triangles[7][1]);
  const auto t = mesh_topology(m);
  EXPECT_FALSE(t.oriented);
  EXPECT_TRUE(t.closed);
  EXPECT_EQ(t.genus, 0);
}

TEST(Measures, EmptyAndBadIndices) {
  TriMesh empty;
  const auto t = mesh_topology(empty);
  EXPECT_EQ(t.vertices, 0);
  EXPECT_EQ(t.components, 0);
  EXPECT_FALSE(t.oriented);
  EXPECT_EQ(mesh_area(empty), 0);
  EXPECT_TRUE(mesh_bounds(empty).empty);
  TriMesh bad = make_box(Vec3d(0, 0, 0), Vec3d(1, 1, 1));
  bad.triangles[3][1] = 8;
  EXPECT_THROW(mesh_topology(bad), TopologyError);
  EXPECT_THROW(mesh_area(bad), TopologyError);
  EXPECT_THROW(triangle_components(bad), TopologyError);
}

TEST(Measures, SameResultForAnyThreadCount) {
  const TriMesh m = transformed(make_icosphere(Vec3d::Zero(), 7, 6), oblique_scale(), Vec3d(1, 2, 3));
  set_threads(1);
  const double a1 = mesh_area(m), v1 = mesh_volume(m);
  const auto t1 = mesh_topology(m);
  set_threads(4);
  EXPECT_EQ(a1, mesh_area(m));
  EXPECT_EQ(v1, mesh_volume(m));
  EXPECT_EQ(t1.edges, mesh_topology(m).edges);
}

TEST(Measures, AgreesWithVtkMassProperties) {
  const TriMesh m = transformed(make_torus(15, 4, 40, 20), oblique_scale(), Vec3d(-3, 8, 1));
  double vtk_area = 0;
  const double vtk_vol = vtk_volume(m, &vtk_area);
  EXPECT_NEAR(mesh_area(m), vtk_area, 1e-9 * vtk_area);
  EXPECT_NEAR(mesh_volume(m), vtk_vol, 1e-6 * vtk_vol);
}

TEST(Measures, RealBrainMeshAgainstVtk) {
  const auto path = test::shared_data_dir() / "niivue-misc" / "simplify_brain.obj";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "real data absent: " << path;
  // Read through VTK itself so that this test checks the measures only (mesh_io has its own).
  vtkNew<vtkOBJReader> reader;
  reader->SetFileName(path.c_str());
  reader->Update();
  vtkPolyData* pd = reader->GetOutput();
  TriMesh m;
  for (vtkIdType i = 0; i < pd->GetNumberOfPoints(); ++i) {
    double p[3];
    pd->GetPoint(i, p);
    m.points.emplace_back(p[0], p[1], p[2]);
  }
  const vtkIdType* ids = nullptr;
  vtkIdType n = 0;
  auto polys = pd->GetPolys();
  for (polys->InitTraversal(); polys->GetNextCell(n, ids);)
    if (n == 3)
      m.triangles.push_back({static_cast<std::int32_t>(ids[0]), static_cast<std::int32_t>(ids[1]),
                             static_cast<std::int32_t>(ids[2])});
  ASSERT_FALSE(m.empty());
  double vtk_area = 0;
  const double vtk_vol = vtk_volume(m, &vtk_area);
  EXPECT_NEAR(mesh_area(m), vtk_area, 1e-9 * vtk_area);
  // vtkMassProperties reports |volume| by a different (projected) formula: equal for closed meshes.
  const auto t = mesh_topology(m);
  if (t.closed) {
    EXPECT_NEAR(std::abs(mesh_volume(m)), vtk_vol, 1e-6 * vtk_vol);
  }
  EXPECT_GT(t.vertices, 1000);
  EXPECT_EQ(t.triangles, pd->GetNumberOfPolys());
  // Boundary and non-manifold edge counts against vtkFeatureEdges on the same data.
  for (const bool nonmanifold : {false, true}) {
    vtkNew<vtkFeatureEdges> fe;
    fe->SetInputData(pd);
    fe->FeatureEdgesOff();
    fe->ManifoldEdgesOff();
    fe->SetBoundaryEdges(!nonmanifold);
    fe->SetNonManifoldEdges(nonmanifold);
    fe->Update();
    EXPECT_EQ(nonmanifold ? t.nonmanifold_edges : t.boundary_edges,
              fe->GetOutput()->GetNumberOfLines())
        << (nonmanifold ? "non-manifold" : "boundary");
  }
}
