#pragma once
/// \file
/// The ITK peer of our 2-simplex meshes (tests and benchmarks): itk::SimplexMesh from ours and
/// the edge-map gradient that ITK's DeformableSimplexMesh3DBalloonForceFilter deforms on (as the
/// peer in ../shared/peers/seg and ITK's own test: sigmoid of the gradient magnitude, then its
/// gradient). ITK's filter needs origin 0 and unit spacing.
#include "anatomesh/deform/simplex_mesh.hpp"
#include "anatomesh/image/image.hpp"
#include "support/itk_bridge.hpp"

#include <itkDefaultDynamicMeshTraits.h>
#include <itkDeformableSimplexMesh3DBalloonForceFilter.h>
#include <itkGradientMagnitudeRecursiveGaussianImageFilter.h>
#include <itkGradientRecursiveGaussianImageFilter.h>
#include <itkSigmoidImageFilter.h>
#include <itkSimplexMesh.h>

namespace anatomesh::test {

using ItkTraits = itk::DefaultDynamicMeshTraits<double, 3, 3, double, double>;
using ItkSimplex = itk::SimplexMesh<double, 3, ItkTraits>;
using ItkBalloon = itk::DeformableSimplexMesh3DBalloonForceFilter<ItkSimplex, ItkSimplex>;

/// Our simplex mesh as an itk::SimplexMesh: same points, same neighbour order (so ITK's normal
/// (n1 − n0)×(n2 − n0) is ours), uniform reference metrics.
inline ItkSimplex::Pointer to_itk_simplex(const SimplexMesh& m) {
  auto out = ItkSimplex::New();
  for (std::size_t i = 0; i < m.vertex_count(); ++i) {
    ItkSimplex::PointType p;
    for (int a = 0; a < 3; ++a)
      p[static_cast<unsigned>(a)] = m.points[i][a];
    out->SetPoint(i, p);
    auto* g = new itk::SimplexMeshGeometry();
    g->referenceMetrics.Fill(1.0 / 3.0);
    out->SetGeometryData(i, g);
    for (int k = 0; k < 3; ++k)
      out->AddNeighbor(
          i, static_cast<ItkSimplex::PointIdentifier>(m.neighbors[i][static_cast<std::size_t>(k)]));
  }
  return out;
}

/// ∇ sigmoid(|∇(G_σ * image)|) with the peer's sigmoid (α 3, β 15, output 0..1), σ in mm.
inline ItkBalloon::GradientImageType::Pointer itk_edge_gradient(const Image<float>& image,
                                                               double sigma_mm = 1.0) {
  using F = itk::Image<float, 3>;
  auto gm = itk::GradientMagnitudeRecursiveGaussianImageFilter<F, F>::New();
  gm->SetInput(to_itk(image));
  gm->SetSigma(sigma_mm);
  auto sg = itk::SigmoidImageFilter<F, F>::New();
  sg->SetInput(gm->GetOutput());
  sg->SetOutputMinimum(0);
  sg->SetOutputMaximum(1);
  sg->SetAlpha(3.0);
  sg->SetBeta(15.0);
  auto gr = itk::GradientRecursiveGaussianImageFilter<F, ItkBalloon::GradientImageType>::New();
  gr->SetInput(sg->GetOutput());
  gr->SetSigma(sigma_mm);
  gr->Update();
  ItkBalloon::GradientImageType::Pointer out = gr->GetOutput();
  out->DisconnectPipeline();
  return out;
}

/// ITK's DeformableSimplexMesh3DBalloonForceFilter on `init` with the peer's parameters
/// (../shared/peers/seg: kappa 0.1, alpha 0.1, beta 2, gamma 0.05, rigidity 1).
inline ItkBalloon::Pointer itk_balloon_filter(const SimplexMesh& init,
                                              ItkBalloon::GradientImageType* gradient,
                                              int iterations) {
  auto df = ItkBalloon::New();
  df->SetInput(to_itk_simplex(init));
  df->SetGradient(gradient);
  df->SetKappa(0.1);
  df->SetAlpha(0.1);
  df->SetBeta(2.0);
  df->SetGamma(0.05);
  df->SetRigidity(1);
  df->SetIterations(iterations);
  return df;
}

} // namespace anatomesh::test
