#include "anatomesh/mesh/multilabel.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/cuberille.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>

namespace anatomesh {
namespace {

// Three labels: a ball (1) inside a box (2), a slab (3) touching the box and the ball, and a
// diagonal contact of label 3 with itself (edge-touching voxels).
Image<std::uint8_t> three_labels(const ImageGeometry& g) {
  Image<std::uint8_t> img(g, 0);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double x = double(i) - 8, y = double(j) - 8, z = double(k) - 7;
        std::uint8_t l = 0;
        if (i >= 2 && i <= 13 && j >= 2 && j <= 13 && k >= 2 && k <= 12) l = 2;
        if (x * x + y * y + z * z <= 16) l = 1;
        if (k >= 7 && k <= 9 && i >= 8 && i <= 15 && j >= 6 && j <= 10) l = 3;
        img(i, j, k) = l;
      }
  img(1, 1, 1) = 3; // a separate piece of label 3
  img(0, 0, 0) = 3; // touching it only at a corner
  return img;
}

std::vector<Vec3d> positions(const TriMesh& m, std::size_t t) {
  std::vector<Vec3d> p;
  for (auto v : m.triangles[t]) p.push_back(m.points[static_cast<std::size_t>(v)]);
  return p;
}

/// Everything the complex and the per-label surfaces promise, checked on `img` against brute-force
/// counts: one complex quad per face-adjacent pair of different labels, closed manifold label
/// surfaces with the exact voxel volume, each of their triangles a complex triangle (same
/// positions, reversed on the other side), volumes adding up to the union's.
/// `allow_fanned`: quads a label fans around edge midpoints (see multilabel.hpp) are checked to
/// tile their complex square instead of being its two triangles.
template <class T> void check_complex(const Image<T>& img, bool allow_fanned) {
  const ImageGeometry& g = img.geometry();
  const MultiLabelSurfaces r = multilabel_surfaces(img.cview());
  const auto& clab = r.complex.face_attributes.get<std::int32_t>("labels");

  std::int64_t pairs = 0;
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return g.contains(i, j, k) ? int(img(i, j, k)) : 0;
  };
  for (std::int64_t k = -1; k < g.size[2]; ++k)
    for (std::int64_t j = -1; j < g.size[1]; ++j)
      for (std::int64_t i = -1; i < g.size[0]; ++i)
        pairs += (at(i, j, k) != at(i + 1, j, k)) + (at(i, j, k) != at(i, j + 1, k)) +
                 (at(i, j, k) != at(i, j, k + 1));
  EXPECT_EQ(static_cast<std::int64_t>(r.complex.triangle_count()), 2 * pairs);
  for (std::size_t t = 0; t < r.complex.triangle_count(); ++t) EXPECT_GT(clab[2 * t], clab[2 * t + 1]);

  double sum = 0;
  std::int64_t shared_checked = 0, fanned = 0;
  for (std::size_t s = 0; s < r.surfaces.size(); ++s) {
    const TriMesh& m = r.surfaces[s];
    const auto t = test::check_topology(m);
    EXPECT_TRUE(t.manifold()) << "label " << r.labels[s];
    const double vol = test::signed_volume(m);
    std::int64_t voxels = 0;
    for (auto v : img.buffer()) voxels += v == r.labels[s];
    EXPECT_NEAR(vol, double(voxels) * g.voxel_volume(), 1e-6);
    sum += vol;
    // Each triangle is a complex triangle: same positions, orientation out of this label.
    const auto& lab = m.face_attributes.get<std::int32_t>("labels");
    const auto& ifc = m.face_attributes.get<std::int32_t>("interface");
    std::map<std::int32_t, int> per_quad; // triangles of each complex quad in this surface
    for (auto q : ifc) ++per_quad[q];
    for (std::size_t f = 0; f < m.triangle_count(); ++f) {
      const auto q = static_cast<std::size_t>(ifc[f]);
      ASSERT_EQ(lab[2 * f], r.labels[s]);
      const int a = clab[4 * q], b = clab[4 * q + 1];
      ASSERT_EQ(std::max<int>(lab[2 * f], lab[2 * f + 1]), a);
      ASSERT_EQ(std::min<int>(lab[2 * f], lab[2 * f + 1]), b);
      auto mine = positions(m, f);
      if (per_quad[ifc[f]] != 2) {
        ASSERT_TRUE(allow_fanned) << "label " << r.labels[s] << " triangle " << f << " is fanned";
        // A quad fanned around edge midpoints where the label touches itself along an edge
        // (see multilabel.hpp): its triangles tile the same square, so each of their points lies
        // in the box of the complex quad.
        Vec3d lo = Vec3d::Constant(1e300), hi = Vec3d::Constant(-1e300);
        for (std::size_t c : {2 * q, 2 * q + 1})
          for (const Vec3d& p : positions(r.complex, c)) {
            lo = lo.cwiseMin(p);
            hi = hi.cwiseMax(p);
          }
        for (const Vec3d& p : mine)
          ASSERT_TRUE((p.array() >= lo.array() - 1e-9).all() && (p.array() <= hi.array() + 1e-9).all());
        ++fanned;
        continue;
      }
      bool found = false;
      for (std::size_t c : {2 * q, 2 * q + 1}) {
        auto theirs = positions(r.complex, c);
        if (lab[2 * f] != a) std::swap(theirs[1], theirs[2]); // reversed on the other side
        for (int rot = 0; rot < 3 && !found; ++rot) {
          found = (mine[0] - theirs[0]).norm() < 1e-9 && (mine[1] - theirs[1]).norm() < 1e-9 &&
                  (mine[2] - theirs[2]).norm() < 1e-9;
          std::rotate(theirs.begin(), theirs.begin() + 1, theirs.end());
        }
      }
      ASSERT_TRUE(found) << "label " << r.labels[s] << " triangle " << f;
      shared_checked += lab[2 * f + 1] != 0;
    }
  }
  EXPECT_GT(shared_checked, 100);
  EXPECT_LT(fanned, shared_checked / 10 + 100);
  // Per-label volumes add up to the union's.
  auto fg = test::make_mask(g, [&](auto i, auto j, auto k) { return img(i, j, k) != 0; });
  EXPECT_NEAR(sum, test::signed_volume(cuberille(fg.cview())), 1e-6);
}

TEST(MultiLabel, InterfacesAreSharedExactlyAndVolumesAddUp) {
  for (bool oblique : {false, true}) {
    ImageGeometry g;
    g.size = {17, 16, 15, 1};
    if (oblique) g = test::oblique_geometry(17, 16, 15, true);
    const auto img = three_labels(g);
    ASSERT_EQ(multilabel_surfaces(img.cview()).labels, (std::vector<std::int64_t>{1, 2, 3}));
    check_complex(img, false);
  }
}

// Random labels 0..3 everywhere (the image border included) on rows wider than a 64-bit word,
// in a 16-bit label type.
Image<std::int16_t> random_labels(std::int64_t nx, std::int64_t ny, std::int64_t nz,
                                  std::uint32_t seed) {
  Image<std::int16_t> img(test::oblique_geometry(nx, ny, nz, seed % 2 == 1), 0);
  std::uint32_t state = seed;
  for (auto& v : img.buffer()) {
    state = state * 1664525u + 1013904223u;
    const std::uint32_t r = (state >> 16) % 10;
    v = static_cast<std::int16_t>(r < 4 ? 0 : r < 6 ? 1 : r < 8 ? 2 : 300);
  }
  return img;
}

TEST(MultiLabel, RandomMapsAcrossWordBoundariesKeepEveryPromise) {
  for (std::int64_t nx : {64, 67, 130}) check_complex(random_labels(nx, 6, 5, std::uint32_t(nx)), true);
}

TEST(MultiLabel, RandomMapResultDoesNotDependOnTheThreadCount) {
  const auto img = random_labels(70, 14, 23, 5);
  const int before = thread_count();
  set_threads(0);
  const MultiLabelSurfaces serial = multilabel_surfaces(img.cview(), {.connectivity = 18});
  set_threads(2);
  const MultiLabelSurfaces two = multilabel_surfaces(img.cview(), {.connectivity = 18});
  set_threads(before);
  EXPECT_EQ(serial.complex.points, two.complex.points);
  EXPECT_EQ(serial.complex.triangles, two.complex.triangles);
  ASSERT_EQ(serial.surfaces.size(), two.surfaces.size());
  for (std::size_t s = 0; s < serial.surfaces.size(); ++s) {
    EXPECT_EQ(serial.surfaces[s].points, two.surfaces[s].points);
    EXPECT_EQ(serial.surfaces[s].triangles, two.surfaces[s].triangles);
    EXPECT_EQ(serial.surfaces[s].face_attributes.get<std::int32_t>("interface"),
              two.surfaces[s].face_attributes.get<std::int32_t>("interface"));
  }
}

TEST(MultiLabel, ResultDoesNotDependOnTheThreadCount) {
  const auto img = three_labels(test::oblique_geometry(17, 16, 15, true));
  const int before = thread_count();
  set_threads(0);
  const MultiLabelSurfaces serial = multilabel_surfaces(img.cview());
  set_threads(2);
  const MultiLabelSurfaces two = multilabel_surfaces(img.cview());
  set_threads(before);
  ASSERT_EQ(serial.surfaces.size(), two.surfaces.size());
  EXPECT_EQ(serial.complex.triangles, two.complex.triangles);
  for (std::size_t s = 0; s < serial.surfaces.size(); ++s) {
    EXPECT_EQ(serial.surfaces[s].points, two.surfaces[s].points);
    EXPECT_EQ(serial.surfaces[s].triangles, two.surfaces[s].triangles);
    EXPECT_EQ(serial.surfaces[s].face_attributes.get<std::int32_t>("interface"),
              two.surfaces[s].face_attributes.get<std::int32_t>("interface"));
  }
}

TEST(MultiLabel, SelectedLabelsAndBadInput) {
  ImageGeometry g;
  g.size = {17, 16, 15, 1};
  const auto img = three_labels(g);
  const auto r = multilabel_surfaces(img.cview(), {.labels = {3}});
  ASSERT_EQ(r.surfaces.size(), 1u);
  EXPECT_EQ(test::check_topology(r.surfaces[0]).components, 3); // slab + two corner-touching voxels
  EXPECT_THROW(multilabel_surfaces(img.cview(), {.labels = {9}}), InputError);
  MultiLabelOptions bad;
  bad.connectivity = 5;
  EXPECT_THROW(multilabel_surfaces(img.cview(), bad), ParameterError);
  Image<std::int32_t> zero(g, 0);
  EXPECT_THROW(multilabel_surfaces(zero.cview()), InputError);
}

} // namespace
} // namespace anatomesh
