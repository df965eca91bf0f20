// The MC33 interior test: interior_components (one node per sign run of a vertical edge)
// against interior_components_reference (the plain z-sweep graph, a node per slice corner and
// interval), which must give the same partition of the eight corners for every cell; and both
// against the components of {F > 0} and {F < 0} counted on a fine grid of the trilinear
// interpolant, for cells whose interior connection is not decided by a sliver.
#include "mesh/detail/mc33_tables.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <vector>

namespace anatomesh::detail::mc33 {
namespace {

/// Whether corners a and b share a component, for every pair: the partition without its ids.
std::array<bool, 64> same_component(const int comp[8]) {
  std::array<bool, 64> s{};
  for (int a = 0; a < 8; ++a)
    for (int b = 0; b < 8; ++b)
      s[static_cast<std::size_t>(8 * a + b)] = comp[a] == comp[b];
  return s;
}

/// Cells whose corner signs make the interior test matter: each case with two same-sign
/// corners that no face path joins (body or face diagonals), values of every magnitude.
std::vector<std::array<double, 8>> random_cells(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> scale(-6, 2);
  std::vector<std::array<double, 8>> cells;
  for (std::size_t k = 0; k < n; ++k) {
    std::array<double, 8> b{};
    for (double& v : b) {
      v = u(rng) * std::pow(10.0, scale(rng) / 2.0);
      if (v == 0) v = 1e-9;
    }
    // a third with the classic tunnel pattern (opposite corners of one sign, the others mixed)
    if (k % 3 == 0) {
      for (int c : {0, 6})
        b[static_cast<std::size_t>(c)] = std::abs(b[static_cast<std::size_t>(c)]);
      for (int c : {1, 3, 4})
        b[static_cast<std::size_t>(c)] = -std::abs(b[static_cast<std::size_t>(c)]);
    }
    cells.push_back(b);
  }
  return cells;
}

TEST(Mc33Interior, RunGraphGivesTheReferencePartition) {
  int joined = 0, split = 0;
  for (const auto& b : random_cells(400000, 11)) {
    int fast[8], ref[8];
    interior_components(b.data(), fast);
    interior_components_reference(b.data(), ref);
    const auto sf = same_component(fast), sr = same_component(ref);
    ASSERT_EQ(sf, sr) << "b = " << b[0] << " " << b[1] << " " << b[2] << " " << b[3] << " " << b[4]
                      << " " << b[5] << " " << b[6] << " " << b[7];
    // corners of different sign never share a component
    for (int a = 0; a < 8; ++a)
      for (int c = 0; c < 8; ++c) {
        if ((b[static_cast<std::size_t>(a)] > 0) != (b[static_cast<std::size_t>(c)] > 0)) {
          ASSERT_NE(fast[a], fast[c]);
        }
      }
    // the tunnel pattern: corners 0 and 6 joined through the interior or not
    if (b[0] > 0 && b[6] > 0 && b[1] < 0 && b[3] < 0 && b[4] < 0 && b[2] < 0 && b[5] < 0 &&
        b[7] < 0)
      ++(fast[0] == fast[6] ? joined : split);
  }
  // both outcomes of the body-diagonal case (MC33 case 4.1 against 4.2) occur among the cells
  EXPECT_GT(joined, 100);
  EXPECT_GT(split, 100);
}

/// The partition of the corners by paths on the cell's six faces alone: neighbours of one sign
/// on a face are joined, and on a face whose corners alternate, the diagonal that the asymptotic
/// decider joins (the positive one iff the product of its values exceeds the negative one's).
std::array<bool, 64> face_partition(const std::array<double, 8>& b) {
  // corner c: x = 1 for 1, 2, 5, 6; y = 1 for 2, 3, 6, 7; z = 1 for 4..7; each face in cyclic order
  const int faces[6][4] = {{0, 1, 2, 3}, {4, 5, 6, 7}, {0, 1, 5, 4},
                           {3, 2, 6, 7}, {0, 3, 7, 4}, {1, 2, 6, 5}};
  int comp[8] = {0, 1, 2, 3, 4, 5, 6, 7};
  const auto join = [&](int x, int y) {
    const int from = comp[y], to = comp[x];
    for (int& c : comp)
      if (c == from) c = to;
  };
  const auto pos = [&](int c) { return b[static_cast<std::size_t>(c)] > 0; };
  for (const auto& f : faces) {
    for (int k = 0; k < 4; ++k)
      if (pos(f[k]) == pos(f[(k + 1) % 4])) join(f[k], f[(k + 1) % 4]);
    if (pos(f[0]) == pos(f[2]) && pos(f[1]) == pos(f[3]) && pos(f[0]) != pos(f[1])) {
      const double d02 = b[static_cast<std::size_t>(f[0])] * b[static_cast<std::size_t>(f[2])];
      const double d13 = b[static_cast<std::size_t>(f[1])] * b[static_cast<std::size_t>(f[3])];
      const bool join_pos = pos(f[0]) ? d02 > d13 : d13 > d02;
      if (pos(f[0]) == join_pos)
        join(f[0], f[2]);
      else
        join(f[1], f[3]);
    }
  }
  return same_component(comp);
}

TEST(Mc33Interior, PreTestNeverMissesAnInteriorJoin) {
  // interior_joins lets cell_triangles skip the sweep: it may report a sign needlessly but must
  // never leave out the sign of two corners that the interior joins and the faces do not; and it
  // is to rule out nearly every cell without such a join.
  int flagged = 0, joined_cells = 0, pairs[2] = {0, 0};
  for (const auto& b : random_cells(400000, 23)) {
    int ref[8];
    interior_components_reference(b.data(), ref);
    const auto inside = same_component(ref), faces = face_partition(b);
    const unsigned may = interior_joins(b.data());
    bool joined = false;
    for (int x = 0; x < 8; ++x)
      for (int y = x + 1; y < 8; ++y) {
        const auto k = static_cast<std::size_t>(8 * x + y);
        if (!inside[k] || faces[k]) continue;
        const bool positive = b[static_cast<std::size_t>(x)] > 0;
        ++pairs[positive ? 0 : 1];
        joined = true;
        ASSERT_NE(may & (positive ? kJoinPositive : kJoinNegative), 0u)
            << "corners " << x << " " << y << ", b = " << b[0] << " " << b[1] << " " << b[2] << " "
            << b[3] << " " << b[4] << " " << b[5] << " " << b[6] << " " << b[7];
      }
    joined_cells += joined;
    flagged += may != 0;
  }
  std::printf("%d cells flagged, %d with joins through the interior (%d positive and %d "
              "negative pairs)\n",
              flagged, joined_cells, pairs[0], pairs[1]);
  EXPECT_GT(pairs[0], 1000); // the property is exercised for both signs
  EXPECT_GT(pairs[1], 1000);
  // measured: 11,992 cells flagged for 11,905 with a join
  EXPECT_LT(flagged, joined_cells + joined_cells / 20);
}

TEST(Mc33Interior, ZipperPreTestKeepsEveryTube) {
  // The zippers of the tube search reject, per loop edge, viewpoints where no vertex of the other
  // loop can close a triangle with it; the plain dynamic programme (pre-test off) is the
  // reference: every cell must get the same triangles and interior vertices.
  int tubes = 0;
  for (const auto& b : random_cells(100000, 31)) {
    int cc = 0;
    for (int k = 0; k < 8; ++k)
      if (b[static_cast<std::size_t>(k)] > 0) cc |= 1 << k;
    if (!tables().needs_test[cc] || interior_joins(b.data()) == 0) continue;
    std::vector<LocalTri> with, without;
    Interior iw, io;
    set_zipper_pretest(true);
    cell_triangles(b.data(), cc, with, iw);
    set_zipper_pretest(false);
    cell_triangles(b.data(), cc, without, io);
    set_zipper_pretest(true);
    ASSERT_EQ(with, without) << "case " << cc;
    ASSERT_EQ(iw.used, io.used);
    ASSERT_EQ(iw.at, io.at);
    bool tube = false; // a tube adds triangles between two loops' vertices or a ring (ids ≥ 16)
    for (const auto& t : with)
      for (auto id : t)
        tube = tube || id >= 16;
    tubes += tube;
  }
  std::printf("%d cells with ring tubes compared\n", tubes);
  EXPECT_GT(tubes, 100);
}

/// Components of {F > 0} and {F < 0} among the eight corners, by flood fill on an m³ lattice of
/// the trilinear interpolant (6-connected lattice points of equal sign).
std::array<bool, 64> lattice_partition(const std::array<double, 8>& b, int m) {
  const auto F = [&](double x, double y, double z) {
    return b[0] * (1 - x) * (1 - y) * (1 - z) + b[1] * x * (1 - y) * (1 - z) +
           b[2] * x * y * (1 - z) + b[3] * (1 - x) * y * (1 - z) + b[4] * (1 - x) * (1 - y) * z +
           b[5] * x * (1 - y) * z + b[6] * x * y * z + b[7] * (1 - x) * y * z;
  };
  const int n = m + 1;
  std::vector<int> label(static_cast<std::size_t>(n * n * n), -1);
  std::vector<std::int8_t> sign(label.size());
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        sign[static_cast<std::size_t>((k * n + j) * n + i)] =
            F(double(i) / m, double(j) / m, double(k) / m) > 0;
  int next = 0;
  std::vector<int> stack;
  for (std::size_t v = 0; v < label.size(); ++v) {
    if (label[v] >= 0) continue;
    label[v] = next;
    stack.push_back(static_cast<int>(v));
    while (!stack.empty()) {
      const int w = stack.back();
      stack.pop_back();
      const int i = w % n, j = w / n % n, k = w / (n * n);
      const int nb[6][3] = {{i - 1, j, k}, {i + 1, j, k}, {i, j - 1, k},
                            {i, j + 1, k}, {i, j, k - 1}, {i, j, k + 1}};
      for (const auto& q : nb) {
        if (q[0] < 0 || q[1] < 0 || q[2] < 0 || q[0] >= n || q[1] >= n || q[2] >= n) continue;
        const auto x = static_cast<std::size_t>((q[2] * n + q[1]) * n + q[0]);
        if (label[x] >= 0 || sign[x] != sign[static_cast<std::size_t>(w)]) continue;
        label[x] = next;
        stack.push_back(static_cast<int>(x));
      }
    }
    ++next;
  }
  int comp[8];
  for (int c = 0; c < 8; ++c) {
    const int i = (c == 1 || c == 2 || c == 5 || c == 6) ? m : 0;
    const int j = (c == 2 || c == 3 || c == 6 || c == 7) ? m : 0;
    const int k = c >= 4 ? m : 0;
    comp[c] = label[static_cast<std::size_t>((k * n + j) * n + i)];
  }
  return same_component(comp);
}

TEST(Mc33Interior, MatchesAFineLatticeOfTheInterpolant) {
  // Values of one scale, so that the regions are not slivers thinner than the lattice; a cell
  // counts only when the lattice partition is the same at m = 24 and m = 48 (settled).
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int compared = 0, joined = 0;
  for (int k = 0; k < 2000 && compared < 200; ++k) {
    std::array<double, 8> b{};
    for (double& v : b)
      v = u(rng);
    for (int c : {0, 6})
      b[static_cast<std::size_t>(c)] = std::abs(b[static_cast<std::size_t>(c)]);
    for (int c : {1, 3, 4})
      b[static_cast<std::size_t>(c)] = -std::abs(b[static_cast<std::size_t>(c)]);
    const auto coarse = lattice_partition(b, 24);
    if (coarse != lattice_partition(b, 48)) continue;
    int comp[8];
    interior_components(b.data(), comp);
    EXPECT_EQ(same_component(comp), coarse);
    ++compared;
    joined += comp[0] == comp[6];
  }
  std::printf("%d settled cells compared, %d joined through the interior\n", compared, joined);
  EXPECT_GE(compared, 200);
  EXPECT_GT(joined, 10);
  EXPECT_LT(joined, compared - 10);
}

} // namespace
} // namespace anatomesh::detail::mc33
