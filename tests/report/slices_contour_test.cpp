// Mesh contours on slice panels: the plane ∩ mesh segments of a sphere mesh lie on the analytic
// circle, form closed polylines, vanish for a plane that misses the mesh, and are drawn where the
// circle is in the picture — on an oblique, left-handed, anisotropic grid (panels are world-axis
// planes whatever the image's direction).
#include "anatomesh/mesh/shapes.hpp"
#include "anatomesh/report/slices.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

namespace anatomesh {
namespace {

const Vec3d kCentre{12.0, -30.0, 45.0};
constexpr double kR = 20.0;

ImageGeometry oblique_geometry() {
  ImageGeometry g;
  g.size = {60, 56, 40, 1};
  g.spacing = {1.3, 1.1, 2.0};
  Mat3d flip = Mat3d::Identity();
  flip(1, 1) = -1; // left-handed
  g.direction = Eigen::AngleAxisd(0.5, Vec3d(1, 2, 3).normalized()).toRotationMatrix() * flip;
  const Vec3d half{(g.size[0] - 1) / 2.0, (g.size[1] - 1) / 2.0, (g.size[2] - 1) / 2.0};
  g.origin = kCentre - g.index_to_world_matrix() * half;
  return g;
}

} // namespace

TEST(SliceContour, SphereMeshGivesClosedCircleOnEveryPanel) {
  const TriMesh sphere = make_icosphere(kCentre, kR, 4); // edge ≈ 1.2 mm: sagitta < 0.01 R
  const ImageGeometry g = oblique_geometry();
  for (auto o : {report::SliceOrientation::axial, report::SliceOrientation::coronal,
                 report::SliceOrientation::sagittal}) {
    // Planes 0.37 mm off the centre (no mesh vertex lies on them): circles of radius rc.
    const Vec3d off = kCentre + Vec3d(0.37, 0.37, 0.37);
    const double rc = std::sqrt(kR * kR - 0.37 * 0.37);
    const report::SlicePlane pl = report::make_slice_plane(g, o, off, 0.5);
    const auto segs = report::mesh_contour(sphere, pl);
    ASSERT_GT(segs.size(), 50u) << report::slice_orientation_name(o);
    const Vec2d c = pl.world_to_pixel(kCentre);
    double length = 0;
    for (const auto& s : segs) {
      for (const Vec2d& p : {s.a, s.b}) {
        const double r = (p - c).norm() * pl.pixel_mm;
        EXPECT_LE(r, rc + 1e-9);
        EXPECT_GE(r, 0.99 * rc);
        // Closed: every end point is the end point of exactly one other segment.
        int matches = 0;
        for (const auto& t : segs)
          matches += ((t.a - p).norm() < 1e-9) + ((t.b - p).norm() < 1e-9);
        EXPECT_EQ(matches, 2);
      }
      length += (s.b - s.a).norm() * pl.pixel_mm;
    }
    EXPECT_NEAR(length, 2 * M_PI * rc, 0.01 * 2 * M_PI * rc);
  }
  // A plane 1.5 R away from the centre misses the sphere.
  const report::SlicePlane off = report::make_slice_plane(g, report::SliceOrientation::axial,
                                                          kCentre + Vec3d(0, 0, 1.5 * kR), 0.5);
  EXPECT_TRUE(report::mesh_contour(sphere, off).empty());
}

TEST(SliceContour, DrawnPixelsLieOnTheCircle) {
  const ImageGeometry g = oblique_geometry();
  const Image<float> img(g, 10.0f);
  report::SliceViewOptions o;
  o.world_point = kCentre;
  o.pixel_mm = 0.5;
  o.window = std::array<double, 2>{0.0, 100.0};
  auto view = report::render_orthogonal_slices(img, nullptr, o);
  const TriMesh sphere = make_icosphere(kCentre, kR, 4);
  report::draw_mesh_contour(view, sphere, {255, 0, 0});
  for (const auto& panel : view.panels) {
    const Vec2d c = panel.plane.world_to_pixel(kCentre);
    int red = 0;
    for (int r = 0; r < panel.plane.height; ++r)
      for (int col = 0; col < panel.plane.width; ++col) {
        const std::uint8_t* p = view.image.at(panel.x0 + col, panel.y0 + r);
        if (p[0] == 255 && p[1] == 0 && p[2] == 0) {
          ++red;
          const double rad = (Vec2d(col, r) - c).norm() * panel.plane.pixel_mm;
          EXPECT_NEAR(rad, kR, 0.5 + 0.01 * kR); // rounding to pixels + chord sagitta
        }
      }
    // The circle is ~250 pixels around and lies inside every panel.
    EXPECT_GT(red, 200);
  }
}

} // namespace anatomesh
