// `anatomesh surface` end to end: label methods against an analytic volume, --merge-faces against
// the voxel count of the label, --labels (interface complex + per-label surfaces) against the
// label map itself on the brain3 phantom and on an oblique, left-handed map with triple junctions,
// and one-line errors with no output for every bad input (exit 1) or combination (exit 2).
#include "support/paths.hpp"

#include "anatomesh/image/image.hpp"
#include "anatomesh/io/image_io.hpp"
#include "anatomesh/io/mesh_io.hpp"
#include "anatomesh/mesh/measures.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <random>
#include <set>
#include <string>

using namespace anatomesh;
namespace fs = std::filesystem;

namespace {

std::string q(const fs::path& p) { return "'" + p.string() + "'"; }

Image<std::int32_t> read_labels(const fs::path& p) {
  return std::get<Image<std::int32_t>>(cast_image(read_image(p), PixelType::i32));
}

/// Label of voxel (i, j, k), 0 outside the image.
std::int32_t at(const Image<std::int32_t>& l, std::int64_t i, std::int64_t j, std::int64_t k) {
  return l.geometry().contains(i, j, k) ? l(i, j, k) : 0;
}

/// Face-adjacent voxel pairs with different labels, keyed (high, low); outside counts as 0.
std::map<std::pair<int, int>, std::int64_t> interface_faces(const Image<std::int32_t>& l,
                                                            std::map<std::pair<int, int>, double>* area = nullptr) {
  std::map<std::pair<int, int>, std::int64_t> n;
  const auto& s = l.geometry().size;
  const Vec3d& sp = l.geometry().spacing;
  const double face_area[3] = {sp[1] * sp[2], sp[0] * sp[2], sp[0] * sp[1]};
  for (std::int64_t k = -1; k < s[2]; ++k)
    for (std::int64_t j = -1; j < s[1]; ++j)
      for (std::int64_t i = -1; i < s[0]; ++i) {
        const int a = at(l, i, j, k);
        const int nb[3] = {at(l, i + 1, j, k), at(l, i, j + 1, k), at(l, i, j, k + 1)};
        for (int axis = 0; axis < 3; ++axis) {
          const int b = nb[axis];
          if (a == b) continue;
          ++n[{std::max(a, b), std::min(a, b)}];
          if (area) (*area)[{std::max(a, b), std::min(a, b)}] += face_area[axis];
        }
      }
  return n;
}

/// An oriented triangle as quantised positions, rotated so that the smallest corner is first.
using Key = std::array<std::array<std::int64_t, 3>, 3>;
Key key(const TriMesh& m, std::size_t t, bool reversed = false) {
  Key k;
  for (std::size_t c = 0; c < 3; ++c) {
    const Vec3d& p = m.points[static_cast<std::size_t>(m.triangles[t][c])];
    for (int d = 0; d < 3; ++d) k[c][static_cast<std::size_t>(d)] = std::llround(p[d] * 1e5);
  }
  if (reversed) std::swap(k[1], k[2]);
  std::rotate(k.begin(), std::min_element(k.begin(), k.end()), k.end());
  return k;
}

/// Generalised winding number of a closed mesh at x (1 inside, 0 outside).
double winding(const TriMesh& m, const Vec3d& x) {
  double w = 0;
  for (const Tri& t : m.triangles) {
    const Vec3d a = m.points[static_cast<std::size_t>(t[0])] - x,
                b = m.points[static_cast<std::size_t>(t[1])] - x,
                c = m.points[static_cast<std::size_t>(t[2])] - x;
    const double la = a.norm(), lb = b.norm(), lc = c.norm();
    w += 2 * std::atan2(a.dot(b.cross(c)),
                        la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb);
  }
  return w / (4 * M_PI);
}

/// Runs `surface LAB OUT --labels SPEC --split DIR --json` and checks the complex and the
/// per-label surfaces against the label map: interface triangle counts, identical shared
/// triangles on both sides, closed manifold per-label surfaces with the voxel volume, volumes
/// adding up to the union's, and (at sampled voxel centres) each point inside exactly the
/// surface of its own label.
void check_labels_output(const fs::path& lab_file, const fs::path& dir, const std::string& spec,
                         const std::vector<int>& expect_labels, bool merge = false) {
  const fs::path out = dir / "complex.vtp", split = dir / "split";
  const auto r = test::run_cli("surface " + q(lab_file) + " " + q(out) + " --labels " + spec +
                               " --split " + q(split) + " --json --force" +
                               (merge ? " --merge-faces" : ""));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  const Image<std::int32_t> lab = read_labels(lab_file);
  const ImageGeometry& g = lab.geometry();
  const std::set<int> wanted(expect_labels.begin(), expect_labels.end());

  // The complex: one quad (two triangles) per face-adjacent pair with a requested label.
  const TriMesh cx = read_mesh(out);
  const auto& hi = cx.face_attributes.get<std::int32_t>("label_high");
  const auto& lo = cx.face_attributes.get<std::int32_t>("label_low");
  std::map<std::pair<int, int>, std::int64_t> cx_count;
  std::map<std::pair<int, int>, double> cx_area;
  std::map<Key, std::pair<int, int>> cx_tris;
  for (std::size_t t = 0; t < cx.triangle_count(); ++t) {
    ASSERT_GT(hi[t], lo[t]);
    ++cx_count[{hi[t], lo[t]}];
    const Tri& f = cx.triangles[t];
    cx_area[{hi[t], lo[t]}] += 0.5 * (cx.points[std::size_t(f[1])] - cx.points[std::size_t(f[0])])
                                         .cross(cx.points[std::size_t(f[2])] -
                                                cx.points[std::size_t(f[0])])
                                         .norm();
    ASSERT_TRUE(cx_tris.emplace(key(cx, t), std::pair{hi[t], lo[t]}).second)
        << "a triangle appears twice in the complex";
  }
  std::map<std::pair<int, int>, std::int64_t> truth; // triangles of the unmerged complex
  std::map<std::pair<int, int>, double> truth_area;
  std::int64_t faces = 0, tris = 0;
  for (const auto& [k, n] : interface_faces(lab, &truth_area))
    if (wanted.count(k.first) || wanted.count(k.second)) {
      truth[k] = 2 * n;
      faces += n;
    }
  if (!merge) {
    EXPECT_EQ(cx_count, truth);
  }
  ASSERT_EQ(j["metrics"]["interfaces"].size(), truth.size());
  for (const auto& e : j["metrics"]["interfaces"]) {
    const std::pair<int, int> k{e["labels"][0].get<int>(), e["labels"][1].get<int>()};
    EXPECT_EQ(2 * e["voxel_faces"].get<std::int64_t>(), truth[k]);
    EXPECT_EQ(e["triangles"].get<std::int64_t>(), cx_count[k]);
    EXPECT_NEAR(e["area_mm2"].get<double>(), cx_area[k], 1e-6 * cx_area[k]);
    EXPECT_NEAR(cx_area[k], truth_area[k], 1e-6 * truth_area[k]);
    tris += cx_count[k];
  }
  if (merge) {
    const auto& fm = j["metrics"]["face_merge"];
    EXPECT_EQ(fm["voxel_faces"].get<std::int64_t>(), faces);
    EXPECT_EQ(fm["triangles_before"].get<std::int64_t>(), 2 * faces);
    EXPECT_EQ(fm["triangles_after"].get<std::int64_t>(), tris);
    EXPECT_LT(10 * tris, 8 * 2 * faces) << "merging should remove many triangles";
    const auto& poly = cx.face_attributes.get<std::int32_t>("polygon");
    EXPECT_EQ(fm["polygons"].get<std::int64_t>(),
              static_cast<std::int64_t>(std::set<std::int32_t>(poly.begin(), poly.end()).size()));
  }

  // Per-label surfaces.
  ASSERT_EQ(j["metrics"]["labels"].size(), expect_labels.size());
  std::map<int, TriMesh> surf;
  double sum = 0;
  std::int64_t union_voxels = 0;
  for (std::int64_t v = 0; v < lab.count(); ++v) union_voxels += wanted.count(lab[v]) != 0;
  for (std::size_t i = 0; i < expect_labels.size(); ++i) {
    const int L = expect_labels[i];
    const auto& m = j["metrics"]["labels"][i];
    ASSERT_EQ(m["label"].get<int>(), L);
    const fs::path file = split / ("complex_" + std::to_string(L) + ".vtp");
    ASSERT_EQ(m["file"].get<std::string>(), file.string());
    ASSERT_TRUE(fs::exists(file.string() + ".json"));
    surf[L] = read_mesh(file);
    const MeshTopology t = mesh_topology(surf[L]);
    EXPECT_TRUE(t.closed && t.oriented) << "label " << L;
    EXPECT_EQ(t.nonmanifold_edges + t.nonmanifold_vertices, 0) << "label " << L;
    EXPECT_TRUE(m["closed"].get<bool>() && m["manifold"].get<bool>()) << "label " << L;
    std::int64_t voxels = 0;
    for (std::int64_t v = 0; v < lab.count(); ++v) voxels += lab[v] == L;
    const double vol = mesh_volume(surf[L]);
    EXPECT_NEAR(vol, double(voxels) * g.voxel_volume(), 1e-6 * vol) << "label " << L;
    EXPECT_NEAR(m["volume_mm3"].get<double>(), vol, 1e-6 * vol);
    EXPECT_NEAR(m["area_mm2"].get<double>(), mesh_area(surf[L]), 1e-6 * vol);
    sum += vol;
    // Every triangle is a complex triangle, oriented out of L, tagged with the right neighbour.
    const auto& nb = surf[L].face_attributes.get<std::int32_t>("neighbour");
    for (std::size_t f = 0; f < surf[L].triangle_count(); ++f) {
      const bool high = L > nb[f];
      const auto it = cx_tris.find(key(surf[L], f, !high));
      ASSERT_NE(it, cx_tris.end()) << "label " << L << " triangle " << f << " not in the complex";
      ASSERT_EQ(it->second, (std::pair<int, int>{std::max(L, nb[f]), std::min(L, nb[f])}));
    }
  }
  const double union_volume = double(union_voxels) * g.voxel_volume();
  EXPECT_NEAR(sum, union_volume, 1e-6 * union_volume);
  EXPECT_NEAR(j["metrics"]["union_volume_mm3"].get<double>(), union_volume, 1e-6 * union_volume);

  // Interfaces between two requested labels: the same triangles on both sides, reversed.
  for (int a : expect_labels)
    for (int b : expect_labels) {
      if (a <= b) continue;
      std::multiset<Key> from_a, from_b;
      const auto& na = surf[a].face_attributes.get<std::int32_t>("neighbour");
      const auto& nb = surf[b].face_attributes.get<std::int32_t>("neighbour");
      for (std::size_t f = 0; f < surf[a].triangle_count(); ++f)
        if (na[f] == b) from_a.insert(key(surf[a], f));
      for (std::size_t f = 0; f < surf[b].triangle_count(); ++f)
        if (nb[f] == a) from_b.insert(key(surf[b], f, true));
      EXPECT_EQ(from_a, from_b) << "interface " << a << "|" << b;
      const std::int64_t expected = truth[{a, b}];
      if (!merge) {
        EXPECT_EQ(static_cast<std::int64_t>(from_a.size()), expected);
      }
      EXPECT_EQ(from_a.empty(), expected == 0) << "interface " << a << "|" << b;
    }

  // No overlap, no gap: sampled voxel centres lie inside their own label's surface only.
  std::mt19937 rng(7);
  std::uniform_int_distribution<std::int64_t> vi(0, lab.count() - 1);
  int inside_checked = 0;
  for (int s = 0; s < 120; ++s) {
    const std::int64_t v = vi(rng);
    const std::int64_t i = v % g.size[0], jj = (v / g.size[0]) % g.size[1],
                       k = v / (g.size[0] * g.size[1]);
    const Vec3d x = g.index_to_world(Vec3d(double(i), double(jj), double(k)));
    for (int L : expect_labels) {
      const double w = winding(surf[L], x);
      ASSERT_NEAR(w, lab(i, jj, k) == L ? 1.0 : 0.0, 1e-6) << "label " << L << " at voxel " << v;
      inside_checked += lab(i, jj, k) == L;
    }
  }
  EXPECT_GT(inside_checked, 10);
}

void expect_fail(const test::RunResult& r, const std::string& word, const fs::path& out) {
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("anatomesh: error:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(word), std::string::npos) << "expected '" << word << "' in: " << r.err;
  EXPECT_LE(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(out)) << out;
  EXPECT_FALSE(fs::exists(out.string() + ".json")) << out;
}

/// A refused combination of options: a usage error (exit 2), one line, no output.
void expect_usage(const test::RunResult& r, const std::string& word, const fs::path& out) {
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("anatomesh: usage error:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find(word), std::string::npos) << "expected '" << word << "' in: " << r.err;
  EXPECT_LE(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(out)) << out;
  EXPECT_FALSE(fs::exists(out.string() + ".json")) << out;
}

} // namespace

TEST(SurfaceCli, LabelMethodsGiveClosedSurfacesNearTheAnalyticVolume) {
  const auto dir = test::scratch_dir("surface_cli");
  const std::string img = (dir / "s.nii.gz").string(), lab = (dir / "l.nii.gz").string();
  auto r = test::run_cli("phantom sphere '" + img + "' --size 40 --spacing 1,1,1.5 --labels '" +
                         lab + "' --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const double V = nlohmann::json::parse(r.out)["objects"][0]["volume_mm3"].get<double>();
  for (const std::string method : {"mc", "cuberille", "dual"}) {
    const std::string out = (dir / (method + ".vtp")).string();
    r = test::run_cli("surface '" + lab + "' '" + out + "' --label 1 --method " + method +
                      " --json");
    ASSERT_EQ(r.exit_code, 0) << method << ": " << r.err;
    const auto m = nlohmann::json::parse(r.out)["metrics"];
    EXPECT_TRUE(m["closed"].get<bool>()) << method;
    EXPECT_EQ(m["genus"].get<int>(), 0) << method;
    EXPECT_NEAR(m["volume_mm3"].get<double>(), V, 0.05 * V) << method;
    if (method == "mc") {
      // --no-normals takes the slab-wise label path (no float copy of the image): the same
      // MC33 surface as the whole-image path above.
      r = test::run_cli("surface '" + lab + "' '" + (dir / "mc_nn.vtp").string() +
                        "' --label 1 --no-normals --json");
      ASSERT_EQ(r.exit_code, 0) << r.err;
      const auto n = nlohmann::json::parse(r.out)["metrics"];
      EXPECT_EQ(n["triangles"], m["triangles"]);
      EXPECT_EQ(n["vertices"], m["vertices"]);
      EXPECT_TRUE(n["closed"].get<bool>());
      EXPECT_NEAR(n["area_mm2"].get<double>(), m["area_mm2"].get<double>(),
                  1e-9 * m["area_mm2"].get<double>());
      EXPECT_NEAR(n["volume_mm3"].get<double>(), m["volume_mm3"].get<double>(), 1e-9 * V);
    }
  }
  // Voxel methods need a label input.
  r = test::run_cli("surface '" + img + "' '" + (dir / "x.vtp").string() + "' --method dual");
  EXPECT_EQ(r.exit_code, 2); // a usage error
  EXPECT_NE(r.err.find("--method dual"), std::string::npos) << r.err;
}

TEST(SurfaceCli, MergeFacesKeepsTheBlockGeometryAndReportsFaceCounts) {
  const auto dir = test::scratch_dir("surface_cli_merge");
  const fs::path img = dir / "s.nii.gz", lab = dir / "l.nii.gz";
  auto r = test::run_cli("phantom ellipsoid " + q(img) + " --size 36 --spacing 0.8,1,1.5 --labels " +
                         q(lab));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Image<std::int32_t> l = read_labels(lab);
  std::int64_t voxels = 0;
  for (std::int64_t v = 0; v < l.count(); ++v) voxels += l[v] == 1;
  std::int64_t faces = 0;
  for (const auto& [k, n] : interface_faces(l))
    if (k.first == 1 || k.second == 1) faces += n;
  ASSERT_GT(voxels, 1000);

  const fs::path block = dir / "block.vtp", merged = dir / "merged.vtp";
  r = test::run_cli("surface " + q(lab) + " " + q(block) + " --label 1 --method cuberille --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto jb = nlohmann::json::parse(r.out)["metrics"];
  r = test::run_cli("surface " + q(lab) + " " + q(merged) + " --label 1 --merge-faces --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto jm = nlohmann::json::parse(r.out)["metrics"];
  const auto& fm = jm["face_merge"];
  EXPECT_EQ(fm["voxel_faces"].get<std::int64_t>(), faces);
  EXPECT_EQ(fm["triangles_before"].get<std::int64_t>(), 2 * faces);
  EXPECT_EQ(fm["triangles_before"].get<std::int64_t>(), jb["triangles"].get<std::int64_t>());
  const TriMesh m = read_mesh(merged);
  EXPECT_EQ(fm["triangles_after"].get<std::int64_t>(), static_cast<std::int64_t>(m.triangle_count()));
  EXPECT_LT(m.triangle_count() * 10, static_cast<std::size_t>(7 * 2 * faces));
  const auto& poly = m.face_attributes.get<std::int32_t>("polygon");
  EXPECT_EQ(fm["polygons"].get<std::int64_t>(),
            static_cast<std::int64_t>(std::set<std::int32_t>(poly.begin(), poly.end()).size()));
  EXPECT_LT(fm["polygons"].get<std::int64_t>(), faces);
  // Exactly the block geometry: the voxel volume, the block area, a closed oriented manifold.
  const double V = double(voxels) * l.geometry().voxel_volume();
  EXPECT_NEAR(mesh_volume(m), V, 1e-6 * V);
  EXPECT_NEAR(mesh_area(m), jb["area_mm2"].get<double>(), 1e-6 * mesh_area(m));
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed && t.oriented);
  EXPECT_EQ(t.nonmanifold_edges + t.nonmanifold_vertices, 0);
  EXPECT_EQ(t.genus, 0);
  // Each polygon is planar: all its vertices on one plane.
  std::map<std::int32_t, std::vector<Vec3d>> pts;
  for (std::size_t f = 0; f < m.triangle_count(); ++f)
    for (auto v : m.triangles[f]) pts[poly[f]].push_back(m.points[static_cast<std::size_t>(v)]);
  for (const auto& [p, ps] : pts) {
    const Vec3d n = (ps[1] - ps[0]).cross(ps[2] - ps[0]).normalized();
    for (const Vec3d& x : ps) ASSERT_NEAR(n.dot(x - ps[0]), 0.0, 1e-9) << "polygon " << p;
  }
}

TEST(SurfaceCli, LabelsGiveOneSharedInterfaceComplexOnBrain3) {
  const auto dir = test::scratch_dir("surface_cli_brain3");
  const fs::path img = dir / "b.nii.gz", lab = dir / "l.nii.gz";
  auto r = test::run_cli("phantom brain3 " + q(img) + " --size 36 --spacing 1.1,1,1.3 --labels " +
                         q(lab));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  check_labels_output(lab, dir, "all", {1, 2, 3});
  check_labels_output(lab, dir, "all", {1, 2, 3}, /*merge=*/true);
}

TEST(SurfaceCli, LabelsOnAnObliqueLeftHandedMapWithTripleJunctions) {
  // Three labels meeting along lines and at points, a label touching itself along an edge and
  // at a corner, a label at the image border; oblique, left-handed, anisotropic geometry.
  const auto dir = test::scratch_dir("surface_cli_triple");
  ImageGeometry g;
  g.size = {14, 13, 12, 1};
  g.spacing = Vec3d(0.9, 1.2, 1.6);
  g.origin = Vec3d(-20, 13, 4);
  const Mat3d rot = Eigen::AngleAxisd(0.4, Vec3d(1, 2, 3).normalized()).toRotationMatrix();
  g.direction = rot * Vec3d(1, 1, -1).asDiagonal();
  Image<std::int32_t> l(g, 0);
  for (std::int64_t k = 0; k < 12; ++k)
    for (std::int64_t j = 0; j < 13; ++j)
      for (std::int64_t i = 0; i < 14; ++i) {
        std::int32_t v = 0;
        if (i >= 2 && i <= 11 && j >= 2 && j <= 10 && k >= 2 && k <= 9) v = i <= 6 ? 5 : 7;
        if (v && j >= 7 && k >= 6) v = 40; // meets 5 and 7 along lines
        if (i >= 9 && j <= 4 && k <= 3) v = 5; // reaches the image border
        l(i, j, k) = v;
      }
  l(12, 12, 11) = 7;
  l(13, 11, 11) = 7; // 7 touches itself along an edge
  l(12, 11, 10) = 7; // and at a corner
  const fs::path lab = dir / "l.mha";
  write_image(AnyImage(l), lab);
  ASSERT_LT(Mat3d(read_labels(lab).geometry().direction).determinant(), 0);
  check_labels_output(lab, dir, "7,5,40", {5, 7, 40});
  check_labels_output(lab, dir, "7,5,40", {5, 7, 40}, /*merge=*/true);
  // A subset: the complex holds the interfaces of 7 only (7|0, 7|5, 40|7).
  const fs::path out = dir / "seven.vtp";
  auto r = test::run_cli("surface " + q(lab) + " " + q(out) + " --labels 7 --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::set<std::pair<int, int>> pairs;
  const auto js = nlohmann::json::parse(r.out);
  for (const auto& e : js["metrics"]["interfaces"])
    pairs.insert({e["labels"][0].get<int>(), e["labels"][1].get<int>()});
  EXPECT_EQ(pairs, (std::set<std::pair<int, int>>{{7, 0}, {7, 5}, {40, 7}}));
}

/// A small sphere phantom and its label map (label 1), written once for the bad-input tests.
struct BadInputFiles {
  fs::path dir, img, lab, out;
};
const BadInputFiles& bad_input_files() {
  static const BadInputFiles f = [] {
    BadInputFiles b;
    b.dir = test::scratch_dir("surface_cli_bad");
    b.img = b.dir / "s.nii.gz";
    b.lab = b.dir / "l.nii.gz";
    b.out = b.dir / "o.vtp";
    const auto r = test::run_cli("phantom sphere " + q(b.img) + " --size 16 --labels " + q(b.lab));
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return b;
  }();
  return f;
}

TEST(SurfaceCli, OptionsThatDoNotApplyGiveOneLineErrorsAndNoOutput) {
  const auto& [dir, img, lab, out] = bad_input_files();
  const std::string base = "surface " + q(lab) + " " + q(out) + " ";
  expect_fail(test::run_cli(base + "--label 9"), "--label 9", out);
  expect_fail(test::run_cli(base + "--labels 1,9"), "label 9 is not in", out);
  expect_usage(test::run_cli(base + "--label 1 --merge-faces --method mc"), "--merge-faces", out);
  expect_usage(test::run_cli(base + "--label 1 --merge-faces --method dual"), "--merge-faces", out);
  expect_usage(test::run_cli("surface " + q(img) + " " + q(out) + " --iso 50 --merge-faces"),
              "--merge-faces", out);
  expect_usage(test::run_cli(base + "--labels all --merge-faces --connectivity 18"),
              "--connectivity 6", out);
  expect_usage(test::run_cli(base + "--labels all --method mc"), "--labels", out);
  expect_usage(test::run_cli(base + "--labels all --largest"), "--largest", out);
  expect_usage(test::run_cli(base + "--label 1 --split " + q(dir / "d")), "--split", out);
  expect_fail(test::run_cli(base + "--labels 1 --split " + q(img)), "--split", out);
  EXPECT_FALSE(fs::exists(dir / "d"));
}

TEST(SurfaceCli, BadLabelListsGiveOneLineErrorsAndNoOutput) {
  const auto& [dir, img, lab, out] = bad_input_files();
  const std::string base = "surface " + q(lab) + " " + q(out) + " ";
  expect_fail(test::run_cli(base + "--labels ''"), "empty", out);
  expect_fail(test::run_cli(base + "--labels 1,,2"), "not a label", out);
  expect_fail(test::run_cli(base + "--labels 1,"), "empty entry", out);
  expect_fail(test::run_cli(base + "--labels 1,1"), "twice", out);
  expect_fail(test::run_cli(base + "--labels 0"), "background", out);
  expect_fail(test::run_cli(base + "--labels=-3"), "outside", out);
  expect_fail(test::run_cli(base + "--labels 99999999999"), "outside", out);
  expect_fail(test::run_cli(base + "--labels 1.5"), "not a label", out);
  expect_fail(test::run_cli(base + "--labels all,1"), "not a label", out);
}

TEST(SurfaceCli, LabelMapWithoutLabelsGivesOneLineErrors) {
  const auto& [dir, img, lab, out] = bad_input_files();
  ImageGeometry g;
  g.size = {6, 6, 6, 1};
  const fs::path zero = dir / "zero.nii.gz";
  write_image(AnyImage(Image<std::uint8_t>(g, 0)), zero);
  expect_fail(test::run_cli("surface " + q(zero) + " " + q(out) + " --labels all"),
              "no nonzero label", out);
  expect_fail(test::run_cli("surface " + q(zero) + " " + q(out) + " --label 1"), "--label 1", out);
}
