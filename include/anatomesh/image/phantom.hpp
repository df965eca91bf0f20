#pragma once
/// \file
/// Synthetic images with exact ground truth, for tests, demos and benchmarks.
///
/// Every phantom is defined analytically in world millimetres, sampled on a grid given by
/// `PhantomOptions` (size, spacing, origin, direction), with its label map computed per voxel
/// centre from the same analytic inside-test. The analytic volume and area of each object are
/// returned so that discretisation errors can be measured.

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
  } ultrasound;
};

/// Builds phantom `kind`. Throws ParameterError for out-of-range options.
Phantom make_phantom(PhantomKind kind, const PhantomOptions& options = {});

} // namespace anatomesh
