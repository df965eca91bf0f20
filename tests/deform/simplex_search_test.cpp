// The gradient line search against a brute-force scan of the same line through ITK's linear
// interpolator (every sample taken, no pruning): the cell and brick masks of GradientSearch may
// only skip samples that cannot pass the threshold, so the forces must agree. And against a
// plain scan of every sample with the documented float interpolation, bit for bit: whatever
// the search skips, shares or reorders to be fast, its f_ext and found must be exactly those.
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
#include <string>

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

/// The documented choice on a fully sampled line (mag[k + K + 1], ok[k + K + 1] for
/// k = −K−1 .. K+1; mag −1 outside the grid): the candidate nearest the vertex (0, 1, −1, 2, …)
/// that is a local maximum of |g|, refined by a parabola through its neighbours (offset clamped
/// to ±½ step); the balloon force when there is none. Returns whether one was found.
bool nearest_maximum(const std::vector<double>& mag, const std::vector<bool>& ok, int K,
                     const GradientSearchOptions& o, const Vec3d& n, Vec3d& f) {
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
  return nearest_maximum(mag, ok, K, o, n, f);
}

/// The documented search, brute force and bit for bit: every sample k = −K−1 .. K+1 of the line,
/// each the trilinear interpolation of the float field (g_x, g_y, g_z) at continuous index
/// x0 + k·dx (single-precision products and sums in the documented order: along x, then y, then
/// z), magnitude and tests in double, then the nearest-first candidate loop. No pruning, no
/// sharing: what GradientSearch computes must equal this exactly.
struct PlainScan {
  const VectorImage& g;
  const Image<float>* intensity; ///< for a window; null otherwise
  Mat3d w2i;

  PlainScan(const VectorImage& grad, const Image<float>* in) : g(grad), intensity(in) {
    const auto& geo = g.c[0].geometry();
    w2i = geo.spacing.cwiseInverse().asDiagonal() * geo.direction.transpose();
  }
  bool sample(const Vec3d& x, Vec3d& out) const {
    const auto& s = g.c[0].geometry().size;
    for (std::size_t a = 0; a < 3; ++a)
      if (!(x[static_cast<Eigen::Index>(a)] >= 0 &&
            x[static_cast<Eigen::Index>(a)] <= static_cast<double>(s[a] - 1)))
        return false;
    std::array<std::int64_t, 3> i0{}, st{1, s[0], s[0] * s[1]};
    std::array<float, 3> t{};
    for (std::size_t a = 0; a < 3; ++a) {
      const double xa = x[static_cast<Eigen::Index>(a)];
      i0[a] = std::min<std::int64_t>(static_cast<std::int64_t>(xa), std::max<std::int64_t>(s[a] - 2, 0));
      t[a] = s[a] == 1 ? 0.f : static_cast<float>(xa - static_cast<double>(i0[a]));
      if (s[a] == 1) st[a] = 0;
    }
    const std::int64_t base = (i0[2] * s[1] + i0[1]) * s[0] + i0[0];
    for (std::size_t c = 0; c < 3; ++c) {
      const float* p = g.c[c].data() + base;
      const auto lx = [&](std::int64_t o) { return p[o] * (1 - t[0]) + p[o + st[0]] * t[0]; };
      const float c0 = lx(0) * (1 - t[1]) + lx(st[1]) * t[1];
      const float c1 = lx(st[2]) * (1 - t[1]) + lx(st[2] + st[1]) * t[1];
      out[static_cast<Eigen::Index>(c)] = static_cast<double>(c0 * (1 - t[2]) + c1 * t[2]);
    }
    return true;
  }
  /// The smoothed intensity at x (double interpolation, as the window documents).
  bool intensity_at(const Vec3d& x, double& v) const {
    const auto& s = intensity->geometry().size;
    std::array<std::int64_t, 3> i0{}, st{1, s[0], s[0] * s[1]};
    std::array<double, 3> t{};
    for (std::size_t a = 0; a < 3; ++a) {
      const double xa = x[static_cast<Eigen::Index>(a)];
      if (!(xa >= 0 && xa <= static_cast<double>(s[a] - 1))) return false;
      i0[a] = std::min<std::int64_t>(static_cast<std::int64_t>(xa), std::max<std::int64_t>(s[a] - 2, 0));
      t[a] = xa - static_cast<double>(i0[a]);
      if (s[a] == 1) st[a] = 0;
    }
    const float* p = intensity->data() + (i0[2] * s[1] + i0[1]) * s[0] + i0[0];
    const auto L = [](double a, double b, double u) { return a + (b - a) * u; };
    const auto lx = [&](std::int64_t o) { return L(p[o], p[o + st[0]], t[0]); };
    v = L(L(lx(0), lx(st[1]), t[1]), L(lx(st[2]), lx(st[2] + st[1]), t[1]), t[2]);
    return true;
  }
  /// f and found of one vertex at world p with unit normal n (zero normal: no force).
  bool force(const GradientSearchOptions& o, const Vec3d& p, const Vec3d& n, Vec3d& f) const {
    f = Vec3d::Zero();
    if (n.squaredNorm() < 0.5) return false;
    const int K = static_cast<int>(std::ceil(o.range_mm / o.step_mm));
    const double sign = o.polarity == Polarity::bright ? -1.0 : 1.0;
    const double woff = o.window_offset_mm > 0 ? o.window_offset_mm : 2.0 * o.step_mm;
    const Vec3d x0 = w2i * (p - g.c[0].geometry().origin);
    const Vec3d dx = w2i * (o.step_mm * n);
    std::vector<double> mag(static_cast<std::size_t>(2 * K + 3));
    std::vector<bool> ok(mag.size());
    for (int k = -K - 1; k <= K + 1; ++k) {
      const auto idx = static_cast<std::size_t>(k + K + 1);
      const Vec3d xk = x0 + static_cast<double>(k) * dx;
      Vec3d gr;
      if (!sample(xk, gr)) {
        mag[idx] = -1;
        ok[idx] = false;
        continue;
      }
      const double m = gr.norm(), gn = gr.dot(n);
      mag[idx] = m;
      ok[idx] = m > o.threshold && sign * gn > 0 && std::abs(gn) > o.min_cos * m;
      if (ok[idx] && intensity) {
        double v = 0;
        ok[idx] = intensity_at(xk - w2i * (woff * n), v) && v >= o.window_low && v <= o.window_high;
      }
    }
    return nearest_maximum(mag, ok, K, o, n, f);
  }
};

/// The oblique, left-handed, anisotropic ellipsoid phantom of these tests.
Phantom oblique_phantom(std::int64_t size) {
  PhantomOptions po;
  po.size = size;
  po.noise_sigma = 4.0;
  po.seed = 11;
  po.spacing = Vec3d(1.0, 1.25, 0.8);
  po.direction = Eigen::AngleAxisd(0.6, Vec3d(1, -2, 3).normalized()).toRotationMatrix() *
                 Vec3d(1, -1, 1).asDiagonal(); // oblique, left-handed
  po.origin = Vec3d(-12.0, 30.0, 5.0);
  return make_phantom(PhantomKind::ellipsoid, po);
}

/// Indices of the interior voxels of the (cubic) phantom whose label differs from one of their
/// six neighbours: the voxels next to the object's boundary.
std::vector<std::int64_t> boundary_voxels(const Phantom& ph) {
  const auto S = ph.labels.geometry().size[0];
  std::vector<std::int64_t> edge;
  for (std::int64_t k = 1; k + 1 < S; ++k)
    for (std::int64_t j = 1; j + 1 < S; ++j)
      for (std::int64_t i = 1; i + 1 < S; ++i) {
        const auto v = (k * S + j) * S + i;
        const auto l = ph.labels[v];
        if (l != ph.labels[v + 1] || l != ph.labels[v - 1] || l != ph.labels[v + S] ||
            l != ph.labels[v - S] || l != ph.labels[v + S * S] || l != ph.labels[v - S * S])
          edge.push_back(v);
      }
  return edge;
}

/// Lines of every kind: a third anywhere over (and a little beyond) the field of view with
/// random normals, a third within 4 mm of the labels' boundary with random normals, and a third
/// within 0.6 mm of it with a normal near the outward one (−∇I/|∇I| for a bright object), as on
/// a converged mesh, where the first candidate is the vertex's own sample; a few zero normals.
void make_lines(const Phantom& ph, const VectorImage& grad, std::size_t n, SimplexMesh& mesh,
                SimplexGeometry& g) {
  const auto& geo = ph.image.geometry();
  const auto S = geo.size[0];
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-0.1, 1.1);
  std::normal_distribution<double> z(0.0, 1.0);
  const std::vector<std::int64_t> edge = boundary_voxels(ph);
  ASSERT_FALSE(edge.empty());
  std::uniform_int_distribution<std::size_t> pick(0, edge.size() - 1);
  mesh.points.resize(n);
  g.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec3d rnd = Vec3d(z(rng), z(rng), z(rng)).normalized();
    if (i % 3 == 0) {
      mesh.points[i] = geo.index_to_world(Vec3d(u(rng) * double(S - 1), u(rng) * double(S - 1),
                                                u(rng) * double(S - 1)));
      g.normal[i] = rnd;
    } else {
      const auto v = edge[pick(rng)];
      const double reach = i % 3 == 1 ? 4.0 : 0.6;
      mesh.points[i] = geo.index_to_world(Vec3d(double(v % S), double((v / S) % S), double(v / (S * S)))) +
                       reach * u(rng) * Vec3d(z(rng), z(rng), z(rng)).normalized();
      const Vec3d gv(grad.c[0][v], grad.c[1][v], grad.c[2][v]);
      g.normal[i] = i % 3 == 1 || gv.norm() == 0 ? rnd : (-gv.normalized() + 0.3 * rnd).normalized();
    }
    if (i % 97 == 0) g.normal[i] = Vec3d::Zero();
  }
}

/// Lines found, and lines whose force or found flag differs (the first three reported).
struct ScanComparison {
  int found = 0, differ = 0;
};

/// `search` over every line of (mesh, g) against the plain scan, bit for bit.
ScanComparison compare_with_plain_scan(const GradientSearch& search, const PlainScan& plain,
                                       const SimplexMesh& mesh, const SimplexGeometry& g,
                                       const std::string& what) {
  std::vector<Vec3d> f;
  std::vector<std::uint8_t> found;
  search.compute(mesh, g, f, found);
  ScanComparison c;
  if (f.size() != mesh.vertex_count() || found.size() != mesh.vertex_count()) {
    ADD_FAILURE() << what << ": " << f.size() << " forces for " << mesh.vertex_count() << " lines";
    c.differ = static_cast<int>(mesh.vertex_count());
    return c;
  }
  for (std::size_t i = 0; i < mesh.vertex_count(); ++i) {
    Vec3d fr;
    const bool fd = plain.force(search.options(), mesh.points[i], g.normal[i], fr);
    c.found += fd;
    if ((fd != (found[i] != 0) || f[i] != fr) && ++c.differ <= 3)
      ADD_FAILURE() << what << ": line " << i << " found " << int(found[i]) << " f ("
                    << f[i].transpose() << "), plain scan " << fd << " (" << fr.transpose() << ")";
  }
  std::printf("%s: %d of %zu lines found, %d differ\n", what.c_str(), c.found, mesh.vertex_count(),
              c.differ);
  return c;
}

} // namespace

TEST(GradientSearchExact, EqualsAPlainFloatScanBitForBit) {
  const Phantom ph = oblique_phantom(40);
  const VectorImage grad = gradient(ph.image.cview(), {.sigma_mm = 1.0});
  const Image<float> smooth = gaussian(ph.image.cview(), {.sigma_mm = 1.0});
  SimplexMesh mesh;
  SimplexGeometry g;
  make_lines(ph, grad, 6000, mesh, g);
  double mx = 0;
  for (std::int64_t v = 0; v < grad.c[0].count(); ++v)
    mx = std::max(mx, std::hypot(double(grad.c[0][v]), double(grad.c[1][v]), double(grad.c[2][v])));
  // Default step and threshold (resolved by the search); ±3 mm; a long range (more samples than
  // the search keeps on its stack); dark polarity; an intensity window on the inner side.
  const std::vector<std::pair<const char*, GradientSearchOptions>> cases{
      {"default", {.range_mm = 3.0, .polarity = Polarity::bright, .balloon_mm = 1.0}},
      {"step 0.4", {.range_mm = 3.0, .step_mm = 0.4, .threshold = 0.25 * mx, .balloon_mm = -0.5}},
      {"long", {.range_mm = 30.0, .step_mm = 0.2, .threshold = 0.2 * mx}},
      {"dark", {.range_mm = 4.0, .step_mm = 0.5, .threshold = 0.1 * mx, .polarity = Polarity::dark}},
      {"window", {.range_mm = 3.0, .threshold = 0.1 * mx, .window_low = 60, .window_high = 1e9,
                  .window_offset_mm = 1.5}},
  };
  for (const auto& [name, opt] : cases) {
    const bool window = std::isfinite(opt.window_low);
    const GradientSearch search(grad.c[0], grad.c[1], grad.c[2], opt, window ? smooth : Image<float>());
    const PlainScan plain(grad, window ? &smooth : nullptr);
    const ScanComparison c = compare_with_plain_scan(search, plain, mesh, g, name);
    EXPECT_EQ(c.differ, 0) << name;
    // The comparison covers many boundary lines (dark polarity: the inward-looking third).
    EXPECT_GT(c.found, opt.polarity == Polarity::dark ? 300 : 1500) << name;
    EXPECT_LT(c.found, 5000) << name; // and many that find nothing
  }
}

TEST(GradientSearchExact, BrickPruningOnALargeFieldEqualsAPlainScan) {
  // On the small phantoms above nearly every brick is near the boundary, so the brick test that
  // settles most lines of a real search (a mesh far from its boundary) rarely decides there.
  // Here a sphere fills a fraction of a larger oblique field: deep inside it and towards the
  // corners whole bricks are cold, and lines from 0 to 14 mm off the boundary cross from the
  // brick-pruned band through the cell-pruned one into lines that sample. Bit for bit as above.
  PhantomOptions po;
  po.size = 96;
  po.noise_sigma = 2.0;
  po.seed = 5;
  po.spacing = Vec3d(1.0, 0.9, 1.2);
  po.direction = Eigen::AngleAxisd(0.4, Vec3d(2, 1, -1).normalized()).toRotationMatrix();
  po.origin = Vec3d(7.0, -20.0, 3.0);
  const Phantom ph = make_phantom(PhantomKind::sphere, po);
  const VectorImage grad = gradient(ph.image.cview(), {.sigma_mm = 1.0});
  const auto& geo = ph.image.geometry();
  const auto S = geo.size[0];
  const std::vector<std::int64_t> edge = boundary_voxels(ph);
  ASSERT_FALSE(edge.empty());
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> z(0.0, 1.0);
  std::uniform_int_distribution<std::size_t> pick(0, edge.size() - 1);
  constexpr std::size_t kN = 12000;
  SimplexMesh mesh;
  SimplexGeometry g;
  mesh.points.resize(kN);
  g.resize(kN);
  for (std::size_t i = 0; i < kN; ++i) {
    const Vec3d rnd = Vec3d(z(rng), z(rng), z(rng)).normalized();
    if (i % 4 == 0) { // anywhere in (and a little beyond) the field of view
      mesh.points[i] = geo.index_to_world(Vec3d((1.1 * u(rng) - 0.05) * double(S - 1),
                                                (1.1 * u(rng) - 0.05) * double(S - 1),
                                                (1.1 * u(rng) - 0.05) * double(S - 1)));
    } else { // 0..14 mm off a boundary voxel
      const auto v = edge[pick(rng)];
      mesh.points[i] =
          geo.index_to_world(Vec3d(double(v % S), double((v / S) % S), double(v / (S * S)))) +
          14.0 * u(rng) * Vec3d(z(rng), z(rng), z(rng)).normalized();
    }
    g.normal[i] = rnd;
  }
  for (const GradientSearchOptions& opt :
       {GradientSearchOptions{.range_mm = 3.0, .polarity = Polarity::bright, .balloon_mm = 1.0},
        GradientSearchOptions{.range_mm = 6.0, .step_mm = 0.3, .polarity = Polarity::dark}}) {
    const GradientSearch search(grad.c[0], grad.c[1], grad.c[2], opt);
    const PlainScan plain(grad, nullptr);
    const ScanComparison c =
        compare_with_plain_scan(search, plain, mesh, g, "range " + std::to_string(opt.range_mm));
    EXPECT_EQ(c.differ, 0);
    EXPECT_GT(c.found, 1000);
    EXPECT_LT(c.found, 6000);
  }
}

TEST(GradientSearchPruning, AgreesWithABruteForceScanThroughItk) {
  const Phantom ph = oblique_phantom(48);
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
  const auto S = geo.size[0];
  const std::vector<std::int64_t> edge = boundary_voxels(ph);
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
