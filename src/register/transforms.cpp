#include "anatomesh/register/transforms.hpp"

#include "anatomesh/core/error.hpp"

#include <Eigen/LU>
#include <Eigen/SVD>

#include <string>

namespace anatomesh {

TransformClass parse_transform_class(std::string_view n) {
  if (n == "rigid") return TransformClass::rigid;
  if (n == "similarity") return TransformClass::similarity;
  if (n == "affine") return TransformClass::affine;
  throw ParameterError("unknown transform class '" + std::string(n) +
                       "' (allowed: rigid, similarity, affine)");
}

std::string_view transform_class_name(TransformClass c) {
  switch (c) {
  case TransformClass::rigid: return "rigid";
  case TransformClass::similarity: return "similarity";
  case TransformClass::affine: return "affine";
  }
  return "?";
}

Mat4d fit_transform(TransformClass cls, std::span<const Vec3d> from, std::span<const Vec3d> to,
                    std::span<const double> weights) {
  const std::size_t n = from.size();
  if (to.size() != n) throw InputError("fit_transform: point sets differ in size");
  if (!weights.empty() && weights.size() != n)
    throw InputError("fit_transform: weights differ in size from the points");
  if (n < 3) throw InputError("fit_transform: at least 3 point pairs are needed");
  double wsum = 0;
  Vec3d pm = Vec3d::Zero(), cm = Vec3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    wsum += w;
    pm += w * from[i];
    cm += w * to[i];
  }
  if (!(wsum > 0)) throw InputError("fit_transform: weights sum to zero");
  pm /= wsum;
  cm /= wsum;
  Mat3d Scp = Mat3d::Zero(), Spp = Mat3d::Zero();
  double var_p = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    const Vec3d p = from[i] - pm, c = to[i] - cm;
    Scp += w * c * p.transpose();
    Spp += w * p * p.transpose();
    var_p += w * p.squaredNorm();
  }
  Scp /= wsum;
  Spp /= wsum;
  var_p /= wsum;
  if (!(var_p > 0)) throw InputError("fit_transform: the source points coincide");

  Mat4d T = Mat4d::Identity();
  if (cls == TransformClass::affine) {
    Eigen::FullPivLU<Mat3d> lu(Spp);
    if (lu.rank() < 3 || std::abs(Spp.determinant()) < 1e-14 * var_p * var_p * var_p)
      throw InputError("fit_transform: an affine fit needs points that are not coplanar");
    const Mat3d A = Scp * Spp.inverse();
    T.topLeftCorner<3, 3>() = A;
    T.topRightCorner<3, 1>() = cm - A * pm;
    return T;
  }
  // Umeyama: Scp = U Σ Vᵀ, R = U S Vᵀ with S = diag(1, 1, det(U Vᵀ)).
  Eigen::JacobiSVD<Mat3d> svd(Scp, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec3d sv = svd.singularValues();
  if (!(sv[1] > 1e-12 * sv[0]))
    throw InputError("fit_transform: a rigid or similarity fit needs 3 non-collinear points");
  Mat3d S = Mat3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) S(2, 2) = -1;
  const Mat3d R = svd.matrixU() * S * svd.matrixV().transpose();
  double scale = 1.0;
  if (cls == TransformClass::similarity) scale = (sv.asDiagonal() * S).trace() / var_p;
  T.topLeftCorner<3, 3>() = scale * R;
  T.topRightCorner<3, 1>() = cm - scale * R * pm;
  return T;
}

} // namespace anatomesh
