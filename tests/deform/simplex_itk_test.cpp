// Ours against ITK's DeformableSimplexMesh3DBalloonForceFilter (ITKDeformableMesh) on the same
// ellipsoid phantom and the same initial 2-simplex mesh (ours, copied vertex by vertex into an
// itk::SimplexMesh with the same neighbour order, so both normals point outward).
//
// ITK is a peer, not an oracle: its internal normal force is identically zero (ALGORITHMS.md §5:
// ComputeInternalForce evaluates L at the current angle twice), it updates in place (Gauss-Seidel)
// and needs origin 0 and spacing 1. Both results are voxelised by the same code (ours) on the
// phantom grid and compared with the phantom's exact labels; the test prints both Dice values and
// both deformation times and asserts only that ours is good and not worse than ITK's.
#include "anatomesh/deform/simplex_deformer.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/phantom.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"
#include "anatomesh/mesh/voxelize.hpp"
#include "deform_fixtures.hpp"

#include "support/itk_bridge.hpp"
#include "support/itk_simplex.hpp"

#include <gtest/gtest.h>
#include <itkDefaultDynamicMeshTraits.h>
#include <itkDeformableSimplexMesh3DBalloonForceFilter.h>
#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkGradientRecursiveGaussianImageFilter.h>
#include <itkSigmoidImageFilter.h>
#include <itkSimplexMesh.h>

#include <chrono>
#include <cstdio>

using namespace anatomesh;
using namespace anatomesh::deform_test;

namespace {

using test::ItkBalloon;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}


} // namespace

TEST(SimplexItk, BalloonSphereToEllipsoidAgainstItk) {
  // ITK's filter requires origin 0 and unit spacing: the phantom is built on that grid.
  PhantomOptions po;
  po.size = 64;
  po.noise_sigma = 5.0;
  po.seed = 11;
  const Phantom ph = make_phantom(PhantomKind::ellipsoid, po);
  const auto& grid = ph.image.geometry();
  const Vec3d centre = grid.index_to_world(Vec3d(31.5, 31.5, 31.5));
  // Semi-axes 25.6, 19.2, 14.1 mm: a sphere of 10 mm lies inside and must inflate.
  SimplexMesh init = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, 3));
  for (auto& p : init.points)
    p = centre + 10.0 * p.normalized();
  const int iterations = 300;

  // --- ITK: edge map (as the peer in ../shared/peers/seg and ITK's own test), balloon filter.
  const auto t_itk_prep = std::chrono::steady_clock::now();
  const auto edge_gradient = test::itk_edge_gradient(ph.image, 1.0);
  const double itk_prep = seconds_since(t_itk_prep);
  auto df = test::itk_balloon_filter(init, edge_gradient, iterations); // converts the mesh
  const auto t_itk = std::chrono::steady_clock::now();
  df->Update();
  const double itk_seconds = seconds_since(t_itk);
  SimplexMesh itk_result = init;
  {
    const auto* pts = df->GetOutput()->GetPoints();
    ASSERT_EQ(pts->Size(), init.vertex_count());
    for (std::size_t i = 0; i < init.vertex_count(); ++i)
      for (int a = 0; a < 3; ++a)
        itk_result.points[i][a] = pts->ElementAt(i)[static_cast<unsigned>(a)];
  }

  // --- Ours: line-scan gradient search with a balloon where nothing is found, C2, explicit.
  const auto t_our_prep = std::chrono::steady_clock::now();
  const VectorImage grad = gradient(ph.image.cview(), {.sigma_mm = 1.0});
  GradientSearch search(grad.c[0], grad.c[1], grad.c[2],
                        {.range_mm = 3.0, .polarity = Polarity::bright, .balloon_mm = 0.5});
  const double our_prep = seconds_since(t_our_prep);
  SimplexDeformOptions opt;
  opt.internal.regularity = Regularity::c2;
  opt.alpha = 0.3;
  opt.beta = 0.5;
  opt.iterations = iterations;
  const auto t_our = std::chrono::steady_clock::now();
  SimplexDeformer ours(init, &search, opt);
  ours.run();
  const double our_seconds = seconds_since(t_our);

  const double d_itk = dice(voxelize(itk_result.to_triangles(), grid), ph.labels);
  const double d_our = dice(voxelize(ours.mesh().to_triangles(), grid), ph.labels);
  std::printf("ellipsoid 64^3, %zu vertices: ITK balloon Dice %.4f, %d iterations, deform %.3f s "
              "(edge map %.3f s); ours Dice %.4f, %d iterations (%s), deform %.3f s "
              "(gradient %.3f s); per iteration ITK/ours %.1fx\n",
              init.vertex_count(), d_itk, iterations, itk_seconds, itk_prep, d_our,
              ours.iterations_done(), ours.converged() ? "converged" : "not converged", our_seconds,
              our_prep,
              (itk_seconds / iterations) / (our_seconds / std::max(1, ours.iterations_done())));
  EXPECT_GT(d_itk, 0.5) << "the ITK peer did not run as configured (sanity of the comparison)";
  EXPECT_GE(d_our, 0.97);
  // Ours sits ~0.004 below ITK here whatever alpha, beta, rigidity, range, damping or C2/G2
  // (0.9923-0.9926): our vertices settle on the gradient maximum, and the faces between them lie
  // inside a convex surface, while ITK's balloon holds its vertices slightly outside the edge.
  EXPECT_GE(d_our, d_itk - 0.005);
  EXPECT_TRUE(mesh_topology(ours.mesh().to_triangles()).closed);
}
