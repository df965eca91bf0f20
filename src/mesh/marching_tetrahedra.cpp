// Marching tetrahedra over 5- or 6-tetrahedra cell splits. See include/anatomesh/mesh/marching.hpp.
#include "anatomesh/core/error.hpp"
#include "anatomesh/mesh/marching.hpp"
#include "mesh/detail/marching_common.hpp"
#include "mesh/detail/mc33_tables.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <string>

namespace anatomesh {
namespace {

using detail::mc33::corner_x;
using detail::mc33::corner_y;
using detail::mc33::corner_z;
using Tet = std::array<int, 4>;

int det_sign(const Tet& t) {
  auto p = [&](int k) {
    return Vec3d(corner_x[t[static_cast<std::size_t>(k)]], corner_y[t[static_cast<std::size_t>(k)]],
                 corner_z[t[static_cast<std::size_t>(k)]]);
  };
  const double d = (p(1) - p(0)).cross(p(2) - p(0)).dot(p(3) - p(0));
  return d > 0 ? 1 : (d < 0 ? -1 : 0);
}

/// Positively oriented tetrahedra of a cell: [0] for 6-split, [1] even 5-split, [2] odd 5-split.
struct TetSets {
  std::vector<Tet> sets[3];
  TetSets() {
    sets[0] = {{0, 1, 2, 6}, {0, 2, 3, 6}, {0, 3, 7, 6}, {0, 7, 4, 6}, {0, 4, 5, 6}, {0, 5, 1, 6}};
    sets[1] = {{1, 3, 4, 6}, {0, 1, 3, 4}, {2, 1, 3, 6}, {5, 1, 4, 6}, {7, 3, 4, 6}};
    const int mirror[8] = {1, 0, 3, 2, 5, 4, 7, 6}; // x → 1 − x
    for (const Tet& t : sets[1])
      sets[2].push_back({mirror[t[0]], mirror[t[1]], mirror[t[2]], mirror[t[3]]});
    for (auto& s : sets)
      for (Tet& t : s)
        if (det_sign(t) < 0) std::swap(t[2], t[3]);
  }
};

const TetSets& tet_sets() {
  static const TetSets s;
  return s;
}

// The 12 even permutations of (0, 1, 2, 3).
constexpr int kEven[12][4] = {{0, 1, 2, 3}, {0, 2, 3, 1}, {0, 3, 1, 2}, {1, 0, 3, 2},
                              {1, 2, 0, 3}, {1, 3, 2, 0}, {2, 0, 1, 3}, {2, 1, 3, 0},
                              {2, 3, 0, 1}, {3, 0, 2, 1}, {3, 1, 0, 2}, {3, 2, 1, 0}};

// direction (dx,dy,dz) with first non-zero component > 0 → slot 0..12
int direction_slot(int dx, int dy, int dz) {
  static const std::array<int, 27> slots = [] {
    std::array<int, 27> s{};
    s.fill(-1);
    int n = 0;
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) {
          const bool canon = dx > 0 || (dx == 0 && (dy > 0 || (dy == 0 && dz > 0)));
          if (canon) s[static_cast<std::size_t>((dx + 1) * 9 + (dy + 1) * 3 + dz + 1)] = n++;
        }
    return s;
  }();
  return slots[static_cast<std::size_t>((dx + 1) * 9 + (dy + 1) * 3 + dz + 1)];
}

class TetExtractor {
public:
  TetExtractor(detail::SliceSource& src, double iso, const detail::WorldMap& world, bool normals,
               int split)
      : src_(src), iso_(iso), cut_(detail::float_cut(iso)), world_(world), normals_(normals),
        split_(split), nx_(src.nx),
        ny_(src.ny), nz_(src.nz) {
    for (auto& c : cache_) c.assign(static_cast<std::size_t>(13 * nx_ * ny_), -1);
  }

  detail::SlabMesh run(Progress& progress) {
    const auto& sets = tet_sets();
    for (std::int64_t s = 0; s + 1 < nz_; ++s) {
      progress.check();
      std::fill(cache_[1].begin(), cache_[1].end(), -1);
      const float* c0 = src_.slice(s);
      const float* c1 = src_.slice(s + 1);
      for (std::int64_t j = 0; j + 1 < ny_; ++j) {
        for (std::int64_t i = 0; i + 1 < nx_; ++i) {
          const std::int64_t o = j * nx_ + i;
          const float v[8] = {c0[o], c0[o + 1], c0[o + nx_ + 1], c0[o + nx_],
                              c1[o], c1[o + 1], c1[o + nx_ + 1], c1[o + nx_]};
          int cc = 0;
          for (int k = 0; k < 8; ++k) {
            if (v[k] != v[k]) nan_ = true;
            cc |= (v[k] > cut_ ? 1 : 0) << k;
          }
          if (cc == 0 || cc == 255) continue;
          const int which = split_ == 6 ? 0 : (((i + j + s) & 1) ? 2 : 1);
          for (const Tet& t : sets.sets[which]) tet(t, cc, v, i, j, s);
        }
      }
      std::swap(cache_[0], cache_[1]);
      progress.report(double(s + 1) / double(nz_ - 1), "marching tetrahedra");
    }
    return std::move(out_);
  }

  bool saw_nan() const { return nan_; }

private:
  void tet(const Tet& t, int cc, const float v[8], std::int64_t i, std::int64_t j,
           std::int64_t s) {
    int npos = 0;
    for (int k = 0; k < 4; ++k) npos += (cc >> t[static_cast<std::size_t>(k)]) & 1;
    if (npos == 0 || npos == 4) return;
    // even permutation bringing the pattern to +−−− (npos 1), −+++ (npos 3) or ++−− (npos 2)
    const int want[3][4] = {{1, 0, 0, 0}, {1, 1, 0, 0}, {0, 1, 1, 1}};
    const int* w = want[npos - 1];
    int q[4] = {0, 0, 0, 0};
    for (const auto& perm : kEven) {
      bool ok = true;
      for (int k = 0; k < 4 && ok; ++k)
        ok = ((cc >> t[static_cast<std::size_t>(perm[k])]) & 1) == w[k];
      if (ok) {
        for (int k = 0; k < 4; ++k) q[k] = t[static_cast<std::size_t>(perm[k])];
        break;
      }
    }
    auto e = [&](int a, int b) { return edge_vertex(q[a], q[b], v, i, j, s); };
    if (npos == 1) {
      emit(e(0, 1), e(0, 2), e(0, 3));
    } else if (npos == 3) {
      emit(e(0, 1), e(0, 3), e(0, 2));
    } else {
      const std::int32_t a = e(0, 2), b = e(0, 3), c = e(1, 3), d = e(1, 2);
      emit(a, b, c);
      emit(a, c, d);
    }
  }

  void emit(std::int32_t a, std::int32_t b, std::int32_t c) {
    if (world_.flip) std::swap(b, c);
    out_.tris.push_back({a, b, c});
  }

  Vec3d grad(std::int64_t i, std::int64_t j, std::int64_t s) {
    const float* c = src_.slice(s);
    const std::int64_t o = j * nx_ + i;
    Vec3d g;
    g[0] = i == 0 ? c[o + 1] - c[o]
                  : (i == nx_ - 1 ? c[o] - c[o - 1] : 0.5 * (double(c[o + 1]) - c[o - 1]));
    g[1] = j == 0 ? c[o + nx_] - c[o]
                  : (j == ny_ - 1 ? c[o] - c[o - nx_] : 0.5 * (double(c[o + nx_]) - c[o - nx_]));
    if (s == 0) g[2] = double(src_.slice(1)[o]) - c[o];
    else if (s == nz_ - 1) g[2] = double(c[o]) - src_.slice(s - 1)[o];
    else g[2] = 0.5 * (double(src_.slice(s + 1)[o]) - double(src_.slice(s - 1)[o]));
    return g;
  }

  std::int32_t edge_vertex(int ca, int cb, const float v[8], std::int64_t i, std::int64_t j,
                           std::int64_t s) {
    int a = ca, b = cb;
    int dx = corner_x[b] - corner_x[a], dy = corner_y[b] - corner_y[a],
        dz = corner_z[b] - corner_z[a];
    if (!(dx > 0 || (dx == 0 && (dy > 0 || (dy == 0 && dz > 0))))) {
      std::swap(a, b);
      dx = -dx;
      dy = -dy;
      dz = -dz;
    }
    const std::int64_t pi = i + corner_x[a], pj = j + corner_y[a];
    const int layer = corner_z[a];
    const std::size_t key =
        static_cast<std::size_t>((direction_slot(dx, dy, dz) * ny_ + pj) * nx_ + pi);
    std::int32_t& id = cache_[static_cast<std::size_t>(layer)][key];
    if (id >= 0) return id;
    const float va = v[a], vb = v[b];
    const double t = detail::edge_parameter(iso_, va, vb);
    const Vec3d pa(double(pi), double(pj), double(s + layer));
    const Vec3d d(dx, dy, dz);
    const Vec3d p = pa + t * d;
    out_.points.push_back(world_.origin + world_.m * p);
    if (normals_) {
      const Vec3d g = (1.0 - t) * grad(pi, pj, s + layer) +
                      t * grad(pi + dx, pj + dy, s + layer + dz);
      Vec3d n = -(world_.gradient * g);
      const double len = n.norm();
      if (len > 0) n /= len;
      for (int k = 0; k < 3; ++k) out_.normals.push_back(static_cast<float>(n[k]));
    }
    id = static_cast<std::int32_t>(out_.points.size() - 1);
    return id;
  }

  detail::SliceSource& src_;
  double iso_; // interpolation
  float cut_;  // classification of the float samples (float_cut(iso_))
  const detail::WorldMap& world_;
  bool normals_;
  int split_;
  std::int64_t nx_, ny_, nz_;
  std::array<std::vector<std::int32_t>, 2> cache_; // [0] slice s, [1] slice s + 1
  detail::SlabMesh out_;
  bool nan_ = false;
};

} // namespace

TriMesh marching_tetrahedra(ImageView<const float> image, double iso,
                            const MarchingTetrahedraOptions& opt) {
  detail::check_iso_input(image.geometry, iso, opt.cap, "marching_tetrahedra");
  if (opt.split != 5 && opt.split != 6)
    throw ParameterError("marching_tetrahedra: split must be 5 or 6 (got " +
                         std::to_string(opt.split) + ")");
  const int pad = opt.cap ? 1 : 0;
  const detail::WorldMap world(image.geometry, pad);
  detail::SliceSource src(image, detail::float_cut(iso), opt.cap);
  TetExtractor ex(src, iso, world, opt.compute_normals, opt.split);
  std::vector<detail::SlabMesh> slabs;
  slabs.push_back(ex.run(opt.progress ? *opt.progress : Progress::none()));
  if (ex.saw_nan()) throw InputError("marching_tetrahedra: the image contains NaN samples");
  TriMesh mesh;
  detail::merge_slabs(slabs, opt.compute_normals, mesh);
  return mesh;
}

} // namespace anatomesh
