// Marching cubes (MC33) and marching tetrahedra: topology of every cube configuration against the
// trilinear interpolant, watertightness on random fields, analytic SDFs in oblique anisotropic
// and left-handed geometry, and agreement with VTK's flying edges on real MR data.
#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/image/filters.hpp"
#include "anatomesh/mesh/distance.hpp"
#include "anatomesh/mesh/intersect.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "anatomesh/mesh/measures.hpp"
#include "support/itk_bridge.hpp"
#include "support/paths.hpp"

#include <gtest/gtest.h>
#include <itkImageFileReader.h>
#include <itkNiftiImageIOFactory.h>
#include <vtkFlyingEdges3D.h>
#include <vtkImageData.h>
#include <vtkMassProperties.h>
#include <vtkFloatArray.h>
#include <vtkPointData.h>
#include <vtkPolyData.h>
#include <vtkSmartPointer.h>
#include <vtkTriangleFilter.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <functional>
#include <map>
#include <random>
#include <set>
#include <thread>
#include <unordered_map>

namespace anatomesh {
namespace {

Mat3d rotation(double ax, double ay, double az) {
  Mat3d rx, ry, rz;
  rx << 1, 0, 0, 0, std::cos(ax), -std::sin(ax), 0, std::sin(ax), std::cos(ax);
  ry << std::cos(ay), 0, std::sin(ay), 0, 1, 0, -std::sin(ay), 0, std::cos(ay);
  rz << std::cos(az), -std::sin(az), 0, std::sin(az), std::cos(az), 0, 0, 0, 1;
  return rz * ry * rx;
}

/// Oblique, anisotropic geometry; left-handed when `left` (one axis flipped).
ImageGeometry oblique_geometry(std::int64_t n, Vec3d spacing, bool left) {
  ImageGeometry g;
  g.size = {n, n, n, 1};
  g.spacing = spacing;
  g.direction = rotation(0.3, -0.5, 0.7);
  if (left) g.direction.col(1) *= -1.0;
  g.origin = Vec3d(-12.5, 30.0, 7.25);
  return g;
}

Vec3d centre_of(const ImageGeometry& g) {
  return g.index_to_world(Vec3d(double(g.size[0] - 1) / 2, double(g.size[1] - 1) / 2,
                                double(g.size[2] - 1) / 2));
}

template <class F> Image<float> sample(const ImageGeometry& g, F f) {
  Image<float> img(g);
  for (std::int64_t k = 0; k < g.size[2]; ++k)
    for (std::int64_t j = 0; j < g.size[1]; ++j)
      for (std::int64_t i = 0; i < g.size[0]; ++i)
        img(i, j, k) = static_cast<float>(f(g.index_to_world(Vec3d(double(i), double(j), double(k)))));
  return img;
}

void expect_closed_manifold(const TriMesh& m, const std::string& what) {
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed) << what << ": boundary " << t.boundary_edges << " nonmanifold "
                        << t.nonmanifold_edges;
  EXPECT_TRUE(t.oriented) << what;
  EXPECT_EQ(t.boundary_edges, 0) << what;
  EXPECT_EQ(t.nonmanifold_edges, 0) << what;
  EXPECT_EQ(t.nonmanifold_vertices, 0) << what;
  EXPECT_EQ(t.unreferenced_vertices, 0) << what;
}

// ---------------------------------------------------------------------------------------------
// Reference topology of the trilinear interpolant of a small grid, by fine sampling: the
// superlevel set P as a union of closed fine cubes (26-connected), its complement 6-connected.
// Surfaces = components(P) + components(complement) − 1 and χ(surface) = 2 χ(P).
// Only the box [lo, hi] (index units) is sampled, padded by one fine layer of "outside"; the
// caller guarantees that P lies inside the box, and `box_clear` reports whether every sample on
// the box boundary is indeed outside (so nothing of P was cut off).
struct RefTopology {
  int surfaces = 0;
  long euler = 0;
  bool box_clear = true;
};

/// 8 · (contribution of one lattice vertex to χ of a union of closed cubes) for the 256
/// configurations of its 8 incident cubes (bit b: cube at offset (b&1, b>>1&1, b>>2&1) is in):
/// 8·[vertex] − 4·#edges + 2·#faces − #cubes (an edge has 2 ends, a face 4 corners, a cube 8).
const std::array<int, 256>& euler_table() {
  static const std::array<int, 256> t = [] {
    std::array<int, 256> r{};
    for (int c = 0; c < 256; ++c) {
      auto in = [&](int x, int y, int z) { return (c >> (x | (y << 1) | (z << 2))) & 1; };
      const int v = c != 0;
      int e = 0, f = 0;
      // half-edges at the vertex: along axis d on side s, present iff one of the 4 cubes on that
      // side touching the axis line is in.
      for (int d = 0; d < 3; ++d)
        for (int s = 0; s < 2; ++s) {
          bool any = false;
          for (int u = 0; u < 2; ++u)
            for (int w = 0; w < 2; ++w) {
              int q[3];
              q[d] = s;
              q[(d + 1) % 3] = u;
              q[(d + 2) % 3] = w;
              any = any || in(q[0], q[1], q[2]);
            }
          e += any;
        }
      // face quarters at the vertex: plane normal d, quadrant (s1, s2), present iff one of the
      // two cubes on either side of it is in.
      for (int d = 0; d < 3; ++d)
        for (int s1 = 0; s1 < 2; ++s1)
          for (int s2 = 0; s2 < 2; ++s2) {
            bool any = false;
            for (int u = 0; u < 2; ++u) {
              int q[3];
              q[d] = u;
              q[(d + 1) % 3] = s1;
              q[(d + 2) % 3] = s2;
              any = any || in(q[0], q[1], q[2]);
            }
            f += any;
          }
      const int n = std::popcount(static_cast<unsigned>(c));
      r[static_cast<std::size_t>(c)] = 8 * v - 4 * e + 2 * f - n;
    }
    return r;
  }();
  return t;
}

RefTopology trilinear_reference(const Image<float>& img, float iso, int sub,
                                Vec3d lo = Vec3d::Constant(-1), Vec3d hi = Vec3d::Constant(-1)) {
  const auto& g = img.geometry();
  if (lo[0] < 0) {
    lo = Vec3d::Zero();
    hi = Vec3d(double(g.size[0] - 1), double(g.size[1] - 1), double(g.size[2] - 1));
  }
  std::int64_t n[3];
  for (int a = 0; a < 3; ++a) n[a] = std::int64_t(std::llround((hi[a] - lo[a]) * sub)) + 1;
  // padded by two fine samples of "outside" on each side (no bounds checks below)
  const std::int64_t m[3] = {n[0] + 4, n[1] + 4, n[2] + 4};
  std::vector<std::uint8_t> in(static_cast<std::size_t>(m[0] * m[1] * m[2]), 0);
  auto at = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
    return static_cast<std::size_t>((k * m[1] + j) * m[0] + i);
  };
  RefTopology r;
  // trilinear weights per axis: cell index and fraction of every fine sample
  std::vector<std::int64_t> c0[3];
  std::vector<double> fr[3];
  for (int a = 0; a < 3; ++a)
    for (std::int64_t i = 0; i < n[a]; ++i) {
      const double x = lo[a] + double(i) / sub;
      const std::int64_t x0 = std::clamp<std::int64_t>(std::int64_t(std::floor(x)), 0, g.size[a] - 2);
      c0[a].push_back(x0);
      fr[a].push_back(x - double(x0));
    }
  for (std::int64_t k = 0; k < n[2]; ++k)
    for (std::int64_t j = 0; j < n[1]; ++j)
      for (std::int64_t i = 0; i < n[0]; ++i) {
        const std::int64_t x0 = c0[0][size_t(i)], y0 = c0[1][size_t(j)], z0 = c0[2][size_t(k)];
        const double u = fr[0][size_t(i)], v = fr[1][size_t(j)], w = fr[2][size_t(k)];
        auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
        auto row = [&](std::int64_t y, std::int64_t z) {
          return lerp(img(x0, y, z), img(x0 + 1, y, z), u);
        };
        const double f = lerp(lerp(row(y0, z0), row(y0 + 1, z0), v),
                              lerp(row(y0, z0 + 1), row(y0 + 1, z0 + 1), v), w);
        const bool inside = f > iso;
        in[at(i + 2, j + 2, k + 2)] = inside;
        const bool on_box = i == 0 || j == 0 || k == 0 || i == n[0] - 1 || j == n[1] - 1 ||
                            k == n[2] - 1;
        if (on_box && inside) r.box_clear = false;
      }
  auto components = [&](std::uint8_t want, bool full) {
    std::vector<std::int64_t> offs;
    for (int dk = -1; dk <= 1; ++dk)
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di) {
          const int nz = (di != 0) + (dj != 0) + (dk != 0);
          if (nz == 0 || (!full && nz != 1)) continue;
          offs.push_back((dk * m[1] + dj) * m[0] + di);
        }
    // the outer padding layer is marked seen: never a seed, never entered (the inner padding
    // layer connects the outside all around)
    std::vector<std::uint8_t> seen(in.size(), 0);
    for (std::int64_t k = 0; k < m[2]; ++k)
      for (std::int64_t j = 0; j < m[1]; ++j)
        for (std::int64_t i = 0; i < m[0]; ++i)
          if (i == 0 || j == 0 || k == 0 || i == m[0] - 1 || j == m[1] - 1 || k == m[2] - 1)
            seen[at(i, j, k)] = 1;
    int count = 0;
    std::vector<std::int64_t> stack;
    stack.reserve(in.size()); // no regrowth while flooding
    for (std::size_t s = 0; s < in.size(); ++s) {
      if (in[s] != want || seen[s]) continue;
      ++count;
      seen[s] = 1;
      stack.push_back(std::int64_t(s));
      while (!stack.empty()) {
        const std::int64_t c = stack.back();
        stack.pop_back();
        for (std::int64_t o : offs) {
          const auto q = static_cast<std::size_t>(c + o);
          if (in[q] == want && !seen[q]) {
            seen[q] = 1;
            stack.push_back(std::int64_t(q));
          }
        }
      }
    }
    return count;
  };
  // χ of the union of closed cubes, summed over lattice vertices (vertex (i,j,k) is the corner
  // shared by cubes (i-1..i, j-1..j, k-1..k)); the padding keeps every lookup inside.
  const auto& table = euler_table();
  long chi8 = 0;
  for (std::int64_t k = 1; k < m[2]; ++k)
    for (std::int64_t j = 1; j < m[1]; ++j)
      for (std::int64_t i = 1; i < m[0]; ++i) {
        int c = 0;
        for (int b = 0; b < 8; ++b)
          c |= in[at(i - 1 + (b & 1), j - 1 + ((b >> 1) & 1), k - 1 + ((b >> 2) & 1))] << b;
        chi8 += table[size_t(c)];
      }
  r.surfaces = components(1, true) + components(0, false) - 1;
  r.euler = 2 * (chi8 / 8);
  return r;
}

int mesh_surfaces(const MeshTopology& t) { return static_cast<int>(t.components); }

// A 4×4×4 grid, outside value −1 everywhere except the central cell's corners.
Image<float> embed_cell(const std::array<float, 8>& v) {
  ImageGeometry g;
  g.size = {4, 4, 4, 1};
  Image<float> img(g, -1.0f);
  static const int cx[8] = {0, 1, 1, 0, 0, 1, 1, 0}, cy[8] = {0, 0, 1, 1, 0, 0, 1, 1},
                   cz[8] = {0, 0, 0, 0, 1, 1, 1, 1};
  for (int c = 0; c < 8; ++c) img(1 + cx[c], 1 + cy[c], 1 + cz[c]) = v[static_cast<std::size_t>(c)];
  return img;
}

std::string signature(const std::array<float, 8>& v) {
  auto tris = detail::mc33_cell_triangles(v, 0.0f);
  for (auto& t : tris) std::rotate(t.begin(), std::min_element(t.begin(), t.end()), t.end());
  std::sort(tris.begin(), tris.end());
  std::string s;
  for (const auto& t : tris) s += std::to_string(t[0]) + "," + std::to_string(t[1]) + "," + std::to_string(t[2]) + ";";
  return s;
}

/// Runs body(i) for i in [0, n) on all cores, one item per chunk (the thread setting in force
/// before is restored after). Failures are collected by the caller, in item order.
void for_items_in_parallel(std::int64_t n, const std::function<void(std::int64_t)>& body) {
  const int before = thread_count();
  set_threads(std::max(2, static_cast<int>(std::thread::hardware_concurrency())));
  parallel_for(0, n, 1, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t i = b; i < e; ++i) body(i);
  });
  set_threads(before);
}

TEST(MarchingCubes, EveryConfigurationMatchesTrilinearTopology) {
  // For each of the 256 sign configurations, draw corner magnitudes at random and keep one
  // representative of every distinct triangulation the MC33 logic produces (face decider outcomes
  // and interior tunnels); each is embedded in a grid of outside values and its topology compared
  // with the finely sampled trilinear interpolant. The superlevel set of the embedded cell lies
  // within [0.5, 2.5]³ (index units: every corner magnitude is at most 1 and the neighbours are
  // −1), so only that box is sampled (`box_clear` checks it); the cases run in parallel.
  std::mt19937 rng(12345);
  std::uniform_real_distribution<float> mag(0.05f, 1.0f);
  struct Item {
    int cc;
    std::string sig;
    std::array<float, 8> v;
  };
  std::vector<Item> items;
  int cases_with_variants = 0;
  for (int cc = 0; cc < 256; ++cc) {
    std::map<std::string, std::array<float, 8>> reps;
    for (int draw = 0; draw < 200; ++draw) {
      std::array<float, 8> v{};
      for (int c = 0; c < 8; ++c)
        v[static_cast<std::size_t>(c)] = ((cc >> c) & 1) ? mag(rng) : -mag(rng);
      reps.emplace(signature(v), v);
    }
    for (const auto& [sig, v] : reps) items.push_back({cc, sig, v});
    if (reps.size() > 1) ++cases_with_variants;
  }
  struct Outcome {
    std::string failure;
    bool unstable = false;
  };
  std::vector<Outcome> outcomes(items.size());
  const Vec3d lo = Vec3d::Constant(0.5), hi = Vec3d::Constant(2.5);
  for_items_in_parallel(std::int64_t(items.size()), [&](std::int64_t n) {
    const Item& it = items[static_cast<std::size_t>(n)];
    Outcome& o = outcomes[static_cast<std::size_t>(n)];
    const Image<float> img = embed_cell(it.v);
    const TriMesh mc = marching_cubes(img.cview(), 0.0f, {.compute_normals = false});
    const MeshTopology t = mesh_topology(mc);
    const std::string what = "case " + std::to_string(it.cc) + " [" + it.sig + "]";
    if (it.cc != 0 && !(t.closed && t.oriented && t.nonmanifold_vertices == 0 &&
                        mesh_volume(mc) > 0)) {
      o.failure = what + ": not a closed oriented manifold of positive volume";
      return;
    }
    // the sampled reference is trusted where two resolutions agree (a saddle within a fine
    // voxel of the iso-value makes the sampling itself ambiguous)
    const RefTopology ref = trilinear_reference(img, 0.0f, 16, lo, hi);
    const RefTopology ref2 = trilinear_reference(img, 0.0f, 27, lo, hi);
    if (!ref.box_clear || !ref2.box_clear) {
      o.failure = what + ": superlevel set reaches the sampled box";
      return;
    }
    if (ref.surfaces != ref2.surfaces || ref.euler != ref2.euler) {
      o.unstable = true;
      return;
    }
    if (mesh_surfaces(t) != ref.surfaces || t.euler != ref.euler)
      o.failure = what + ": surfaces " + std::to_string(mesh_surfaces(t)) + " (reference " +
                  std::to_string(ref.surfaces) + "), euler " + std::to_string(t.euler) +
                  " (reference " + std::to_string(ref.euler) + ")";
  });
  int tested = 0, unstable = 0;
  for (const Outcome& o : outcomes) {
    if (!o.failure.empty()) ADD_FAILURE() << o.failure;
    else if (o.unstable) ++unstable;
    else ++tested;
  }
  // the ambiguous configurations were realised in more than one way, and nearly all compared
  EXPECT_GT(cases_with_variants, 100);
  EXPECT_GT(tested, 20 * unstable);
  RecordProperty("configurations_tested", tested);
  RecordProperty("configurations_unstable_reference", unstable);
}

TEST(MarchingCubes, AmbiguousFaceBothWays) {
  // Face ambiguity (case 3: corners 0 and 2 above iso on the bottom face): the asymptotic
  // decider joins them when a0·a2 > a1·a3.
  const std::array<float, 8> joined{1.0f, -0.2f, 1.0f, -0.2f, -1, -1, -1, -1};
  const std::array<float, 8> separated{0.2f, -1.0f, 0.2f, -1.0f, -1, -1, -1, -1};
  const auto tj = mesh_topology(marching_cubes(embed_cell(joined).cview(), 0.0f));
  const auto ts = mesh_topology(marching_cubes(embed_cell(separated).cview(), 0.0f));
  EXPECT_EQ(tj.components, 1);
  EXPECT_EQ(ts.components, 2);
  EXPECT_EQ(trilinear_reference(embed_cell(joined), 0.0f, 24).surfaces, 1);
  EXPECT_EQ(trilinear_reference(embed_cell(separated), 0.0f, 24).surfaces, 2);
}

TEST(MarchingCubes, InteriorTunnelBothWays) {
  // Case 4 (corners 0 and 6 above iso, no ambiguous face): a tunnel through the cell interior
  // joins them when the trilinear interpolant is above iso along the diagonal.
  const std::array<float, 8> tunnel{1.0f, -0.1f, -0.1f, -0.1f, -0.1f, -0.1f, 1.0f, -0.1f};
  const std::array<float, 8> apart{0.2f, -1.0f, -1.0f, -1.0f, -1.0f, -1.0f, 0.2f, -1.0f};
  // the central cell alone (corners of neighbouring cells are all -1 and do not join the two)
  const auto tt = mesh_topology(marching_cubes(embed_cell(tunnel).cview(), 0.0f));
  const auto ta = mesh_topology(marching_cubes(embed_cell(apart).cview(), 0.0f));
  const auto rt = trilinear_reference(embed_cell(tunnel), 0.0f, 24);
  const auto ra = trilinear_reference(embed_cell(apart), 0.0f, 24);
  EXPECT_EQ(rt.surfaces, 1);
  EXPECT_EQ(ra.surfaces, 2);
  EXPECT_EQ(tt.components, rt.surfaces);
  EXPECT_EQ(ta.components, ra.surfaces);
  EXPECT_EQ(tt.euler, rt.euler);
  EXPECT_EQ(ta.euler, ra.euler);
}

TEST(MarchingCubes, TunnelBandDoesNotFoldOntoItself) {
  // Case 6.1.2 (corners 3, 6, 5 below iso, face +y ambiguous, the interior joins corner 3 to
  // edge 5–6): a tube of 3 + 4 vertices. Chosen from edge midpoints, the band folded through
  // itself for these crossings (found on a random field, mirrored in y here: the geometric band
  // needs a chord on the ambiguous face, allowed on the upper faces only); chosen from the actual
  // crossings (all triangles facing one viewpoint in the tunnel) it must not — exact test, every
  // contact counts.
  const std::array<float, 8> cell{0.119f, 0.309f, 0.833f, -0.911f, 0.259f, -0.851f, -0.076f, 0.338f};
  const Image<float> img = embed_cell(cell);
  const TriMesh m = marching_cubes(img.cview(), 0.0f, {.compute_normals = false});
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed && t.oriented);
  EXPECT_EQ(t.nonmanifold_edges, 0);
  const auto ref = trilinear_reference(img, 0.0f, 24);
  EXPECT_EQ(t.components, ref.surfaces);
  EXPECT_EQ(t.euler, ref.euler);
  EXPECT_EQ(self_intersections(m).count, 0);
  // the cell itself is a tube (7 triangles over 7 crossings, no interior vertex)
  const auto tris = detail::mc33_cell_triangles(cell, 0.0f);
  EXPECT_EQ(tris.size(), 7u);
}

/// Cells in a row along x (cell c spans x = c + 1 .. c + 2; neighbours must agree on their
/// shared corners), all other samples −1.
Image<float> embed_row(const std::vector<std::array<float, 8>>& cells) {
  ImageGeometry g;
  g.size = {static_cast<std::int64_t>(cells.size()) + 3, 4, 4, 1};
  Image<float> img(g, -1.0f);
  static const int cx[8] = {0, 1, 1, 0, 0, 1, 1, 0}, cy[8] = {0, 0, 1, 1, 0, 0, 1, 1},
                   cz[8] = {0, 0, 0, 0, 1, 1, 1, 1};
  for (std::size_t k = 0; k < cells.size(); ++k)
    for (int c = 0; c < 8; ++c)
      img(static_cast<std::int64_t>(k) + 1 + cx[c], 1 + cy[c], 1 + cz[c]) = cells[k][static_cast<std::size_t>(c)];
  return img;
}

TEST(MarchingCubes, TubeCellsCrossNeitherThemselvesNorTheirNeighbours) {
  // Tube cells from random fields that self-intersected with the tabled tubes (exact test, every
  // contact counts; the pair counts are those of the previous triangulation):
  //  - a 6.1.2 cell whose direct tube needs a chord on a lower face (7 pairs);
  //  - two neighbouring ring-tube cells (7.4.2 next to 10.1.2/12.1.2) whose ring vertices, at the
  //    mean of two crossings on one face, lay on their shared face (44 pairs, most across it);
  //  - a 6.1.2-like cell with crossings near three corners (8 pairs);
  //  - a cell where no direct zipper and no 3-vertex ring with the shortest bands was simple
  //    (an earlier version of the candidate search left a hole there).
  const std::vector<std::vector<std::array<float, 8>>> cases = {
      {{-0.9109f, 0.8328f, 0.3086f, 0.1194f, 0.3385f, -0.0757f, -0.8515f, 0.2594f}},
      {{-0.8317f, -0.1997f, 0.4324f, 0.7572f, -0.2292f, 0.2718f, -0.5317f, 0.6893f},
       {-0.1997f, 0.2626f, -0.3105f, 0.4324f, 0.2718f, -0.2913f, -0.2524f, -0.5317f}},
      {{0.0189654827f, -0.00875103474f, 0.0807241201f, -0.236653388f, 0.997812986f,
        -0.00924855471f, -0.464334249f, -0.264675796f}},
      {{0.0275956392f, -0.0672476888f, -0.607627332f, -0.076793611f, -0.205613852f, 0.982676029f,
        0.473933697f, 0.611061811f}}};
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const Image<float> img = embed_row(cases[k]);
    const TriMesh m = marching_cubes(img.cview(), 0.0f, {.compute_normals = false});
    const MeshTopology t = mesh_topology(m);
    EXPECT_TRUE(t.closed && t.oriented) << "case " << k;
    EXPECT_EQ(t.nonmanifold_edges, 0) << "case " << k;
    const auto ref = trilinear_reference(img, 0.0f, 24);
    EXPECT_EQ(t.components, ref.surfaces) << "case " << k;
    EXPECT_EQ(t.euler, ref.euler) << "case " << k;
    EXPECT_EQ(self_intersections(m).count, 0) << "case " << k;
    // every interior vertex lies strictly inside its cell (never on a face the neighbour sees)
    for (const Vec3d& p : m.points) {
      const Vec3d frac = p - p.array().floor().matrix();
      const auto on_grid_planes = (frac.array() == 0.0).count();
      EXPECT_NE(on_grid_planes, 1) << "case " << k << ": a vertex on a cell face, off its edges";
    }
  }
}

TEST(MarchingCubes, HookMatchesCellTopologyOfCaseFour) {
  // the tunnel triangulation (a band between two triangles) has no disc
  const std::array<float, 8> tunnel{1.0f, -0.1f, -0.1f, -0.1f, -0.1f, -0.1f, 1.0f, -0.1f};
  const std::array<float, 8> apart{0.2f, -1.0f, -1.0f, -1.0f, -1.0f, -1.0f, 0.2f, -1.0f};
  EXPECT_EQ(detail::mc33_cell_triangles(tunnel, 0.0f).size(), 6u);
  EXPECT_EQ(detail::mc33_cell_triangles(apart, 0.0f).size(), 2u);
}

// ---------------------------------------------------------------------------------------------
Image<float> random_field(std::uint32_t seed, std::int64_t n = 16) {
  ImageGeometry g;
  g.size = {n + 2, n + 2, n + 2, 1};
  g.spacing = Vec3d(0.7, 1.1, 1.9);
  g.direction = rotation(0.2, 0.4, -0.3);
  Image<float> img(g, -1.0f);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (std::int64_t k = 1; k <= n; ++k)
    for (std::int64_t j = 1; j <= n; ++j)
      for (std::int64_t i = 1; i <= n; ++i) img(i, j, k) = u(rng);
  return img;
}

/// "" when `m` is a closed, oriented 2-manifold of positive volume (and, with `intersections`,
/// without self-intersections: exact AABB-tree test, every contact counts), else what is wrong.
std::string random_field_defects(const TriMesh& m, bool intersections) {
  const MeshTopology t = mesh_topology(m);
  if (!(t.closed && t.oriented && t.nonmanifold_vertices == 0 && t.unreferenced_vertices == 0))
    return "boundary " + std::to_string(t.boundary_edges) + " nonmanifold edges " +
           std::to_string(t.nonmanifold_edges) + " vertices " +
           std::to_string(t.nonmanifold_vertices) + (t.oriented ? "" : " not oriented");
  if (!(mesh_volume(m) > 0)) return "volume " + std::to_string(mesh_volume(m));
  if (!intersections) return {};
  const SelfIntersections si = self_intersections(m, {.max_listed = 1});
  if (si.count != 0)
    return std::to_string(si.count) + " self-intersecting triangle pairs, e.g. " +
           std::to_string(si.pairs[0][0]) + "/" + std::to_string(si.pairs[0][1]);
  return {};
}

/// Checks `fields` seeded random fields of n³ with `extract(seed, image)`, in parallel; every
/// `intersect_every`-th field (0: none) also for self-intersections.
template <class Extract>
void check_random_fields(const char* method, int fields, std::int64_t n, int intersect_every,
                         Extract extract) {
  std::vector<std::string> defects(static_cast<std::size_t>(fields));
  for_items_in_parallel(fields, [&](std::int64_t f) {
    const auto seed = static_cast<std::uint32_t>(f + 1);
    const Image<float> img = random_field(seed, n);
    const bool intersections = intersect_every > 0 && f % intersect_every == 0;
    defects[static_cast<std::size_t>(f)] = random_field_defects(extract(seed, img), intersections);
  });
  int failed = 0;
  for (int f = 0; f < fields; ++f) {
    if (defects[static_cast<std::size_t>(f)].empty()) continue;
    if (++failed <= 5)
      ADD_FAILURE() << method << " seed " << f + 1 << ": " << defects[static_cast<std::size_t>(f)];
  }
  EXPECT_EQ(failed, 0) << method;
}

TEST(MarchingCubes, RandomFieldsAreClosedOrientedManifoldsWithoutSelfIntersections) {
  // 1,000 seeded fields of 16³ in oblique anisotropic geometry: closed oriented manifolds; on
  // every 10th field the exact test (every contact counts) must find no intersecting pair. A
  // triangle lies in its (convex) cell and meets a cell face only along contour segments (or, in
  // a tube, chords on the cell's own upper faces), so neighbouring cells cannot cross; tube cells
  // keep the first candidate triangulation that crosses nothing in its cell (see marching.hpp).
  // All 1,000 fields pass the test too (~33 s CPU, too much for CI). Before, 42 of 200 random 8³
  // fields had intersecting pairs (605 pairs: 331 in direct tubes of case 6.1.2, 274 from ring
  // tubes whose ring vertices lay on a cell face, 170 of them against the neighbouring cell).
  check_random_fields("mc", 1000, 16, 10, [](std::uint32_t, const Image<float>& img) {
    return marching_cubes(img.cview(), 0.0f, {.compute_normals = false});
  });
}

TEST(MarchingCubes, RandomFieldTopologyMatchesTrilinear) {
  // small random fields, compared with the finely sampled trilinear interpolant
  int compared = 0;
  for (std::uint32_t seed = 1; seed <= 40; ++seed) {
    const Image<float> img = random_field(seed, 3);
    const TriMesh m = marching_cubes(img.cview(), 0.0f, {.compute_normals = false});
    const MeshTopology t = mesh_topology(m);
    // fine sampling of the interpolant in index space (geometry does not change topology)
    const RefTopology ref = trilinear_reference(img, 0.0f, 12);
    const RefTopology ref2 = trilinear_reference(img, 0.0f, 17);
    if (ref.surfaces != ref2.surfaces || ref.euler != ref2.euler) continue;
    EXPECT_EQ(t.components, ref.surfaces) << "seed " << seed;
    EXPECT_EQ(t.euler, ref.euler) << "seed " << seed;
    ++compared;
  }
  EXPECT_GE(compared, 35);
}

TEST(MarchingTetrahedra, RandomFieldsAreClosedOrientedManifoldsWithoutSelfIntersections) {
  // 1,000 seeded fields of 16³ in oblique anisotropic geometry, the two splits alternating (500
  // each): closed oriented manifolds. The surface is the level set of a piecewise-linear
  // function on a conforming tetrahedral mesh (each triangle inside its tetrahedron, neighbours
  // sharing vertices by index), so it cannot cross itself; on every 10th field (50 per split)
  // the exact test (every contact counts) must find no pair. All 1,000 pass that test too, but
  // it costs ~60 s CPU, too much for CI. (Before the orientation predicates were exact, rounding
  // in the oblique world geometry made coplanar fans of the 5-tet split look crossing in 27 of
  // 30 fields of 8³.)
  check_random_fields("mt", 1000, 16, 10, [](std::uint32_t seed, const Image<float>& img) {
    return marching_tetrahedra(img.cview(), 0.0f,
                               {.split = seed % 2 ? 5 : 6, .compute_normals = false});
  });
}

// ---------------------------------------------------------------------------------------------
struct SdfResult {
  double area_err, volume_err, max_dist_over_diag, centroid_err, radius_err;
  MeshTopology topo;
};

SdfResult sphere_case(double radius_voxels, bool left, bool tets = false) {
  const Vec3d spacing(0.8, 1.0, 1.3);
  const double h = spacing.mean();
  const double R = radius_voxels * h;
  const auto n = static_cast<std::int64_t>(std::ceil(2 * R / spacing.minCoeff())) + 6;
  const ImageGeometry g = oblique_geometry(n, spacing, left);
  const Vec3d c = centre_of(g) + Vec3d(0.31, -0.17, 0.23);
  const Image<float> img = sample(g, [&](const Vec3d& p) { return R - (p - c).norm(); });
  const TriMesh m = tets ? marching_tetrahedra(img.cview(), 0.0f)
                         : marching_cubes(img.cview(), 0.0f);
  SdfResult r{};
  r.topo = mesh_topology(m);
  r.area_err = std::abs(mesh_area(m) / (4 * M_PI * R * R) - 1);
  r.volume_err = std::abs(mesh_volume(m) / (4.0 / 3.0 * M_PI * R * R * R) - 1);
  const double diag = spacing.norm();
  double maxd = 0, rad = 0;
  Vec3d cen = Vec3d::Zero();
  for (const Vec3d& p : m.points) {
    maxd = std::max(maxd, std::abs((p - c).norm() - R));
    rad += (p - c).norm();
    cen += p;
  }
  for (const Tri& t : m.triangles) {
    const Vec3d q = (m.points[size_t(t[0])] + m.points[size_t(t[1])] + m.points[size_t(t[2])]) / 3;
    maxd = std::max(maxd, std::abs((q - c).norm() - R));
  }
  r.max_dist_over_diag = maxd / diag;
  r.centroid_err = (cen / double(m.points.size()) - c).norm() / h;
  r.radius_err = std::abs(rad / double(m.points.size()) - R) / h;
  return r;
}

TEST(MarchingCubes, SphereSdfConvergesInObliqueAnisotropicGeometry) {
  for (bool left : {false, true}) {
    double prev_area = 1, prev_vol = 1;
    for (double rv : {5.0, 10.0, 20.0}) {
      const SdfResult r = sphere_case(rv, left);
      const std::string what = "R=" + std::to_string(rv) + (left ? " left-handed" : "");
      EXPECT_TRUE(r.topo.closed && r.topo.oriented) << what;
      EXPECT_EQ(r.topo.components, 1) << what;
      EXPECT_EQ(r.topo.genus, 0) << what;
      EXPECT_LT(r.area_err, prev_area) << what;
      EXPECT_LT(r.volume_err, prev_vol) << what;
      EXPECT_LT(r.max_dist_over_diag, 0.1) << what;
      EXPECT_LT(r.centroid_err, 0.5) << what;
      EXPECT_LT(r.radius_err, 0.5) << what;
      if (rv == 20.0) {
        EXPECT_LT(r.area_err, 0.01) << what;
        EXPECT_LT(r.volume_err, 0.01) << what;
      }
      prev_area = r.area_err;
      prev_vol = r.volume_err;
    }
  }
}

TEST(MarchingTetrahedra, SphereSdfInObliqueGeometry) {
  for (bool left : {false, true}) {
    const SdfResult r = sphere_case(12.0, left, true);
    EXPECT_TRUE(r.topo.closed && r.topo.oriented);
    EXPECT_EQ(r.topo.genus, 0);
    EXPECT_LT(r.area_err, 0.03);
    EXPECT_LT(r.volume_err, 0.01);
    EXPECT_LT(r.max_dist_over_diag, 0.1);
  }
}

TEST(MarchingCubes, TorusSdfGenusOneAndMeasures) {
  const Vec3d spacing(0.9, 1.2, 0.75);
  for (bool left : {false, true}) {
    const double Rt = 24.0, rt = 9.0; // mm
    const auto n = static_cast<std::int64_t>(2 * (Rt + rt) / spacing.minCoeff()) + 6;
    const ImageGeometry g = oblique_geometry(n, spacing, left);
    const Vec3d c = centre_of(g);
    const Mat3d axes = rotation(0.4, 0.1, 0.2);
    const Image<float> img = sample(g, [&](const Vec3d& p) {
      const Vec3d q = axes.transpose() * (p - c);
      const double rho = std::hypot(q[0], q[1]) - Rt;
      return rt - std::hypot(rho, q[2]);
    });
    for (int method = 0; method < 3; ++method) {
      const TriMesh m = method == 0 ? marching_cubes(img.cview(), 0.0f)
                                    : marching_tetrahedra(img.cview(), 0.0f, {.split = method == 1 ? 5 : 6});
      const MeshTopology t = mesh_topology(m);
      EXPECT_TRUE(t.closed && t.oriented) << method;
      EXPECT_EQ(t.genus, 1) << method;
      EXPECT_EQ(t.components, 1) << method;
      EXPECT_LT(std::abs(mesh_area(m) / (4 * M_PI * M_PI * Rt * rt) - 1), 0.01) << method;
      EXPECT_LT(std::abs(mesh_volume(m) / (2 * M_PI * M_PI * Rt * rt * rt) - 1), 0.01) << method;
      double maxd = 0;
      for (const Vec3d& p : m.points) {
        const Vec3d q = axes.transpose() * (p - c);
        maxd = std::max(maxd, std::abs(rt - std::hypot(std::hypot(q[0], q[1]) - Rt, q[2])));
      }
      EXPECT_LT(maxd, 0.1 * spacing.norm()) << method;
    }
  }
}

TEST(MarchingCubes, EllipsoidVolumeAreaAndNormals) {
  const Vec3d spacing(1.1, 0.7, 0.9);
  const double a = 22, b = 15, cc = 11;
  const ImageGeometry g = oblique_geometry(static_cast<std::int64_t>(2 * a / 0.7) + 6, spacing, true);
  const Vec3d c = centre_of(g);
  // scaled algebraic distance: exact zero set, gradient ≈ 1 near the surface
  const Image<float> img = sample(g, [&](const Vec3d& p) {
    const Vec3d q = p - c;
    const double r = std::sqrt(q[0] * q[0] / (a * a) + q[1] * q[1] / (b * b) + q[2] * q[2] / (cc * cc));
    return (1 - r) * cc;
  });
  const TriMesh m = marching_cubes(img.cview(), 0.0f);
  const MeshTopology t = mesh_topology(m);
  EXPECT_TRUE(t.closed && t.oriented);
  EXPECT_EQ(t.genus, 0);
  EXPECT_LT(std::abs(mesh_volume(m) / (4.0 / 3.0 * M_PI * a * b * cc) - 1), 0.01);
  // area by midpoint quadrature of the parametric area element
  double area = 0;
  const int nt = 800, np = 1600;
  for (int it = 0; it < nt; ++it) {
    const double th = (it + 0.5) * M_PI / nt;
    for (int ip = 0; ip < np; ++ip) {
      const double ph = (ip + 0.5) * 2 * M_PI / np;
      const Vec3d dth(a * std::cos(th) * std::cos(ph), b * std::cos(th) * std::sin(ph), -cc * std::sin(th));
      const Vec3d dph(-a * std::sin(th) * std::sin(ph), b * std::sin(th) * std::cos(ph), 0);
      area += dth.cross(dph).norm() * (M_PI / nt) * (2 * M_PI / np);
    }
  }
  EXPECT_LT(std::abs(mesh_area(m) / area - 1), 0.01);
  // normals: unit, outward (towards lower values), close to the analytic normal
  const auto& nrm = m.vertex_attributes.get<float>("normals");
  ASSERT_EQ(nrm.size(), 3 * m.points.size());
  double worst = 1;
  for (std::size_t v = 0; v < m.points.size(); ++v) {
    const Vec3d q = m.points[v] - c;
    const Vec3d an = Vec3d(q[0] / (a * a), q[1] / (b * b), q[2] / (cc * cc)).normalized();
    const Vec3d n(nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]);
    worst = std::min(worst, n.dot(an));
  }
  EXPECT_GT(worst, 0.98);
}

// ---------------------------------------------------------------------------------------------
TEST(MarchingCubes, CapClosesObjectsAtTheBorder) {
  // a constant field above iso fills the image: the cap lies half a voxel outside the samples,
  // so the closed surface encloses exactly n³ voxel volumes.
  const ImageGeometry g = oblique_geometry(7, Vec3d(0.5, 0.8, 1.5), true);
  const Image<float> full(g, 3.0f);
  const TriMesh m = marching_cubes(full.cview(), 1.0f, {.cap = true});
  expect_closed_manifold(m, "cap");
  // the cap is the box [-1/2, n-1/2]^3 (index space) with its edges and corners bevelled by the
  // half-way crossings: (n-1)^3 + 3(n-1)^2 + 3/2 (n-1) + 1/6 voxel volumes
  const double cells = 216.0 + 3 * 36 + 1.5 * 6 + 1.0 / 6.0;
  EXPECT_NEAR(mesh_volume(m), cells * g.voxel_volume(), 1e-9 * cells * g.voxel_volume());
  EXPECT_TRUE(marching_cubes(full.cview(), 1.0f).empty());
  // a sphere cut by the image border: open without cap, closed with it
  const Vec3d corner = g.index_to_world(Vec3d(0, 0, 0));
  const Image<float> ball = sample(g, [&](const Vec3d& p) { return 4.0 - (p - corner).norm(); });
  EXPECT_GT(mesh_topology(marching_cubes(ball.cview(), 0.0f)).boundary_edges, 0);
  const TriMesh capped = marching_cubes(ball.cview(), 0.0f, {.cap = true});
  expect_closed_manifold(capped, "capped ball");
  EXPECT_EQ(mesh_topology(capped).genus, 0);
  const MeshTopology tt = mesh_topology(marching_tetrahedra(ball.cview(), 0.0f, {.cap = true}));
  EXPECT_TRUE(tt.closed && tt.oriented);
  // a 2D image (single slice) is accepted with cap
  ImageGeometry g2;
  g2.size = {5, 4, 1, 1};
  Image<float> flat(g2, 0.0f);
  flat(2, 2, 0) = 1.0f;
  const TriMesh m2 = marching_cubes(flat.cview(), 0.5f, {.cap = true});
  expect_closed_manifold(m2, "2D cap");
}

TEST(MarchingCubes, ResultDoesNotDependOnThreadCount) {
  // one thread runs the slabs in sequence into one output (foreign ids resolved in place), more
  // threads run them in parallel and merge: the same vertices, triangles and normals
  const Image<float> img = random_field(7, 40);
  for (bool cap : {false, true}) {
    set_threads(1);
    const TriMesh a1 = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 3});
    set_threads(2);
    const TriMesh b1 = marching_cubes(img.cview(), 0.1f, {.cap = cap, .slab_layers = 3});
    ASSERT_EQ(a1.points.size(), b1.points.size()) << cap;
    ASSERT_EQ(a1.triangles, b1.triangles) << cap;
    for (std::size_t i = 0; i < a1.points.size(); ++i) ASSERT_EQ(a1.points[i], b1.points[i]) << cap;
    EXPECT_EQ(a1.vertex_attributes.get<float>("normals"), b1.vertex_attributes.get<float>("normals"));
    expect_closed_manifold(a1, cap ? "one thread, cap" : "one thread");
  }
  set_threads(1);
  const TriMesh a = marching_cubes(img.cview(), 0.1f, {.slab_layers = 3});
  set_threads(2);
  const TriMesh b = marching_cubes(img.cview(), 0.1f, {.slab_layers = 3});
  set_threads(0);
  ASSERT_EQ(a.points.size(), b.points.size());
  ASSERT_EQ(a.triangles, b.triangles);
  for (std::size_t i = 0; i < a.points.size(); ++i) ASSERT_EQ(a.points[i], b.points[i]);
  // other slab sizes give the same surface (same area, volume and vertex set size)
  const TriMesh c = marching_cubes(img.cview(), 0.1f, {.slab_layers = 1000});
  EXPECT_EQ(c.points.size(), a.points.size());
  EXPECT_EQ(c.triangles.size(), a.triangles.size());
  EXPECT_NEAR(mesh_area(c), mesh_area(a), 1e-9 * mesh_area(a));
  expect_closed_manifold(c, "one slab");
}

TEST(MarchingCubes, BadInputIsRejectedWithClearErrors) {
  const Image<float> img = random_field(3, 4);
  EXPECT_THROW(marching_cubes(img.cview(), std::nanf("")), ParameterError);
  EXPECT_THROW(marching_cubes(img.cview(), INFINITY), ParameterError);
  EXPECT_THROW(marching_cubes(img.cview(), 0.0f, {.slab_layers = 0}), ParameterError);
  Image<float> nan = img;
  nan(2, 2, 2) = std::nanf("");
  try {
    marching_cubes(nan.cview(), 0.0f);
    ADD_FAILURE() << "NaN accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("NaN"), std::string::npos);
  }
  EXPECT_THROW(marching_tetrahedra(nan.cview(), 0.0f), InputError);
  ImageGeometry g2;
  g2.size = {5, 4, 1, 1};
  const Image<float> flat(g2, 0.0f);
  try {
    marching_cubes(flat.cview(), 0.5f);
    ADD_FAILURE() << "2D image accepted without cap";
  } catch (const ParameterError& e) {
    EXPECT_NE(std::string(e.what()).find("5x4x1"), std::string::npos) << e.what();
  }
  ImageGeometry g4;
  g4.dimension = 4;
  g4.size = {3, 3, 3, 2};
  const Image<float> four(g4, 0.0f);
  EXPECT_THROW(marching_cubes(four.cview(), 0.5f), ParameterError);
  ImageView<const float> bad = img.cview();
  bad.geometry.spacing[1] = 0;
  EXPECT_THROW(marching_cubes(bad, 0.0f), ParameterError);
  EXPECT_THROW(marching_tetrahedra(img.cview(), 0.0f, {.split = 4}), ParameterError);
  // iso outside the value range: an empty mesh, not an error
  EXPECT_TRUE(marching_cubes(img.cview(), 5.0f).empty());
  EXPECT_TRUE(marching_tetrahedra(img.cview(), -5.0f).empty());
}

TEST(MarchingCubes, DoubleOverloadMatchesFloat) {
  const Image<float> img = random_field(11, 8);
  Image<double> d(img.geometry());
  for (std::int64_t n = 0; n < img.count(); ++n) d[n] = img[n];
  const TriMesh a = marching_cubes(img.cview(), 0.25f);
  const TriMesh b = marching_cubes(d.cview(), 0.25);
  EXPECT_EQ(a.triangles, b.triangles);
}

// ---------------------------------------------------------------------------------------------
// Against VTK's flying edges in the same test (index-space geometry: VTK 9.1 filters ignore the
// direction matrix, so both use spacing and origin only).

Image<float> read_real_mr();

/// Nearest-vertex distance from every point of `a` to the points of `b` (uniform bucket grid).
double max_nearest_distance(const std::vector<Vec3d>& a, const std::vector<Vec3d>& b, double cell) {
  std::unordered_map<std::int64_t, std::vector<std::size_t>> grid;
  auto key = [&](const Vec3d& p, int dx, int dy, int dz) {
    const std::int64_t x = std::int64_t(std::floor(p[0] / cell)) + dx;
    const std::int64_t y = std::int64_t(std::floor(p[1] / cell)) + dy;
    const std::int64_t z = std::int64_t(std::floor(p[2] / cell)) + dz;
    return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791);
  };
  for (std::size_t i = 0; i < b.size(); ++i) grid[key(b[i], 0, 0, 0)].push_back(i);
  double worst = 0;
  for (const Vec3d& p : a) {
    double best = 1e300;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          auto it = grid.find(key(p, dx, dy, dz));
          if (it == grid.end()) continue;
          for (std::size_t i : it->second) best = std::min(best, (b[i] - p).squaredNorm());
        }
    worst = std::max(worst, std::sqrt(best));
  }
  return worst;
}

struct VtkSurface {
  std::vector<Vec3d> points;
  double area = 0, volume = 0;
  TriMesh mesh; ///< the same triangles as a TriMesh
};

VtkSurface vtk_flying_edges(const Image<float>& img, float iso) {
  const auto& g = img.geometry();
  auto data = vtkSmartPointer<vtkImageData>::New();
  data->SetDimensions(int(g.size[0]), int(g.size[1]), int(g.size[2]));
  data->SetSpacing(g.spacing[0], g.spacing[1], g.spacing[2]);
  data->SetOrigin(g.origin[0], g.origin[1], g.origin[2]);
  auto arr = vtkSmartPointer<vtkFloatArray>::New();
  arr->SetNumberOfComponents(1);
  arr->SetArray(const_cast<float*>(img.data()), img.count(), 1);
  data->GetPointData()->SetScalars(arr);
  auto fe = vtkSmartPointer<vtkFlyingEdges3D>::New();
  fe->SetInputData(data);
  fe->SetValue(0, iso);
  fe->ComputeNormalsOff();
  fe->Update();
  auto mp = vtkSmartPointer<vtkMassProperties>::New();
  mp->SetInputConnection(fe->GetOutputPort());
  mp->Update();
  VtkSurface s;
  s.area = mp->GetSurfaceArea();
  s.volume = mp->GetVolume();
  auto* out = fe->GetOutput();
  for (vtkIdType i = 0; i < out->GetNumberOfPoints(); ++i) {
    double p[3];
    out->GetPoint(i, p);
    s.points.emplace_back(p[0], p[1], p[2]);
  }
  s.mesh.points = s.points;
  auto* polys = out->GetPolys();
  polys->InitTraversal();
  vtkIdType npts = 0;
  const vtkIdType* pts = nullptr;
  while (polys->GetNextCell(npts, pts))
    s.mesh.triangles.push_back({std::int32_t(pts[0]), std::int32_t(pts[1]), std::int32_t(pts[2])});
  return s;
}

/// True when the sign configuration `cc` of a cell (corner order of marching.hpp, bit c set when
/// corner c is above iso) leaves the triangulation a topological choice: a face whose diagonal
/// corners have equal signs and differ from the other diagonal's, or two corners alone on a main
/// diagonal of the cube (MC33 case 4 and its complement, the interior ambiguity without an
/// ambiguous face).
bool ambiguous_configuration(int cc) {
  static const int faces[6][4] = {{0, 3, 2, 1}, {4, 5, 6, 7}, {0, 1, 5, 4},
                                  {3, 7, 6, 2}, {0, 4, 7, 3}, {1, 2, 6, 5}};
  for (const auto& f : faces) {
    const int a = (cc >> f[0]) & 1, b = (cc >> f[1]) & 1, c = (cc >> f[2]) & 1, d = (cc >> f[3]) & 1;
    if (a == c && b == d && a != b) return true;
  }
  for (const int c : {0, 1, 2, 3}) {
    const int pair = (1 << c) | (1 << (c < 2 ? c + 6 : c + 2)); // 0–6, 1–7, 2–4, 3–5
    if (cc == pair || cc == (255 ^ pair)) return true;
  }
  return false;
}

/// Triangles and their measures grouped by the cell that holds them (a marching-cubes triangle
/// lies in one closed cell; its centroid is inside it). Unit direction assumed (as VTK).
struct CellSplit {
  std::map<std::int64_t, std::vector<std::int32_t>> unambiguous; ///< cell id → triangles
  std::int64_t ambiguous_triangles = 0;
  double area_unambiguous = 0, area_ambiguous = 0;
  double volume_unambiguous = 0; ///< Σ p0·(p1×p2)/6 about the image origin
};

CellSplit split_by_cell(const TriMesh& m, const Image<float>& img, float iso) {
  const ImageGeometry& g = img.geometry();
  static const int cx[8] = {0, 1, 1, 0, 0, 1, 1, 0}, cy[8] = {0, 0, 1, 1, 0, 0, 1, 1},
                   cz[8] = {0, 0, 0, 0, 1, 1, 1, 1};
  CellSplit r;
  for (std::size_t t = 0; t < m.triangles.size(); ++t) {
    const Tri& tr = m.triangles[t];
    const Vec3d a = m.points[size_t(tr[0])] - g.origin, b = m.points[size_t(tr[1])] - g.origin,
                c = m.points[size_t(tr[2])] - g.origin;
    const Vec3d q = ((a + b + c) / 3.0).cwiseQuotient(g.spacing);
    const std::int64_t i = std::int64_t(std::floor(q[0])), j = std::int64_t(std::floor(q[1])),
                       k = std::int64_t(std::floor(q[2]));
    int cc = 0;
    for (int n = 0; n < 8; ++n) cc |= (img(i + cx[n], j + cy[n], k + cz[n]) > iso ? 1 : 0) << n;
    const double area = 0.5 * (b - a).cross(c - a).norm();
    if (ambiguous_configuration(cc)) {
      ++r.ambiguous_triangles;
      r.area_ambiguous += area;
      continue;
    }
    r.unambiguous[(k * g.size[1] + j) * g.size[0] + i].push_back(std::int32_t(t));
    r.area_unambiguous += area;
    r.volume_unambiguous += a.dot(b.cross(c)) / 6.0;
  }
  return r;
}

TEST(MarchingCubes, AgreesWithVtkFlyingEdgesOnRealMr) {
  // Measured cause of the whole-surface difference on this noisy 8-bit MR (iso 50.5): VTK's
  // case table resolves every ambiguous configuration the same fixed way, MC33 by the trilinear
  // interpolant (asymptotic decider, interior test), and here 19 % of the triangles lie in
  // ambiguous cells. Ours has 4.5 % less area than VTK in total (0.2 % of it in unambiguous
  // cells, the rest in ambiguous ones, where VTK's triangles have a third more area), and the
  // same picture on a Gaussian-smoothed copy is −0.3 % (only 2 % of the triangles ambiguous).
  // So the bounds are asserted on what must match: the cells whose configuration is
  // unambiguous hold the same loops (same vertices, same triangle count, cell by cell), their
  // area agrees within 0.5 % and the volume between the two surfaces there is below 0.5 % of
  // the enclosed volume; every crossed grid edge has the same vertex in both. The whole
  // surfaces are compared on the smoothed copy. Both run on the image padded by one voxel of
  // 0 (below iso): the head touches the first and last slice, and the volume of an open surface
  // is not defined.
  const auto path = test::itk_examples_dir() / "KmeansTest_T1UCharRaw.nii.gz";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "missing " << path;
  const Image<float> raw = read_real_mr();
  ImageGeometry g = raw.geometry();
  g.direction = Mat3d::Identity(); // VTK 9.1 filters ignore the direction
  g.size = {g.size[0] + 2, g.size[1] + 2, g.size[2] + 2, 1};
  g.origin -= g.spacing;
  Image<float> img(g, 0.0f);
  for (std::int64_t k = 0; k + 2 < g.size[2]; ++k)
    for (std::int64_t j = 0; j + 2 < g.size[1]; ++j)
      for (std::int64_t i = 0; i + 2 < g.size[0]; ++i) img(i + 1, j + 1, k + 1) = raw(i, j, k);
  const float iso = 50.5f;
  const double h = g.spacing.minCoeff();
  const VtkSurface ref = vtk_flying_edges(img, iso);
  const TriMesh ours = marching_cubes(img.cview(), iso, {.compute_normals = false});
  expect_closed_manifold(ours, "padded MR");
  ASSERT_TRUE(mesh_topology(ref.mesh).closed);
  const CellSplit a = split_by_cell(ours, img, iso), b = split_by_cell(ref.mesh, img, iso);
  // the same unambiguous cells with the same loops: triangle count and vertex set per cell
  ASSERT_EQ(a.unambiguous.size(), b.unambiguous.size());
  std::int64_t mismatched = 0;
  for (const auto& [cell, ta] : a.unambiguous) {
    auto it = b.unambiguous.find(cell);
    if (it == b.unambiguous.end() || it->second.size() != ta.size()) {
      ++mismatched;
      continue;
    }
    auto corners = [&](const TriMesh& m, const std::vector<std::int32_t>& tris) {
      std::vector<Vec3d> p;
      for (std::int32_t t : tris)
        for (int k = 0; k < 3; ++k) p.push_back(m.points[size_t(m.triangles[size_t(t)][k])]);
      return p;
    };
    const auto pa = corners(ours, ta), pb = corners(ref.mesh, it->second);
    if (max_nearest_distance(pa, pb, h) > 1e-3 * h || max_nearest_distance(pb, pa, h) > 1e-3 * h)
      ++mismatched;
  }
  EXPECT_EQ(mismatched, 0);
  const double volume = mesh_volume(ours);
  EXPECT_LT(std::abs(a.area_unambiguous / b.area_unambiguous - 1), 0.005);
  EXPECT_LT(std::abs(a.volume_unambiguous - b.volume_unambiguous) / volume, 0.005);
  // every VTK vertex is one of ours (same crossing on the same grid edge) ...
  EXPECT_LE(max_nearest_distance(ref.points, ours.points, h), 1e-3 * h);
  // ... and each of ours on a grid edge is one of VTK's (cell-interior MC33 vertices aside)
  std::vector<Vec3d> on_edges;
  for (const Vec3d& p : ours.points) {
    const Vec3d q = (p - g.origin).cwiseQuotient(g.spacing);
    int integral = 0;
    for (int k = 0; k < 3; ++k) integral += std::abs(q[k] - std::round(q[k])) < 1e-6;
    if (integral >= 2) on_edges.push_back(p);
  }
  EXPECT_GE(on_edges.size(), ref.points.size());
  EXPECT_LE(max_nearest_distance(on_edges, ref.points, h), 1e-3 * h);
  RecordProperty("area_ratio_total", std::to_string(mesh_area(ours) / mesh_area(ref.mesh)));
  RecordProperty("volume_ratio_total", std::to_string(volume / mesh_volume(ref.mesh)));
  RecordProperty("ambiguous_triangles_ours", std::to_string(a.ambiguous_triangles));
  RecordProperty("ambiguous_triangles_vtk", std::to_string(b.ambiguous_triangles));
  // the difference of the whole surfaces lies in the ambiguous cells
  const double total = mesh_area(ours) - mesh_area(ref.mesh);
  EXPECT_LT(std::abs(a.area_unambiguous - b.area_unambiguous), 0.1 * std::abs(total));

  // the smoothed copy: whole surfaces within 0.5 % in area and volume
  const Image<float> smooth = gaussian(img.cview(), {.sigma_mm = 2.0});
  const VtkSurface sref = vtk_flying_edges(smooth, iso);
  const TriMesh sours = marching_cubes(smooth.cview(), iso, {.compute_normals = false});
  EXPECT_LT(std::abs(mesh_area(sours) / mesh_area(sref.mesh) - 1), 0.005);
  EXPECT_LT(std::abs(mesh_volume(sours) / mesh_volume(sref.mesh) - 1), 0.005);
  EXPECT_LE(max_nearest_distance(sref.points, sours.points, h), 1e-3 * h);
  // For the record (measured 0.87 h raw and 0.72 h smoothed, h = 2 mm): the symmetric
  // Hausdorff distance of the whole surfaces is set by the ambiguous cells, where MC33 follows
  // the trilinear interpolant and VTK's table does not; it cannot be bounded by 0.1 h here.
  RecordProperty("hausdorff_raw_over_h", std::to_string(surface_distance(ours, ref.mesh).hausdorff / h));
  RecordProperty("hausdorff_smoothed_over_h", std::to_string(surface_distance(sours, sref.mesh).hausdorff / h));
}

/// Ours against vtkFlyingEdges3D on `img`: area and volume within the tolerances, the same
/// vertices, symmetric Hausdorff and mean surface distance within the given fractions of the
/// smallest spacing h; returns the surface distance (mm).
SurfaceDistance compare_with_vtk(const Image<float>& img, float iso, const std::string& what,
                                 double hausdorff_h, double mean_h, double area_tol = 0.005,
                                 double volume_tol = 0.005) {
  const VtkSurface ref = vtk_flying_edges(img, iso);
  const TriMesh ours = marching_cubes(img.cview(), iso, {.compute_normals = false});
  EXPECT_FALSE(ours.empty()) << what;
  expect_closed_manifold(ours, what);
  const double h = img.geometry().spacing.minCoeff();
  EXPECT_LT(std::abs(mesh_area(ours) / ref.area - 1), area_tol) << what;
  EXPECT_LT(std::abs(std::abs(mesh_volume(ours)) / ref.volume - 1), volume_tol) << what;
  // vertices lie on the same grid edges; ours adds a few cell-centre vertices of long loops,
  // which lie inside the cell, so the VTK → ours direction is the strict one.
  EXPECT_LE(max_nearest_distance(ref.points, ours.points, h), 0.1 * h) << what;
  EXPECT_LE(max_nearest_distance(ours.points, ref.points, h), 0.75 * img.geometry().spacing.norm())
      << what;
  // the surfaces themselves (exact point-to-triangle, both directions). The vertex sets agree
  // to float rounding and, in unambiguous cells, every cell has the same loops (checked on the
  // real MR); the surfaces still differ where a non-planar loop is split along another diagonal.
  const SurfaceDistance sd = surface_distance(ours, ref.mesh);
  EXPECT_LE(sd.hausdorff, hausdorff_h * h) << what;
  EXPECT_LE(sd.mean, mean_h * h) << what;
  return sd;
}

TEST(MarchingCubes, AgreesWithVtkFlyingEdgesOnAnalyticPhantoms) {
  // Smooth implicit shapes, off-grid centres, isotropic and anisotropic spacing: here MC33 and
  // VTK's table resolve the (few) ambiguous cells alike and split the loops along nearly
  // coplanar diagonals, so the bounds hold on the whole surfaces: area and volume within
  // 0.5 %, symmetric Hausdorff (exact point-to-triangle, both directions) at most 0.1 × spacing.
  // Measured: Hausdorff 0.003–0.006 h on the sphere and ellipsoid, 0.034–0.071 h on the torus
  // (its inner rim is the most curved), area within 2e-5, volume within 1e-3. The real MR and
  // the Gaussian-blob phantom are compared above and below, where they cannot hold.
  struct Shape {
    const char* name;
    Vec3d spacing;
    std::function<double(const Vec3d&, int)> f; ///< > 0 inside; world point, grid size n
  };
  const std::vector<Shape> shapes = {
      {"sphere", Vec3d(1, 1, 1),
       [](const Vec3d& p, int n) { return 0.3 * n - (p - Vec3d(n / 2.0 + 0.13, n / 2.0 - 0.21, n / 2.0 + 0.07)).norm(); }},
      {"anisotropic ellipsoid", Vec3d(0.8, 1.0, 1.3),
       [](const Vec3d& p, int n) {
         const Vec3d c(0.8 * n / 2.0 + 0.05, 1.0 * n / 2.0 - 0.1, 1.3 * n / 2.0);
         return 1.0 - (p - c).cwiseQuotient(Vec3d(0.35 * n * 0.8, 0.3 * n, 0.25 * n * 1.3)).norm();
       }},
      {"torus", Vec3d(1, 1, 1),
       [](const Vec3d& p, int n) {
         const Vec3d q = p - Vec3d(n / 2.0 + 0.1, n / 2.0 - 0.2, n / 2.0 + 0.3);
         return 0.12 * n - std::hypot(std::hypot(q[0], q[1]) - 0.28 * n, q[2]);
       }},
  };
  for (const Shape& sh : shapes)
    for (int n : {32, 64}) {
      ImageGeometry g;
      g.size = {n, n, n, 1};
      g.spacing = sh.spacing;
      const Image<float> img = sample(g, [&](const Vec3d& p) { return sh.f(p, n); });
      const std::string what = std::string(sh.name) + " n=" + std::to_string(n);
      const SurfaceDistance sd = compare_with_vtk(img, 0.0f, what, 0.1, 0.005);
      RecordProperty(what + " hausdorff/h", std::to_string(sd.hausdorff / g.spacing.minCoeff()));
    }
}

TEST(MarchingCubes, AgreesWithVtkFlyingEdgesOnPhantom) {
  // Gaussian blobs and a torus tube (the benchmark field), anisotropic spacing
  ImageGeometry g;
  g.size = {72, 64, 56, 1};
  g.spacing = Vec3d(0.6, 0.7, 0.9);
  g.origin = Vec3d(3, -4, 5);
  const Image<float> img = sample(g, [&](const Vec3d& p) {
    const Vec3d u((p[0] - 3) / (71 * 0.6) * 2 - 1, (p[1] + 4) / (63 * 0.7) * 2 - 1,
                  (p[2] - 5) / (55 * 0.9) * 2 - 1);
    const double blobs[4][5] = {{-0.35, -0.20, 0.00, 0.28, 1.0}, {0.30, 0.25, 0.10, 0.24, 1.0},
                                {0.05, -0.10, 0.40, 0.18, 0.9}, {0.10, 0.40, -0.35, 0.16, 1.0}};
    double f = 0;
    for (const auto& b : blobs)
      f += b[4] * std::exp(-(u - Vec3d(b[0], b[1], b[2])).squaredNorm() / (2 * b[3] * b[3]));
    const double rho = std::hypot(u[0], u[1]);
    f += std::exp(-((rho - 0.55) * (rho - 0.55) + (u[2] + 0.3) * (u[2] + 0.3)) / (2 * 0.09 * 0.09));
    return f;
  });
  // The loops there are split along other diagonals than VTK's where they are strongly
  // non-planar (near saddles): measured Hausdorff 0.21 h, all of it in unambiguous cells, mean
  // 0.003 h; hence 0.25 h on the maximum and 0.01 h on the mean.
  compare_with_vtk(img, 0.5f, "blobs phantom", 0.25, 0.01);
}

} // namespace
} // namespace anatomesh

namespace anatomesh {
namespace {

Image<float> read_real_mr() {
  const auto path = test::itk_examples_dir() / "KmeansTest_T1UCharRaw.nii.gz";
  itk::NiftiImageIOFactory::RegisterOneFactory();
  using ItkImage = itk::Image<float, 3>;
  auto reader = itk::ImageFileReader<ItkImage>::New();
  reader->SetFileName(path.string());
  reader->Update();
  return test::from_itk<float, 3>(reader->GetOutput());
}

TEST(MarchingCubes, CapOnRealMrIsClosedOrientedManifold) {
  // Regression (issue 3 follow-up): `anatomesh surface KmeansTest_T1UCharRaw.nii.gz --iso 50.5
  // --cap` reported closed: false with no boundary edges (non-manifold edges) with a binary built
  // before commit 88c12e8 (238864 triangles); 88c12e8 gives a closed surface (239002 triangles).
  // Guards it with and without normals (the CLI computes them), in the file's own geometry.
  const auto path = test::itk_examples_dir() / "KmeansTest_T1UCharRaw.nii.gz";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "missing " << path;
  const Image<float> img = read_real_mr();
  for (bool normals : {false, true}) {
    const TriMesh m = marching_cubes(img.cview(), 50.5f, {.compute_normals = normals, .cap = true});
    const MeshTopology t = mesh_topology(m);
    std::map<std::pair<int, int>, int> count;
    for (const Tri& tr : m.triangles)
      for (int k = 0; k < 3; ++k) {
        int a = tr[k], b = tr[(k + 1) % 3];
        if (a > b) std::swap(a, b);
        ++count[{a, b}];
      }
    int shown = t.closed ? 5 : 0; // locate a few offending edges on failure
    const ImageGeometry& g = img.geometry();
    for (const auto& [e, c] : count)
      if (c > 2 && shown++ < 5) {
        const Vec3d p = g.world_to_index(m.points[size_t(e.first)]);
        const Vec3d q = g.world_to_index(m.points[size_t(e.second)]);
        ADD_FAILURE() << "edge " << e.first << "-" << e.second << " x" << c << " at " << p.transpose()
                  << " / " << q.transpose();
      }
    expect_closed_manifold(m, normals ? "real MR cap, normals" : "real MR cap");
  }
}

} // namespace
} // namespace anatomesh
