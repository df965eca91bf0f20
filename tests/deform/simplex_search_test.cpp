// The gradient line search against a brute-force scan of the same line through ITK's linear
// interpolator (every sample taken, no pruning): the cell and brick masks of GradientSearch may
// only skip samples that cannot pass the threshold, so the forces must agree.
#include "anatomesh/deform/simplex_forces.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/image/phantom.hpp"

#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkLinearInterpolateImageFunction.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

using namespace anatomesh;

namespace {

using ItkImage = itk::Image<float, 3>;
using Interp = itk::LinearInterpolateImageFunction<ItkImage, double>;

struct Reference {
  std::array<ItkImage::Pointer, 3> img;
  std::array<Interp::Pointer, 3> lin;
  Vec3d size;

  explicit Reference(const VectorImage& g) {
    for (std::size_t c = 0; c < 3; ++c) {
      img[c] = test::to_itk(g.c[c]);
      lin[c] = Interp::New();
      lin[c]->SetInputImage(img[c]);
    }
    const auto s = g.c[0].geometry().size;
    size = Vec3d(double(s[0]), double(s[1]), double(s[2]));
  }
  /// The world gradient at world point p; false outside [0, size − 1] in continuous index.
  bool sample(const Vec3d& p, Vec3d& out) const {
    ItkImage::PointType q;
    for (unsigned a = 0; a < 3; ++a) q[a] = p[a];
    const auto ci = img[0]->TransformPhysicalPointToContinuousIndex<double>(q);
    for (unsigned a = 0; a < 3; ++a)
      if (!(ci[a] >= -1e-9 && ci[a] <= size[a] - 1 + 1e-9)) return false;
    for (std::size_t c = 0; c < 3; ++c) out[static_cast<Eigen::Index>(c)] = lin[c]->EvaluateAtContinuousIndex(ci);
    return true;
  }
};

/// The documented search, brute force: all samples k = −K−1 .. K+1, then nearest-first.
bool reference_force(const Reference& ref, const GradientSearchOptions& o, const Vec3d& p,
                     const Vec3d& n, Vec3d& f) {
  const int K = static_cast<int>(std::ceil(o.range_mm / o.step_mm));
  std::vector<double> mag(static_cast<std::size_t>(2 * K + 3));
  std::vector<bool> ok(mag.size());
  for (int k = -K - 1; k <= K + 1; ++k) {
    const auto idx = static_cast<std::size_t>(k + K + 1);
    Vec3d g;
    if (!ref.sample(p + k * o.step_mm * n, g)) {
      mag[idx] = -1;
      ok[idx] = false;
      continue;
    }
    mag[idx] = g.norm();
    const double gn = g.dot(n);
    ok[idx] = mag[idx] > o.threshold && -gn > 0 && std::abs(gn) > o.min_cos * mag[idx];
  }
  for (int step = 0; step <= 2 * K; ++step) {
    const int k = (step % 2 == 1) ? (step + 1) / 2 : -(step / 2);
    const auto idx = static_cast<std::size_t>(k + K + 1);
    if (!ok[idx] || mag[idx] < mag[idx - 1] || mag[idx] < mag[idx + 1]) continue;
    double off = 0;
    const double den = mag[idx - 1] - 2 * mag[idx] + mag[idx + 1];
    if (mag[idx - 1] >= 0 && mag[idx + 1] >= 0 && den < 0)
      off = std::clamp(0.5 * (mag[idx - 1] - mag[idx + 1]) / den, -0.5, 0.5);
    f = ((k + off) * o.step_mm) * n;
    return true;
  }
  f = o.balloon_mm * n;
  return false;
}

} // namespace

TEST(GradientSearchPruning, AgreesWithABruteForceScanThroughItk) {
  PhantomOptions po;
  po.size = 48;
  po.noise_sigma = 4.0;
  po.seed = 11;
  po.spacing = Vec3d(1.0, 1.25, 0.8);
  po.direction = Eigen::AngleAxisd(0.6, Vec3d(1, -2, 3).normalized()).toRotationMatrix() *
                 Vec3d(1, -1, 1).asDiagonal(); // oblique, left-handed
  po.origin = Vec3d(-12.0, 30.0, 5.0);
  const Phantom ph = make_phantom(PhantomKind::ellipsoid, po);
  const VectorImage grad = gradient(ph.image.cview(), {.sigma_mm = 1.0});
  double mx = 0;
  for (std::int64_t v = 0; v < grad.c[0].count(); ++v)
    mx = std::max(mx, std::hypot(double(grad.c[0][v]), double(grad.c[1][v]), double(grad.c[2][v])));
  const GradientSearchOptions o{.range_mm = 3.0, .step_mm = 0.4, .threshold = 0.25 * mx,
                                .min_cos = 0.5, .polarity = Polarity::bright, .balloon_mm = 0.7};
  const GradientSearch search(grad.c[0], grad.c[1], grad.c[2], o);
  const Reference ref(grad);

  // Random vertices over (and a little beyond) the field of view with random normals: most of
  // these lines are far from the ellipsoid's edge (pruned), some cross it, some leave the grid.
  const auto& geo = ph.image.geometry();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.1, 1.1);
  std::normal_distribution<double> z(0.0, 1.0);
  constexpr std::size_t kN = 16000;
  SimplexMesh mesh;
  SimplexGeometry g;
  mesh.points.resize(kN);
  g.resize(kN);
  // Half of them within 4 mm of a boundary voxel of the labels, where the masks matter most.
  std::vector<std::int64_t> edge;
  const auto S = po.size;
  for (std::int64_t k = 1; k + 1 < S; ++k)
    for (std::int64_t j = 1; j + 1 < S; ++j)
      for (std::int64_t i = 1; i + 1 < S; ++i) {
        const auto v = (k * S + j) * S + i;
        const auto l = ph.labels[v];
        if (l != ph.labels[v + 1] || l != ph.labels[v - 1] || l != ph.labels[v + S] ||
            l != ph.labels[v - S] || l != ph.labels[v + S * S] || l != ph.labels[v - S * S])
          edge.push_back(v);
      }
  ASSERT_FALSE(edge.empty());
  std::uniform_int_distribution<std::size_t> pick(0, edge.size() - 1);
  for (std::size_t i = 0; i < kN; ++i) {
    if (i % 2 == 0) {
      mesh.points[i] = geo.index_to_world(Vec3d(u(rng) * double(S - 1), u(rng) * double(S - 1),
                                                u(rng) * double(S - 1)));
    } else {
      const auto v = edge[pick(rng)];
      const Vec3d x(double(v % S), double((v / S) % S), double(v / (S * S)));
      mesh.points[i] = geo.index_to_world(x) + 4.0 * u(rng) * Vec3d(z(rng), z(rng), z(rng)).normalized();
    }
    g.normal[i] = Vec3d(z(rng), z(rng), z(rng)).normalized();
  }
  std::vector<Vec3d> f;
  std::vector<std::uint8_t> found;
  search.compute(mesh, g, f, found);
  int nfound = 0, mismatch = 0;
  for (std::size_t i = 0; i < kN; ++i) {
    Vec3d fr;
    const bool fd = reference_force(ref, o, mesh.points[i], g.normal[i], fr);
    nfound += fd;
    // Float (ours) against double (ITK) interpolation may flip a sample at the threshold.
    if (fd != (found[i] != 0) || (f[i] - fr).norm() > 1e-3) ++mismatch;
  }
  EXPECT_GT(nfound, 1000); // enough lines cross the edge for the comparison to mean something
  EXPECT_LT(nfound, 8000);
  std::printf("gradient search vs brute force: %d of %zu lines found, %d mismatches\n", nfound, kN, mismatch);
  EXPECT_LE(mismatch, 2) << mismatch << " mismatches of " << kN << " lines, " << nfound << " found";
}
