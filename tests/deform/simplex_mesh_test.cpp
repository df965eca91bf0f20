#include "anatomesh/core/error.hpp"
#include "anatomesh/deform/simplex_mesh.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "anatomesh/mesh/shapes.hpp"

#include "deform/detail/internal_forces.hpp"
#include "deform/detail/simplex_math.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

using namespace anatomesh;

TEST(SimplexMesh, DualOfIcosahedron) {
  const SimplexMesh s = SimplexMesh::dual_of(make_icosahedron());
  EXPECT_EQ(s.vertex_count(), 20u);
  EXPECT_EQ(s.edge_count(), 30u);
  ASSERT_EQ(s.face_count(), 12u);
  for (std::size_t f = 0; f < s.face_count(); ++f) EXPECT_EQ(s.face(f).size(), 5u);
  EXPECT_EQ(s.euler(), 2);
  EXPECT_EQ(s.genus(), 0);
  EXPECT_NO_THROW(s.validate());
}

TEST(SimplexMesh, TwoEEqualsThreeVAtEveryLevelAndTorusGenus) {
  for (int level = 0; level <= 4; ++level) {
    const SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, level));
    EXPECT_NO_THROW(s.validate());
    EXPECT_EQ(2 * s.edge_count(), 3 * s.vertex_count());
    EXPECT_EQ(s.euler(), 2);
  }
  const SimplexMesh t = SimplexMesh::dual_of(make_torus(3.0, 1.0, 24, 12));
  EXPECT_NO_THROW(t.validate());
  EXPECT_EQ(t.euler(), 0);
  EXPECT_EQ(t.genus(), 1);
}

TEST(SimplexMesh, BackToTrianglesIsClosedAndOriented) {
  const SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d(1, 2, 3), 5.0, 2));
  const TriMesh fan = s.to_triangles();
  const auto topo = mesh_topology(fan);
  EXPECT_TRUE(topo.closed);
  EXPECT_TRUE(topo.oriented);
  EXPECT_EQ(topo.euler, 2);
  EXPECT_GT(mesh_volume(fan), 0.0); // outward
  const TriMesh dual = s.dual_triangles();
  const auto dtopo = mesh_topology(dual);
  EXPECT_TRUE(dtopo.closed && dtopo.oriented);
  EXPECT_EQ(dual.triangle_count(), s.vertex_count());
  EXPECT_GT(mesh_volume(dual), 0.0);
}

TEST(SimplexMesh, RejectsOpenAndNonManifold) {
  EXPECT_THROW(SimplexMesh::dual_of(make_cylinder(1.0, 2.0, 12, 3, false)), TopologyError);
  EXPECT_THROW(SimplexMesh::dual_of(TriMesh{}), TopologyError);
  TriMesh bad = make_icosahedron();
  std::swap(bad.triangles[0][0], bad.triangles[0][1]); // flip one triangle
  EXPECT_THROW(SimplexMesh::dual_of(bad), TopologyError);
}

namespace {
// Dual of an icosphere with every vertex moved to a random place on the sphere of radius R.
SimplexMesh jittered_sphere(double R, const Vec3d& c, std::uint32_t seed) {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, 3));
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 0.02);
  for (auto& p : s.points) {
    Vec3d q = p.normalized() + Vec3d(n(rng), n(rng), n(rng));
    p = c + R * q.normalized();
  }
  return s;
}
} // namespace

TEST(SimplexMesh, PermutedRenumbersVerticesOnly) {
  const SimplexMesh s = SimplexMesh::dual_of(make_torus(4.0, 1.5, 16, 8));
  std::vector<std::int32_t> order(s.vertex_count());
  for (std::size_t i = 0; i < order.size(); ++i)
    order[i] = static_cast<std::int32_t>(i);
  std::mt19937 rng(3);
  std::shuffle(order.begin(), order.end(), rng);
  const SimplexMesh p = s.permuted(order);
  EXPECT_NO_THROW(p.validate());
  EXPECT_EQ(p.euler(), s.euler());
  EXPECT_EQ(p.genus(), 1);
  ASSERT_EQ(p.face_count(), s.face_count());
  // the same neighbours, in the same order, and the same face cycles under the new numbers
  for (std::size_t j = 0; j < order.size(); ++j) {
    const auto o = static_cast<std::size_t>(order[j]);
    EXPECT_EQ(p.points[j], s.points[o]);
    for (std::size_t k = 0; k < 3; ++k) {
      EXPECT_EQ(order[static_cast<std::size_t>(p.neighbors[j][k])], s.neighbors[o][k]);
      EXPECT_EQ(p.face_of[j][k], s.face_of[o][k]);
    }
  }
  for (std::size_t f = 0; f < s.face_count(); ++f) {
    const auto a = s.face(f), b = p.face(f);
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t k = 0; k < a.size(); ++k)
      EXPECT_EQ(order[static_cast<std::size_t>(b[k])], a[k]);
  }
  // per-vertex geometry is a function of the vertex and its ordered neighbours: bit for bit
  const SimplexGeometry gs = compute_geometry(s), gp = compute_geometry(p);
  for (std::size_t j = 0; j < order.size(); ++j) {
    const auto o = static_cast<std::size_t>(order[j]);
    EXPECT_EQ(gp.normal[j], gs.normal[o]);
    EXPECT_EQ(gp.eps[j], gs.eps[o]);
    EXPECT_EQ(gp.phi[j], gs.phi[o]);
  }
  // the triangulations enclose the same volume
  EXPECT_NEAR(mesh_volume(p.to_triangles()), mesh_volume(s.to_triangles()), 1e-9);

  // not a permutation
  auto bad = order;
  bad.pop_back();
  EXPECT_THROW((void)s.permuted(bad), ParameterError);
  bad = order;
  bad[1] = bad[0];
  EXPECT_THROW((void)s.permuted(bad), ParameterError);
  bad = order;
  bad[2] = static_cast<std::int32_t>(order.size());
  EXPECT_THROW((void)s.permuted(bad), ParameterError);
  bad[2] = -1;
  EXPECT_THROW((void)s.permuted(bad), ParameterError);
  // a corrupt neighbour table is reported, not read out of range
  SimplexMesh broken = s;
  broken.neighbors[5][1] = 1 << 30;
  EXPECT_THROW((void)broken.permuted(order), TopologyError);
}

TEST(SimplexMesh, OrderAlongSortsByTheAxisWithTiesInVertexOrder) {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 10.0, 2));
  const Vec3d axis = Vec3d(0.3, -0.5, 0.8).normalized();
  const auto order = order_along(s, axis);
  ASSERT_EQ(order.size(), s.vertex_count());
  std::vector<int> seen(order.size(), 0);
  for (std::size_t j = 0; j < order.size(); ++j) {
    ++seen[static_cast<std::size_t>(order[j])];
    if (j > 0) {
      const double a = s.points[static_cast<std::size_t>(order[j - 1])].dot(axis);
      const double b = s.points[static_cast<std::size_t>(order[j])].dot(axis);
      EXPECT_LE(a, b) << j;
      if (a == b) {
        EXPECT_LT(order[j - 1], order[j]) << "a tie keeps vertex order, " << j;
      }
    }
  }
  for (int c : seen)
    EXPECT_EQ(c, 1);
  // ties: along an axis that every point projects to zero on, the order is the identity
  SimplexMesh flat = s;
  for (auto& p : flat.points)
    p[2] = 0;
  const auto id = order_along(flat, Vec3d::UnitZ());
  for (std::size_t j = 0; j < id.size(); ++j)
    EXPECT_EQ(id[j], static_cast<std::int32_t>(j));
  // a NaN point sorts last instead of breaking the sort
  s.points[7][0] = std::numeric_limits<double>::quiet_NaN();
  const auto withnan = order_along(s, Vec3d::UnitX());
  EXPECT_EQ(withnan.back(), 7);
}

TEST(SimplexGeometry, MeanCurvatureExactOnSphere) {
  const double R = 7.5;
  const SimplexMesh s = jittered_sphere(R, Vec3d(10, -4, 2), 11);
  const auto g = compute_geometry(s);
  for (std::size_t i = 0; i < s.vertex_count(); ++i) {
    // The circumsphere of a vertex and its neighbours is the sphere itself: |H| = 1/R exactly.
    ASSERT_NEAR(std::abs(g.H[i]), 1.0 / R, 1e-10) << "vertex " << i;
    EXPECT_NEAR(g.eps[i].sum(), 1.0, 1e-12);
    // Positive (convex, outward normal) unless the jitter pushed the vertex outside its
    // neighbours' circle, onto the far side of their plane (H = sgn(h)/R).
    if (g.d[i] < g.r[i]) {
      EXPECT_GT(g.h[i], 0.0);
      EXPECT_NEAR(g.H[i], 1.0 / R, 1e-10);
    }
  }
}

TEST(SimplexGeometry, PlanarVertexHasZeroAngle) {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 3.0, 2));
  auto g = compute_geometry(s);
  s.points[0] = g.foot[0]; // into its neighbours' plane
  g = compute_geometry(s);
  EXPECT_NEAR(g.phi[0], 0.0, 1e-12);
  EXPECT_NEAR(g.H[0], 0.0, 1e-12);
  EXPECT_NEAR(simplex_height(2.0, 0.5, 0.0), 0.0, 0.0);
  EXPECT_NEAR(simplex_height(2.0, 0.0, M_PI / 2), 2.0, 1e-14);
  EXPECT_NEAR(simplex_height(2.0, 0.0, M_PI / 4), 2.0 * (std::sqrt(2.0) - 1.0), 1e-14);
}

TEST(SimplexGeometry, FundamentalRelationRebuildsEveryVertex) {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, 3));
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 0.01);
  for (auto& p : s.points) p = Vec3d(3 * p.x(), 2 * p.y(), p.z()) + Vec3d(n(rng), n(rng), n(rng));
  const auto g = compute_geometry(s);
  int checked = 0;
  for (std::size_t i = 0; i < s.vertex_count(); ++i) {
    const auto& nb = s.neighbors[i];
    const Vec3d p = simplex_reconstruct(s.points[static_cast<std::size_t>(nb[0])],
                                        s.points[static_cast<std::size_t>(nb[1])],
                                        s.points[static_cast<std::size_t>(nb[2])], g.eps[i], g.phi[i]);
    ASSERT_LT((p - s.points[i]).norm(), 1e-10 * g.r[i]) << "vertex " << i;
    ++checked;
  }
  EXPECT_EQ(checked, static_cast<int>(s.vertex_count()));
}

TEST(SimplexGeometry, InvariantUnderSimilarities) {
  SimplexMesh s = SimplexMesh::dual_of(make_torus(3.0, 1.2, 30, 14));
  const auto g0 = compute_geometry(s);
  const double scale = 2.5;
  const Mat3d R = Eigen::AngleAxisd(0.7, Vec3d(1, 2, -1).normalized()).toRotationMatrix();
  for (auto& p : s.points) p = scale * (R * p) + Vec3d(4, -1, 9);
  const auto g1 = compute_geometry(s);
  for (std::size_t i = 0; i < s.vertex_count(); ++i) {
    EXPECT_LT((g0.eps[i] - g1.eps[i]).norm(), 1e-9);
    EXPECT_NEAR(g0.phi[i], g1.phi[i], 1e-9);
    EXPECT_NEAR(g0.H[i] / scale, g1.H[i], 1e-9);
  }
}

// The series behind the simplex angle (atan2) and the target angle's sin/cos agree with libm to a
// few ulps on their small-argument ranges, on both sides of the switch-over, and hand larger
// arguments to libm unchanged.
TEST(SimplexGeometry, SmallAngleSeriesMatchLibm) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> t(-0.13, 0.13), x(1e-3, 1e3), big(-3.2, 3.2);
  const auto ulps = [](double a, double b) {
    return std::abs(a - b) / std::max(std::numeric_limits<double>::denorm_min(),
                                      std::numeric_limits<double>::epsilon() * std::abs(b));
  };
  double worst_atan = 0, worst_sin = 0, worst_cos = 0;
  for (int k = 0; k < 200000; ++k) {
    const double X = x(rng), Y = t(rng) * X;
    worst_atan = std::max(worst_atan, ulps(detail::simplex_atan2(Y, X), std::atan2(Y, X)));
    const double phi = 4.0 * t(rng); // |φ| up to 0.52: both paths
    double s = 0, c = 0;
    detail::simplex_sincos(phi, s, c);
    worst_sin = std::max(worst_sin, ulps(s, std::sin(phi)));
    worst_cos = std::max(worst_cos, ulps(c, std::cos(phi)));
    const double Xb = big(rng), Yb = big(rng); // mostly the libm path, all quadrants
    if (Xb > 0 && std::abs(Yb) <= 0.125 * Xb)
      EXPECT_LT(ulps(detail::simplex_atan2(Yb, Xb), std::atan2(Yb, Xb)), 4.0);
    else
      EXPECT_EQ(detail::simplex_atan2(Yb, Xb), std::atan2(Yb, Xb));
  }
  EXPECT_LT(worst_atan, 4.0);
  EXPECT_LT(worst_sin, 4.0);
  EXPECT_LT(worst_cos, 4.0);
  EXPECT_EQ(detail::simplex_atan2(0.0, 1.0), 0.0);
  EXPECT_EQ(detail::simplex_atan2(0.0, -1.0), std::atan2(0.0, -1.0)); // π: the libm branch
  std::printf("series vs libm, worst ulps: atan2 %.2f, sin %.2f, cos %.2f\n", worst_atan, worst_sin, worst_cos);
}

namespace {
// Every field of two geometries, bit for bit (memcmp of the doubles: −0 ≠ +0, NaN = NaN of the
// same payload); the first differing vertex of each field is reported.
void expect_bit_identical(const SimplexGeometry& ref, const SimplexGeometry& got,
                          std::size_t b, std::size_t e, const std::string& what) {
  const auto field = [&](const auto& r, const auto& q, const char* name) {
    ASSERT_EQ(r.size(), q.size()) << what << ": " << name;
    for (std::size_t i = b; i < e; ++i)
      if (std::memcmp(&r[i], &q[i], sizeof(r[i])) != 0) {
        ADD_FAILURE() << what << ": field " << name << " differs first at vertex " << i;
        return;
      }
  };
  field(ref.normal, got.normal, "normal");
  field(ref.eps, got.eps, "eps");
  field(ref.center, got.center, "center");
  field(ref.foot, got.foot, "foot");
  field(ref.r, got.r, "r");
  field(ref.h, got.h, "h");
  field(ref.d, got.d, "d");
  field(ref.phi, got.phi, "phi");
  field(ref.H, got.H, "H");
}

struct FallbackCounts {
  int degenerate = 0, libm_angle = 0, series = 0;
};

// Which branch the scalar reference took at each vertex of [b, e) (X and Y recomputed with the
// reference's own operations).
FallbackCounts count_branches(const SimplexGeometry& g, std::size_t b, std::size_t e) {
  FallbackCounts n;
  for (std::size_t i = b; i < e; ++i) {
    const double r = g.r[i], h = g.h[i], d = g.d[i];
    const double Y = 2.0 * r * h, X = r * r - d * d - h * h;
    if (g.normal[i] == Vec3d::Zero()) ++n.degenerate;
    else if (X > 0 && std::abs(Y) <= 0.125 * X) ++n.series;
    else ++n.libm_angle;
  }
  return n;
}

// geometry_range (SSE2 pairs) against geometry_range_scalar on the whole mesh through
// compute_geometry, and on ranges of odd and even length that start at odd and even vertices.
FallbackCounts check_against_scalar(const SimplexMesh& s, const std::string& what) {
  const auto n = static_cast<std::int64_t>(s.vertex_count());
  SimplexGeometry ref;
  ref.resize(s.vertex_count());
  detail::geometry_range_scalar(s, ref, 0, n);
  expect_bit_identical(ref, compute_geometry(s), 0, s.vertex_count(), what + ", compute_geometry");
  const std::int64_t ranges[][2] = {{1, n}, {0, n - 1}, {3, n - 2}, {5, 6}, {7, 10}};
  for (const auto& be : ranges) {
    SimplexGeometry got;
    got.resize(s.vertex_count());
    detail::geometry_range(s, got, be[0], be[1]);
    expect_bit_identical(ref, got, static_cast<std::size_t>(be[0]), static_cast<std::size_t>(be[1]),
                         what + ", range [" + std::to_string(be[0]) + ", " +
                             std::to_string(be[1]) + ")");
  }
  return count_branches(ref, 0, s.vertex_count());
}
} // namespace

namespace {
/// The dual of a level-4 unit icosphere moved far from the origin, scaled anisotropically and
/// perturbed by Gaussian noise of `noise` (× 40 mm) from `rng`: larger noise folds vertices over.
SimplexMesh perturbed_sphere(std::mt19937& rng, double noise) {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d::Zero(), 1.0, 4));
  std::normal_distribution<double> nd(0.0, noise);
  for (auto& p : s.points)
    p = Vec3d(-800 + 40 * p.x(), 1200 + 25 * p.y(), 3e3 + 60 * p.z()) +
        40.0 * Vec3d(nd(rng), nd(rng), nd(rng));
  return s;
}

/// A level-4 sphere with collinear (vertices 10, 41, 100) and coincident (150, 151) neighbour
/// triples at even and odd vertices, alone in their pair and in pairs of two degenerate vertices.
SimplexMesh degenerate_sphere() {
  SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d(1, 2, 3), 5.0, 4));
  const auto pts = [&](std::size_t i, int k) -> Vec3d& {
    return s.points[static_cast<std::size_t>(s.neighbors[i][static_cast<std::size_t>(k)])];
  };
  for (const std::size_t i : {std::size_t{10}, std::size_t{41}, std::size_t{100}}) // collinear
    pts(i, 2) = 0.25 * pts(i, 0) + 0.75 * pts(i, 1);
  for (const std::size_t i : {std::size_t{150}, std::size_t{151}}) // coincident: w = 0 exactly
    pts(i, 1) = pts(i, 2) = pts(i, 0);
  return s;
}
} // namespace

// The two-vertices-at-a-time SSE2 geometry pass equals the scalar code bit for bit in every
// field, including the vertices that fall back to it (collinear neighbours, angles outside the
// series) next to vertices that do not, and the odd last vertex of a range.
TEST(SimplexGeometry, PairedPassIsBitIdenticalToScalar) {
  for (int level = 2; level <= 4; ++level) {
    const SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d(12.5, -3, 40), 30.0, level));
    const auto n = check_against_scalar(s, "icosphere level " + std::to_string(level));
    std::printf("icosphere level %d: %zu vertices, %d series, %d libm angle, %d degenerate\n", level,
                s.vertex_count(), n.series, n.libm_angle, n.degenerate);
    // φ ≈ r / R: beyond the series' atan(1/8) on the coarse sphere, inside it on the fine one.
    if (level == 2) {
      EXPECT_EQ(n.libm_angle, static_cast<int>(s.vertex_count()));
    } else if (level == 4) {
      EXPECT_EQ(n.series, static_cast<int>(s.vertex_count()));
    }
  }
  // Perturbed vertices (fixed seed), far from the origin and anisotropically scaled; the larger
  // noise folds vertices over (libm angles) beside vertices on the series.
  std::mt19937 rng(2024);
  for (const double noise : {0.0005, 0.004, 0.05}) {
    const SimplexMesh s = perturbed_sphere(rng, noise);
    const auto n = check_against_scalar(s, "perturbed, noise " + std::to_string(noise));
    std::printf("perturbed, noise %g: %d series, %d libm angle, %d degenerate\n", noise, n.series,
                n.libm_angle, n.degenerate);
    EXPECT_GT(n.series, 0);
    if (noise >= 0.05) {
      EXPECT_GT(n.libm_angle, 10) << "the noisy mesh must exercise the fallback";
    }
  }
  // Collinear and coincident neighbour triples.
  const auto n = check_against_scalar(degenerate_sphere(), "degenerate neighbours");
  std::printf("degenerate neighbours: %d series, %d libm angle, %d degenerate\n", n.series,
              n.libm_angle, n.degenerate);
  EXPECT_GE(n.degenerate, 5);
  EXPECT_GT(n.series, 0);
}

namespace {
/// Compares internal_forces_range with internal_forces_range_scalar bit for bit on `s` for every
/// continuity, several rigidities and ranges; returns how many vertices of the C2 rigidity-1
/// neighbourhoods need the fallback (|φ*| > 1/2 or r ≤ 0).
int check_internal_against_scalar(const SimplexMesh& s, const std::string& what) {
  const SimplexGeometry g = compute_geometry(s);
  const auto n = static_cast<std::int64_t>(s.vertex_count());
  int fallback = 0;
  for (const int rigidity : {1, 2, 3}) {
    const Neighborhoods nbh = Neighborhoods::build(s, rigidity);
    if (rigidity == 1)
      for (std::size_t i = 0; i < s.vertex_count(); ++i) {
        double sum = 0;
        const auto o0 = nbh.offsets[i], o1 = nbh.offsets[i + 1];
        for (auto k = o0; k < o1; ++k)
          sum += g.phi[static_cast<std::size_t>(nbh.items[static_cast<std::size_t>(k)])];
        if (!(g.r[i] > 0) || (o1 > o0 && std::abs(sum / (o1 - o0)) > 0.5)) ++fallback;
      }
    for (const Regularity reg : {Regularity::c0, Regularity::c1, Regularity::c2, Regularity::g2}) {
      InternalForceOptions opt;
      opt.regularity = reg;
      std::vector<Vec3d> ref(s.vertex_count(), Vec3d::Constant(-7.0));
      detail::internal_forces_range_scalar(s, g, nbh, opt, nullptr, 0, n, ref.data());
      for (const auto& be :
           {std::array<std::int64_t, 2>{0, n}, std::array<std::int64_t, 2>{1, n},
            std::array<std::int64_t, 2>{0, n - 1}, std::array<std::int64_t, 2>{5, 6}}) {
        std::vector<Vec3d> got(s.vertex_count(), Vec3d::Constant(-7.0));
        detail::internal_forces_range(s, g, nbh, opt, nullptr, be[0], be[1], got.data());
        for (auto i = be[0]; i < be[1]; ++i) {
          const auto k = static_cast<std::size_t>(i);
          if (std::memcmp(ref[k].data(), got[k].data(), sizeof(Vec3d)) != 0) {
            ADD_FAILURE() << what << ", rigidity " << rigidity << ", regularity "
                          << static_cast<int>(reg) << ", vertex " << i << ": " << ref[k].transpose()
                          << " vs " << got[k].transpose();
            return -1;
          }
        }
      }
    }
  }
  return fallback;
}
} // namespace

// The two-vertices-at-a-time SSE2 internal-force pass (C1 and C2 with the uniform metric) equals
// the scalar code bit for bit, with vertices that fall back to it (large simplex angles,
// collinear neighbours) beside vertices that do not, and odd ranges; the other continuities
// take the scalar code itself.
TEST(SimplexInternalForces, PairedPassIsBitIdenticalToScalar) {
  for (int level = 1; level <= 4; ++level) {
    const SimplexMesh s = SimplexMesh::dual_of(make_icosphere(Vec3d(12.5, -3, 40), 30.0, level));
    const int fb = check_internal_against_scalar(s, "icosphere level " + std::to_string(level));
    std::printf("icosphere level %d: %zu vertices, %d need the fallback\n", level, s.vertex_count(),
                fb);
    if (level == 4) {
      EXPECT_EQ(fb, 0);
    }
  }
  std::mt19937 rng(7);
  for (const double noise : {0.004, 0.08}) {
    const SimplexMesh s = perturbed_sphere(rng, noise);
    const int fb = check_internal_against_scalar(s, "perturbed, noise " + std::to_string(noise));
    std::printf("perturbed, noise %g: %d need the fallback\n", noise, fb);
    if (noise > 0.05) {
      EXPECT_GT(fb, 0) << "the noisy mesh must exercise the fallback";
    }
  }
  EXPECT_GT(check_internal_against_scalar(degenerate_sphere(), "degenerate neighbours"), 0);
}

// The two-vertices-at-a-time explicit update equals the scalar one bit for bit: positions and
// the sum and maximum of the step lengths, with clamped and unclamped vertices side by side, a
// vertex at rest, and odd ranges.
TEST(SimplexUpdate, PairedExplicitUpdateIsBitIdenticalToScalar) {
  constexpr std::size_t n = 1001;
  std::mt19937 rng(5);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<Vec3d> p(n), prev(n), fi(n), fe(n);
  int clamped = 0;
  for (std::size_t i = 0; i < n; ++i) {
    p[i] = Vec3d(-300 + 600 * nd(rng), 40 * nd(rng), 1e3 + nd(rng));
    const double scale = (i % 3 == 0) ? 2.0 : 0.05; // every third vertex moves more than max_step
    prev[i] = p[i] - scale * Vec3d(nd(rng), nd(rng), nd(rng));
    fi[i] = scale * Vec3d(nd(rng), nd(rng), nd(rng));
    fe[i] = scale * Vec3d(nd(rng), nd(rng), nd(rng));
  }
  prev[7] = p[7]; // at rest: no displacement
  fi[7] = fe[7] = Vec3d::Zero();
  for (const auto& be :
       {std::array<std::int64_t, 2>{0, std::int64_t{n}},
        std::array<std::int64_t, 2>{1, std::int64_t{n}}, std::array<std::int64_t, 2>{3, 4}}) {
    std::vector<Vec3d> ref(n, Vec3d::Constant(-9.0)), got(n, Vec3d::Constant(-9.0));
    const auto r = detail::explicit_update_range_scalar(
        p.data(), prev.data(), fi.data(), fe.data(), 0.35, 0.3, 0.5, 1.0, be[0], be[1], ref.data());
    const auto g = detail::explicit_update_range(p.data(), prev.data(), fi.data(), fe.data(), 0.35,
                                                 0.3, 0.5, 1.0, be[0], be[1], got.data());
    EXPECT_EQ(std::memcmp(&r.sum, &g.sum, sizeof(double)), 0) << r.sum << " vs " << g.sum;
    EXPECT_EQ(std::memcmp(&r.max, &g.max, sizeof(double)), 0) << r.max << " vs " << g.max;
    for (std::size_t i = 0; i < n; ++i)
      ASSERT_EQ(std::memcmp(ref[i].data(), got[i].data(), sizeof(Vec3d)), 0)
          << "vertex " << i << ": " << ref[i].transpose() << " vs " << got[i].transpose();
    if (be[1] - be[0] > 2)
      for (auto i = be[0]; i < be[1]; ++i)
        clamped +=
            (ref[static_cast<std::size_t>(i)] - p[static_cast<std::size_t>(i)]).norm() > 0.999999;
  }
  EXPECT_GT(clamped, 300) << "the clamp must be exercised";
}
