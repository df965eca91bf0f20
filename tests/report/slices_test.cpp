// Orthogonal slice pictures: world-axis sampling through oblique, left-handed, anisotropic grids,
// radiological orientation, square millimetre pixels, ITK's resampler as the reference, PNG I/O.
#include "anatomesh/core/error.hpp"
#include "anatomesh/report/slices.hpp"
#include "support/itk_bridge.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <itkLinearInterpolateImageFunction.h>
#include <itkResampleImageFilter.h>
#include <vtkImageData.h>
#include <vtkNew.h>
#include <vtkPNGReader.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>

namespace anatomesh {
namespace {

using report::SliceOrientation;

constexpr double kA = 40, kB = 25, kC = 15; // ellipsoid semi-axes along world x, y, z (mm)
const Vec3d kCentre{12.0, -30.0, 45.0};     // world centre of the ellipsoid (LPS mm)
constexpr double kMarkerR = 4.5;
// One marker per plane, each in exactly one of the three planes through kCentre:
const Vec3d kAxialMarker = kCentre + Vec3d{20, -12, 0};     // patient left, anterior
const Vec3d kCoronalMarker = kCentre + Vec3d{20, 0, 8};     // patient left, superior
const Vec3d kSagittalMarker = kCentre + Vec3d{0, -12, 8};   // anterior, superior

/// An oblique, left-handed grid with anisotropic spacing whose centre is kCentre.
ImageGeometry oblique_geometry() {
  ImageGeometry g;
  g.size = {72, 64, 44, 1};
  g.spacing = {1.3, 1.1, 2.4};
  const Mat3d rot = Eigen::AngleAxisd(0.5, Vec3d(1, 2, 3).normalized()).toRotationMatrix();
  Mat3d flip = Mat3d::Identity();
  flip(1, 1) = -1; // left-handed
  g.direction = rot * flip;
  const Vec3d half{(g.size[0] - 1) / 2.0, (g.size[1] - 1) / 2.0, (g.size[2] - 1) / 2.0};
  g.origin = kCentre - g.index_to_world_matrix() * half;
  return g;
}

/// 100 inside the ellipsoid, 200 inside the markers, 0 outside; labels 1 and 2 likewise.
std::pair<Image<float>, Image<std::int32_t>> make_scene(const ImageGeometry& g) {
  Image<float> img(g, 0.0f);
  Image<std::int32_t> lab(g, 0);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const Vec3d p = g.index_to_world(Vec3d(double(i), double(j), double(k)));
        const Vec3d d = p - kCentre;
        const double e = std::pow(d[0] / kA, 2) + std::pow(d[1] / kB, 2) + std::pow(d[2] / kC, 2);
        if (e <= 1) {
          img(i, j, k) = 100;
          lab(i, j, k) = 1;
        }
        for (const Vec3d& m : {kAxialMarker, kCoronalMarker, kSagittalMarker})
          if ((p - m).norm() <= kMarkerR) {
            img(i, j, k) = 200;
            lab(i, j, k) = 2;
          }
      }
  return {std::move(img), std::move(lab)};
}

struct Blob {
  double area_mm2 = 0;
  Vec2d centroid_mm{0, 0}; ///< relative to the projection of kCentre, in (right, down) mm
};

Blob blob(const std::vector<float>& v, const report::SlicePlane& pl, float lo, float hi) {
  Blob b;
  double n = 0;
  const Vec2d c0 = pl.world_to_pixel(kCentre);
  for (int r = 0; r < pl.height; ++r)
    for (int c = 0; c < pl.width; ++c) {
      const float x = v[std::size_t(r) * std::size_t(pl.width) + std::size_t(c)];
      if (std::isfinite(x) && x > lo && x <= hi) {
        n += 1;
        b.centroid_mm += Vec2d(c - c0[0], r - c0[1]) * pl.pixel_mm;
      }
    }
  b.area_mm2 = n * pl.pixel_mm * pl.pixel_mm;
  if (n > 0) b.centroid_mm /= n;
  return b;
}

TEST(Slices, EllipseSectionsAreTrueToScaleOnObliqueLeftHandedAnisotropicGrid) {
  const ImageGeometry g = oblique_geometry();
  ASSERT_LT(g.handedness(), 0);
  auto [img, lab] = make_scene(g);
  const double px = 0.5;
  struct Case {
    SliceOrientation o;
    double s1, s2; // semi-axes of the section (mm)
  };
  for (const Case& cs : {Case{SliceOrientation::axial, kA, kB}, Case{SliceOrientation::coronal, kA, kC},
                         Case{SliceOrientation::sagittal, kB, kC}}) {
    const auto pl = report::make_slice_plane(g, cs.o, kCentre, px);
    const auto v = report::sample_slice(img, pl);
    // The threshold 50 halfway between 0 and 100 puts the linear-interpolated edge on the surface
    // to within a fraction of a voxel.
    const Blob b = blob(v, pl, 50, 1e9);
    const double expect = M_PI * cs.s1 * cs.s2;
    EXPECT_NEAR(b.area_mm2, expect, 0.04 * expect) << report::slice_orientation_name(cs.o);
    // Width and height of the section along the panel axes (mm).
    double wmin = 1e9, wmax = -1e9, hmin = 1e9, hmax = -1e9;
    const Vec2d c0 = pl.world_to_pixel(kCentre);
    for (int r = 0; r < pl.height; ++r)
      for (int c = 0; c < pl.width; ++c)
        if (v[std::size_t(r) * std::size_t(pl.width) + std::size_t(c)] > 50) {
          wmin = std::min(wmin, (c - c0[0]) * px);
          wmax = std::max(wmax, (c - c0[0]) * px);
          hmin = std::min(hmin, (r - c0[1]) * px);
          hmax = std::max(hmax, (r - c0[1]) * px);
        }
    EXPECT_NEAR(wmax - wmin, 2 * cs.s1, 3.0) << report::slice_orientation_name(cs.o);
    EXPECT_NEAR(hmax - hmin, 2 * cs.s2, 3.0) << report::slice_orientation_name(cs.o);
  }
}

TEST(Slices, RadiologicalOrientationOfMarkers) {
  const ImageGeometry g = oblique_geometry();
  auto [img, lab] = make_scene(g);
  const double px = 0.5;
  auto marker = [&](SliceOrientation o) {
    const auto pl = report::make_slice_plane(g, o, kCentre, px);
    return blob(report::sample_slice(img, pl), pl, 150, 1e9);
  };
  // Axial: patient left (+x) on the picture's right, anterior (−y) up.
  const Blob ax = marker(SliceOrientation::axial);
  ASSERT_GT(ax.area_mm2, 20);
  EXPECT_NEAR(ax.centroid_mm[0], 20, 1.0);
  EXPECT_NEAR(ax.centroid_mm[1], -12, 1.0);
  // Coronal: patient left on the right, superior (+z) up.
  const Blob co = marker(SliceOrientation::coronal);
  ASSERT_GT(co.area_mm2, 20);
  EXPECT_NEAR(co.centroid_mm[0], 20, 1.0);
  EXPECT_NEAR(co.centroid_mm[1], -8, 1.0);
  // Sagittal: anterior on the left, superior up.
  const Blob sa = marker(SliceOrientation::sagittal);
  ASSERT_GT(sa.area_mm2, 20);
  EXPECT_NEAR(sa.centroid_mm[0], -12, 1.0);
  EXPECT_NEAR(sa.centroid_mm[1], -8, 1.0);
}

TEST(Slices, SamplingMatchesItkLinearResampling) {
  const ImageGeometry g = oblique_geometry();
  auto [img, lab] = make_scene(g);
  const auto in = test::to_itk(img);
  for (auto o : {SliceOrientation::axial, SliceOrientation::coronal, SliceOrientation::sagittal}) {
    const auto pl = report::make_slice_plane(g, o, kCentre + Vec3d(0.7, -0.3, 1.1), 0.8);
    const auto ours = report::sample_slice(img, pl);
    using I = itk::Image<float, 3>;
    auto rs = itk::ResampleImageFilter<I, I>::New();
    rs->SetInput(in);
    rs->SetInterpolator(itk::LinearInterpolateImageFunction<I, double>::New());
    I::SizeType sz;
    sz[0] = itk::SizeValueType(pl.width);
    sz[1] = itk::SizeValueType(pl.height);
    sz[2] = 1;
    I::SpacingType sp;
    sp.Fill(pl.pixel_mm);
    I::PointType org;
    I::DirectionType dir;
    const Vec3d normal = pl.right.cross(pl.down);
    for (unsigned a = 0; a < 3; ++a) {
      org[a] = pl.top_left[int(a)];
      dir(a, 0) = pl.right[int(a)];
      dir(a, 1) = pl.down[int(a)];
      dir(a, 2) = normal[int(a)];
    }
    rs->SetSize(sz);
    rs->SetOutputSpacing(sp);
    rs->SetOutputOrigin(org);
    rs->SetOutputDirection(dir);
    rs->SetDefaultPixelValue(-1);
    rs->Update();
    const float* ref = rs->GetOutput()->GetBufferPointer();
    const Mat3d to_idx = g.index_to_world_matrix().inverse();
    std::int64_t compared = 0;
    for (int r = 0; r < pl.height; ++r)
      for (int c = 0; c < pl.width; ++c) {
        const Vec3d idx = to_idx * (pl.pixel_to_world(c, r) - g.origin);
        bool interior = true; // away from the outer half voxel, where border rules differ
        for (int a = 0; a < 3; ++a)
          interior = interior && idx[a] > 0.01 && idx[a] < double(g.size[std::size_t(a)] - 1) - 0.01;
        const std::size_t k = std::size_t(r) * std::size_t(pl.width) + std::size_t(c);
        if (!interior) {
          if (idx.minCoeff() < -0.51 || idx[0] > g.size[0] - 0.49 || idx[1] > g.size[1] - 0.49 ||
              idx[2] > g.size[2] - 0.49) {
            EXPECT_TRUE(std::isnan(ours[k])) << "outside the image must be NaN";
          }
          continue;
        }
        ASSERT_NEAR(ours[k], ref[k], 1e-3) << "pixel " << c << "," << r;
        ++compared;
      }
    EXPECT_GT(compared, pl.width * pl.height / 4);
  }
}

TEST(Slices, CompositeLayoutWindowAndOverlay) {
  const ImageGeometry g = oblique_geometry();
  auto [img, lab] = make_scene(g);
  report::SliceViewOptions o;
  o.world_point = kCentre;
  o.pixel_mm = 0.5;
  o.window = std::array<double, 2>{0.0, 200.0};
  o.overlay_opacity = 0.5;
  o.gap_pixels = 4;
  const auto plain = report::render_orthogonal_slices(img, nullptr, o);
  const auto over = report::render_orthogonal_slices(img, &lab, o);
  const auto& p = plain.panels;
  EXPECT_EQ(plain.image.width, p[0].plane.width + p[1].plane.width + p[2].plane.width + 8);
  EXPECT_EQ(plain.image.height,
            std::max({p[0].plane.height, p[1].plane.height, p[2].plane.height}));
  EXPECT_EQ(p[1].x0, p[0].plane.width + 4);
  EXPECT_EQ(p[2].x0, p[1].x0 + p[1].plane.width + 4);
  // Square millimetre pixels: each panel's size in mm is the grid's projected extent.
  for (const auto& panel : p) EXPECT_DOUBLE_EQ(panel.plane.pixel_mm, 0.5);
  // A pixel 10 mm right of the centre in the axial panel: inside the ellipsoid (100 → 128 grey),
  // tinted toward label 1's colour with the overlay.
  for (std::size_t n = 0; n < 3; ++n) {
    const auto& pl = p[n].plane;
    const Vec2d c = pl.world_to_pixel(kCentre + 5.0 * pl.right);
    const int x = p[n].x0 + int(std::lround(c[0])), y = p[n].y0 + int(std::lround(c[1]));
    const auto* a = plain.image.at(x, y);
    EXPECT_NEAR(a[0], 128, 1);
    EXPECT_EQ(a[0], a[1]);
    EXPECT_EQ(a[1], a[2]);
    const auto* b = over.image.at(x, y);
    const auto col = report::label_colour(1);
    for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(b[ch], 0.5 * 127.5 + 0.5 * col[std::size_t(ch)], 1.5);
    // Outside the grid: black.
    EXPECT_EQ(plain.image.at(p[n].x0, p[n].y0)[0], 0);
  }
}

TEST(Slices, DefaultPointIsImageCentreAndPanelsAreLargeEnough) {
  const ImageGeometry g = oblique_geometry();
  auto [img, lab] = make_scene(g);
  const auto v = report::render_orthogonal_slices(img, nullptr, {});
  EXPECT_NEAR((v.world_point - kCentre).norm(), 0, 1e-9);
  int longest = 0;
  for (const auto& p : v.panels) longest = std::max({longest, p.plane.width, p.plane.height});
  EXPECT_GE(longest, 255);
  EXPECT_LT(v.window[0], v.window[1]);
}

TEST(Slices, PanelsThroughAFarPointKeepTheImageExtent) {
  // A point 1e29 mm away used to cancel the image's extent out of (corner − point)·axis: the
  // panels had no width and the pixel size came out as 0. The extent does not depend on where
  // in the plane the point lies; only its coordinate along the normal places the plane.
  const ImageGeometry g = oblique_geometry();
  for (auto o : {SliceOrientation::axial, SliceOrientation::coronal, SliceOrientation::sagittal}) {
    const auto near = report::make_slice_plane(g, o, kCentre, 0.7);
    const Vec3d n = near.right.cross(near.down);
    const Vec3d far_in_plane = kCentre + 1e29 * near.right - 3e28 * near.down;
    const auto far = report::make_slice_plane(g, o, far_in_plane, 0.7);
    EXPECT_EQ(far.width, near.width);
    EXPECT_EQ(far.height, near.height);
    EXPECT_NEAR((far.top_left - near.top_left).norm(), 0, 1e-9);
    const Vec3d off_plane = kCentre + 1e29 * near.right + 5.0 * n;
    const auto shifted = report::make_slice_plane(g, o, off_plane, 0.7);
    EXPECT_NEAR((shifted.top_left - (near.top_left + 5.0 * n)).norm(), 0, 1e-9);
  }
  report::SliceViewOptions opt;
  opt.world_point = Vec3d(1e29, 1e29, 1e29);
  const auto [img, lab] = make_scene(g);
  const auto v = report::render_orthogonal_slices(img, nullptr, opt);
  for (const auto& p : v.panels)
    EXPECT_GT(p.plane.pixel_mm, 0);
}

TEST(Slices, PngRoundTripKeepsRowsTopToBottom) {
  report::RgbImage pic(5, 3);
  pic.at(0, 0)[0] = 255;          // top-left red
  pic.at(0, 2)[2] = 255;          // bottom-left blue
  pic.at(4, 0)[1] = 200;          // top-right green
  const auto dir = test::scratch_dir("PngRoundTrip");
  const auto path = dir / "pic.png";
  report::write_png(pic, path, false);
  vtkNew<vtkPNGReader> reader;
  reader->SetFileName(path.string().c_str());
  reader->Update();
  vtkImageData* im = reader->GetOutput();
  int dims[3];
  im->GetDimensions(dims);
  ASSERT_EQ(dims[0], 5);
  ASSERT_EQ(dims[1], 3);
  ASSERT_EQ(im->GetNumberOfScalarComponents(), 3);
  // VTK's y = 0 is the bottom row of the file.
  auto px = [&](int x, int y_top, int ch) {
    return static_cast<unsigned char*>(im->GetScalarPointer(x, 2 - y_top, 0))[ch];
  };
  EXPECT_EQ(px(0, 0, 0), 255);
  EXPECT_EQ(px(0, 2, 2), 255);
  EXPECT_EQ(px(4, 0, 1), 200);
  EXPECT_EQ(px(2, 1, 0), 0);
  // Existing output without force: refused, file untouched.
  EXPECT_THROW(report::write_png(report::RgbImage(2, 2), path, false), IoError);
  reader->Modified();
  reader->Update();
  reader->GetOutput()->GetDimensions(dims);
  EXPECT_EQ(dims[0], 5);
  EXPECT_NO_THROW(report::write_png(report::RgbImage(2, 2), path, true));
}

TEST(Slices, BadInputIsRefused) {
  const ImageGeometry g = oblique_geometry();
  auto [img, lab] = make_scene(g);
  EXPECT_THROW(report::make_slice_plane(g, SliceOrientation::axial, kCentre, 0.0), ParameterError);
  EXPECT_THROW(report::make_slice_plane(g, SliceOrientation::axial, kCentre, 1e-4), ParameterError);
  report::SliceViewOptions neg, flat, opaque;
  neg.pixel_mm = -1;
  flat.window = std::array<double, 2>{5.0, 5.0};
  opaque.overlay_opacity = 1.5;
  EXPECT_THROW(report::render_orthogonal_slices(img, nullptr, neg), ParameterError);
  EXPECT_THROW(report::render_orthogonal_slices(img, nullptr, flat), ParameterError);
  EXPECT_THROW(report::render_orthogonal_slices(img, nullptr, opaque), ParameterError);
  Image<float> nan_img(g, std::numeric_limits<float>::quiet_NaN());
  EXPECT_THROW(report::render_orthogonal_slices(nan_img, nullptr, {}), InputError);
  const auto dir = test::scratch_dir("PngBad");
  EXPECT_THROW(report::write_png(report::RgbImage(2, 2), dir / "x.jpg", false), ParameterError);
  EXPECT_THROW(report::write_png(report::RgbImage(), dir / "x.png", false), ParameterError);
  EXPECT_THROW(report::write_png(report::RgbImage(2, 2), dir / "missing" / "x.png", false), IoError);
  EXPECT_FALSE(std::filesystem::exists(dir / "x.png"));
}

} // namespace
} // namespace anatomesh
