#include "anatomesh/mesh/dual.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "mesh/detail/block_surface.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <utility>
#include <vector>

namespace anatomesh {

namespace {

/// Connected components of the vertices through the triangles (union-find), numbered 0.. in
/// order of first vertex; returns the count.
std::int32_t vertex_components(std::size_t nv, const std::vector<Tri>& tris,
                               std::vector<std::int32_t>& comp) {
  std::vector<std::int32_t> parent(nv);
  for (std::size_t v = 0; v < nv; ++v) parent[v] = static_cast<std::int32_t>(v);
  auto find = [&](std::int32_t x) {
    while (parent[static_cast<std::size_t>(x)] != x)
      x = parent[static_cast<std::size_t>(x)] =
          parent[static_cast<std::size_t>(parent[static_cast<std::size_t>(x)])];
    return x;
  };
  for (const Tri& t : tris)
    for (int k = 1; k < 3; ++k) {
      const std::int32_t a = find(t[0]), b = find(t[static_cast<std::size_t>(k)]);
      if (a != b) parent[static_cast<std::size_t>(std::max(a, b))] = std::min(a, b);
    }
  comp.assign(nv, -1);
  std::int32_t n = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    const auto r = static_cast<std::size_t>(find(static_cast<std::int32_t>(v)));
    if (comp[r] < 0) comp[r] = n++;
    comp[v] = comp[r];
  }
  return n;
}

/// Moves the vertices `q` (index space) so that every component encloses `target[c]` (NaN: left
/// as it is): Newton
/// steps along the volume gradient ∂V/∂q_v = Σ (q_b × q_c) / 6 over the triangles (v, b, c)
/// around v (the least-squares smallest move for a given volume change), each vertex clamped to
/// its cell (home ± ½). Serial, so identical for any thread count.
void restore_volume(std::vector<Vec3d>& q, const std::vector<Vec3d>& home,
                    const std::vector<Tri>& tris, const std::vector<std::int32_t>& comp,
                    const std::vector<double>& target) {
  const std::size_t nc = target.size();
  std::vector<Vec3d> grad(q.size());
  for (int step = 0; step < 8; ++step) {
    std::vector<double> vol(nc, 0.0), norm2(nc, 0.0);
    std::fill(grad.begin(), grad.end(), Vec3d::Zero());
    for (const Tri& t : tris) {
      const Vec3d& a = q[static_cast<std::size_t>(t[0])];
      const Vec3d& b = q[static_cast<std::size_t>(t[1])];
      const Vec3d& c = q[static_cast<std::size_t>(t[2])];
      const auto ci = static_cast<std::size_t>(comp[static_cast<std::size_t>(t[0])]);
      vol[ci] += a.dot(b.cross(c)) / 6.0;
      grad[static_cast<std::size_t>(t[0])] += b.cross(c) / 6.0;
      grad[static_cast<std::size_t>(t[1])] += c.cross(a) / 6.0;
      grad[static_cast<std::size_t>(t[2])] += a.cross(b) / 6.0;
    }
    for (std::size_t v = 0; v < q.size(); ++v)
      norm2[static_cast<std::size_t>(comp[v])] += grad[v].squaredNorm();
    bool done = true;
    std::vector<double> scale(nc, 0.0);
    for (std::size_t c = 0; c < nc; ++c) {
      const double miss = target[c] - vol[c]; // NaN target: component left as it is
      if (std::abs(miss) > 1e-9 * std::abs(target[c]) && norm2[c] > 0) {
        scale[c] = miss / norm2[c];
        done = false;
      }
    }
    if (done) return;
    for (std::size_t v = 0; v < q.size(); ++v) {
      const Vec3d p = q[v] + scale[static_cast<std::size_t>(comp[v])] * grad[v];
      for (int k = 0; k < 3; ++k) q[v][k] = std::clamp(p[k], home[v][k] - 0.5, home[v][k] + 0.5);
    }
  }
}

/// Splits each plain quad (a run of exactly two triangles of `block`, i.e. (v0,v1,v2),(v0,v2,v3))
/// along its shorter diagonal at the world positions `p`; fanned quads are copied.
void split_quads(const std::vector<Tri>& block, const std::vector<std::int32_t>& quad,
                 const std::vector<Vec3d>& p, std::vector<Tri>& out) {
  const auto nt = static_cast<std::int64_t>(block.size());
  out = block;
  parallel_for(0, nt, 1 << 14, [&](std::int64_t b, std::int64_t e) {
    // A chunk starts inside a run when the run began before b: skip to the next run start.
    std::int64_t t = b;
    const auto Q = [&](std::int64_t f) { return quad[static_cast<std::size_t>(f)]; };
    while (t > 0 && t < e && Q(t - 1) == Q(t)) ++t;
    while (t < e) {
      std::int64_t r = t + 1;
      while (r < nt && Q(r) == Q(t)) ++r;
      if (r - t == 2) {
        const Tri& t0 = block[static_cast<std::size_t>(t)];
        const std::int32_t v0 = t0[0], v1 = t0[1], v2 = t0[2],
                           v3 = block[static_cast<std::size_t>(t + 1)][2];
        const auto P = [&](std::int32_t v) -> const Vec3d& {
          return p[static_cast<std::size_t>(v)];
        };
        if ((P(v1) - P(v3)).squaredNorm() < (P(v0) - P(v2)).squaredNorm()) {
          out[static_cast<std::size_t>(t)] = {v0, v1, v3};
          out[static_cast<std::size_t>(t + 1)] = {v1, v2, v3};
        }
      }
      t = r;
    }
  });
}

} // namespace

TriMesh dual_surface(ImageView<const std::uint8_t> mask, const DualOptions& options) {
  if (options.iterations < 0 || options.iterations > 1000)
    throw ParameterError("dual: iterations " + std::to_string(options.iterations) +
                         " is outside [0, 1000]");
  if (!(options.relaxation > 0 && options.relaxation <= 1))
    throw ParameterError("dual: relaxation " + error_number(options.relaxation) +
                         " is outside (0, 1]");
  if (!mask.data || mask.count() == 0) throw InputError("dual: the mask is empty");
  if (mask.geometry.size[3] != 1)
    throw InputError("dual: the mask has " + std::to_string(mask.geometry.size[3]) +
                     " frames; a 2D or 3D mask is required");
  if (options.label < 0 || options.label > 255)
    throw ParameterError("dual: label " + std::to_string(options.label) + " is outside [0, 255]");
  const int conn = options.connectivity;
  if (conn != 6 && conn != 18 && conn != 26)
    throw ParameterError("dual: connectivity " + std::to_string(conn) +
                         " is not one of 6, 18, 26");
  // Block form in index space (cells are unit cubes): the same engine and vertex order as
  // cuberille.
  const ImageGeometry& g = mask.geometry;
  const std::int64_t lo[3] = {0, 0, 0}, size[3] = {g.size[0], g.size[1], g.size[2]};
  const detail::VoxelBits bits = detail::make_voxel_bits(
      mask, lo, size, static_cast<std::uint8_t>(options.label), options.label == 0);
  TriMesh m = detail::block_surface(bits, conn != 6, Mat3d::Identity(), Vec3d::Constant(-0.5),
                                    false);
  if (m.triangles.empty())
    throw InputError(options.label == 0 ? std::string("dual: the mask has no foreground voxel")
                                        : "dual: the mask has no voxel with label " +
                                              std::to_string(options.label));
  const auto nv = static_cast<std::int64_t>(m.points.size());
  const auto nt = static_cast<std::int64_t>(m.triangles.size());
  const auto& quad = m.face_attributes.get<std::int32_t>("quad");

  // Edge neighbours as directed edges: the surface is a closed oriented 2-manifold, so each
  // undirected edge is walked once in each direction, by its two faces. A plain quad (a run of
  // two triangles (v0,v1,v2),(v0,v2,v3)) gives v0→v1→v2→v3→v0 (its diagonal is not an edge); a
  // fanned quad gives every directed edge of its triangles. "to" of the directed edge from a is
  // stored in a's CSR row.
  auto plain = [&](std::int64_t t) { // t starts a run of exactly two triangles
    return t + 1 < nt && quad[static_cast<std::size_t>(t + 1)] == quad[static_cast<std::size_t>(t)] &&
           (t + 2 >= nt || quad[static_cast<std::size_t>(t + 2)] != quad[static_cast<std::size_t>(t)]);
  };
  auto for_edges = [&](std::int64_t t, auto&& fn) -> std::int64_t { // returns the next run start
    const Tri& a = m.triangles[static_cast<std::size_t>(t)];
    if (plain(t)) {
      const std::int32_t v3 = m.triangles[static_cast<std::size_t>(t + 1)][2];
      fn(a[0], a[1]);
      fn(a[1], a[2]);
      fn(a[2], v3);
      fn(v3, a[0]);
      return t + 2;
    }
    std::int64_t e = t;
    while (e < nt && quad[static_cast<std::size_t>(e)] == quad[static_cast<std::size_t>(t)]) {
      const Tri& f = m.triangles[static_cast<std::size_t>(e)];
      fn(f[0], f[1]);
      fn(f[1], f[2]);
      fn(f[2], f[0]);
      ++e;
    }
    return e;
  };
  std::vector<std::int32_t> start(static_cast<std::size_t>(nv) + 1, 0);
  for (std::int64_t t = 0; t < nt;)
    t = for_edges(t, [&](std::int32_t a, std::int32_t) { ++start[static_cast<std::size_t>(a) + 1]; });
  for (std::int64_t v = 0; v < nv; ++v)
    start[static_cast<std::size_t>(v) + 1] += start[static_cast<std::size_t>(v)];
  std::vector<std::int32_t> nbr;
  huge_resize(nbr, static_cast<std::size_t>(start.back()));
  {
    std::vector<std::int32_t> fill(start.begin(), start.end() - 1);
    for (std::int64_t t = 0; t < nt;)
      t = for_edges(t, [&](std::int32_t a, std::int32_t b) {
        nbr[static_cast<std::size_t>(fill[static_cast<std::size_t>(a)]++)] = b;
      });
  }

  // Relaxation within the cells (Jacobi, so any thread count gives the same result), in flat
  // float triples: the cell bounds home ± ½ are exact in float.
  struct P3 {
    float x, y, z;
  };
  std::vector<P3> home, cur, next;
  huge_resize(home, static_cast<std::size_t>(nv));
  huge_resize(next, static_cast<std::size_t>(nv));
  for (std::int64_t v = 0; v < nv; ++v) {
    const Vec3d& p = m.points[static_cast<std::size_t>(v)];
    home[static_cast<std::size_t>(v)] = {float(p[0]), float(p[1]), float(p[2])};
  }
  huge_resize(cur, home.size());
  std::copy(home.begin(), home.end(), cur.begin());
  const auto lambda = static_cast<float>(options.relaxation);
  for (int it = 0; it < options.iterations; ++it) {
    parallel_for(0, nv, 1 << 14, [&](std::int64_t b, std::int64_t e) {
      const P3* c = cur.data();
      for (std::int64_t vi = b; vi < e; ++vi) {
        const auto v = static_cast<std::size_t>(vi);
        const std::int32_t n0 = start[v], n1 = start[v + 1];
        float sx = 0, sy = 0, sz = 0;
        for (std::int32_t n = n0; n < n1; ++n) {
          const P3& q = c[nbr[static_cast<std::size_t>(n)]];
          sx += q.x;
          sy += q.y;
          sz += q.z;
        }
        const P3 p = c[v], h = home[v];
        P3 r = p;
        if (n1 > n0) {
          const float inv = 1.0f / static_cast<float>(n1 - n0);
          r = {p.x + lambda * (sx * inv - p.x), p.y + lambda * (sy * inv - p.y),
               p.z + lambda * (sz * inv - p.z)};
        }
        next[v] = {std::clamp(r.x, h.x - 0.5f, h.x + 0.5f), std::clamp(r.y, h.y - 0.5f, h.y + 0.5f),
                   std::clamp(r.z, h.z - 0.5f, h.z + 0.5f)};
      }
    });
    std::swap(cur, next);
  }

  // World coordinates, then shorter-diagonal splits. With preserve_volume, each component is
  // first moved back to the volume of its block form (Laplacian relaxation shrinks convex
  // objects: −14 % for a sphere of radius 5 voxels), with the triangles of the split, which is
  // then redone at the moved positions (two rounds).
  const Mat3d to_world = g.index_to_world_matrix();
  std::vector<Vec3d> q(static_cast<std::size_t>(nv)), home_d(static_cast<std::size_t>(nv));
  for (std::size_t v = 0; v < q.size(); ++v) {
    q[v] = Vec3d(cur[v].x, cur[v].y, cur[v].z);
    home_d[v] = Vec3d(home[v].x, home[v].y, home[v].z);
  }
  auto to_world_points = [&] {
    parallel_for(0, nv, 1 << 14, [&](std::int64_t b, std::int64_t e) {
      for (std::int64_t v = b; v < e; ++v)
        m.points[static_cast<std::size_t>(v)] =
            g.origin + to_world * q[static_cast<std::size_t>(v)];
    });
  };
  const std::vector<Tri> block = m.triangles;
  to_world_points();
  split_quads(block, quad, m.points, m.triangles);
  if (options.preserve_volume && options.iterations > 0) {
    std::vector<std::int32_t> comp;
    const std::int32_t nc = vertex_components(q.size(), block, comp);
    std::vector<double> target(static_cast<std::size_t>(nc), 0.0);
    for (const Tri& t : block) { // the block form's volume (voxel count) per component
      const Vec3d& a = home_d[static_cast<std::size_t>(t[0])];
      const Vec3d& b = home_d[static_cast<std::size_t>(t[1])];
      const Vec3d& c = home_d[static_cast<std::size_t>(t[2])];
      target[static_cast<std::size_t>(comp[static_cast<std::size_t>(t[0])])] +=
          a.dot(b.cross(c)) / 6.0;
    }
    // Components that touch themselves or another one (two vertices at one voxel corner, where
    // cuberille split them) are left as relaxed: pushed out, the touching sheets would cross.
    std::vector<std::size_t> order(q.size());
    for (std::size_t v = 0; v < order.size(); ++v) order[v] = v;
    const auto key = [&](std::size_t v) {
      return std::array<float, 3>{home[v].x, home[v].y, home[v].z};
    };
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return key(a) < key(b) || (key(a) == key(b) && a < b);
    });
    for (std::size_t i = 1; i < order.size(); ++i)
      if (key(order[i]) == key(order[i - 1]))
        for (const std::size_t v : {order[i], order[i - 1]})
          target[static_cast<std::size_t>(comp[v])] = std::numeric_limits<double>::quiet_NaN();
    for (int round = 0; round < 2; ++round) {
      restore_volume(q, home_d, m.triangles, comp, target);
      to_world_points();
      split_quads(block, quad, m.points, m.triangles);
    }
  }
  if (to_world.determinant() < 0)
    for (auto& f : m.triangles) std::swap(f[1], f[2]);
  return m;
}

} // namespace anatomesh
