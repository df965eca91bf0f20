#include "anatomesh/mesh/label_marching.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <random>

namespace anatomesh {
namespace {

// Labels 1..3 in blobs and random specks, touching the image border (so the caps matter).
Image<std::uint8_t> label_map(const ImageGeometry& g, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  Image<std::uint8_t> img(g, 0);
  const double cx = double(g.size[0]) * 0.45, cy = double(g.size[1]) * 0.5,
               cz = double(g.size[2]) * 0.55;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double x = double(i) - cx, y = double(j) - cy, z = double(k) - cz;
        const double r2 = x * x + 1.5 * y * y + 0.8 * z * z;
        std::uint8_t l = r2 < 60 ? 2 : (r2 < 140 ? 1 : 0);
        if (i + j < 6) l = 3; // a wedge on the border
        const double n = u(rng);
        if (n < 0.12) l = 3;
        else if (n < 0.18) l = 2;
        img(i, j, k) = l;
      }
  return img;
}

/// Triangles as position triples, each rotated to start at its smallest point (orientation kept),
/// sorted: equal lists mean the same triangles up to vertex numbering.
std::vector<std::array<Vec3d, 3>> triangle_set(const TriMesh& m) {
  auto less = [](const Vec3d& a, const Vec3d& b) {
    return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
  };
  std::vector<std::array<Vec3d, 3>> out;
  for (const Tri& t : m.triangles) {
    std::array<Vec3d, 3> p{m.points[std::size_t(t[0])], m.points[std::size_t(t[1])],
                           m.points[std::size_t(t[2])]};
    // Round to 1e-9 mm so that the same point from two computations compares equal.
    for (auto& q : p)
      for (int c = 0; c < 3; ++c) q[c] = std::round(q[c] * 1e9) / 1e9;
    const auto first = std::min_element(p.begin(), p.end(), less) - p.begin();
    std::rotate(p.begin(), p.begin() + first, p.end());
    out.push_back(p);
  }
  std::sort(out.begin(), out.end(), [&](const auto& a, const auto& b) {
    for (int v = 0; v < 3; ++v) {
      if (less(a[std::size_t(v)], b[std::size_t(v)])) return true;
      if (less(b[std::size_t(v)], a[std::size_t(v)])) return false;
    }
    return false;
  });
  return out;
}

TEST(LabelMarching, SameTrianglesAsMarchingCubesOnTheFloatIndicator) {
  for (bool left : {false, true}) {
    const auto g = test::oblique_geometry(23, 19, 17, left);
    const auto img = label_map(g, left ? 3u : 4u);
    for (int label : {0, 1, 2, 3}) {
      Image<float> f(g, 0.0f);
      for (std::int64_t v = 0; v < f.count(); ++v)
        f.data()[v] = (label == 0 ? img.data()[v] != 0 : img.data()[v] == label) ? 1.0f : 0.0f;
      const TriMesh ref = marching_cubes(f.cview(), 0.5f, {.compute_normals = false, .cap = true});
      for (int slab : {1, 4, 16, 100}) {
        const TriMesh m = label_marching_cubes(img.cview(), {.label = label, .slab_slices = slab});
        ASSERT_EQ(m.vertex_count(), ref.vertex_count()) << "label " << label << " slab " << slab;
        ASSERT_EQ(m.triangle_count(), ref.triangle_count()) << "label " << label;
        EXPECT_TRUE(triangle_set(m) == triangle_set(ref)) << "label " << label << " slab " << slab;
        if (slab == 4) {
          const auto t = test::check_topology(m);
          EXPECT_TRUE(t.manifold()) << "label " << label;
          EXPECT_NEAR(test::signed_volume(m), test::signed_volume(ref), 1e-6);
          EXPECT_GT(test::signed_volume(m), 0.0); // outward, also when det(direction) < 0
        }
      }
    }
  }
}

TEST(LabelMarching, ResultDoesNotDependOnTheThreadCount) {
  const auto img = label_map(test::oblique_geometry(40, 30, 45, true), 9u);
  const int before = thread_count();
  set_threads(0);
  const TriMesh serial = label_marching_cubes(img.cview(), {.label = 2, .slab_slices = 5});
  set_threads(2);
  const TriMesh two = label_marching_cubes(img.cview(), {.label = 2, .slab_slices = 5});
  const TriMesh other_slabs = label_marching_cubes(img.cview(), {.label = 2, .slab_slices = 7});
  set_threads(before);
  EXPECT_EQ(serial.points, two.points);
  EXPECT_EQ(serial.triangles, two.triangles);
  EXPECT_TRUE(triangle_set(serial) == triangle_set(other_slabs));
}

TEST(LabelMarching, BadInputIsRejected) {
  ImageGeometry g;
  g.size = {4, 4, 4, 1};
  Image<std::uint8_t> img(g, 0);
  EXPECT_THROW(label_marching_cubes(img.cview()), InputError);
  img(1, 1, 1) = 5;
  EXPECT_THROW(label_marching_cubes(img.cview(), {.label = 2}), InputError);
  EXPECT_THROW(label_marching_cubes(img.cview(), {.label = 256}), ParameterError);
  EXPECT_THROW(label_marching_cubes(img.cview(), {.label = 5, .slab_slices = 0}), ParameterError);
  EXPECT_THROW(label_marching_cubes(ImageView<const std::uint8_t>{}), InputError);
  // One voxel: an octahedron through the six face midpoints.
  const TriMesh one = label_marching_cubes(img.cview(), {.label = 5});
  EXPECT_EQ(one.vertex_count(), 6u);
  EXPECT_EQ(one.triangle_count(), 8u);
}

} // namespace
} // namespace anatomesh
