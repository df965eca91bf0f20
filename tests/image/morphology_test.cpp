// Binary morphology against ITK's BinaryDilate/ErodeImageFilter with a ball.
#include "anatomesh/image/morphology.hpp"
#include "image/filter_fixtures.hpp"
#include "support/itk_bridge.hpp"

#include <gtest/gtest.h>
#include <itkBinaryBallStructuringElement.h>
#include <itkBinaryDilateImageFilter.h>
#include <itkBinaryErodeImageFilter.h>

#include <limits>

using namespace anatomesh;
using namespace anatomesh::test;

namespace {

using I = itk::Image<std::uint8_t, 3>;
using Ball = itk::BinaryBallStructuringElement<std::uint8_t, 3>;

Ball make_ball(int rx, int ry, int rz) {
  Ball b;
  Ball::SizeType r;
  r[0] = static_cast<itk::SizeValueType>(rx);
  r[1] = static_cast<itk::SizeValueType>(ry);
  r[2] = static_cast<itk::SizeValueType>(rz);
  b.SetRadius(r);
  b.CreateStructuringElement();
  return b;
}

Image<std::uint8_t> blobby_mask(const ImageGeometry& g, unsigned seed) {
  Image<std::uint8_t> m = random_mask(g, 0.01, seed);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i) {
        const double x = (i - g.size[0] / 2.0) * g.spacing[0];
        const double y = (j - g.size[1] / 2.0) * g.spacing[1];
        const double z = (k - g.size[2] / 2.0) * g.spacing[2];
        if (x * x / 40 + y * y / 90 + z * z / 60 < 1 || (std::abs(x - 6) < 1.5 && std::abs(y) < 9))
          m(i, j, k) = 1;
        if (i == 0 && j > 10) m(i, j, k) = 1; // an object touching the border
      }
  return m;
}

} // namespace

TEST(Morphology, DilateAndErodeMatchItkBallOnAnisotropicGrid) {
  // r = 2.5 mm with spacing (1, 5/7, 5/3) is ITK's ball of radii (2, 3, 1) voxels (semi-axes
  // R + 1/2 voxels), so the results must be identical.
  const ImageGeometry g = make_geometry(30, 36, 16, Vec3d(1.0, 5.0 / 7.0, 5.0 / 3.0), true, true);
  const Image<std::uint8_t> m = blobby_mask(g, 5);
  const Ball ball = make_ball(2, 3, 1);
  auto d = itk::BinaryDilateImageFilter<I, I, Ball>::New();
  d->SetInput(to_itk(m));
  d->SetKernel(ball);
  d->SetForegroundValue(1);
  d->Update();
  const Image<std::uint8_t> dref = from_itk(d->GetOutput());
  const Image<std::uint8_t> dours = dilate(m.cview(), 2.5);
  auto e = itk::BinaryErodeImageFilter<I, I, Ball>::New();
  e->SetInput(to_itk(m));
  e->SetKernel(ball);
  e->SetForegroundValue(1);
  e->SetBackgroundValue(0);
  e->Update();
  const Image<std::uint8_t> eref = from_itk(e->GetOutput());
  const Image<std::uint8_t> eours = erode(m.cview(), 2.5);
  std::int64_t dmis = 0, emis = 0, dcount = 0, ecount = 0, mcount = 0;
  for (std::int64_t n = 0; n < m.count(); ++n) {
    dmis += dours[n] != dref[n];
    emis += eours[n] != eref[n];
    dcount += dours[n];
    ecount += eours[n];
    mcount += m[n];
  }
  EXPECT_EQ(dmis, 0);
  EXPECT_EQ(emis, 0);
  EXPECT_GT(dcount, mcount);
  EXPECT_LT(ecount, mcount);
  EXPECT_GT(ecount, 0);
}

TEST(Morphology, OpenAndCloseAreIdempotentAndOrdered) {
  const ImageGeometry g = make_geometry(28, 24, 14, Vec3d(0.8, 1.1, 1.7));
  const Image<std::uint8_t> m = blobby_mask(g, 9);
  const auto o = morphology(m.cview(), MorphOp::open, {.radius_mm = 1.8});
  const auto c = morphology(m.cview(), MorphOp::close, {.radius_mm = 1.8});
  const auto oo = morphology(o.cview(), MorphOp::open, {.radius_mm = 1.8});
  const auto cc = morphology(c.cview(), MorphOp::close, {.radius_mm = 1.8});
  for (std::int64_t n = 0; n < m.count(); ++n) {
    ASSERT_LE(o[n], m[n]); // opening is anti-extensive
    ASSERT_GE(c[n], m[n]); // closing is extensive
    ASSERT_EQ(oo[n], o[n]);
    ASSERT_EQ(cc[n], c[n]);
  }
  const auto same = morphology(m.cview(), MorphOp::dilate, {.radius_mm = 0.0});
  EXPECT_EQ(same.buffer(), std::vector<std::uint8_t>(m.buffer().begin(), m.buffer().end()));
}

TEST(Morphology, BadInput) {
  const ImageGeometry g = make_geometry(8, 8, 8, Vec3d(1, 1, 1));
  const Image<std::uint8_t> m(g, 1);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(morphology(m.cview(), MorphOp::dilate, {.radius_mm = -1}), ParameterError);
  EXPECT_THROW(morphology(m.cview(), MorphOp::erode, {.radius_mm = nan}), ParameterError);
  EXPECT_THROW(morphology(m.cview(), MorphOp::erode, {.radius_mm = 1e9}), ParameterError);
  ImageGeometry g4 = g;
  g4.dimension = 4;
  g4.size[3] = 2;
  const Image<std::uint8_t> m4(g4, 1);
  EXPECT_THROW(dilate(m4.cview(), 1.0), InputError);
}
