// Volume bias of the dual (surface-nets) surface on phantom spheres with exact labels, against
// the analytic volume 4/3 π r³, and beside marching cubes of the same masks at 0.5.
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/mesh/dual.hpp"
#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "e2_mesh_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

namespace anatomesh {
namespace {

struct Sphere {
  Phantom p;
  double analytic = 0, voxels = 0; // mm³
  double radius_voxels = 0;
};

/// The phantom sphere of radius 0.35 L on an n³ grid (radius 0.35 n voxels).
Sphere sphere(std::int64_t n, const Vec3d& spacing = Vec3d::Ones()) {
  PhantomOptions o;
  o.size = n;
  o.spacing = spacing;
  Sphere s{make_phantom(PhantomKind::sphere, o), 0, 0, 0};
  s.analytic = s.p.objects.at(0).volume_mm3;
  std::int64_t count = 0;
  for (std::int64_t v = 0; v < s.p.labels.count(); ++v) count += s.p.labels[v] != 0;
  s.voxels = double(count) * s.p.labels.geometry().voxel_volume();
  s.radius_voxels = 0.35 * double(n);
  return s;
}

TEST(DualBias, SpheresOfRadius3To30KeepTheVoxelVolume) {
  // radius 0.35 n voxels: 3.15, 4.2, 5.25, 7, 10.5, 14, 21, 30.1
  for (const std::int64_t n : {9, 12, 15, 20, 30, 40, 60, 86}) {
    const Sphere s = sphere(n);
    const TriMesh d = dual_surface(s.p.labels.cview());
    const TriMesh shrunk = dual_surface(s.p.labels.cview(), {.preserve_volume = false});
    Image<float> f(s.p.labels.geometry(), 0.0f);
    for (std::int64_t v = 0; v < f.count(); ++v) f[v] = s.p.labels[v];
    const TriMesh mc = marching_cubes(f.cview(), 0.5, {.compute_normals = false, .cap = true});
    const double vd = test::signed_volume(d), vs = test::signed_volume(shrunk),
                 vm = test::signed_volume(mc);
    const double bias = (vd - s.analytic) / s.analytic;
    std::printf("r %5.2f voxels: voxel count %+6.2f %%, dual %+6.2f %% (without the volume step "
                "%+6.2f %%), marching cubes %+6.2f %%\n",
                s.radius_voxels, 100 * (s.voxels - s.analytic) / s.analytic, 100 * bias,
                100 * (vs - s.analytic) / s.analytic, 100 * (vm - s.analytic) / s.analytic);
    // the volume step restores the voxel volume ...
    EXPECT_NEAR(vd, s.voxels, 5e-4 * s.voxels) << n;
    // ... so the bias against the analytic sphere is the voxelisation's (|N·v − V| ≲ A·h)
    const double r = s.radius_voxels;
    EXPECT_LT(std::abs(bias), r < 4 ? 0.065 : (r < 14 ? 0.026 : 0.007)) << n;
    // without it the relaxation shrinks small spheres (−39 % at r = 3.15, −14 % at 5.25)
    if (r < 6) {
      EXPECT_LT((vs - s.analytic) / s.analytic, -0.10) << n;
    }
    EXPECT_LT(vs, vd) << n;
    // no worse than marching cubes beyond the voxel count's own error
    EXPECT_LT(std::abs(vd - s.analytic), std::abs(vm - s.analytic) +
                                             std::abs(s.voxels - s.analytic) + 1e-3 * s.analytic)
        << n;
    const auto topo = test::check_topology(d);
    EXPECT_TRUE(topo.manifold()) << n;
    EXPECT_EQ(topo.euler(), 2) << n;
    EXPECT_EQ(self_intersections(d, {.ignore_touching = true}).count, 0) << n;
  }
}

TEST(DualBias, AnisotropicObliqueSphereKeepsItsVoxelVolume) {
  PhantomOptions o;
  o.size = 24;
  o.spacing = {0.8, 1.1, 1.7};
  o.direction = test::oblique_geometry(2, 2, 2, true).direction; // left-handed, oblique
  const Phantom p = make_phantom(PhantomKind::sphere, o);
  std::int64_t count = 0;
  for (std::int64_t v = 0; v < p.labels.count(); ++v) count += p.labels[v] != 0;
  const double voxels = double(count) * p.labels.geometry().voxel_volume();
  const TriMesh d = dual_surface(p.labels.cview());
  EXPECT_NEAR(test::signed_volume(d), voxels, 5e-4 * voxels);
  EXPECT_GT(test::signed_volume(d), 0.0);
  EXPECT_TRUE(test::check_topology(d).manifold());
  // every vertex stays in its cell (within half a voxel of a voxel corner on each axis)
  const ImageGeometry& g = p.labels.geometry();
  for (const Vec3d& x : d.points) {
    const Vec3d q = g.world_to_index(x) + Vec3d::Constant(0.5);
    for (int k = 0; k < 3; ++k) EXPECT_LE(std::abs(q[k] - std::round(q[k])), 0.5 + 1e-9);
  }
}

TEST(DualBias, TouchingComponentsAreLeftRelaxed) {
  // Two cubes touching along one voxel edge (6-connectivity: two components sharing split
  // vertices): the volume step would push the sheets into each other, so both keep their
  // relaxed shape, identical to the surface without the step.
  ImageGeometry g;
  g.size = {12, 12, 8, 1};
  const auto img = test::make_mask(g, [](auto i, auto j, auto k) {
    const bool a = i >= 2 && i < 6 && j >= 2 && j < 6 && k >= 2 && k < 6;
    const bool b = i >= 6 && i < 10 && j >= 6 && j < 10 && k >= 2 && k < 6;
    return a || b;
  });
  const TriMesh d = dual_surface(img.cview());
  const TriMesh plain = dual_surface(img.cview(), {.preserve_volume = false});
  EXPECT_EQ(d.points, plain.points);
  EXPECT_EQ(self_intersections(d, {.ignore_touching = true}).count, 0);
}

} // namespace
} // namespace anatomesh
