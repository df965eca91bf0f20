// Iso-values that samples take: no zero-area triangles, and the topology of "samples >= iso
// inside". References: VTK's vtkFlyingEdges3D and vtkMarchingCubes run in the same test, and the
// numbers measured with them on the 20³ sphere mask (r < 6 voxels, 912 voxels).
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "e2_mesh_check.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <vtkFlyingEdges3D.h>
#include <vtkFloatArray.h>
#include <vtkImageData.h>
#include <vtkMarchingCubes.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

namespace anatomesh {
namespace {

/// The sphere mask of the measured table: voxel centres strictly within 6 of (9.5, 9.5, 9.5).
Image<float> sphere_mask() {
  ImageGeometry g;
  g.size = {20, 20, 20, 1};
  Image<float> img(g, 0.0f);
  for (std::int64_t k = 0; k < 20; ++k)
    for (std::int64_t j = 0; j < 20; ++j)
      for (std::int64_t i = 0; i < 20; ++i)
        img(i, j, k) = (Vec3d(double(i), double(j), double(k)) - Vec3d::Constant(9.5)).norm() < 6.0
                           ? 1.0f
                           : 0.0f;
  return img;
}

/// VTK's iso-surface of `img` (unit spacing, origin 0 as our test images) as a TriMesh.
TriMesh vtk_iso(const Image<float>& img, double iso, bool flying_edges) {
  const auto& g = img.geometry();
  auto data = vtkSmartPointer<vtkImageData>::New();
  data->SetDimensions(int(g.size[0]), int(g.size[1]), int(g.size[2]));
  data->SetSpacing(g.spacing[0], g.spacing[1], g.spacing[2]);
  data->SetOrigin(g.origin[0], g.origin[1], g.origin[2]);
  auto arr = vtkSmartPointer<vtkFloatArray>::New();
  arr->SetNumberOfComponents(1);
  arr->SetArray(const_cast<float*>(img.data()), img.count(), 1);
  data->GetPointData()->SetScalars(arr);
  vtkPolyData* out = nullptr;
  auto fe = vtkSmartPointer<vtkFlyingEdges3D>::New();
  auto mc = vtkSmartPointer<vtkMarchingCubes>::New();
  if (flying_edges) {
    fe->SetInputData(data);
    fe->SetValue(0, iso);
    fe->ComputeNormalsOff();
    fe->Update();
    out = fe->GetOutput();
  } else {
    mc->SetInputData(data);
    mc->SetValue(0, iso);
    mc->ComputeNormalsOff();
    mc->Update();
    out = mc->GetOutput();
  }
  TriMesh m;
  for (vtkIdType i = 0; i < out->GetNumberOfPoints(); ++i) {
    double p[3];
    out->GetPoint(i, p);
    m.points.emplace_back(p[0], p[1], p[2]);
  }
  auto* polys = out->GetPolys();
  polys->InitTraversal();
  vtkIdType npts = 0;
  const vtkIdType* pts = nullptr;
  while (polys->GetNextCell(npts, pts))
    m.triangles.push_back({std::int32_t(pts[0]), std::int32_t(pts[1]), std::int32_t(pts[2])});
  return m;
}

/// Triangles whose area, computed in double from the vertex coordinates, is exactly zero.
std::int64_t zero_area(const TriMesh& m) {
  std::int64_t n = 0;
  for (const Tri& t : m.triangles) {
    const Vec3d& a = m.points[std::size_t(t[0])];
    if ((m.points[std::size_t(t[1])] - a).cross(m.points[std::size_t(t[2])] - a).squaredNorm() == 0)
      ++n;
  }
  return n;
}

/// Points with identical coordinates merged, triangles with a repeated vertex dropped
/// (vtkCleanPolyData's welding).
TriMesh weld(const TriMesh& m) {
  std::map<std::array<double, 3>, std::int32_t> id;
  std::vector<std::int32_t> map(m.points.size());
  TriMesh out;
  for (std::size_t v = 0; v < m.points.size(); ++v) {
    const std::array<double, 3> key{m.points[v][0], m.points[v][1], m.points[v][2]};
    auto [it, fresh] = id.emplace(key, std::int32_t(out.points.size()));
    if (fresh) out.points.push_back(m.points[v]);
    map[v] = it->second;
  }
  for (const Tri& t : m.triangles) {
    const Tri r{map[std::size_t(t[0])], map[std::size_t(t[1])], map[std::size_t(t[2])]};
    if (r[0] != r[1] && r[1] != r[2] && r[0] != r[2]) out.triangles.push_back(r);
  }
  return out;
}

std::int64_t unique_points(const TriMesh& m) { return std::int64_t(weld(m).points.size()); }

/// Generalised winding number of the closed mesh `m` at `p` (1 inside, 0 outside): the solid
/// angles of its triangles (Van Oosterom & Strackee), robust where a ray would graze an edge.
double winding_number(const TriMesh& m, const Vec3d& p) {
  double w = 0;
  for (const Tri& t : m.triangles) {
    const Vec3d a = m.points[std::size_t(t[0])] - p, b = m.points[std::size_t(t[1])] - p,
                c = m.points[std::size_t(t[2])] - p;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    const double num = a.dot(b.cross(c));
    const double den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    w += 2.0 * std::atan2(num, den);
  }
  return w / (4.0 * M_PI);
}

/// Voxels of `img` (unit spacing, origin 0) whose centre is inside `m` differently from
/// `sample >= 1`.
std::int64_t inside_set_mismatches(const TriMesh& m, const Image<float>& img) {
  std::int64_t differ = 0;
  const auto& s = img.geometry().size;
  for (std::int64_t k = 0; k < s[2]; ++k)
    for (std::int64_t j = 0; j < s[1]; ++j)
      for (std::int64_t i = 0; i < s[0]; ++i) {
        const bool in = winding_number(m, Vec3d(double(i), double(j), double(k))) > 0.5;
        differ += in != (img(i, j, k) >= 1.0f);
      }
  return differ;
}

/// True when the sign configuration of a cell (bit c: corner c above iso, corner order of
/// marching.hpp) has a face whose diagonal corners agree and differ from the other diagonal's,
/// or two corners alone on a main diagonal: there MC33 decides from the interpolant and VTK
/// from its fixed table, so the two may differ.
bool ambiguous_cell(int cc) {
  static const int faces[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                  {3, 7, 6, 2}, {0, 4, 7, 3}, {1, 2, 6, 5}};
  for (const auto& f : faces) {
    const int a = (cc >> f[0]) & 1, b = (cc >> f[1]) & 1;
    const int c = (cc >> f[2]) & 1, d = (cc >> f[3]) & 1;
    if (a == c && b == d && a != b) return true;
  }
  for (const int c : {0, 1, 2, 3}) {
    const int pair = (1 << c) | (1 << (c < 2 ? c + 6 : c + 2));
    if (cc == pair || cc == (255 ^ pair)) return true;
  }
  return false;
}

/// Per-cell comparison of two marching-cubes surfaces of `img` (unit spacing, origin 0) at
/// `iso`: in every unambiguous cell the same number of triangles on the same vertices (to
/// 1e-6 voxel: VTK rounds iso to float), and the signed volume Σ p0·(p1×p2)/6 of the triangles
/// in unambiguous cells.
struct CellComparison {
  std::int64_t unambiguous_cells = 0, mismatched = 0, ambiguous_cells = 0;
  double volume_a = 0, volume_b = 0; ///< unambiguous cells only
};
CellComparison compare_cells(const TriMesh& a, const TriMesh& b, const Image<float>& img,
                             double iso) {
  static const int cx[8] = {0, 1, 1, 0, 0, 1, 1, 0}, cy[8] = {0, 0, 1, 1, 0, 0, 1, 1},
                   cz[8] = {0, 0, 0, 0, 1, 1, 1, 1};
  const auto& s = img.geometry().size;
  struct Cell {
    std::vector<std::array<double, 3>> corners[2];
    double volume[2] = {0, 0};
    bool ambiguous = false;
  };
  std::map<std::int64_t, Cell> cells;
  for (int which = 0; which < 2; ++which) {
    const TriMesh& m = which == 0 ? a : b;
    for (const Tri& t : m.triangles) {
      const Vec3d p0 = m.points[std::size_t(t[0])], p1 = m.points[std::size_t(t[1])],
                  p2 = m.points[std::size_t(t[2])];
      const Vec3d q = (p0 + p1 + p2) / 3.0;
      const auto i = std::int64_t(std::floor(q[0])), j = std::int64_t(std::floor(q[1])),
                 k = std::int64_t(std::floor(q[2]));
      Cell& c = cells[(k * s[1] + j) * s[0] + i];
      int cc = 0;
      for (int n = 0; n < 8; ++n) cc |= (img(i + cx[n], j + cy[n], k + cz[n]) > iso ? 1 : 0) << n;
      c.ambiguous = ambiguous_cell(cc);
      for (const Vec3d* p : {&p0, &p1, &p2})
        c.corners[which].push_back({std::round((*p)[0] * 1e6) / 1e6,
                                    std::round((*p)[1] * 1e6) / 1e6,
                                    std::round((*p)[2] * 1e6) / 1e6});
      c.volume[which] += p0.dot(p1.cross(p2)) / 6.0;
    }
  }
  CellComparison r;
  for (auto& [id, c] : cells) {
    if (c.ambiguous) {
      ++r.ambiguous_cells;
      continue;
    }
    ++r.unambiguous_cells;
    // the same loops: as many triangles on the same vertices (the triangulation of a loop may
    // differ: MC33 derives it, VTK tables it)
    const bool same_count = c.corners[0].size() == c.corners[1].size();
    for (auto& v : c.corners) {
      std::sort(v.begin(), v.end());
      v.erase(std::unique(v.begin(), v.end()), v.end());
    }
    if (!same_count || c.corners[0] != c.corners[1]) ++r.mismatched;
    r.volume_a += c.volume[0];
    r.volume_b += c.volume[1];
  }
  return r;
}

TEST(IsoBetweenSamples, IntegerAndFloatRules) {
  EXPECT_EQ(iso_between_samples(226.0, true), 225.5);
  EXPECT_EQ(iso_between_samples(1.0, true), 0.5);
  EXPECT_EQ(iso_between_samples(-3.0, true), -3.5);
  EXPECT_EQ(iso_between_samples(50.5, true), 50.5); // no integer sample equals it
  // float: half the gap to the next float below, so strictly between two floats
  const double one = iso_between_samples(1.0, false);
  EXPECT_EQ(one, 1.0 - std::ldexp(1.0, -25));
  for (const double v : {1.0, 226.0, -226.0, 0.0, 1e-30, 3.0e38, -3.0e38, 0.75}) {
    const double u = iso_between_samples(double(float(v)), false);
    const float below = std::nextafter(float(v), -INFINITY);
    EXPECT_LT(u, double(float(v))) << v;
    EXPECT_GT(u, double(below)) << v;
    EXPECT_NE(double(static_cast<float>(u)), u) << v; // no float sample equals it
  }
  EXPECT_EQ(iso_between_samples(0.3, false), 0.3); // not a float: no float sample equals it
  EXPECT_THROW(iso_between_samples(NAN, true), ParameterError);
}

TEST(IsoDegenerate, SphereMaskAtHalfMatchesVtkAndTheMeasuredTable) {
  const Image<float> img = sphere_mask();
  double count = 0;
  for (std::int64_t v = 0; v < img.count(); ++v) count += img[v];
  ASSERT_EQ(count, 912);
  const TriMesh ours = marching_cubes(img.cview(), 0.5, {.compute_normals = false});
  const TriMesh fe = vtk_iso(img, 0.5, true), mc = vtk_iso(img, 0.5, false);
  // measured table: 1,340 triangles, 672 points, volume 900.3333, no zero-area triangle
  EXPECT_EQ(fe.triangle_count(), 1340u);
  EXPECT_EQ(mc.triangle_count(), 1340u);
  EXPECT_NEAR(mesh_volume(fe), 900.3333, 1e-4);
  EXPECT_NEAR(mesh_volume(mc), 900.3333, 1e-4);
  EXPECT_EQ(ours.triangle_count(), 1340u);
  EXPECT_EQ(ours.vertex_count(), 672u);
  EXPECT_EQ(zero_area(ours), 0);
  EXPECT_TRUE(test::check_topology(ours).manifold());
  // Cell by cell, where the configuration is unambiguous, the same loops as VTK's (vertices and
  // triangle count). The triangulation of a loop is MC33's own (derived, not VTK's table), so
  // the volume differs slightly (measured 898.8333, −0.17 %).
  for (const TriMesh* ref : {&fe, &mc}) {
    const CellComparison c = compare_cells(ours, *ref, img, 0.5);
    EXPECT_EQ(c.mismatched, 0);
    EXPECT_GT(c.unambiguous_cells, 600);
    EXPECT_NEAR(mesh_volume(ours), mesh_volume(*ref), 0.005 * mesh_volume(*ref));
  }
  std::cout << "sphere mask at 0.5: ours " << mesh_volume(ours) << " mm3, VTK "
            << mesh_volume(fe) << " mm3\n";
}

TEST(IsoDegenerate, SphereMaskAtOneWithoutRemedyDegeneratesInVtk) {
  // What the remedy avoids (measured table): VTK at iso 1 puts vertices on the samples.
  const Image<float> img = sphere_mask();
  const TriMesh fe = vtk_iso(img, 1.0, true), mc = vtk_iso(img, 1.0, false);
  EXPECT_EQ(fe.triangle_count(), 1340u);
  EXPECT_EQ(unique_points(fe), 336);
  EXPECT_EQ(zero_area(fe), 672);
  EXPECT_EQ(weld(fe).triangle_count(), 668u);
  EXPECT_EQ(mc.triangle_count(), 668u);
  EXPECT_NEAR(mesh_volume(fe), 723.6667, 1e-4);
  EXPECT_NEAR(mesh_volume(mc), 723.6667, 1e-4);
}

TEST(IsoDegenerate, SphereMaskAtOneOnAnIntegerImageIsTheHalfWaySurface) {
  // samples >= 1 inside, extracted at 0.5: VTK's surface at 0.5, nothing degenerate, and the
  // voxels inside the surface are exactly those with value >= 1.
  const Image<float> img = sphere_mask();
  const double used = iso_between_samples(1.0, true);
  ASSERT_EQ(used, 0.5);
  for (const bool mt : {false, true}) {
    const TriMesh ours = mt ? marching_tetrahedra(img.cview(), used, {.compute_normals = false})
                            : marching_cubes(img.cview(), used, {.compute_normals = false});
    EXPECT_EQ(zero_area(ours), 0) << mt;
    const auto topo = test::check_topology(ours);
    EXPECT_TRUE(topo.manifold()) << mt;
    EXPECT_EQ(topo.bad_edges, 0) << mt;
    EXPECT_EQ(inside_set_mismatches(ours, img), 0) << mt;
    if (!mt) {
      const TriMesh fe = vtk_iso(img, 0.5, true);
      EXPECT_EQ(ours.triangle_count(), fe.triangle_count());
      EXPECT_EQ(compare_cells(ours, fe, img, used).mismatched, 0);
      EXPECT_NEAR(mesh_volume(ours), mesh_volume(fe), 0.005 * mesh_volume(fe));
    }
  }
}

TEST(IsoDegenerate, SphereMaskAtOneOnAFloatImageHasTheTopologyOfSamplesAtLeastOne) {
  // Float samples: half a float step below 1. VTK's surface just below 1 (1 − 1e-6, the table's
  // "1 − 1e-6" row: 1,340 triangles, no zero area, volume 723.6670) is the reference; ours
  // places those vertices 1e-6 of an edge off the samples as well (kMinEdgeT).
  const Image<float> img = sphere_mask();
  const double used = iso_between_samples(1.0, false);
  const TriMesh ours = marching_cubes(img.cview(), used, {.compute_normals = false});
  const TriMesh fe = vtk_iso(img, 1.0 - 1e-6, true);
  EXPECT_EQ(ours.triangle_count(), 1340u);
  EXPECT_EQ(fe.triangle_count(), 1340u);
  EXPECT_EQ(zero_area(ours), 0);
  EXPECT_EQ(zero_area(fe), 0);
  EXPECT_NEAR(mesh_volume(fe), 723.6670, 1e-4);
  const CellComparison c = compare_cells(ours, fe, img, used);
  EXPECT_EQ(c.mismatched, 0);
  EXPECT_GT(c.unambiguous_cells, 600);
  EXPECT_NEAR(mesh_volume(ours), mesh_volume(fe), 0.005 * mesh_volume(fe));
  std::cout << "sphere mask at " << used << " (float): ours " << mesh_volume(ours)
            << " mm3, VTK at 1 - 1e-6 " << mesh_volume(fe) << " mm3\n";
  EXPECT_TRUE(test::check_topology(ours).manifold());
  // the voxels inside are those with value >= 1 (their centres lie 1e-6 voxel inside)
  EXPECT_EQ(inside_set_mismatches(ours, img), 0);
  // marching tetrahedra follows the same rule
  const TriMesh mt = marching_tetrahedra(img.cview(), used, {.compute_normals = false});
  EXPECT_EQ(zero_area(mt), 0);
  EXPECT_TRUE(test::check_topology(mt).manifold());
}

/// 20 random 0/1 volumes of 10³ with a random 8³ interior of density 0.5 (the measured set used
/// numpy's default_rng(0); the claim does not depend on the generator).
std::vector<Image<float>> random_set() {
  std::mt19937_64 rng(0);
  std::bernoulli_distribution coin(0.5);
  std::vector<Image<float>> set;
  ImageGeometry g;
  g.size = {10, 10, 10, 1};
  for (int n = 0; n < 20; ++n) {
    Image<float> img(g, 0.0f);
    for (std::int64_t k = 1; k < 9; ++k)
      for (std::int64_t j = 1; j < 9; ++j)
        for (std::int64_t i = 1; i < 9; ++i) img(i, j, k) = coin(rng) ? 1.0f : 0.0f;
    set.push_back(std::move(img));
  }
  return set;
}

TEST(IsoDegenerate, RandomVolumesAreManifoldAtOneAfterTheRemedy) {
  std::int64_t vtk_bad_edges = 0, vtk_bad_vertices = 0, vtk_zero = 0;
  for (const Image<float>& img : random_set()) {
    // iso 0.5 and iso 1 on an integer image (the same surface) and iso 1 on a float image
    for (const double iso :
         {0.5, iso_between_samples(1.0, true), iso_between_samples(1.0, false)}) {
      for (const bool mt : {false, true}) {
        const TriMesh m = mt ? marching_tetrahedra(img.cview(), iso, {.compute_normals = false})
                             : marching_cubes(img.cview(), iso, {.compute_normals = false});
        const auto topo = test::check_topology(m);
        EXPECT_EQ(zero_area(m), 0) << iso << " mt " << mt;
        EXPECT_EQ(topo.bad_edges, 0) << iso << " mt " << mt;
        EXPECT_EQ(topo.bad_vertices, 0) << iso << " mt " << mt;
        EXPECT_EQ(topo.misoriented, 0) << iso << " mt " << mt;
      }
    }
    // without a remedy (VTK at 1, welded): degenerate and not a manifold
    const TriMesh fe = vtk_iso(img, 1.0, true);
    vtk_zero += zero_area(fe);
    const auto topo = test::check_topology(weld(fe));
    vtk_bad_edges += topo.bad_edges;
    vtk_bad_vertices += topo.bad_vertices;
  }
  EXPECT_GT(vtk_zero, 0);
  EXPECT_GT(vtk_bad_edges, 0);
  EXPECT_GT(vtk_bad_vertices, 0);
}

/// Triangles with area below `eps` mm² (slivers included; zero-area ones too).
std::int64_t tiny_area(const TriMesh& m, double eps) {
  std::int64_t n = 0;
  for (const Tri& t : m.triangles) {
    const Vec3d& a = m.points[std::size_t(t[0])];
    if (0.5 * (m.points[std::size_t(t[1])] - a).cross(m.points[std::size_t(t[2])] - a).norm() < eps)
      ++n;
  }
  return n;
}

/// A real int16 CT at 226 HU (bone threshold): VTK and our extraction at exactly 226 put
/// vertices on (or, ours, 1e-6 of an edge from) the samples equal to 226; at 225.5 nothing is
/// degenerate.
void check_real_ct(const Image<float>& ct, const std::string& name) {
  ImageGeometry g = ct.geometry();
  g.direction = Mat3d::Identity(); // VTK 9.1's filters ignore the direction
  g.origin = Vec3d::Zero();
  Image<float> img(g, 0.0f);
  std::copy(ct.data(), ct.data() + ct.count(), img.data());
  std::int64_t equal = 0;
  for (std::int64_t v = 0; v < img.count(); ++v) equal += img[v] == 226.0f;
  ASSERT_GT(equal, 0) << name;
  const TriMesh fe = vtk_iso(img, 226.0, true);
  const TriMesh exact = marching_cubes(img.cview(), 226.0, {.compute_normals = false});
  const double used = iso_between_samples(226.0, true);
  const TriMesh half = marching_cubes(img.cview(), used, {.compute_normals = false});
  const double h = g.spacing.minCoeff();
  const double eps = 1e-10 * h * h;
  std::cout << name << ": " << equal << " samples equal 226; VTK FlyingEdges at 226: "
            << fe.triangle_count() << " triangles, " << zero_area(fe)
            << " zero-area; ours at 226: " << zero_area(exact) << " zero-area, "
            << tiny_area(exact, eps) << " below 1e-10 voxel^2; ours at " << used << ": "
            << half.triangle_count() << " triangles, " << zero_area(half) << " zero-area, "
            << tiny_area(half, eps) << " below 1e-10 voxel^2\n";
  EXPECT_GT(zero_area(fe), 0) << name;
  EXPECT_EQ(zero_area(exact), 0) << name;
  EXPECT_GT(tiny_area(exact, eps), 0) << name;
  EXPECT_EQ(zero_area(half), 0) << name;
  EXPECT_EQ(tiny_area(half, eps), 0) << name;
}

TEST(IsoDegenerate, RealAbdominalCtAtTheBoneThreshold) {
  const auto path = test::shared_data_dir() / "totalseg-ct-abdomen" / "example_ct_sm.nii.gz";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "missing " << path;
  check_real_ct(to_float(read_image(path)), "example_ct_sm");
}

/// InVesalius project: a gzip tar with main.plist (shape z, y, x) and matrix.dat (raw int16,
/// x fastest). Empty image when it cannot be read.
Image<float> read_inv3(const std::filesystem::path& inv3) {
  const auto dir = test::scratch_dir("inv3");
  const std::string cmd = "tar -xzf '" + inv3.string() + "' -C '" + dir.string() + "' 2>/dev/null";
  if (std::system(cmd.c_str()) != 0) return {};
  std::filesystem::path plist, raw;
  for (const auto& e : std::filesystem::recursive_directory_iterator(dir)) {
    if (e.path().filename() == "main.plist") plist = e.path();
    if (e.path().filename() == "matrix.dat") raw = e.path();
  }
  if (plist.empty() || raw.empty()) return {};
  std::ifstream pf(plist);
  std::stringstream ss;
  ss << pf.rdbuf();
  const std::string text = ss.str();
  // <key>matrix</key> ... <key>shape</key><array><integer>Z</integer><integer>Y</integer>...
  std::vector<std::int64_t> shape;
  std::vector<double> spacing;
  auto numbers_after = [&](const std::string& key, const std::string& tag) {
    std::vector<double> v;
    const auto k = text.find("<key>" + key + "</key>");
    if (k == std::string::npos) return v;
    const auto end = text.find("</array>", k);
    for (auto p = text.find("<" + tag + ">", k); p != std::string::npos && p < end;
         p = text.find("<" + tag + ">", p + 1))
      v.push_back(std::atof(text.c_str() + p + tag.size() + 2));
    return v;
  };
  for (double d : numbers_after("shape", "integer")) shape.push_back(std::int64_t(d));
  spacing = numbers_after("spacing", "real");
  if (shape.size() != 3 || spacing.size() != 3) return {};
  ImageGeometry g;
  g.size = {shape[2], shape[1], shape[0], 1};
  g.spacing = {spacing[0], spacing[1], spacing[2]};
  const auto n = std::size_t(g.size[0] * g.size[1] * g.size[2]);
  if (std::filesystem::file_size(raw) != 2 * n) return {};
  std::vector<std::int16_t> v(n);
  std::ifstream rf(raw, std::ios::binary);
  rf.read(reinterpret_cast<char*>(v.data()), std::streamsize(2 * n));
  Image<float> img(g, 0.0f);
  for (std::size_t i = 0; i < n; ++i) img[std::int64_t(i)] = v[i];
  return img;
}

TEST(IsoDegenerate, RealHeadCtAtTheBoneThreshold) {
  const std::filesystem::path inv3 = "/usr/share/doc/invesalius-examples/examples/Cranium.inv3";
  if (!std::filesystem::exists(inv3)) GTEST_SKIP() << "missing " << inv3;
  const Image<float> ct = read_inv3(inv3);
  if (ct.count() == 0) GTEST_SKIP() << "could not unpack " << inv3;
  check_real_ct(ct, "Cranium.inv3");
}

} // namespace
} // namespace anatomesh
