#include "anatomesh/core/error.hpp"
#include "anatomesh/register/transforms.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <random>
#include <vector>

using namespace anatomesh;

namespace {
std::vector<Vec3d> random_points(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> u(-50, 50);
  std::vector<Vec3d> p;
  for (int i = 0; i < n; ++i) p.emplace_back(u(rng), u(rng), u(rng));
  return p;
}
Mat4d random_transform(std::mt19937& rng, TransformClass cls) {
  std::uniform_real_distribution<double> u(-1, 1);
  Mat4d T = Mat4d::Identity();
  const Mat3d R = Eigen::AngleAxisd(3 * u(rng), Vec3d(u(rng), u(rng), u(rng)).normalized())
                      .toRotationMatrix();
  Mat3d A = R;
  if (cls == TransformClass::similarity) A *= 1.5 + u(rng);
  if (cls == TransformClass::affine) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) A(i, j) += 0.3 * u(rng);
  }
  T.topLeftCorner<3, 3>() = A;
  T.topRightCorner<3, 1>() = Vec3d(20 * u(rng), 20 * u(rng), 20 * u(rng));
  return T;
}
} // namespace

TEST(Transforms, RecoverRandomKnownTransforms) {
  std::mt19937 rng(3);
  for (auto cls : {TransformClass::rigid, TransformClass::similarity, TransformClass::affine}) {
    for (int trial = 0; trial < 50; ++trial) {
      const auto p = random_points(rng, 40);
      const Mat4d T = random_transform(rng, cls);
      std::vector<Vec3d> c;
      for (const auto& q : p) c.push_back(apply_transform(T, q));
      const Mat4d F = fit_transform(cls, p, c);
      EXPECT_LT((F - T).cwiseAbs().maxCoeff(), 1e-9) << transform_class_name(cls);
    }
  }
}

TEST(Transforms, RigidNeverReflects) {
  std::mt19937 rng(9);
  auto p = random_points(rng, 30);
  std::vector<Vec3d> c;
  for (const auto& q : p) c.emplace_back(-q.x(), q.y(), q.z()); // a mirror image
  const Mat4d F = fit_transform(TransformClass::rigid, p, c);
  const Mat3d R = F.topLeftCorner<3, 3>();
  EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
}

TEST(Transforms, WeightsSelectPoints) {
  std::mt19937 rng(4);
  auto p = random_points(rng, 20);
  const Mat4d T = random_transform(rng, TransformClass::rigid);
  std::vector<Vec3d> c;
  std::vector<double> w;
  for (std::size_t i = 0; i < p.size(); ++i) {
    c.push_back(i < 10 ? apply_transform(T, p[i]) : Vec3d(1e3, 0, 0)); // outliers
    w.push_back(i < 10 ? 1.0 : 0.0);
  }
  EXPECT_LT((fit_transform(TransformClass::rigid, p, c, w) - T).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Transforms, DegenerateInputsAreRefused) {
  std::vector<Vec3d> line{{0, 0, 0}, {1, 0, 0}, {2, 0, 0}, {3, 0, 0}};
  EXPECT_THROW(fit_transform(TransformClass::rigid, line, line), InputError);
  std::vector<Vec3d> plane{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  EXPECT_THROW(fit_transform(TransformClass::affine, plane, plane), InputError);
  EXPECT_THROW(fit_transform(TransformClass::rigid, std::vector<Vec3d>(2), std::vector<Vec3d>(2)),
               InputError);
  EXPECT_THROW(parse_transform_class("bspline"), ParameterError);
}
