#pragma once
/// \file
/// Synthetic images with exact ground truth, for tests, demos and benchmarks.
///
/// Every phantom is defined analytically in world millimetres, sampled on a grid given by
/// `PhantomOptions` (size, spacing, origin, direction), with its label map computed per voxel
/// centre from the same analytic inside-test. The analytic volume and area of each object are
/// returned so that discretisation errors can be measured.
///
/// Placement: every object is defined in world axes (LPS mm) around the world centre of the field
/// of view, `origin + D·diag(spacing)·(size−1)/2`, and scaled to the smallest physical extent
/// L = min_a(size·spacing_a), so that it fits inside the grid for any direction matrix (oblique or
/// left-handed). Labels are the analytic inside-test evaluated at each voxel centre, so for a
/// closed object of area A the voxel-count volume obeys |N·v − V| ≲ A·h, h = half the voxel
/// diagonal (the misclassified region lies in a one-sided shell of width h around the surface).
///
/// Kinds (labels in brackets):
///  - sphere [1]: radius 0.35 L.   ellipsoid [1]: semi-axes (0.40, 0.30, 0.22) L along world x, y, z.
///  - torus [1]: genus 1, axis world z, major radius 0.25 L, minor radius 0.10 L.
///  - two-spheres [1, 2]: radius 0.2 L, centres ±0.2 L along world x, tangent at the centre.
///  - shepp-logan [1..10]: the 3D modified Shepp–Logan table (Toft 1996 intensities, as in
///    Schabel's phantom3d), unit cube scaled by 0.45 L; label = the last ellipsoid of the table
///    that contains the voxel; intensity = 100 × the sum of the contrasts of all containing ones.
///  - brain3 [1 CSF, 2 grey, 3 white]: three nested smooth star-shaped blobs (the same
///    low-order harmonic shape at scales 0.36, 0.31, 0.24 L: about 36 / 34 / 30 % of the
///    brain volume); intensities 30 / 70 / 100 (a T1-like
///    grey/white contrast of 1.43, so that a ±25 % bias makes the classes overlap), times a
///    smooth gain 1 + F·g(x / R_csf), |g| ≤ 1 (it spans most of ±F inside the brain), plus Gaussian
///    noise. Volumes are those of the shells.
///  - beating [1]: 4D; frame f of `frames` is an ellipsoid with semi-axes
///    (0.36, 0.30, 0.40) L · (s(f), s(f), 1/√s(f)), s(f) = 1 − 0.15 (1 − cos(2π f / frames)), over
///    one period; time_step = 0.8 s / frames. Per-frame analytic volumes in `frame_volumes_mm3`.
///  - ultrasound [1]: the cylindrical geometry of 3D ultrasound (seed 000): `planes` image
///    planes through one common axis (world direction column 2 of D, through the centre) at
///    angles k·π/planes. The image is (size radial samples) × (size axial samples) × planes;
///    its ImageGeometry is *not* Cartesian: map samples with `ultrasound_sample_to_world`. The
///    object is an ellipsoid (semi-axes 0.30, 0.22, 0.35 L) centred on the axis.
///
/// Noise is a counter-based Gaussian (hash of seed and voxel index), so images are identical for
/// any thread count and differ between seeds.

#include "anatomesh/image/image.hpp"

#include <cstdint>
#include <string>
#include <vector>

namespace anatomesh {

enum class PhantomKind { sphere, ellipsoid, torus, two_spheres, shepp_logan, brain3, beating, ultrasound };
PhantomKind parse_phantom_kind(const std::string& name); ///< "sphere", "two-spheres", ...
std::string phantom_kind_name(PhantomKind k);

struct PhantomOptions {
  std::int64_t size = 64;             ///< samples per axis (cube); 2..2048
  Vec3d spacing{1.0, 1.0, 1.0};       ///< mm, > 0
  Vec3d origin{0.0, 0.0, 0.0};        ///< mm; the object is centred in the field of view
  Mat3d direction = Mat3d::Identity();
  double noise_sigma = 0.0;           ///< Gaussian noise, in intensity units (objects are ~100)
  double bias = 0.0;                  ///< brain3: multiplicative smooth bias of ±bias (0..0.9)
  std::uint64_t seed = 1;
  int frames = 8;                     ///< beating: frames (≥ 8)
  int planes = 32;                    ///< ultrasound: image planes through the common axis
};

struct PhantomObject {
  std::string name;
  int label = 1;
  double volume_mm3 = 0; ///< analytic (for 4D: of frame 0; see `frame_volumes_mm3`)
  double area_mm2 = 0;   ///< analytic surface area
  std::vector<double> frame_volumes_mm3; ///< beating: per frame
};

struct Phantom {
  Image<float> image;          ///< intensities
  Image<std::uint8_t> labels;  ///< exact per-voxel labels (0 = background)
  std::vector<PhantomObject> objects;
  Image<float> bias_field;     ///< brain3: the multiplicative gain actually applied (else empty)
  /// ultrasound: each plane's world axis and angle, so later code maps planes to world space.
  struct UltrasoundGeometry {
    Vec3d axis_point{0, 0, 0}, axis_direction{0, 0, 1};
    std::vector<double> plane_angles_rad;
    double radial_spacing_mm = 1, axial_spacing_mm = 1;
    /// World direction of the radial axis of the plane at angle 0 (unit, ⟂ axis_direction);
    /// the plane at angle θ has radial direction cos θ·radial_reference + sin θ·(axis × ref).
    Vec3d radial_reference{1, 0, 0};
    std::int64_t radial_samples = 0, axial_samples = 0; ///< per plane
  } ultrasound;
  /// World position (mm) of the centre of the field of view, around which objects are placed.
  Vec3d centre_mm{0, 0, 0};
};

/// Builds phantom `kind`. Throws ParameterError for out-of-range options.
Phantom make_phantom(PhantomKind kind, const PhantomOptions& options = {});

/// World position (mm) of ultrasound sample (radial index i, axial index j) on plane `plane`:
/// axis_point + (j − (n_axial−1)/2)·axial·axis + (i − (n_radial−1)/2)·radial·u(θ_plane).
Vec3d ultrasound_sample_to_world(const Phantom::UltrasoundGeometry& g, double i, double j,
                                 int plane);

/// Surface area (mm²) of the ellipsoid with semi-axes a, b, c (mm), by Gauss–Legendre × trapezoid
/// quadrature of the parametric area element (relative error < 1e-10 for axis ratios up to 100).
double ellipsoid_area(double a, double b, double c);

} // namespace anatomesh
