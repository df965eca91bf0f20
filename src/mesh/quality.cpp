#include "anatomesh/mesh/quality.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace anatomesh {
namespace {

struct Measures {
  double min_angle = 0, aspect = 0;
  bool degenerate = false;
};

Measures measure(const Vec3d& a, const Vec3d& b, const Vec3d& c) {
  const double l0 = (b - a).norm(), l1 = (c - b).norm(), l2 = (a - c).norm();
  const double area = 0.5 * (b - a).cross(c - a).norm();
  Measures m;
  const double lmax = std::max({l0, l1, l2});
  if (!(area > 0) || !(lmax > 0) || area <= 1e-14 * lmax * lmax) {
    m.degenerate = true;
    m.aspect = std::numeric_limits<double>::infinity();
    m.min_angle = 0;
    return m;
  }
  m.aspect = lmax * (l0 + l1 + l2) / (4.0 * std::sqrt(3.0) * area);
  // Angle opposite each edge via atan2(|cross|, dot) (accurate for small angles).
  auto angle = [](const Vec3d& u, const Vec3d& v) {
    return std::atan2(u.cross(v).norm(), u.dot(v));
  };
  const double aa = angle(b - a, c - a), ab = angle(a - b, c - b), ac = angle(a - c, b - c);
  m.min_angle = std::min({aa, ab, ac}) * 180.0 / std::numbers::pi;
  return m;
}

std::vector<Measures> all(const TriMesh& mesh) {
  mesh.validate("mesh");
  std::vector<Measures> out(mesh.triangles.size());
  parallel_for(0, static_cast<std::int64_t>(out.size()), 4096, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) {
      const Tri& t = mesh.triangles[static_cast<std::size_t>(i)];
      out[static_cast<std::size_t>(i)] =
          measure(mesh.points[static_cast<std::size_t>(t[0])], mesh.points[static_cast<std::size_t>(t[1])],
                  mesh.points[static_cast<std::size_t>(t[2])]);
    }
  });
  return out;
}

} // namespace

std::vector<double> triangle_min_angles(const TriMesh& mesh) {
  std::vector<double> r;
  for (const auto& m : all(mesh)) r.push_back(m.min_angle);
  return r;
}

std::vector<double> triangle_aspect_ratios(const TriMesh& mesh) {
  std::vector<double> r;
  for (const auto& m : all(mesh)) r.push_back(m.aspect);
  return r;
}

TriangleQuality triangle_quality(const TriMesh& mesh) {
  const auto ms = all(mesh);
  TriangleQuality q;
  q.triangles = static_cast<std::int64_t>(ms.size());
  if (ms.empty()) return q;
  q.min_angle_min = std::numeric_limits<double>::infinity();
  double sum_angle = 0, sum_aspect = 0;
  for (const auto& m : ms) {
    q.min_angle_min = std::min(q.min_angle_min, m.min_angle);
    sum_angle += m.min_angle;
    q.below_20_degrees += m.min_angle < 20.0;
    q.aspect_ratio_max = std::max(q.aspect_ratio_max, m.aspect);
    if (m.degenerate)
      ++q.degenerate;
    else
      sum_aspect += m.aspect;
  }
  q.min_angle_mean = sum_angle / double(ms.size());
  const auto good = q.triangles - q.degenerate;
  q.aspect_ratio_mean = good > 0 ? sum_aspect / double(good) : 0.0;
  return q;
}

} // namespace anatomesh
