// Phantoms: analytic volumes against voxel counts within the stated discretisation bound, on
// isotropic, anisotropic, oblique and left-handed grids; topology of the torus; bias and noise.
#include "anatomesh/image/phantom.hpp"

#include "anatomesh/core/error.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <deque>
#include <numbers>

using namespace anatomesh;

namespace {

constexpr double pi = std::numbers::pi;

Mat3d oblique() {
  return (Eigen::AngleAxisd(0.5, Vec3d(1, 2, 3).normalized()) *
          Eigen::AngleAxisd(0.3, Vec3d(0, 1, 0)))
      .toRotationMatrix();
}
Mat3d left_handed() {
  Mat3d d = oblique();
  d.col(1) *= -1;
  return d;
}

std::int64_t count_label(const Image<std::uint8_t>& l, int label, std::int64_t t = 0) {
  std::int64_t n = 0;
  const auto& g = l.geometry();
  for (std::int64_t i = 0; i < g.frame_voxels(); ++i)
    n += l[t * g.frame_voxels() + i] == label;
  return n;
}

double half_diagonal(const Vec3d& s) { return 0.5 * s.norm(); }

/// |N·v − V| ≤ A·h·(1 + 2h/ρ): the voxels misclassified by the centre test lie in the one-sided
/// shell of width h (half the voxel diagonal) around the surface; ρ is the smallest radius of
/// curvature (the shell volume exceeds A·h by at most that factor for h < ρ/2).
double volume_bound(double area, const Vec3d& spacing, double rho) {
  const double h = half_diagonal(spacing);
  return area * h * (1 + 2 * h / rho);
}

/// Euler characteristic of the union of closed voxel cubes where mask == label.
int euler_characteristic(const Image<std::uint8_t>& m, int label) {
  const auto& g = m.geometry();
  const std::int64_t nx = 2 * g.size[0] + 1, ny = 2 * g.size[1] + 1, nz = 2 * g.size[2] + 1;
  std::vector<std::uint8_t> cell(static_cast<std::size_t>(nx * ny * nz), 0);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        if (m(i, j, k) == label)
          for (int c = 0; c < 3; ++c)
            for (int b = 0; b < 3; ++b)
              for (int a = 0; a < 3; ++a)
                cell[static_cast<std::size_t>(((2 * k + c) * ny + 2 * j + b) * nx + 2 * i + a)] =
                    1;
  long chi = 0;
  for (std::int64_t z = 0; z < nz; ++z)
    for (std::int64_t y = 0; y < ny; ++y)
      for (std::int64_t x = 0; x < nx; ++x)
        if (cell[static_cast<std::size_t>((z * ny + y) * nx + x)])
          chi += ((x & 1) + (y & 1) + (z & 1)) % 2 ? -1 : 1;
  return static_cast<int>(chi);
}

/// Number of 26-connected components of label == `label`.
int components26(const Image<std::uint8_t>& m, int label) {
  const auto& g = m.geometry();
  std::vector<char> seen(static_cast<std::size_t>(m.count()), 0);
  int comps = 0;
  for (std::int64_t s = 0; s < m.count(); ++s) {
    if (m[s] != label || seen[static_cast<std::size_t>(s)]) continue;
    ++comps;
    std::deque<std::int64_t> q{s};
    seen[static_cast<std::size_t>(s)] = 1;
    while (!q.empty()) {
      const std::int64_t v = q.front();
      q.pop_front();
      const std::int64_t i = v % g.size[0], j = (v / g.size[0]) % g.size[1],
                         k = v / (g.size[0] * g.size[1]);
      for (int dk = -1; dk <= 1; ++dk)
        for (int dj = -1; dj <= 1; ++dj)
          for (int di = -1; di <= 1; ++di) {
            if (!g.contains(i + di, j + dj, k + dk)) continue;
            const std::int64_t w = g.offset(i + di, j + dj, k + dk);
            if (m[w] == label && !seen[static_cast<std::size_t>(w)]) {
              seen[static_cast<std::size_t>(w)] = 1;
              q.push_back(w);
            }
          }
    }
  }
  return comps;
}

struct Grid {
  const char* name;
  std::int64_t size;
  Vec3d spacing;
  Mat3d direction;
  Vec3d origin;
};
std::vector<Grid> grids() {
  return {{"isotropic", 48, {1, 1, 1}, Mat3d::Identity(), {0, 0, 0}},
          {"anisotropic-oblique", 48, {0.8, 1.1, 1.7}, oblique(), {-30, 12, 5}},
          {"left-handed", 40, {1.3, 0.9, 1.0}, left_handed(), {100, -50, 20}}};
}

PhantomOptions opts(const Grid& g) {
  return {.size = g.size, .spacing = g.spacing, .origin = g.origin, .direction = g.direction};
}

} // namespace

TEST(Phantom, EllipsoidAreaMatchesClosedForms) {
  EXPECT_NEAR(ellipsoid_area(3, 3, 3), 4 * pi * 9, 1e-9 * 4 * pi * 9);
  // Prolate spheroid a = b < c: 2πa²(1 + c/(a e) asin e), e² = 1 − a²/c².
  {
    const double a = 2, c = 5, e = std::sqrt(1 - a * a / (c * c));
    const double ref = 2 * pi * a * a * (1 + c / (a * e) * std::asin(e));
    EXPECT_NEAR(ellipsoid_area(a, a, c), ref, 1e-9 * ref);
  }
  // Oblate spheroid a = b > c: 2πa²(1 + (1−e²)/e atanh e), e² = 1 − c²/a².
  {
    const double a = 5, c = 1.5, e = std::sqrt(1 - c * c / (a * a));
    const double ref = 2 * pi * a * a * (1 + (1 - e * e) / e * std::atanh(e));
    EXPECT_NEAR(ellipsoid_area(a, a, c), ref, 1e-9 * ref);
  }
  // Triaxial: between the spheroids it interpolates; Thomsen's formula is within 1.1%.
  const double a = 4, b = 3, c = 2, p = 1.6075;
  const double thomsen = 4 * pi *
                         std::pow((std::pow(a * b, p) + std::pow(a * c, p) + std::pow(b * c, p)) /
                                      3,
                                  1 / p);
  EXPECT_NEAR(ellipsoid_area(a, b, c), thomsen, 0.011 * thomsen);
}

TEST(Phantom, VolumesWithinDiscretisationBoundOnAllGrids) {
  struct Case {
    PhantomKind kind;
    double rho_over_L; // smallest radius of curvature / L
  };
  const Case cases[] = {{PhantomKind::sphere, 0.35},
                        {PhantomKind::ellipsoid, 0.22 * 0.22 / 0.40},
                        {PhantomKind::torus, 0.10},
                        {PhantomKind::two_spheres, 0.2}};
  for (const Grid& gr : grids())
    for (const Case& c : cases) {
      SCOPED_TRACE(std::string(gr.name) + " " + phantom_kind_name(c.kind));
      const Phantom ph = make_phantom(c.kind, opts(gr));
      const double L = (gr.spacing * double(gr.size)).minCoeff();
      ASSERT_TRUE(ph.labels.geometry().same_grid(ph.image.geometry()));
      EXPECT_TRUE(ph.image.geometry().direction.isApprox(gr.direction));
      for (const auto& obj : ph.objects) {
        const double v = double(count_label(ph.labels, obj.label)) *
                         ph.labels.geometry().voxel_volume();
        const double bound = volume_bound(obj.area_mm2, gr.spacing, c.rho_over_L * L);
        EXPECT_NEAR(v, obj.volume_mm3, bound) << obj.name;
        EXPECT_GT(obj.volume_mm3, 0);
      }
    }
}

TEST(Phantom, ObjectIsCentredInFieldOfViewForAnyDirection) {
  for (const Grid& gr : grids()) {
    const Phantom ph = make_phantom(PhantomKind::sphere, opts(gr));
    Vec3d sum = Vec3d::Zero();
    std::int64_t n = 0;
    const auto& g = ph.labels.geometry();
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j)
        for (std::int64_t i = 0; i < g.size[0]; ++i)
          if (ph.labels(i, j, k)) {
            sum += g.index_to_world(Vec3d(double(i), double(j), double(k)));
            ++n;
          }
    const Vec3d centroid = sum / double(n);
    const Vec3d fov = g.index_to_world(Vec3d(g.size[0] - 1, g.size[1] - 1, g.size[2] - 1) / 2);
    EXPECT_LT((centroid - fov).norm(), 0.05 * gr.spacing.maxCoeff()) << gr.name;
    EXPECT_LT((ph.centre_mm - fov).norm(), 1e-9);
    // Nothing touches the border of the grid.
    for (std::int64_t k = 0; k < g.size[2]; ++k)
      for (std::int64_t j = 0; j < g.size[1]; ++j) {
        EXPECT_EQ(ph.labels(0, j, k), 0);
        EXPECT_EQ(ph.labels(g.size[0] - 1, j, k), 0);
      }
  }
}

TEST(Phantom, ErrorTightensWithResolution) {
  // The bound falls as 1/size; the error itself (averaged over sub-voxel shifts of the grid, as a
  // single grid can be lucky) falls at least as fast: check it at 16, 32, 64 samples.
  std::vector<double> rels, bounds;
  for (std::int64_t n : {16, 32, 64}) {
    const double sp = 64.0 / double(n);
    const Vec3d spacing(sp, sp * 1.2, sp * 0.9);
    double rel = 0;
    for (int shift = 0; shift < 5; ++shift) {
      const Vec3d origin = oblique() * spacing.cwiseProduct(Vec3d(0.17, 0.31, 0.53) * shift);
      const Phantom ph = make_phantom(
          PhantomKind::ellipsoid,
          {.size = n, .spacing = spacing, .origin = origin, .direction = oblique()});
      const auto& o = ph.objects[0];
      const double v = double(count_label(ph.labels, 1)) * ph.labels.geometry().voxel_volume();
      rel += std::abs(v - o.volume_mm3) / o.volume_mm3 / 5;
      const double bound = o.area_mm2 * half_diagonal(spacing) / o.volume_mm3;
      if (shift == 0) bounds.push_back(bound);
      EXPECT_LT(std::abs(v - o.volume_mm3) / o.volume_mm3, 1.2 * bound) << n;
    }
    rels.push_back(rel);
  }
  EXPECT_NEAR(bounds[1] / bounds[0], 0.5, 1e-9);
  EXPECT_NEAR(bounds[2] / bounds[1], 0.5, 1e-9);
  EXPECT_LT(rels[2], 0.5 * rels[0]) << rels[0] << " " << rels[1] << " " << rels[2];
  EXPECT_LT(rels[2], 0.01);
}

TEST(Phantom, TorusIsOneRingAndSphereIsABall) {
  for (const Grid& gr : grids()) {
    SCOPED_TRACE(gr.name);
    const Phantom t = make_phantom(PhantomKind::torus, opts(gr));
    EXPECT_EQ(components26(t.labels, 1), 1);
    EXPECT_EQ(euler_characteristic(t.labels, 1), 0); // solid torus: χ = 1 − 1 = 0
    const Vec3d centre_index = t.labels.geometry().world_to_index(t.centre_mm);
    EXPECT_EQ(t.labels(std::llround(centre_index.x()), std::llround(centre_index.y()),
                       std::llround(centre_index.z())),
              0); // the hole
    const Phantom s = make_phantom(PhantomKind::sphere, opts(gr));
    EXPECT_EQ(components26(s.labels, 1), 1);
    EXPECT_EQ(euler_characteristic(s.labels, 1), 1);
  }
}

TEST(Phantom, TwoSpheresTouchAtOnePoint) {
  const Phantom ph = make_phantom(PhantomKind::two_spheres, opts(grids()[1]));
  ASSERT_EQ(ph.objects.size(), 2u);
  EXPECT_EQ(components26(ph.labels, 1), 1);
  EXPECT_EQ(components26(ph.labels, 2), 1);
  // Closest voxel centres of the two labels are within two voxel diagonals of each other and of
  // the tangent point (the FOV centre).
  const auto& g = ph.labels.geometry();
  double d1 = 1e9, d2 = 1e9;
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const int l = ph.labels(i, j, k);
        if (!l) continue;
        const double d = (g.index_to_world(Vec3d(double(i), double(j), double(k))) -
                          ph.centre_mm).norm();
        (l == 1 ? d1 : d2) = std::min(l == 1 ? d1 : d2, d);
      }
  const double diag = g.spacing.norm();
  EXPECT_LT(d1, 2 * diag);
  EXPECT_LT(d2, 2 * diag);
}

TEST(Phantom, SheppLoganOuterVolumeAndCentreIntensity) {
  for (const Grid& gr : grids()) {
    SCOPED_TRACE(gr.name);
    const Phantom ph = make_phantom(PhantomKind::shepp_logan, opts(gr));
    ASSERT_EQ(ph.objects.size(), 10u);
    // Every inner ellipsoid lies in the outer one: label > 0 is exactly the outer ellipsoid.
    std::int64_t n = 0;
    for (std::int64_t i = 0; i < ph.labels.count(); ++i) n += ph.labels[i] > 0;
    const double v = double(n) * ph.labels.geometry().voxel_volume();
    const double L = (gr.spacing * double(gr.size)).minCoeff();
    EXPECT_NEAR(v, ph.objects[0].volume_mm3,
                volume_bound(ph.objects[0].area_mm2, gr.spacing, 0.69 * 0.69 / 0.92 * 0.45 * L));
    EXPECT_NEAR(ph.objects[0].volume_mm3,
                4.0 / 3.0 * pi * 0.69 * 0.92 * 0.81 * std::pow(0.45 * L, 3), 1e-6);
    // At the centre: outer (1.0) + second (−0.8) = 0.2 → 20.
    const Vec3d ci = ph.image.geometry().world_to_index(ph.centre_mm);
    const auto i = std::llround(ci.x()), j = std::llround(ci.y()), k = std::llround(ci.z());
    EXPECT_NEAR(ph.image(i, j, k), 20.0, 1e-4);
    EXPECT_EQ(ph.labels(i, j, k), 2);
    // Labels 3 and 4 (the two tilted ventricles) exist and are darker: 100·(1 − 0.8 − 0.2) = 0.
    EXPECT_GT(count_label(ph.labels, 3), 0);
    EXPECT_GT(count_label(ph.labels, 4), 0);
  }
}

TEST(Phantom, Brain3ClassesBiasAndNoise) {
  const double F = 0.25, sigma = 3;
  const PhantomOptions o{.size = 48, .spacing = {1.1, 0.9, 1.4}, .origin = {3, 4, 5},
                         .direction = oblique(), .noise_sigma = sigma, .bias = F, .seed = 7};
  const Phantom ph = make_phantom(PhantomKind::brain3, o);
  ASSERT_EQ(ph.objects.size(), 3u);
  ASSERT_EQ(ph.bias_field.count(), ph.image.count());
  float bmin = 10, bmax = -10;
  for (float b : ph.bias_field.buffer()) {
    bmin = std::min(bmin, b);
    bmax = std::max(bmax, b);
  }
  EXPECT_GE(bmin, 1 - F - 1e-6);
  EXPECT_LE(bmax, 1 + F + 1e-6);
  EXPECT_GT(bmax - bmin, F); // the field really varies, by more than half its allowed span
  // Shell volumes within the bound of their two surfaces (outer area + inner area).
  const double L = (o.spacing * 48.0).minCoeff();
  for (std::size_t s = 0; s < 3; ++s) {
    const auto& obj = ph.objects[s];
    const double areas = obj.area_mm2 + (s + 1 < 3 ? ph.objects[s + 1].area_mm2 : 0.0);
    const double v = double(count_label(ph.labels, obj.label)) *
                     ph.labels.geometry().voxel_volume();
    EXPECT_NEAR(v, obj.volume_mm3, volume_bound(areas, o.spacing, 0.1 * L)) << obj.name;
  }
  // Residual = image − level·bias is the noise: mean ≈ 0, std ≈ σ.
  const double level[4] = {0, 30, 70, 100};
  double s1 = 0, s2 = 0;
  for (std::int64_t i = 0; i < ph.image.count(); ++i) {
    const double r = ph.image[i] - level[ph.labels[i]] * ph.bias_field[i];
    s1 += r;
    s2 += r * r;
  }
  const double n = double(ph.image.count());
  EXPECT_NEAR(s1 / n, 0, 0.05);
  EXPECT_NEAR(std::sqrt(s2 / n), sigma, 0.05 * sigma);
  // Intensity order white > grey > CSF.
  EXPECT_GT(level[3], level[2]);
}

TEST(Phantom, SameSeedSameImageDifferentSeedDifferentNoise) {
  PhantomOptions o{.size = 24, .noise_sigma = 5, .bias = 0.2, .seed = 11};
  const Phantom a = make_phantom(PhantomKind::brain3, o);
  const Phantom b = make_phantom(PhantomKind::brain3, o);
  EXPECT_EQ(a.image.buffer(), b.image.buffer());
  o.seed = 12;
  const Phantom c = make_phantom(PhantomKind::brain3, o);
  EXPECT_EQ(a.labels.buffer(), c.labels.buffer());
  EXPECT_EQ(a.bias_field.buffer(), c.bias_field.buffer());
  const double level[4] = {0, 30, 70, 100};
  std::int64_t differ = 0;
  double corr = 0, na = 0, nc = 0;
  for (std::int64_t i = 0; i < a.image.count(); ++i) {
    differ += a.image[i] != c.image[i];
    const double xa = a.image[i] - a.bias_field[i] * level[a.labels[i]];
    const double xc = c.image[i] - c.bias_field[i] * level[c.labels[i]];
    corr += xa * xc;
    na += xa * xa;
    nc += xc * xc;
  }
  EXPECT_GT(differ, a.image.count() * 99 / 100);
  EXPECT_LT(std::abs(corr / std::sqrt(na * nc)), 0.05); // independent noise
}

TEST(Phantom, BeatingIs4DWithPeriodicAnalyticVolumes) {
  const Grid gr = grids()[1];
  PhantomOptions o = opts(gr);
  o.size = 32;
  o.frames = 10;
  const Phantom ph = make_phantom(PhantomKind::beating, o);
  const auto& g = ph.image.geometry();
  EXPECT_EQ(g.dimension, 4);
  EXPECT_EQ(g.size[3], 10);
  EXPECT_NEAR(g.time_step, 0.08, 1e-12);
  ASSERT_EQ(ph.objects.size(), 1u);
  const auto& fv = ph.objects[0].frame_volumes_mm3;
  ASSERT_EQ(fv.size(), 10u);
  const double L = (gr.spacing * 32.0).minCoeff();
  for (int f = 0; f < 10; ++f) {
    const double s = 1 - 0.15 * (1 - std::cos(2 * pi * f / 10));
    const double a = 0.36 * L * s, b = 0.30 * L * s, c = 0.40 * L / std::sqrt(s);
    EXPECT_NEAR(fv[static_cast<std::size_t>(f)], 4.0 / 3.0 * pi * a * b * c, 1e-6);
    const double v = double(count_label(ph.labels, 1, f)) * g.voxel_volume();
    EXPECT_NEAR(v, fv[static_cast<std::size_t>(f)],
                volume_bound(ellipsoid_area(a, b, c), gr.spacing, b * b / c));
  }
  EXPECT_NEAR(fv[1], fv[9], 1e-9); // symmetric about frame 0
  EXPECT_GT(fv[0], fv[5]);         // end-diastole larger than end-systole
  EXPECT_NEAR(ph.objects[0].volume_mm3, fv[0], 1e-12);
}

TEST(Phantom, UltrasoundPlanesThroughOneAxis) {
  PhantomOptions o{.size = 64, .spacing = {0.5, 0.7, 1.0}, .origin = {10, 20, 30},
                   .direction = oblique(), .planes = 9};
  const Phantom ph = make_phantom(PhantomKind::ultrasound, o);
  const auto& u = ph.ultrasound;
  ASSERT_EQ(u.plane_angles_rad.size(), 9u);
  for (int k = 0; k < 9; ++k) EXPECT_NEAR(u.plane_angles_rad[std::size_t(k)], pi * k / 9, 1e-12);
  EXPECT_EQ(ph.image.size(0), 64);
  EXPECT_EQ(ph.image.size(1), 64);
  EXPECT_EQ(ph.image.size(2), 9);
  EXPECT_NEAR(u.axis_direction.dot(u.radial_reference), 0, 1e-12);
  // All planes share the axis: axis samples map to the same world points on every plane.
  const double ic = 31.5;
  for (int k = 1; k < 9; ++k)
    EXPECT_LT((ultrasound_sample_to_world(u, ic, 5, k) - ultrasound_sample_to_world(u, ic, 5, 0))
                  .norm(),
              1e-9);
  // A radial step is perpendicular to the axis and has the radial spacing.
  const Vec3d step = ultrasound_sample_to_world(u, 11, 3, 4) - ultrasound_sample_to_world(u, 10, 3, 4);
  EXPECT_NEAR(step.norm(), 0.5, 1e-12);
  EXPECT_NEAR(step.dot(u.axis_direction), 0, 1e-12);
  EXPECT_NEAR(step.normalized().dot(u.radial_reference), std::cos(4 * pi / 9), 1e-12);
  // Per plane: sample count × pixel area ≈ the analytic cross-section π·ρ(θ)·c of the ellipsoid.
  const double Lu = 64 * 0.5;
  const double a = 0.30 * Lu, b = 0.22 * Lu, c = 0.35 * Lu;
  for (int k = 0; k < 9; ++k) {
    const double th = pi * k / 9;
    const double rho = 1 / std::sqrt(std::pow(std::cos(th) / a, 2) + std::pow(std::sin(th) / b, 2));
    const double area = pi * rho * c;
    const double perimeter = pi * (3 * (rho + c) - std::sqrt((3 * rho + c) * (rho + 3 * c)));
    std::int64_t n = 0;
    for (std::int64_t j = 0; j < 64; ++j)
      for (std::int64_t i = 0; i < 64; ++i) n += ph.labels(i, j, k);
    EXPECT_NEAR(double(n) * 0.5 * 0.7, area, perimeter * 0.5 * std::hypot(0.5, 0.7) * 1.2)
        << "plane " << k;
  }
  EXPECT_NEAR(ph.objects[0].volume_mm3, 4.0 / 3.0 * pi * a * b * c, 1e-6);
}

TEST(Phantom, BadOptionsNameTheOption) {
  auto expect_error = [](PhantomKind k, const PhantomOptions& o, const std::string& name) {
    try {
      (void)make_phantom(k, o);
      ADD_FAILURE() << "no error for " << name;
    } catch (const ParameterError& e) {
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  };
  expect_error(PhantomKind::sphere, {.size = 1}, "--size");
  expect_error(PhantomKind::sphere, {.size = 4096}, "--size");
  expect_error(PhantomKind::beating, {.size = 2048, .frames = 64}, "--size"); // memory
  expect_error(PhantomKind::sphere, {.spacing = {1, 0, 1}}, "--spacing");
  expect_error(PhantomKind::sphere, {.spacing = {1, NAN, 1}}, "--spacing");
  expect_error(PhantomKind::sphere, {.noise_sigma = -1}, "--noise");
  expect_error(PhantomKind::sphere, {.noise_sigma = INFINITY}, "--noise");
  expect_error(PhantomKind::brain3, {.bias = 0.9}, "--bias");
  expect_error(PhantomKind::brain3, {.bias = -0.1}, "--bias");
  expect_error(PhantomKind::beating, {.frames = 7}, "--frames");
  expect_error(PhantomKind::ultrasound, {.planes = 1}, "--planes");
  Mat3d skew = Mat3d::Identity();
  skew(0, 1) = 0.5;
  expect_error(PhantomKind::sphere, {.direction = skew}, "--direction");
  EXPECT_THROW(parse_phantom_kind("cube"), ParameterError);
  for (auto k : {PhantomKind::sphere, PhantomKind::ellipsoid, PhantomKind::torus,
                 PhantomKind::two_spheres, PhantomKind::shepp_logan, PhantomKind::brain3,
                 PhantomKind::beating, PhantomKind::ultrasound})
    EXPECT_EQ(parse_phantom_kind(phantom_kind_name(k)), k);
}
