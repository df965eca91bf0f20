// Mesh I/O: round trips through every format (against the original mesh and against VTK's own
// readers on our files), coordinate-system tags, and every bad-input case.
#include "anatomesh/core/error.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "support/paths.hpp"

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <vtkFieldData.h>
#include <vtkNew.h>
#include <vtkOBJReader.h>
#include <vtkPLYReader.h>
#include <vtkPolyData.h>
#include <vtkCellData.h>
#include <vtkFloatArray.h>
#include <vtkIntArray.h>
#include <vtkPLYWriter.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyDataReader.h>
#include <vtkPolyDataWriter.h>
#include <vtkSTLWriter.h>
#include <vtkXMLPolyDataWriter.h>
#include <vtkSTLReader.h>
#include <vtkStringArray.h>
#include <vtkXMLPolyDataReader.h>

#include <fstream>
#include <sstream>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

/// Oblique, anisotropic ellipsoid (an icosphere under a rotation and axis scaling, off-origin),
/// with vertex normals, a vertex scalar and a face label.
TriMesh test_mesh() {
  TriMesh m = make_icosphere(Vec3d::Zero(), 1.0, 3);
  const Mat3d a = Eigen::AngleAxisd(0.6, Vec3d(1, -2, 0.5).normalized()).toRotationMatrix() *
                  Vec3d(31.5, 12.25, 7.125).asDiagonal();
  const Mat3d normal_map = a.inverse().transpose();
  auto& normals = m.vertex_attributes.add<float>("normals", 3, m.points.size());
  auto& scalars = m.vertex_attributes.add<float>("thickness", 1, m.points.size());
  for (std::size_t i = 0; i < m.points.size(); ++i) {
    const Vec3d n = (normal_map * m.points[i]).normalized();
    for (int k = 0; k < 3; ++k) normals[3 * i + static_cast<std::size_t>(k)] = static_cast<float>(n[k]);
    scalars[i] = static_cast<float>(0.25 * static_cast<double>(i));
    m.points[i] = a * m.points[i] + Vec3d(-120.5, 85.25, 310.75);
  }
  auto& labels = m.face_attributes.add<std::int32_t>("labels", 1, m.triangles.size());
  for (std::size_t t = 0; t < labels.size(); ++t) labels[t] = static_cast<std::int32_t>(t % 7) - 3;
  return m;
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out << bytes;
}

void expect_same_geometry(const TriMesh& a, const TriMesh& b, double rel, const std::string& what) {
  ASSERT_EQ(a.triangle_count(), b.triangle_count()) << what;
  const double scale = (mesh_bounds(a).max - mesh_bounds(a).min).norm();
  double worst = 0;
  for (std::size_t t = 0; t < a.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k)
      worst = std::max(worst, (a.points[static_cast<std::size_t>(a.triangles[t][static_cast<std::size_t>(k)])] -
                               b.points[static_cast<std::size_t>(b.triangles[t][static_cast<std::size_t>(k)])])
                                  .norm());
  EXPECT_LE(worst, rel * scale) << what;
  const auto ta = mesh_topology(a), tb = mesh_topology(b);
  EXPECT_EQ(ta.vertices, tb.vertices) << what;
  EXPECT_EQ(ta.edges, tb.edges) << what;
  EXPECT_EQ(ta.euler, tb.euler) << what;
  EXPECT_EQ(ta.genus, tb.genus) << what;
  EXPECT_EQ(ta.oriented, tb.oriented) << what;
  EXPECT_NEAR(mesh_volume(a), mesh_volume(b), 1e-5 * std::abs(mesh_volume(a))) << what;
}

template <class T>
void expect_attribute(const AttributeSet& got, const AttributeSet& want, const std::string& name,
                      double tol, const std::string& what) {
  ASSERT_TRUE(got.has(name)) << what << ": attribute '" << name << "' lost";
  const auto* g = got.find(name);
  ASSERT_EQ(g->components, want.find(name)->components) << what << " " << name;
  const auto& w = want.get<T>(name);
  // Stored type may widen (e.g. float read back as float, int as int32).
  std::vector<double> gv = std::visit(
      [](const auto& v) { return std::vector<double>(v.begin(), v.end()); }, g->values);
  ASSERT_EQ(gv.size(), w.size()) << what << " " << name;
  for (std::size_t i = 0; i < w.size(); ++i)
    ASSERT_NEAR(gv[i], static_cast<double>(w[i]), tol) << what << " " << name << "[" << i << "]";
}

struct Case {
  std::string ext;
  bool binary;
  bool keeps_indices;   ///< point order and count survive
  double rel;           ///< position tolerance relative to the bounding-box diagonal
  bool normals, scalars, labels;
};

const std::vector<Case>& cases() {
  static const std::vector<Case> c = {
      {".vtp", true, true, 1e-12, true, true, true},   {".vtp", false, true, 1e-9, true, true, true},
      {".vtk", true, true, 1e-12, true, true, true},   {".vtk", false, true, 1e-6, true, true, true},
      {".stl", true, false, 1e-6, false, false, false}, {".stl", false, false, 1e-6, false, false, false},
      {".ply", true, true, 1e-6, true, false, false},  {".ply", false, true, 1e-6, true, false, false},
      {".obj", true, true, 1e-6, true, false, false}, {".off", true, true, 1e-12, false, false, false},
  };
  return c;
}

std::string name_of(const Case& c) { return c.ext + (c.binary ? " binary" : " ascii"); }

} // namespace

TEST(MeshIo, RoundTripEveryFormat) {
  const auto dir = test::scratch_dir("mesh_round_trip");
  const TriMesh m = test_mesh();
  for (const auto& c : cases()) {
    const auto path = dir / ((c.binary ? "bin" : "asc") + c.ext);
    write_mesh(m, path, {.binary = c.binary});
    const auto r = read_mesh_ex(path);
    const std::string what = name_of(c);
    EXPECT_TRUE(r.coordinates_declared) << what;
    EXPECT_EQ(r.file_coordinates, CoordinateSystem::LPS) << what;
    expect_same_geometry(m, r.mesh, c.rel, what);
    if (c.keeps_indices) {
      EXPECT_EQ(r.mesh.triangles, m.triangles) << what;
      ASSERT_EQ(r.mesh.vertex_count(), m.vertex_count()) << what;
    }
    if (c.normals) expect_attribute<float>(r.mesh.vertex_attributes, m.vertex_attributes, "normals", 1e-6, what);
    if (c.scalars) expect_attribute<float>(r.mesh.vertex_attributes, m.vertex_attributes, "thickness", 1e-6, what);
    if (c.labels) expect_attribute<std::int32_t>(r.mesh.face_attributes, m.face_attributes, "labels", 0, what);
  }
}

TEST(MeshIo, OurFilesReadByVtkReaders) {
  // Peer check: VTK's own readers on our files give the same points (OFF has no VTK reader).
  const auto dir = test::scratch_dir("mesh_vtk_peer");
  const TriMesh m = test_mesh();
  auto check = [&](vtkPolyData* pd, const std::string& what, double tol) {
    ASSERT_EQ(pd->GetNumberOfPolys(), static_cast<vtkIdType>(m.triangle_count())) << what;
    ASSERT_GE(pd->GetNumberOfPoints(), 1) << what;
    // Triangle by triangle (STL readers merge and renumber points).
    vtkIdType n = 0;
    const vtkIdType* ids = nullptr;
    std::size_t t = 0;
    double worst = 0;
    for (pd->GetPolys()->InitTraversal(); pd->GetPolys()->GetNextCell(n, ids); ++t) {
      ASSERT_EQ(n, 3) << what;
      for (int k = 0; k < 3; ++k) {
        double p[3];
        pd->GetPoint(ids[k], p);
        worst = std::max(worst, (Vec3d(p[0], p[1], p[2]) -
                                 m.points[static_cast<std::size_t>(m.triangles[t][static_cast<std::size_t>(k)])])
                                    .norm());
      }
    }
    EXPECT_LT(worst, tol) << what;
  };
  write_mesh(m, dir / "a.vtp");
  vtkNew<vtkXMLPolyDataReader> xr;
  xr->SetFileName((dir / "a.vtp").c_str());
  xr->Update();
  check(xr->GetOutput(), "vtp", 1e-9);
  write_mesh(m, dir / "a.vtk");
  vtkNew<vtkPolyDataReader> lr;
  lr->SetFileName((dir / "a.vtk").c_str());
  lr->Update();
  check(lr->GetOutput(), "vtk", 1e-9);
  EXPECT_NE(std::string(lr->GetHeader()).find("SPACE=LPS"), std::string::npos);
  write_mesh(m, dir / "a.stl");
  vtkNew<vtkSTLReader> sr;
  sr->SetFileName((dir / "a.stl").c_str());
  sr->Update();
  check(sr->GetOutput(), "stl", 1e-3);
  write_mesh(m, dir / "a.ply");
  vtkNew<vtkPLYReader> pr;
  pr->SetFileName((dir / "a.ply").c_str());
  pr->Update();
  check(pr->GetOutput(), "ply", 1e-3);
  write_mesh(m, dir / "a.obj");
  vtkNew<vtkOBJReader> orr;
  orr->SetFileName((dir / "a.obj").c_str());
  orr->Update();
  check(orr->GetOutput(), "obj", 1e-3); // vtkOBJReader parses float32
}

TEST(MeshIo, ReadsFilesWrittenByVtkWriters) {
  // Files as other VTK-based tools write them: legacy 5.1 and 4.2, binary and ASCII, with
  // normals, a scalar and a cell label; XML; STL; PLY (float32).
  const auto dir = test::scratch_dir("mesh_vtk_written");
  const TriMesh m = test_mesh();
  vtkNew<vtkPolyData> pd;
  vtkNew<vtkPoints> pts;
  pts->SetDataTypeToDouble();
  for (const auto& p : m.points) pts->InsertNextPoint(p.data());
  vtkNew<vtkCellArray> cells;
  for (const auto& f : m.triangles) {
    const vtkIdType ids[3] = {f[0], f[1], f[2]};
    cells->InsertNextCell(3, ids);
  }
  pd->SetPoints(pts);
  pd->SetPolys(cells);
  vtkNew<vtkFloatArray> normals;
  normals->SetName("Normals");
  normals->SetNumberOfComponents(3);
  for (const float v : m.vertex_attributes.get<float>("normals")) normals->InsertNextValue(v);
  pd->GetPointData()->SetNormals(normals);
  vtkNew<vtkIntArray> labels;
  labels->SetName("labels");
  for (const auto v : m.face_attributes.get<std::int32_t>("labels")) labels->InsertNextValue(v);
  pd->GetCellData()->AddArray(labels);

  for (const int version : {42, 51})
    for (const bool binary : {true, false}) {
      const auto path = dir / ("v" + std::to_string(version) + (binary ? "b" : "a") + ".vtk");
      vtkNew<vtkPolyDataWriter> w;
      w->SetInputData(pd);
      w->SetFileName(path.c_str());
      w->SetFileVersion(version);
      w->SetHeader("3D Slicer output. SPACE=RAS");
      if (binary) w->SetFileTypeToBinary();
      else w->SetFileTypeToASCII();
      ASSERT_EQ(w->Write(), 1);
      const auto r = read_mesh_ex(path);
      const std::string what = path.filename().string();
      EXPECT_EQ(r.file_coordinates, CoordinateSystem::RAS) << what;
      EXPECT_EQ(r.mesh.triangles, m.triangles) << what;
      ASSERT_EQ(r.mesh.vertex_count(), m.vertex_count());
      // Declared RAS: x and y come back negated.
      EXPECT_NEAR(r.mesh.points[3].x(), -m.points[3].x(), 1e-6 * std::abs(m.points[3].x())) << what;
      EXPECT_NEAR(r.mesh.points[3].z(), m.points[3].z(), 1e-6 * std::abs(m.points[3].z())) << what;
      expect_attribute<std::int32_t>(r.mesh.face_attributes, m.face_attributes, "labels", 0, what);
      ASSERT_TRUE(r.mesh.vertex_attributes.has("normals")) << what;
      EXPECT_NEAR(r.mesh.vertex_attributes.get<float>("normals")[0],
                  -m.vertex_attributes.get<float>("normals")[0], 1e-6) << what;
    }
  {
    vtkNew<vtkXMLPolyDataWriter> w;
    w->SetInputData(pd);
    w->SetFileName((dir / "vtk.vtp").c_str());
    ASSERT_EQ(w->Write(), 1);
    const auto r = read_mesh_ex(dir / "vtk.vtp");
    EXPECT_FALSE(r.coordinates_declared);
    expect_same_geometry(m, r.mesh, 1e-12, "vtk.vtp");
    expect_attribute<float>(r.mesh.vertex_attributes, m.vertex_attributes, "normals", 0, "vtk.vtp");
  }
  {
    vtkNew<vtkSTLWriter> w;
    w->SetInputData(pd);
    w->SetFileName((dir / "vtk.stl").c_str());
    ASSERT_EQ(w->Write(), 1);
    expect_same_geometry(m, read_mesh(dir / "vtk.stl"), 1e-6, "vtk.stl");
  }
  {
    vtkNew<vtkPLYWriter> w;
    w->SetInputData(pd);
    w->SetFileName((dir / "vtk.ply").c_str());
    ASSERT_EQ(w->Write(), 1);
    expect_same_geometry(m, read_mesh(dir / "vtk.ply"), 1e-6, "vtk.ply");
  }
}

TEST(MeshIo, RasWrittenDeclaredAndConvertedBack) {
  const auto dir = test::scratch_dir("mesh_ras");
  const TriMesh m = test_mesh();
  for (const auto& c : cases()) {
    const auto path = dir / ((c.binary ? "ras_bin" : "ras_asc") + c.ext);
    write_mesh(m, path, {.coordinates = CoordinateSystem::RAS, .binary = c.binary});
    const std::string what = name_of(c);
    // The tag is in the file, in 3D Slicer's spelling.
    if (c.ext == ".vtp") {
      vtkNew<vtkXMLPolyDataReader> r;
      r->SetFileName(path.c_str());
      r->Update();
      auto* s = vtkStringArray::SafeDownCast(r->GetOutput()->GetFieldData()->GetAbstractArray("SPACE"));
      ASSERT_NE(s, nullptr) << what;
      EXPECT_EQ(s->GetValue(0), "RAS") << what;
      // The stored points are RAS: x and y negated.
      double p[3];
      r->GetOutput()->GetPoint(5, p);
      EXPECT_NEAR(p[0], -m.points[5].x(), 1e-9);
      EXPECT_NEAR(p[1], -m.points[5].y(), 1e-9);
      EXPECT_NEAR(p[2], m.points[5].z(), 1e-9);
    } else {
      const std::string bytes = file_bytes(path);
      EXPECT_NE(bytes.find("SPACE=RAS"), std::string::npos) << what;
      EXPECT_EQ(bytes.find("SPACE=LPS"), std::string::npos) << what;
    }
    const auto r = read_mesh_ex(path);
    EXPECT_TRUE(r.coordinates_declared) << what;
    EXPECT_EQ(r.file_coordinates, CoordinateSystem::RAS) << what;
    expect_same_geometry(m, r.mesh, c.rel, what);
    if (c.normals) expect_attribute<float>(r.mesh.vertex_attributes, m.vertex_attributes, "normals", 1e-6, what);
  }
  // A file without a tag is read as `assume` says.
  const auto plain = dir / "plain.off";
  write_bytes(plain, "OFF\n3 1 0\n1 2 3\n4 5 6\n7 8 10\n3 0 1 2\n");
  const auto lps = read_mesh_ex(plain);
  EXPECT_FALSE(lps.coordinates_declared);
  EXPECT_EQ(lps.mesh.points[0], Vec3d(1, 2, 3));
  const auto ras = read_mesh_ex(plain, {.assume = CoordinateSystem::RAS});
  EXPECT_EQ(ras.file_coordinates, CoordinateSystem::RAS);
  EXPECT_EQ(ras.mesh.points[0], Vec3d(-1, -2, 3));
}

TEST(MeshIo, PolygonsTriangulatedLinesDropped) {
  const auto dir = test::scratch_dir("mesh_polygons");
  // A cube of quads plus a line element, in legacy VTK ASCII, as other tools write it.
  write_bytes(dir / "cube.vtk",
              "# vtk DataFile Version 4.2\ncube SPACE=LPS\nASCII\nDATASET POLYDATA\n"
              "POINTS 8 float\n0 0 0 1 0 0 0 1 0 1 1 0 0 0 1 1 0 1 0 1 1 1 1 1\n"
              "LINES 1 3\n2 0 7\n"
              "POLYGONS 6 30\n4 0 2 3 1\n4 4 5 7 6\n4 0 1 5 4\n4 2 6 7 3\n4 0 4 6 2\n4 1 3 7 5\n");
  const TriMesh cube = read_mesh(dir / "cube.vtk");
  EXPECT_EQ(cube.triangle_count(), 12u);
  EXPECT_NEAR(mesh_volume(cube), 1.0, 1e-12);
  EXPECT_TRUE(mesh_topology(cube).closed);
  write_bytes(dir / "quad.obj", "v 0 0 0\nv 2 0 0\nv 2 3 0\nv 0 3 0\nf 1 2 3 4\nl 1 3\n");
  EXPECT_NEAR(mesh_area(read_mesh(dir / "quad.obj")), 6.0, 1e-12);
  write_bytes(dir / "quad.off", "OFF\n# a quad\n4 1 0\n0 0 0\n2 0 0\n2 3 0\n0 3 0\n4 0 1 2 3\n");
  EXPECT_NEAR(mesh_area(read_mesh(dir / "quad.off")), 6.0, 1e-12);
}

TEST(MeshIo, RealBrainObjAgainstVtkReader) {
  const auto path = test::shared_data_dir() / "niivue-misc" / "simplify_brain.obj";
  if (!fs::exists(path)) GTEST_SKIP() << "real data absent: " << path;
  const auto r = read_mesh_ex(path);
  vtkNew<vtkOBJReader> ref;
  ref->SetFileName(path.c_str());
  ref->Update();
  ASSERT_EQ(static_cast<vtkIdType>(r.mesh.vertex_count()), ref->GetOutput()->GetNumberOfPoints());
  ASSERT_EQ(static_cast<vtkIdType>(r.mesh.triangle_count()), ref->GetOutput()->GetNumberOfPolys());
  for (vtkIdType i = 0; i < ref->GetOutput()->GetNumberOfPoints(); i += 101) {
    double p[3];
    ref->GetOutput()->GetPoint(i, p);
    // vtkOBJReader parses float32, we parse float64: equal to float precision.
    const Vec3d ours = r.mesh.points[static_cast<std::size_t>(i)];
    EXPECT_LE((Vec3d(p[0], p[1], p[2]) - ours).norm(), 1e-6 * std::max(1.0, ours.norm())) << i;
  }
  // And it survives our writers.
  const auto dir = test::scratch_dir("mesh_real");
  write_mesh(r.mesh, dir / "brain.vtp");
  expect_same_geometry(r.mesh, read_mesh(dir / "brain.vtp"), 1e-12, "brain vtp");
}

// ---- bad input -----------------------------------------------------------------------------

namespace {

template <class E> std::string expect_error(const fs::path& path, const std::string& what) {
  try {
    (void)read_mesh(path);
    ADD_FAILURE() << what << ": no error for " << path;
  } catch (const E& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path.filename().string()), std::string::npos) << what << ": " << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << what << ": " << msg;
    return msg;
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << ": wrong exception type: " << e.what();
  }
  return {};
}

} // namespace

TEST(MeshIoBadInput, TruncatedFiles) {
  const auto dir = test::scratch_dir("mesh_truncated");
  const TriMesh m = test_mesh();
  for (const auto& c : cases()) {
    const auto full = dir / ((c.binary ? "full_bin" : "full_asc") + c.ext);
    write_mesh(m, full, {.binary = c.binary});
    const std::string bytes = file_bytes(full);
    const auto cut = dir / ((c.binary ? "cut_bin" : "cut_asc") + c.ext);
    std::size_t at = bytes.size() / 2;
    if (c.ext == ".obj") {
      // A text file cut between two lines is a valid, smaller file; cut inside a 'v' line.
      at = bytes.find("\nv ", bytes.size() / 4) + 8;
    }
    write_bytes(cut, bytes.substr(0, at));
    expect_error<FormatError>(cut, "truncated " + name_of(c));
  }
}

TEST(MeshIoBadInput, GarbageBytes) {
  const auto dir = test::scratch_dir("mesh_garbage");
  std::string garbage(4000, '\0');
  std::uint32_t x = 12345;
  for (auto& ch : garbage) {
    x = x * 1664525u + 1013904223u;
    ch = static_cast<char>(x >> 24);
  }
  for (const std::string ext : {".vtp", ".vtk", ".stl", ".ply", ".obj", ".off"}) {
    const auto path = dir / ("garbage" + ext);
    write_bytes(path, garbage);
    expect_error<FormatError>(path, "garbage " + ext);
  }
}

TEST(MeshIoBadInput, WrongMagicAndHeaders) {
  const auto dir = test::scratch_dir("mesh_magic");
  const TriMesh m = make_icosphere(Vec3d(1, 2, 3), 4, 1);
  write_mesh(m, dir / "good.ply");
  std::string ply = file_bytes(dir / "good.ply");
  ply[0] = 'q';
  write_bytes(dir / "magic.ply", ply);
  expect_error<FormatError>(dir / "magic.ply", "PLY wrong magic");
  write_bytes(dir / "text.vtp", "<?xml version=\"1.0\"?>\n<NotVTK></NotVTK>\n");
  expect_error<FormatError>(dir / "text.vtp", "vtp without VTKFile");
  write_bytes(dir / "grid.vtk", "# vtk DataFile Version 4.2\nx\nASCII\nDATASET STRUCTURED_POINTS\n"
                                "DIMENSIONS 2 2 2\nSPACING 1 1 1\nORIGIN 0 0 0\n");
  expect_error<FormatError>(dir / "grid.vtk", "vtk image instead of polydata");
  write_bytes(dir / "big.off", "OFF\n1000000000 1000000000 0\n0 0 0\n");
  expect_error<FormatError>(dir / "big.off", "OFF absurd counts");
  write_bytes(dir / "notoff.off", "COFF\n3 1 0\n");
  expect_error<FormatError>(dir / "notoff.off", "OFF wrong magic");
  write_bytes(dir / "nan.off", "OFF\n3 1 0\n0 0 0\nnan 1 0\n0 1 1\n3 0 1 2\n");
  expect_error<InputError>(dir / "nan.off", "OFF with NaN");
  // OBJ is read by VTK after a scan of ours, and VTK makes "nan" and "inf" 0: the scan refuses
  // them (before, such a vertex was silently read at 0).
  write_bytes(dir / "nan.obj", "v 0 0 0\nv nan 1 0\nv 0 1 1\nf 1 2 3\n");
  const std::string obj_msg = expect_error<InputError>(dir / "nan.obj", "OBJ with NaN");
  EXPECT_NE(obj_msg.find("line 2"), std::string::npos) << obj_msg;
  write_bytes(dir / "inf.obj", "v 0 0 0\nv 1 1 0\nv 0 -inf 1\nf 1 2 3\n");
  expect_error<InputError>(dir / "inf.obj", "OBJ with -inf");
  write_bytes(dir / "nan.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n"
                               "vertex nan 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid x\n");
  expect_error<InputError>(dir / "nan.stl", "ASCII STL with NaN");
}

TEST(MeshIoBadInput, IndicesOutOfRange) {
  const auto dir = test::scratch_dir("mesh_indices");
  write_bytes(dir / "bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
  expect_error<TopologyError>(dir / "bad.obj", "obj index beyond");
  write_bytes(dir / "neg.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -4\n");
  expect_error<TopologyError>(dir / "neg.obj", "obj relative index beyond");
  write_bytes(dir / "zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
  expect_error<FormatError>(dir / "zero.obj", "obj index 0");
  write_bytes(dir / "bad.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n");
  expect_error<TopologyError>(dir / "bad.off", "off index beyond");
  write_bytes(dir / "bad.vtk", "# vtk DataFile Version 4.2\nx\nASCII\nDATASET POLYDATA\n"
                               "POINTS 3 float\n0 0 0 1 0 0 0 1 0\nPOLYGONS 1 4\n3 0 1 7\n");
  expect_error<TopologyError>(dir / "bad.vtk", "vtk index beyond");
}

TEST(MeshIoBadInput, EmptyFilesAndEmptyMeshes) {
  const auto dir = test::scratch_dir("mesh_empty");
  for (const std::string ext : {".vtp", ".vtk", ".stl", ".ply", ".obj", ".off"}) {
    write_bytes(dir / ("zero" + ext), "");
    expect_error<FormatError>(dir / ("zero" + ext), "0-byte " + ext);
  }
  // A well-formed file with no triangles is an empty mesh (callers decide).
  write_bytes(dir / "none.off", "OFF\n0 0 0\n");
  EXPECT_TRUE(read_mesh(dir / "none.off").empty());
  write_bytes(dir / "points.obj", "# only points\nv 0 0 0\nv 1 1 1\n");
  const TriMesh pts = read_mesh(dir / "points.obj");
  EXPECT_TRUE(pts.empty());
  // Writing an empty mesh is refused, and leaves nothing behind.
  EXPECT_THROW(write_mesh(TriMesh{}, dir / "empty.stl"), InputError);
  EXPECT_FALSE(fs::exists(dir / "empty.stl"));
}

TEST(MeshIoBadInput, PathsAndOverwrite) {
  const auto dir = test::scratch_dir("mesh_paths");
  const TriMesh m = make_box(Vec3d(0, 0, 0), Vec3d(1, 2, 3));
  EXPECT_THROW(read_mesh(dir / "missing.vtp"), IoError);
  expect_error<IoError>(dir / "missing.stl", "missing file");
  write_bytes(dir / "mesh.xyz", "OFF\n");
  expect_error<FormatError>(dir / "mesh.xyz", "unknown extension");
  EXPECT_THROW(write_mesh(m, dir / "out.xyz"), FormatError);
  EXPECT_THROW(write_mesh(m, dir / "no-such-folder" / "out.vtp"), IoError);
  EXPECT_FALSE(is_mesh_path("a.nii.gz"));
  EXPECT_TRUE(is_mesh_path("A.STL"));

  for (const std::string ext : {".vtp", ".vtk", ".stl", ".ply", ".obj", ".off"}) {
    const auto out = dir / ("exists" + ext);
    write_bytes(out, "keep me");
    try {
      write_mesh(m, out);
      ADD_FAILURE() << ext << ": overwrote without force";
    } catch (const IoError& e) {
      EXPECT_NE(std::string(e.what()).find("exists" + ext), std::string::npos) << e.what();
    }
    EXPECT_EQ(file_bytes(out), "keep me") << ext;
    write_mesh(m, out, {.force = true});
    EXPECT_NEAR(mesh_volume(read_mesh(out)), 6.0, 1e-6) << ext;
  }
  // Invalid meshes are refused before anything is written.
  TriMesh bad = m;
  bad.triangles[0][0] = 99;
  EXPECT_THROW(write_mesh(bad, dir / "bad.vtp"), TopologyError);
  EXPECT_FALSE(fs::exists(dir / "bad.vtp"));
  // No temporary file is left in the folder by any of the above.
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".anatomesh-tmp"), std::string::npos) << e.path();
}
