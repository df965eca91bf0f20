#include "anatomesh/mesh/shapes.hpp"

#include "anatomesh/core/error.hpp"

#include <cmath>
#include <cstdint>
#include <numbers>
#include <string>
#include <unordered_map>

namespace anatomesh {
namespace {

void require(bool ok, const std::string& message) {
  if (!ok) throw ParameterError(message);
}

bool positive(double x) { return std::isfinite(x) && x > 0; }

std::int32_t idx(std::size_t i) { return static_cast<std::int32_t>(i); }

} // namespace

TriMesh make_icosahedron(const Vec3d& center, double radius) {
  require(positive(radius),
          "icosahedron radius must be finite and > 0 (got " + error_number(radius) + ")");
  require(center.allFinite(), "icosahedron center must be finite");
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  const double s = radius / std::sqrt(1.0 + phi * phi);
  TriMesh m;
  const double raw[12][3] = {{-1, phi, 0}, {1, phi, 0},  {-1, -phi, 0}, {1, -phi, 0},
                             {0, -1, phi}, {0, 1, phi},  {0, -1, -phi}, {0, 1, -phi},
                             {phi, 0, -1}, {phi, 0, 1},  {-phi, 0, -1}, {-phi, 0, 1}};
  for (const auto& p : raw) m.points.push_back(center + s * Vec3d(p[0], p[1], p[2]));
  m.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                 {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                 {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                 {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  return m;
}

TriMesh make_icosphere(const Vec3d& center, double radius, int subdivisions) {
  require(subdivisions >= 0 && subdivisions <= 9,
          "icosphere subdivisions must be in [0, 9] (got " + std::to_string(subdivisions) + ")");
  TriMesh m = make_icosahedron(Vec3d::Zero(), 1.0);
  for (int level = 0; level < subdivisions; ++level) {
    std::unordered_map<std::uint64_t, std::int32_t> midpoint;
    midpoint.reserve(m.triangles.size() * 2);
    auto mid = [&](std::int32_t a, std::int32_t b) {
      const auto lo = static_cast<std::uint64_t>(std::min(a, b));
      const auto hi = static_cast<std::uint64_t>(std::max(a, b));
      const auto [it, inserted] = midpoint.try_emplace((lo << 32) | hi, idx(m.points.size()));
      if (inserted)
        m.points.push_back(
            (m.points[static_cast<std::size_t>(a)] + m.points[static_cast<std::size_t>(b)])
                .normalized());
      return it->second;
    };
    std::vector<Tri> next;
    next.reserve(m.triangles.size() * 4);
    for (const auto& f : m.triangles) {
      const std::int32_t ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
      next.push_back({f[0], ab, ca});
      next.push_back({f[1], bc, ab});
      next.push_back({f[2], ca, bc});
      next.push_back({ab, bc, ca});
    }
    m.triangles = std::move(next);
  }
  require(positive(radius),
          "icosphere radius must be finite and > 0 (got " + error_number(radius) + ")");
  require(center.allFinite(), "icosphere center must be finite");
  for (auto& p : m.points) p = center + radius * p;
  return m;
}

TriMesh make_torus(double R, double r, int nu, int nv, const Vec3d& center) {
  require(positive(r) && std::isfinite(R) && R > r,
          "torus radii must satisfy R > r > 0 (got R=" + std::to_string(R) +
              ", r=" + std::to_string(r) + ")");
  require(nu >= 3 && nu <= 100000 && nv >= 3 && nv <= 100000,
          "torus segments nu, nv must be in [3, 100000] (got " + std::to_string(nu) + ", " +
              std::to_string(nv) + ")");
  require(center.allFinite(), "torus center must be finite");
  TriMesh m;
  const double two_pi = 2.0 * std::numbers::pi;
  for (int i = 0; i < nu; ++i) {
    const double u = two_pi * i / nu;
    for (int j = 0; j < nv; ++j) {
      const double v = two_pi * j / nv;
      m.points.push_back(center + Vec3d((R + r * std::cos(v)) * std::cos(u),
                                        (R + r * std::cos(v)) * std::sin(u), r * std::sin(v)));
    }
  }
  auto at = [&](int i, int j) { return static_cast<std::int32_t>((i % nu) * nv + (j % nv)); };
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      // Outward normal = ∂/∂u × ∂/∂v, so (u, v) order is counter-clockwise from outside.
      m.triangles.push_back({at(i, j), at(i + 1, j), at(i + 1, j + 1)});
      m.triangles.push_back({at(i, j), at(i + 1, j + 1), at(i, j + 1)});
    }
  return m;
}

TriMesh make_cylinder(double radius, double height, int n_around, int n_along, bool capped,
                      const Vec3d& center) {
  require(positive(radius),
          "cylinder radius must be finite and > 0 (got " + error_number(radius) + ")");
  require(positive(height), "cylinder height must be finite and > 0 (got " +
                                std::to_string(height) + ")");
  require(n_around >= 3 && n_around <= 1000000,
          "cylinder n_around must be in [3, 1000000] (got " + std::to_string(n_around) + ")");
  require(n_along >= 1 && n_along <= 1000000,
          "cylinder n_along must be in [1, 1000000] (got " + std::to_string(n_along) + ")");
  require(center.allFinite(), "cylinder center must be finite");
  TriMesh m;
  const double two_pi = 2.0 * std::numbers::pi;
  for (int k = 0; k <= n_along; ++k) {
    const double z = -0.5 * height + height * k / n_along;
    for (int i = 0; i < n_around; ++i) {
      const double a = two_pi * i / n_around;
      m.points.push_back(center + Vec3d(radius * std::cos(a), radius * std::sin(a), z));
    }
  }
  auto at = [&](int k, int i) { return static_cast<std::int32_t>(k * n_around + (i % n_around)); };
  for (int k = 0; k < n_along; ++k)
    for (int i = 0; i < n_around; ++i) {
      m.triangles.push_back({at(k, i), at(k, i + 1), at(k + 1, i + 1)});
      m.triangles.push_back({at(k, i), at(k + 1, i + 1), at(k + 1, i)});
    }
  if (capped) {
    const auto bottom = idx(m.points.size());
    m.points.push_back(center + Vec3d(0, 0, -0.5 * height));
    const auto top = idx(m.points.size());
    m.points.push_back(center + Vec3d(0, 0, 0.5 * height));
    for (int i = 0; i < n_around; ++i) {
      m.triangles.push_back({bottom, at(0, i + 1), at(0, i)});
      m.triangles.push_back({top, at(n_along, i), at(n_along, i + 1)});
    }
  }
  return m;
}

TriMesh make_box(const Vec3d& min, const Vec3d& max) {
  require(min.allFinite() && max.allFinite() && (max.array() > min.array()).all(),
          "box corners must be finite with max > min in x, y and z");
  TriMesh m;
  for (int c = 0; c < 8; ++c)
    m.points.push_back(Vec3d((c & 1) ? max.x() : min.x(), (c & 2) ? max.y() : min.y(),
                             (c & 4) ? max.z() : min.z()));
  // Corner c = x + 2y + 4z; each face as two CCW triangles seen from outside.
  m.triangles = {{0, 2, 3}, {0, 3, 1},  // z = min (normal −z)
                 {4, 5, 7}, {4, 7, 6},  // z = max
                 {0, 1, 5}, {0, 5, 4},  // y = min
                 {2, 6, 7}, {2, 7, 3},  // y = max
                 {0, 4, 6}, {0, 6, 2},  // x = min
                 {1, 3, 7}, {1, 7, 5}}; // x = max
  return m;
}

} // namespace anatomesh
