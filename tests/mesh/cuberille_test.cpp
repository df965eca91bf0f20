#include "anatomesh/mesh/cuberille.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/mesh/intersect.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace anatomesh {
namespace {

using test::check_topology;
using test::make_mask;

ImageGeometry cube_geometry(std::int64_t n) {
  ImageGeometry g;
  g.size = {n, n, n, 1};
  return g;
}

TEST(Cuberille, SingleVoxelIsACubeWithEightVerticesAndTwelveTriangles) {
  auto img = make_mask(cube_geometry(3), [](auto i, auto j, auto k) {
    return i == 1 && j == 1 && k == 1;
  });
  const TriMesh m = cuberille(img.cview());
  EXPECT_EQ(m.vertex_count(), 8u);
  EXPECT_EQ(m.triangle_count(), 12u);
  const auto t = check_topology(m);
  EXPECT_TRUE(t.manifold());
  EXPECT_EQ(t.edges, 18); // 12 cube edges + 6 quad diagonals
  EXPECT_EQ(t.euler(), 2);
  EXPECT_NEAR(test::signed_volume(m), 1.0, 1e-12);
  EXPECT_NEAR(test::surface_area(m), 6.0, 1e-12);
  // Corners half a voxel from the centre (1, 1, 1).
  for (const auto& p : m.points)
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(std::abs(p[c] - 1.0), 0.5, 1e-12);
}

TEST(Cuberille, SingleVoxelObliqueLeftHandedGeometryKeepsOutwardOrientation) {
  for (bool left : {false, true}) {
    const auto g = test::oblique_geometry(3, 4, 5, left);
    auto img = make_mask(g, [](auto i, auto j, auto k) { return i == 1 && j == 2 && k == 3; });
    const TriMesh m = cuberille(img.cview());
    EXPECT_NEAR(test::signed_volume(m), g.voxel_volume(), 1e-9) << "left-handed " << left;
    const double sx = g.spacing[0], sy = g.spacing[1], sz = g.spacing[2];
    EXPECT_NEAR(test::surface_area(m), 2 * (sx * sy + sy * sz + sx * sz), 1e-9);
    // The centroid of the corners is the voxel centre in world coordinates.
    Vec3d c = Vec3d::Zero();
    for (const auto& p : m.points) c += p;
    EXPECT_LT((c / 8.0 - g.index_to_world(Vec3d(1, 2, 3))).norm(), 1e-9);
  }
}

TEST(Cuberille, DigitalBallIsOneSphereWithExactVolumeAndFaceCount) {
  const auto g = test::oblique_geometry(15, 15, 15, true);
  auto img = make_mask(g, [](auto i, auto j, auto k) {
    const double x = double(i) - 7, y = double(j) - 7, z = double(k) - 7;
    return x * x + y * y + z * z <= 5.5 * 5.5;
  });
  std::int64_t voxels = 0, pairs = 0;
  for (std::int64_t k = 0; k < 15; ++k)
    for (std::int64_t j = 0; j < 15; ++j)
      for (std::int64_t i = 0; i < 15; ++i) {
        if (!img(i, j, k)) continue;
        ++voxels;
        pairs += !img(i - 1, j, k) + !img(i + 1, j, k) + !img(i, j - 1, k) + !img(i, j + 1, k) +
                 !img(i, j, k - 1) + !img(i, j, k + 1);
      }
  for (int conn : {6, 18, 26}) {
    const TriMesh m = cuberille(img.cview(), {.connectivity = conn});
    const auto t = check_topology(m);
    EXPECT_TRUE(t.manifold());
    EXPECT_EQ(t.components, 1);
    EXPECT_EQ(t.euler(), 2);
    EXPECT_EQ(static_cast<std::int64_t>(m.triangle_count()), 2 * pairs);
    EXPECT_EQ(cuberille_face_count(img.cview()), pairs);
    EXPECT_NEAR(test::signed_volume(m), double(voxels) * g.voxel_volume(), 1e-6);
  }
}

// Two voxels sharing only an edge, and two sharing only a corner.
TEST(Cuberille, EdgeTouchingVoxelsSplitFor6AndJoinFor18And26) {
  auto img = make_mask(cube_geometry(4), [](auto i, auto j, auto k) {
    return k == 1 && ((i == 1 && j == 1) || (i == 2 && j == 2));
  });
  {
    const TriMesh m = cuberille(img.cview(), {.connectivity = 6});
    const auto t = check_topology(m);
    EXPECT_TRUE(t.manifold());
    EXPECT_EQ(t.components, 2);
    EXPECT_EQ(t.euler(), 4);
    EXPECT_EQ(m.vertex_count(), 16u);
    EXPECT_NEAR(test::signed_volume(m), 2.0, 1e-12);
  }
  for (int conn : {18, 26}) {
    const TriMesh m = cuberille(img.cview(), {.connectivity = conn});
    const auto t = check_topology(m);
    EXPECT_TRUE(t.manifold()) << conn;
    EXPECT_EQ(t.components, 1) << conn;
    EXPECT_EQ(t.euler(), 2) << conn; // one sphere through the joined edge
    EXPECT_NEAR(test::signed_volume(m), 2.0, 1e-12);
    EXPECT_NEAR(test::surface_area(m), 12.0, 1e-12);
  }
}

TEST(Cuberille, CornerTouchingVoxelsAreTwoSpheresUnderEveryConnectivity) {
  auto img = make_mask(cube_geometry(4), [](auto i, auto j, auto k) {
    return (i == 1 && j == 1 && k == 1) || (i == 2 && j == 2 && k == 2);
  });
  for (int conn : {6, 18, 26}) {
    const TriMesh m = cuberille(img.cview(), {.connectivity = conn});
    const auto t = check_topology(m);
    EXPECT_TRUE(t.manifold()) << conn;
    EXPECT_EQ(t.components, 2) << conn;
    EXPECT_EQ(t.euler(), 4) << conn;
    EXPECT_EQ(m.vertex_count(), 16u) << conn;
  }
}

TEST(Cuberille, LabelSelectsOneValue) {
  auto img = make_mask(cube_geometry(5), [](auto i, auto, auto) { return i >= 1 && i <= 3; });
  for (std::int64_t k = 0; k < 5; ++k)
    for (std::int64_t j = 0; j < 5; ++j) img(2, j, k) = img(2, j, k) ? 7 : 0;
  const TriMesh m = cuberille(img.cview(), {.label = 7});
  EXPECT_NEAR(test::signed_volume(m), 25.0, 1e-9);
  EXPECT_EQ(check_topology(m).components, 1);
}

TEST(Cuberille, RandomFieldsAreClosedOrientedManifolds) {
  for (std::uint32_t seed = 0; seed < 1000; ++seed) {
    const auto img = test::random_field(16, seed, seed % 3 == 0 ? 0.3 : 0.6);
    std::int64_t voxels = 0;
    for (auto v : img.buffer()) voxels += v != 0;
    const int conn = seed % 2 ? 6 : 18;
    const TriMesh m = cuberille(img.cview(), {.connectivity = conn});
    const auto t = check_topology(m);
    ASSERT_TRUE(t.manifold()) << "seed " << seed << " connectivity " << conn << ": "
                              << t.bad_edges << " bad edges, " << t.misoriented
                              << " misoriented, " << t.bad_vertices << " bad vertices";
    ASSERT_NEAR(test::signed_volume(m), double(voxels), 1e-6) << "seed " << seed;
    // The exact pair test is the expensive part: every 10th field (100 fields) gets it.
    if (seed % 10 == 0) {
      ASSERT_EQ(self_intersections(m, {.ignore_touching = true}).count, 0) << "seed " << seed;
    }
  }
}

// Random voxels everywhere, the image border included, on rows that span several 64-bit words.
Image<std::uint8_t> wide_field(std::int64_t nx, std::int64_t ny, std::int64_t nz,
                               std::uint32_t seed, double p) {
  ImageGeometry g = test::oblique_geometry(nx, ny, nz, seed % 2 == 0);
  std::mt19937 rng(seed);
  std::bernoulli_distribution coin(p);
  return make_mask(g, [&](auto, auto, auto) { return coin(rng); });
}

TEST(Cuberille, RowsAcrossWordBoundariesAndTheImageBorderStayExactManifolds) {
  std::uint32_t seed = 0;
  std::int64_t fanned_triangles = 0; // triangles of quads fanned around edge midpoints
  for (std::int64_t nx : {63, 64, 65, 127, 128, 130})
    for (int conn : {6, 18}) {
      ++seed;
      const auto img = wide_field(nx, 6, 5, seed, seed % 3 ? 0.5 : 0.8);
      std::int64_t voxels = 0;
      for (auto v : img.buffer()) voxels += v != 0;
      const TriMesh m = cuberille(img.cview(), {.connectivity = conn});
      const auto t = check_topology(m);
      ASSERT_TRUE(t.manifold()) << "nx " << nx << " connectivity " << conn << ": " << t.bad_edges
                                << " bad edges, " << t.bad_vertices << " bad vertices";
      EXPECT_NEAR(test::signed_volume(m), double(voxels) * img.geometry().voxel_volume(), 1e-6)
          << "nx " << nx;
      // One "quad" per voxel face, counted independently of the extraction.
      const auto& quad = m.face_attributes.get<std::int32_t>("quad");
      EXPECT_EQ(*std::max_element(quad.begin(), quad.end()) + 1, cuberille_face_count(img.cview()));
      fanned_triangles += static_cast<std::int64_t>(m.triangle_count()) - 2 * (quad.back() + 1);
      std::int64_t pairs = 0;
      const auto& g = img.geometry();
      auto in = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
        return g.contains(i, j, k) && img(i, j, k) != 0;
      };
      for (std::int64_t k = 0; k < g.size[2]; ++k)
        for (std::int64_t j = 0; j < g.size[1]; ++j)
          for (std::int64_t i = 0; i < g.size[0]; ++i)
            if (in(i, j, k))
              pairs += !in(i - 1, j, k) + !in(i + 1, j, k) + !in(i, j - 1, k) +
                       !in(i, j + 1, k) + !in(i, j, k - 1) + !in(i, j, k + 1);
      EXPECT_EQ(cuberille_face_count(img.cview()), pairs) << "nx " << nx;
    }
  EXPECT_GT(fanned_triangles, 0); // the midpoint/fan path was exercised
}

TEST(Cuberille, ResultDoesNotDependOnTheThreadCount) {
  for (int conn : {6, 18}) {
    const auto img = wide_field(70, 19, 26, 7u + static_cast<std::uint32_t>(conn), 0.55);
    const int before = thread_count();
    set_threads(0);
    const TriMesh serial = cuberille(img.cview(), {.connectivity = conn});
    set_threads(2);
    const TriMesh two = cuberille(img.cview(), {.connectivity = conn});
    set_threads(before);
    EXPECT_EQ(serial.points, two.points) << conn;
    EXPECT_EQ(serial.triangles, two.triangles) << conn;
    EXPECT_EQ(serial.face_attributes.get<std::int32_t>("quad"),
              two.face_attributes.get<std::int32_t>("quad"));
    EXPECT_TRUE(check_topology(serial).manifold());
  }
}

TEST(Cuberille, BadInputIsRejectedWithOneLineErrors) {
  auto img = make_mask(cube_geometry(3), [](auto, auto, auto) { return false; });
  EXPECT_THROW(cuberille(img.cview()), InputError);
  img(1, 1, 1) = 1;
  EXPECT_THROW(cuberille(img.cview(), {.connectivity = 8}), ParameterError);
  EXPECT_THROW(cuberille(img.cview(), {.label = 300}), ParameterError);
  EXPECT_THROW(cuberille(img.cview(), {.label = 2}), InputError);
  EXPECT_THROW(cuberille(ImageView<const std::uint8_t>{}), InputError);
  try {
    cuberille(img.cview(), {.connectivity = 8});
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("connectivity"), std::string::npos);
  }
}

} // namespace
} // namespace anatomesh
