#include "anatomesh/image/phantom.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <numbers>
#include <string>

#include <unistd.h>

namespace anatomesh {

namespace {

constexpr double pi = std::numbers::pi;

// ---------------------------------------------------------------- quadrature

struct GaussLegendre {
  std::vector<double> x, w; // nodes and weights on [-1, 1]
};

GaussLegendre gauss_legendre(int n) {
  GaussLegendre g;
  g.x.resize(static_cast<std::size_t>(n));
  g.w.resize(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    double z = std::cos(pi * (i + 0.75) / (n + 0.5));
    double dp = 0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = z;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2.0 * k - 1) * z * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (z * p1 - p0) / (z * z - 1);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-15) break;
    }
    g.x[static_cast<std::size_t>(i)] = z;
    g.w[static_cast<std::size_t>(i)] = 2.0 / ((1 - z * z) * dp * dp);
  }
  return g;
}

/// Area and enclosed volume of a closed parametric surface r(θ, φ), θ ∈ [0, π], φ ∈ [0, 2π),
/// oriented outward (r_θ × r_φ points out): Gauss–Legendre in θ, trapezoid (spectral for periodic
/// integrands) in φ; derivatives by central differences.
struct AreaVolume {
  double area = 0, volume = 0;
};
AreaVolume integrate_surface(const std::function<Vec3d(double, double)>& r, int nt = 128,
                             int np = 256) {
  static const GaussLegendre gl = gauss_legendre(128);
  const GaussLegendre g = nt == 128 ? gl : gauss_legendre(nt);
  const double h = 1e-6;
  AreaVolume out;
  for (int i = 0; i < nt; ++i) {
    const double th = 0.5 * pi * (g.x[static_cast<std::size_t>(i)] + 1);
    const double wt = 0.5 * pi * g.w[static_cast<std::size_t>(i)];
    for (int j = 0; j < np; ++j) {
      const double ph = 2 * pi * j / np;
      const Vec3d rt = (r(th + h, ph) - r(th - h, ph)) / (2 * h);
      const Vec3d rp = (r(th, ph + h) - r(th, ph - h)) / (2 * h);
      const Vec3d n = rt.cross(rp);
      const double w = wt * 2 * pi / np;
      out.area += w * n.norm();
      out.volume += w * r(th, ph).dot(n) / 3.0;
    }
  }
  return out;
}

// ---------------------------------------------------------------- noise

std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// Standard normal deviate for (seed, n): Box–Muller on two hashed uniforms.
double gaussian(std::uint64_t seed, std::uint64_t n) {
  const std::uint64_t a = splitmix64(seed * 0xD1B54A32D192ED03ull ^ splitmix64(2 * n));
  const std::uint64_t b = splitmix64(a ^ splitmix64(2 * n + 1));
  const double u1 = (static_cast<double>(a >> 11) + 0.5) * 0x1.0p-53;
  const double u2 = static_cast<double>(b >> 11) * 0x1.0p-53;
  return std::sqrt(-2 * std::log(u1)) * std::cos(2 * pi * u2);
}

// ---------------------------------------------------------------- options

void validate(PhantomKind kind, const PhantomOptions& o) {
  auto bad = [](const std::string& m) { throw ParameterError(m); };
  if (o.size < 2 || o.size > 2048)
    bad("--size: " + std::to_string(o.size) + " is out of range (allowed 2..2048)");
  for (int a = 0; a < 3; ++a)
    if (!(o.spacing[a] > 0) || !std::isfinite(o.spacing[a]) || o.spacing[a] > 1e6)
      bad("--spacing: every component must be positive and finite (got " +
          error_number(o.spacing[a]) + ")");
  if (!o.origin.allFinite()) bad("--origin: must be finite");
  if (!o.direction.allFinite() ||
      !(o.direction.transpose() * o.direction).isApprox(Mat3d::Identity(), 1e-6))
    bad("--direction: must be an orthonormal 3x3 matrix");
  // (the samples are floats: a larger sigma would also make some of them infinite)
  if (!(o.noise_sigma >= 0 && o.noise_sigma <= 1e6))
    bad("--noise: must be in [0, 1e6] intensity units (got " + error_number(o.noise_sigma) + ")");
  if (!(o.bias >= 0 && o.bias < 0.9))
    bad("--bias: " + error_number(o.bias) + " is out of range (allowed 0 <= F < 0.9)");
  if (kind == PhantomKind::beating && (o.frames < 8 || o.frames > 1024))
    bad("--frames: " + std::to_string(o.frames) + " is out of range (allowed 8..1024)");
  if (kind == PhantomKind::ultrasound && (o.planes < 2 || o.planes > 3600))
    bad("--planes: " + std::to_string(o.planes) + " is out of range (allowed 2..3600)");
  // Memory: image (f32) + labels (u8) [+ bias f32], for every frame / plane.
  const double n = static_cast<double>(o.size);
  double samples = n * n * n;
  if (kind == PhantomKind::beating) samples *= o.frames;
  if (kind == PhantomKind::ultrasound) samples = n * n * o.planes;
  const double bytes = samples * (kind == PhantomKind::brain3 ? 9.0 : 5.0);
  const long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGE_SIZE);
  const double phys = pages > 0 && page > 0 ? static_cast<double>(pages) * page : 8e9;
  if (bytes > 0.5 * phys)
    bad("--size: " + std::to_string(o.size) + " needs " +
        std::to_string(static_cast<long long>(bytes / (1 << 20))) +
        " MiB, more than half of this machine's memory (" +
        std::to_string(static_cast<long long>(phys / (1 << 20))) + " MiB)");
}

ImageGeometry cube_geometry(const PhantomOptions& o) {
  ImageGeometry g;
  g.dimension = 3;
  g.size = {o.size, o.size, o.size, 1};
  g.spacing = o.spacing;
  g.origin = o.origin;
  g.direction = o.direction;
  return g;
}

Vec3d fov_centre(const ImageGeometry& g) {
  return g.index_to_world(Vec3d((g.size[0] - 1) / 2.0, (g.size[1] - 1) / 2.0,
                                (g.size[2] - 1) / 2.0));
}

double fov_extent(const ImageGeometry& g) {
  return std::min({g.size[0] * g.spacing[0], g.size[1] * g.spacing[1], g.size[2] * g.spacing[2]});
}

/// Fills labels (and an intensity) of every voxel of frame t from f(world − centre).
/// f returns {label, intensity}.
template <class F>
void sample(Phantom& ph, std::int64_t t, const Vec3d& centre, F&& f) {
  const ImageGeometry& g = ph.image.geometry();
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  const Mat3d m = g.index_to_world_matrix();
  parallel_for(0, nz * ny, 16, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r) {
      const std::int64_t k = r / ny, j = r % ny;
      for (std::int64_t i = 0; i < nx; ++i) {
        const Vec3d q = g.origin + m * Vec3d(double(i), double(j), double(k)) - centre;
        const auto [label, value] = f(q);
        const std::int64_t off = g.offset(i, j, k, t);
        ph.labels[off] = static_cast<std::uint8_t>(label);
        ph.image[off] = static_cast<float>(value);
      }
    }
  });
}

void add_noise(Phantom& ph, const PhantomOptions& o) {
  if (o.noise_sigma <= 0) return;
  float* d = ph.image.data();
  parallel_for(0, ph.image.count(), 1 << 16, [&](std::int64_t a, std::int64_t b) {
    for (std::int64_t n = a; n < b; ++n)
      d[n] += static_cast<float>(o.noise_sigma * gaussian(o.seed, static_cast<std::uint64_t>(n)));
  });
}

PhantomObject ellipsoid_object(const std::string& name, int label, double a, double b,
                               double c) {
  return {name, label, 4.0 / 3.0 * pi * a * b * c, ellipsoid_area(a, b, c), {}};
}

bool in_ellipsoid(const Vec3d& q, double a, double b, double c) {
  const double x = q.x() / a, y = q.y() / b, z = q.z() / c;
  return x * x + y * y + z * z < 1.0;
}

// ---------------------------------------------------------------- brain3 shape

/// Relative radius of the brain3 blob in unit direction u: 1 + p(u), |p| ≤ 0.15.
double blob_radius(const Vec3d& u) {
  return 1.0 + 0.06 * u.x() + 0.05 * 0.5 * (3 * u.z() * u.z() - 1) + 0.04 * 2 * u.x() * u.y();
}

Vec3d sphere_dir(double th, double ph) {
  return {std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)};
}

/// Smooth gain g(q) in [−1, 1] (q in units of L, centred).
double gain_shape(const Vec3d& u) {
  return 0.5 * std::sin(2.2 * u.x() + 0.4) * std::cos(1.7 * u.y() - 0.3) +
         0.5 * std::sin(1.9 * u.z() + 1.9 * u.x() * 0.5 + 0.7);
}

// ---------------------------------------------------------------- Shepp–Logan

struct SlEllipsoid {
  double A, a, b, c, x0, y0, z0, phi, theta, psi;
};
// 3D modified Shepp–Logan (Toft's contrasts), the table of Schabel's phantom3d.
constexpr std::array<SlEllipsoid, 10> shepp_logan_table{{
    {1.0, .6900, .920, .810, 0, 0, 0, 0, 0, 0},
    {-.8, .6624, .874, .780, 0, -.0184, 0, 0, 0, 0},
    {-.2, .1100, .310, .220, .22, 0, 0, -18, 0, 10},
    {-.2, .1600, .410, .280, -.22, 0, 0, 18, 0, 10},
    {.1, .2100, .250, .410, 0, .35, -.15, 0, 0, 0},
    {.1, .0460, .046, .050, 0, .1, .25, 0, 0, 0},
    {.1, .0460, .046, .050, 0, -.1, .25, 0, 0, 0},
    {.1, .0460, .023, .050, -.08, -.605, 0, 0, 0, 0},
    {.1, .0230, .023, .020, 0, -.606, 0, 0, 0, 0},
    {.1, .0230, .046, .020, .06, -.605, 0, 0, 0, 0},
}};

Mat3d euler_zxz(double phi_deg, double theta_deg, double psi_deg) {
  const double ph = phi_deg * pi / 180, th = theta_deg * pi / 180, ps = psi_deg * pi / 180;
  const double cph = std::cos(ph), sph = std::sin(ph), cth = std::cos(th), sth = std::sin(th),
               cps = std::cos(ps), sps = std::sin(ps);
  Mat3d m;
  m << cps * cph - cth * sph * sps, cps * sph + cth * cph * sps, sps * sth,
      -sps * cph - cth * sph * cps, -sps * sph + cth * cph * cps, cps * sth, sth * sph,
      -sth * cph, cth;
  return m;
}

} // namespace

// ---------------------------------------------------------------- public

PhantomKind parse_phantom_kind(const std::string& n) {
  if (n == "sphere") return PhantomKind::sphere;
  if (n == "ellipsoid") return PhantomKind::ellipsoid;
  if (n == "torus") return PhantomKind::torus;
  if (n == "two-spheres" || n == "two_spheres") return PhantomKind::two_spheres;
  if (n == "shepp-logan" || n == "shepp_logan") return PhantomKind::shepp_logan;
  if (n == "brain3") return PhantomKind::brain3;
  if (n == "beating") return PhantomKind::beating;
  if (n == "ultrasound") return PhantomKind::ultrasound;
  throw ParameterError("KIND: unknown phantom '" + n +
                       "' (allowed: sphere, ellipsoid, torus, two-spheres, shepp-logan, brain3, "
                       "beating, ultrasound)");
}

std::string phantom_kind_name(PhantomKind k) {
  switch (k) {
  case PhantomKind::sphere: return "sphere";
  case PhantomKind::ellipsoid: return "ellipsoid";
  case PhantomKind::torus: return "torus";
  case PhantomKind::two_spheres: return "two-spheres";
  case PhantomKind::shepp_logan: return "shepp-logan";
  case PhantomKind::brain3: return "brain3";
  case PhantomKind::beating: return "beating";
  case PhantomKind::ultrasound: return "ultrasound";
  }
  return "?";
}

double ellipsoid_area(double a, double b, double c) {
  return integrate_surface([&](double th, double ph) {
           return Vec3d(a * std::sin(th) * std::cos(ph), b * std::sin(th) * std::sin(ph),
                        c * std::cos(th));
         }).area;
}

Vec3d ultrasound_sample_to_world(const Phantom::UltrasoundGeometry& g, double i, double j,
                                 int plane) {
  const double th = g.plane_angles_rad.at(static_cast<std::size_t>(plane));
  const Vec3d ax = g.axis_direction.normalized();
  const Vec3d e1 = g.radial_reference.normalized();
  const Vec3d e2 = ax.cross(e1);
  const Vec3d u = std::cos(th) * e1 + std::sin(th) * e2;
  return g.axis_point + (j - (g.axial_samples - 1) / 2.0) * g.axial_spacing_mm * ax +
         (i - (g.radial_samples - 1) / 2.0) * g.radial_spacing_mm * u;
}

Phantom make_phantom(PhantomKind kind, const PhantomOptions& o) {
  validate(kind, o);
  Phantom ph;
  ImageGeometry g = cube_geometry(o);
  if (kind == PhantomKind::beating) {
    g.dimension = 4;
    g.size[3] = o.frames;
    g.time_step = 0.8 / o.frames;
  }
  const Vec3d c = fov_centre(g);
  const double L = fov_extent(g);
  ph.centre_mm = c;

  if (kind == PhantomKind::ultrasound) {
    auto& u = ph.ultrasound;
    u.axis_point = c;
    u.axis_direction = o.direction.col(2);
    u.radial_reference = o.direction.col(0);
    u.radial_spacing_mm = o.spacing[0];
    u.axial_spacing_mm = o.spacing[1];
    u.radial_samples = o.size;
    u.axial_samples = o.size;
    for (int k = 0; k < o.planes; ++k) u.plane_angles_rad.push_back(pi * k / o.planes);
    // A Cartesian-looking container: x = radial sample, y = axial sample, z = plane.
    g.size = {o.size, o.size, o.planes, 1};
    g.spacing = Vec3d(o.spacing[0], o.spacing[1], 1.0);
    const double Lu = std::min(o.size * o.spacing[0], o.size * o.spacing[1]);
    const double a = 0.30 * Lu, b = 0.22 * Lu, cc = 0.35 * Lu;
    // Ellipsoid semi-axes along (radial_reference, axis × reference, axis).
    const Vec3d e1 = u.radial_reference, e3 = u.axis_direction, e2 = e3.cross(e1);
    ph.image = Image<float>(g);
    ph.labels = Image<std::uint8_t>(g);
    parallel_for(0, o.planes * o.size, 8, [&](std::int64_t r0, std::int64_t r1) {
      for (std::int64_t r = r0; r < r1; ++r) {
        const int k = static_cast<int>(r / o.size);
        const std::int64_t j = r % o.size;
        for (std::int64_t i = 0; i < o.size; ++i) {
          const Vec3d q = ultrasound_sample_to_world(u, double(i), double(j), k) - c;
          const bool in = in_ellipsoid(Vec3d(q.dot(e1), q.dot(e2), q.dot(e3)), a, b, cc);
          ph.labels(i, j, k) = in ? 1 : 0;
          ph.image(i, j, k) = in ? 20.0f : 80.0f; // dark blood pool in bright tissue
        }
      }
    });
    ph.objects.push_back(ellipsoid_object("cavity", 1, a, b, cc));
    add_noise(ph, o);
    return ph;
  }

  ph.image = Image<float>(g);
  ph.labels = Image<std::uint8_t>(g);
  using LV = std::pair<int, double>;

  switch (kind) {
  case PhantomKind::sphere: {
    const double r = 0.35 * L;
    sample(ph, 0, c, [&](const Vec3d& q) {
      return q.squaredNorm() < r * r ? LV{1, 100.0} : LV{0, 0.0};
    });
    ph.objects.push_back({"sphere", 1, 4.0 / 3.0 * pi * r * r * r, 4 * pi * r * r, {}});
    break;
  }
  case PhantomKind::ellipsoid: {
    const double a = 0.40 * L, b = 0.30 * L, cc = 0.22 * L;
    sample(ph, 0, c, [&](const Vec3d& q) {
      return in_ellipsoid(q, a, b, cc) ? LV{1, 100.0} : LV{0, 0.0};
    });
    ph.objects.push_back(ellipsoid_object("ellipsoid", 1, a, b, cc));
    break;
  }
  case PhantomKind::torus: {
    const double R = 0.25 * L, r = 0.10 * L;
    sample(ph, 0, c, [&](const Vec3d& q) {
      const double d = std::hypot(q.x(), q.y()) - R;
      return d * d + q.z() * q.z() < r * r ? LV{1, 100.0} : LV{0, 0.0};
    });
    ph.objects.push_back({"torus", 1, 2 * pi * pi * R * r * r, 4 * pi * pi * R * r, {}});
    break;
  }
  case PhantomKind::two_spheres: {
    const double r = 0.2 * L;
    const Vec3d c1(-r, 0, 0), c2(r, 0, 0);
    sample(ph, 0, c, [&](const Vec3d& q) {
      if ((q - c1).squaredNorm() < r * r) return LV{1, 100.0};
      if ((q - c2).squaredNorm() < r * r) return LV{2, 100.0};
      return LV{0, 0.0};
    });
    const double v = 4.0 / 3.0 * pi * r * r * r, a = 4 * pi * r * r;
    ph.objects.push_back({"sphere-1", 1, v, a, {}});
    ph.objects.push_back({"sphere-2", 2, v, a, {}});
    break;
  }
  case PhantomKind::shepp_logan: {
    const double s = 0.45 * L;
    std::array<Mat3d, 10> rot;
    for (std::size_t e = 0; e < 10; ++e) {
      const auto& t = shepp_logan_table[e];
      rot[e] = euler_zxz(t.phi, t.theta, t.psi);
      ph.objects.push_back(ellipsoid_object("ellipsoid-" + std::to_string(e + 1),
                                            static_cast<int>(e + 1), t.a * s, t.b * s, t.c * s));
    }
    sample(ph, 0, c, [&](const Vec3d& q) {
      const Vec3d x = q / s;
      int label = 0;
      double v = 0;
      for (std::size_t e = 0; e < 10; ++e) {
        const auto& t = shepp_logan_table[e];
        const Vec3d p = rot[e] * x - Vec3d(t.x0, t.y0, t.z0);
        if (in_ellipsoid(p, t.a, t.b, t.c)) {
          label = static_cast<int>(e + 1);
          v += t.A;
        }
      }
      return LV{label, 100.0 * v};
    });
    break;
  }
  case PhantomKind::brain3: {
    const std::array<double, 3> scale{0.36 * L, 0.31 * L, 0.24 * L}; // CSF, grey, white
    const std::array<double, 4> level{0.0, 30.0, 70.0, 100.0};
    ph.bias_field = Image<float>(g, 1.0f);
    std::array<AreaVolume, 3> av;
    for (std::size_t s = 0; s < 3; ++s)
      av[s] = integrate_surface([&](double th, double phh) {
        const Vec3d u = sphere_dir(th, phh);
        return Vec3d(scale[s] * blob_radius(u) * u);
      });
    const ImageGeometry& gg = ph.image.geometry();
    const Mat3d m = gg.index_to_world_matrix();
    parallel_for(0, gg.size[2] * gg.size[1], 16, [&](std::int64_t r0, std::int64_t r1) {
      for (std::int64_t r = r0; r < r1; ++r) {
        const std::int64_t k = r / gg.size[1], j = r % gg.size[1];
        for (std::int64_t i = 0; i < gg.size[0]; ++i) {
          const Vec3d q = gg.origin + m * Vec3d(double(i), double(j), double(k)) - c;
          const double d = q.norm();
          const double rr = d > 0 ? blob_radius(q / d) : 1.0;
          int label = 0;
          for (int s = 0; s < 3; ++s)
            if (d < scale[static_cast<std::size_t>(s)] * rr) label = s + 1;
          const double gain = 1.0 + o.bias * gain_shape(q / scale[0]);
          const std::int64_t off = gg.offset(i, j, k);
          ph.labels[off] = static_cast<std::uint8_t>(label);
          ph.bias_field[off] = static_cast<float>(gain);
          ph.image[off] = static_cast<float>(level[static_cast<std::size_t>(label)] * gain);
        }
      }
    });
    const char* names[3] = {"csf", "grey", "white"};
    for (std::size_t s = 0; s < 3; ++s) {
      const double inner = s + 1 < 3 ? av[s + 1].volume : 0.0;
      ph.objects.push_back({names[s], static_cast<int>(s + 1), av[s].volume - inner,
                            av[s].area, {}});
    }
    break;
  }
  case PhantomKind::beating: {
    const double a0 = 0.36 * L, b0 = 0.30 * L, c0 = 0.40 * L;
    PhantomObject obj{"ventricle", 1, 0, 0, {}};
    for (int f = 0; f < o.frames; ++f) {
      const double s = 1 - 0.15 * (1 - std::cos(2 * pi * f / o.frames));
      const double a = a0 * s, b = b0 * s, cc = c0 / std::sqrt(s);
      sample(ph, f, c, [&](const Vec3d& q) {
        return in_ellipsoid(q, a, b, cc) ? LV{1, 100.0} : LV{0, 0.0};
      });
      const PhantomObject e = ellipsoid_object("", 1, a, b, cc);
      obj.frame_volumes_mm3.push_back(e.volume_mm3);
      if (f == 0) {
        obj.volume_mm3 = e.volume_mm3;
        obj.area_mm2 = e.area_mm2;
      }
    }
    ph.objects.push_back(obj);
    break;
  }
  case PhantomKind::ultrasound: break; // handled above
  }
  add_noise(ph, o);
  return ph;
}

} // namespace anatomesh
