#pragma once
/// \file
/// Small geometric value types shared by all modules (Eigen fixed-size types, double precision).

#include <Eigen/Core>
#include <Eigen/LU>
#include <array>
#include <cstdint>

namespace anatomesh {

using Vec2d = Eigen::Vector2d;
using Vec3d = Eigen::Vector3d;
using Vec3f = Eigen::Vector3f;
using Vec4d = Eigen::Vector4d;
using Mat3d = Eigen::Matrix3d;
using Mat4d = Eigen::Matrix4d;
using Index3 = std::array<std::int64_t, 3>;
using Tri = std::array<std::int32_t, 3>;

} // namespace anatomesh
