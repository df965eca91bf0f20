// Marching cubes with MC33 topology (tables derived in detail/mc33_tables.cpp), flying-edges
// style passes over slabs of z. See include/anatomesh/mesh/marching.hpp.
#include "anatomesh/mesh/marching.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"
#include "mesh/detail/marching_common.hpp"
#include "mesh/detail/mc33_tables.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <string>

namespace anatomesh {
namespace detail {

void check_iso_input(const ImageGeometry& g, double iso, bool cap, const char* what) {
  std::string why;
  if (!g.valid(&why))
    throw ParameterError(std::string(what) + ": invalid image geometry (" + why + ")");
  if (!std::isfinite(iso))
    throw ParameterError(std::string(what) + ": iso-value must be finite (got " +
                         std::to_string(iso) + ")");
  if (g.size[3] != 1)
    throw ParameterError(std::string(what) + ": image must be 3D (got " +
                         std::to_string(g.size[3]) + " frames; extract one frame first)");
  if (!cap && (g.size[0] < 2 || g.size[1] < 2 || g.size[2] < 2))
    throw ParameterError(std::string(what) + ": image must have at least 2 samples along each " +
                         "axis without cap (size " + std::to_string(g.size[0]) + "x" +
                         std::to_string(g.size[1]) + "x" + std::to_string(g.size[2]) + ")");
}

SliceSource::SliceSource(ImageView<const float> image, float iso, bool cap)
    : image_(image), iso_(iso), pad_(cap ? 1 : 0) {
  const auto& g = image.geometry;
  inx_ = g.size[0];
  iny_ = g.size[1];
  inz_ = g.size[2];
  nx = inx_ + 2 * pad_;
  ny = iny_ + 2 * pad_;
  nz = inz_ + 2 * pad_;
  if (pad_) {
    for (auto& r : ring_) r.assign(static_cast<std::size_t>(nx * ny), iso);
    for (auto& t : tag_) t = -1;
  }
}

float SliceSource::pad_value(float inside_neighbour) const {
  // makes the crossing between a border sample above iso and the pad sit half-way
  return inside_neighbour > iso_ ? 2.0f * iso_ - inside_neighbour : iso_;
}

const float* SliceSource::slice(std::int64_t s) {
  if (!pad_) return image_.data + s * nx * ny;
  const auto slot = static_cast<std::size_t>(s & 3);
  auto& buf = ring_[slot];
  if (tag_[slot] == s) return buf.data();
  tag_[slot] = s;
  const std::int64_t z = s - 1;
  const float* img = image_.data;
  if (z < 0 || z >= inz_) {
    // face layer below/above the image: one in-image neighbour along z
    const std::int64_t zn = z < 0 ? 0 : inz_ - 1;
    std::fill(buf.begin(), buf.end(), iso_);
    for (std::int64_t j = 0; j < iny_; ++j) {
      const float* row = img + (zn * iny_ + j) * inx_;
      float* out = buf.data() + (j + 1) * nx + 1;
      for (std::int64_t i = 0; i < inx_; ++i) out[i] = pad_value(row[i]);
    }
    return buf.data();
  }
  std::fill(buf.begin(), buf.begin() + nx, iso_);
  std::fill(buf.end() - nx, buf.end(), iso_);
  for (std::int64_t j = 0; j < iny_; ++j) {
    const float* row = img + (z * iny_ + j) * inx_;
    float* out = buf.data() + (j + 1) * nx;
    out[0] = pad_value(row[0]);
    std::copy(row, row + inx_, out + 1);
    out[nx - 1] = pad_value(row[inx_ - 1]);
  }
  {
    const float* row0 = img + (z * iny_) * inx_;
    const float* row1 = img + (z * iny_ + iny_ - 1) * inx_;
    float* out0 = buf.data() + 1;
    float* out1 = buf.data() + (ny - 1) * nx + 1;
    for (std::int64_t i = 0; i < inx_; ++i) {
      out0[i] = pad_value(row0[i]);
      out1[i] = pad_value(row1[i]);
    }
  }
  return buf.data();
}

WorldMap::WorldMap(const ImageGeometry& g, int pad) {
  m = g.index_to_world_matrix();
  origin = g.origin - m * Vec3d(pad, pad, pad);
  flip = g.direction.determinant() < 0;
  Mat3d inv_s = Mat3d::Zero();
  for (int a = 0; a < 3; ++a) inv_s(a, a) = 1.0 / g.spacing[a];
  gradient = g.direction * inv_s;
}

void merge_slabs(std::vector<SlabMesh>& slabs, bool normals, TriMesh& mesh) {
  std::vector<std::int64_t> offset(slabs.size() + 1, 0);
  for (std::size_t s = 0; s < slabs.size(); ++s)
    offset[s + 1] = offset[s] + static_cast<std::int64_t>(slabs[s].points.size());
  std::vector<std::int64_t> toff(slabs.size() + 1, 0);
  for (std::size_t s = 0; s < slabs.size(); ++s)
    toff[s + 1] = toff[s] + static_cast<std::int64_t>(slabs[s].tris.size());
  if (offset.back() > std::int64_t{0x7fffffff})
    throw ParameterError("marching: more than 2^31 vertices; crop or downsample the image");
  mesh.points.resize(static_cast<std::size_t>(offset.back()));
  mesh.triangles.resize(static_cast<std::size_t>(toff.back()));
  float* nrm = nullptr;
  if (normals)
    nrm = mesh.vertex_attributes.add<float>("normals", 3, mesh.points.size()).data();
  parallel_for(0, static_cast<std::int64_t>(slabs.size()), 1, [&](std::int64_t b, std::int64_t e) {
    for (std::int64_t s = b; s < e; ++s) {
      auto& slab = slabs[static_cast<std::size_t>(s)];
      const auto base = static_cast<std::int32_t>(offset[static_cast<std::size_t>(s)]);
      const auto next = static_cast<std::int32_t>(offset[static_cast<std::size_t>(s) + 1]);
      std::copy(slab.points.begin(), slab.points.end(), mesh.points.begin() + base);
      if (nrm) std::copy(slab.normals.begin(), slab.normals.end(), nrm + 3 * std::int64_t{base});
      Tri* out = mesh.triangles.data() + toff[static_cast<std::size_t>(s)];
      for (const Tri& t : slab.tris) {
        Tri r;
        for (int k = 0; k < 3; ++k) r[k] = t[k] >= 0 ? t[k] + base : next + (-t[k] - 1);
        *out++ = r;
      }
      slab = SlabMesh{};
    }
  });
}

} // namespace detail

namespace {

using detail::SlabMesh;
using detail::SliceSource;
using detail::WorldMap;
using detail::mc33::LocalTri;

constexpr double kTiny = 1e-30; // stands in for value − iso == 0 ("equal counts as below")

struct RowInfo {
  std::int32_t xl, xr; // samples <= xl and >= xr are constant (sl / sr)
  std::uint8_t sl, sr;
};

class SlabExtractor {
public:
  SlabExtractor(SliceSource& src, float iso, const WorldMap& world, bool normals, bool owns_top)
      : src_(src), iso_(iso), world_(world), normals_(normals), owns_top_(owns_top),
        nx_(src.nx), ny_(src.ny), nz_(src.nz) {
    const auto n = static_cast<std::size_t>(nx_ * ny_);
    for (int a = 0; a < 2; ++a) {
      xid_[a].resize(n);
      yid_[a].resize(n);
      rows_[a].resize(static_cast<std::size_t>(ny_));
    }
    zid_.resize(n);
  }

  SlabMesh run(std::int64_t k0, std::int64_t k1) {
    int bot = 0, top = 1;
    scan_slice(k0, bot, true);
    for (std::int64_t k = k0; k < k1; ++k) {
      scan_slice(k + 1, top, k + 1 < k1 || owns_top_);
      scan_z(k, bot, top);
      cells(k, bot, top);
      std::swap(bot, top);
    }
    return std::move(out_);
  }

  bool saw_nan() const { return nan_; }

private:
  // gradient (index space) at sample (i, j, s)
  Vec3d grad(std::int64_t i, std::int64_t j, std::int64_t s) {
    const float* c = src_.slice(s);
    const std::int64_t o = j * nx_ + i;
    Vec3d g;
    if (i == 0) g[0] = c[o + 1] - c[o];
    else if (i == nx_ - 1) g[0] = c[o] - c[o - 1];
    else g[0] = 0.5 * (double(c[o + 1]) - double(c[o - 1]));
    if (j == 0) g[1] = c[o + nx_] - c[o];
    else if (j == ny_ - 1) g[1] = c[o] - c[o - nx_];
    else g[1] = 0.5 * (double(c[o + nx_]) - double(c[o - nx_]));
    if (s == 0) g[2] = double(src_.slice(1)[o]) - c[o];
    else if (s == nz_ - 1) g[2] = double(c[o]) - src_.slice(s - 1)[o];
    else g[2] = 0.5 * (double(src_.slice(s + 1)[o]) - double(src_.slice(s - 1)[o]));
    return g;
  }

  std::int32_t add_vertex(const Vec3d& p_index, const Vec3d& g_index) {
    out_.points.push_back(world_.origin + world_.m * p_index);
    if (normals_) {
      Vec3d n = -(world_.gradient * g_index);
      const double len = n.norm();
      if (len > 0) n /= len;
      out_.normals.push_back(static_cast<float>(n[0]));
      out_.normals.push_back(static_cast<float>(n[1]));
      out_.normals.push_back(static_cast<float>(n[2]));
    }
    return static_cast<std::int32_t>(out_.points.size() - 1);
  }

  // vertex on the edge from sample a (value va) to sample b (value vb) along axis `axis`
  std::int32_t edge_vertex(bool owned, std::int64_t i, std::int64_t j, std::int64_t s, int axis,
                           float va, float vb) {
    if (!owned) return -(++foreign_);
    const float t = (iso_ - va) / (vb - va);
    Vec3d p(static_cast<double>(i), static_cast<double>(j), static_cast<double>(s));
    p[axis] += t;
    Vec3d g = Vec3d::Zero();
    if (normals_) {
      std::int64_t d[3] = {0, 0, 0};
      d[axis] = 1;
      g = (1.0 - t) * grad(i, j, s) + double(t) * grad(i + d[0], j + d[1], s + d[2]);
    }
    return add_vertex(p, g);
  }

  void scan_slice(std::int64_t s, int slot, bool owned) {
    const float* c = src_.slice(s);
    const float iso = iso_;
    auto& rows = rows_[slot];
    std::int32_t* xid = xid_[slot].data();
    std::int32_t* yid = yid_[slot].data();
    for (std::int64_t j = 0; j < ny_; ++j) {
      const float* r = c + j * nx_;
      RowInfo info{static_cast<std::int32_t>(nx_ - 1), 0, r[0] > iso, r[nx_ - 1] > iso};
      bool prev = r[0] > iso;
      bool nan = r[0] != r[0];
      for (std::int64_t i = 0; i + 1 < nx_; ++i) {
        const float v = r[i + 1];
        nan |= v != v;
        const bool cur = v > iso;
        if (cur != prev) {
          if (info.xr == 0) info.xl = static_cast<std::int32_t>(i);
          info.xr = static_cast<std::int32_t>(i + 1);
          xid[j * nx_ + i] = edge_vertex(owned, i, j, s, 0, r[i], v);
        }
        prev = cur;
      }
      if (info.xr == 0) info.xl = static_cast<std::int32_t>(nx_ - 1);
      if (nan) nan_ = true;
      rows[static_cast<std::size_t>(j)] = info;
    }
    for (std::int64_t j = 0; j + 1 < ny_; ++j) {
      const RowInfo& a = rows[static_cast<std::size_t>(j)];
      const RowInfo& b = rows[static_cast<std::size_t>(j + 1)];
      const std::int64_t lo = a.sl == b.sl ? std::min(a.xl, b.xl) + 1 : 0;
      const std::int64_t hi = a.sr == b.sr ? std::max(a.xr, b.xr) : nx_;
      const float* r0 = c + j * nx_;
      const float* r1 = r0 + nx_;
      for (std::int64_t i = lo; i < hi; ++i) {
        if ((r0[i] > iso) != (r1[i] > iso))
          yid[j * nx_ + i] = edge_vertex(owned, i, j, s, 1, r0[i], r1[i]);
      }
    }
  }

  void scan_z(std::int64_t s, int bot, int top) {
    const float* c0 = src_.slice(s);
    const float* c1 = src_.slice(s + 1);
    const float iso = iso_;
    for (std::int64_t j = 0; j < ny_; ++j) {
      const RowInfo& a = rows_[bot][static_cast<std::size_t>(j)];
      const RowInfo& b = rows_[top][static_cast<std::size_t>(j)];
      const std::int64_t lo = a.sl == b.sl ? std::min(a.xl, b.xl) + 1 : 0;
      const std::int64_t hi = a.sr == b.sr ? std::max(a.xr, b.xr) : nx_;
      const float* r0 = c0 + j * nx_;
      const float* r1 = c1 + j * nx_;
      for (std::int64_t i = lo; i < hi; ++i) {
        if ((r0[i] > iso) != (r1[i] > iso))
          zid_[static_cast<std::size_t>(j * nx_ + i)] = edge_vertex(true, i, j, s, 2, r0[i], r1[i]);
      }
    }
  }

  void cells(std::int64_t s, int bot, int top) {
    const auto& tab = detail::mc33::tables();
    const float* c0 = src_.slice(s);
    const float* c1 = src_.slice(s + 1);
    const float iso = iso_;
    const std::int32_t* xb = xid_[bot].data();
    const std::int32_t* yb = yid_[bot].data();
    const std::int32_t* xt = xid_[top].data();
    const std::int32_t* yt = yid_[top].data();
    const std::int32_t* zc = zid_.data();
    for (std::int64_t j = 0; j + 1 < ny_; ++j) {
      const RowInfo* info[4] = {&rows_[bot][static_cast<std::size_t>(j)],
                                &rows_[bot][static_cast<std::size_t>(j + 1)],
                                &rows_[top][static_cast<std::size_t>(j)],
                                &rows_[top][static_cast<std::size_t>(j + 1)]};
      bool same_l = true, same_r = true;
      std::int64_t mn = nx_ - 1, mx = 0;
      for (const RowInfo* r : info) {
        same_l = same_l && r->sl == info[0]->sl;
        same_r = same_r && r->sr == info[0]->sr;
        mn = std::min<std::int64_t>(mn, r->xl);
        mx = std::max<std::int64_t>(mx, r->xr);
      }
      const std::int64_t lo = same_l ? mn : 0;
      const std::int64_t hi = same_r ? std::min(mx, nx_ - 1) : nx_ - 1;
      if (lo >= hi) continue;
      const float* r00 = c0 + j * nx_;
      const float* r10 = r00 + nx_;
      const float* r01 = c1 + j * nx_;
      const float* r11 = r01 + nx_;
      const std::int64_t o0 = j * nx_, o1 = (j + 1) * nx_;
      // edge id arrays per local edge, with the i offset
      const std::int32_t* ebase[12] = {xb + o0,     yb + o0 + 1, xb + o1,     yb + o0,
                                       xt + o0,     yt + o0 + 1, xt + o1,     yt + o0,
                                       zc + o0,     zc + o0 + 1, zc + o1 + 1, zc + o1};
      for (std::int64_t i = lo; i < hi; ++i) {
        const float v[8] = {r00[i], r00[i + 1], r10[i + 1], r10[i],
                            r01[i], r01[i + 1], r11[i + 1], r11[i]};
        int cc = 0;
        for (int k = 0; k < 8; ++k) cc |= (v[k] > iso ? 1 : 0) << k;
        if (cc == 0 || cc == 255) continue;
        const LocalTri* tb;
        const LocalTri* te;
        bool interior = false;
        if (!tab.needs_test[cc]) {
          const auto idx = static_cast<std::size_t>(cc * 64);
          tb = tab.flat.data() + tab.flat_begin[idx];
          te = tab.flat.data() + tab.flat_begin[idx + 1];
        } else {
          double b[8];
          for (int k = 0; k < 8; ++k) {
            b[k] = double(v[k]) - double(iso);
            if (b[k] == 0) b[k] = -kTiny;
          }
          scratch_.clear();
          interior = detail::mc33::cell_triangles(b, cc, scratch_, derived_);
          tb = scratch_.data();
          te = tb + scratch_.size();
          if (interior) std::fill(std::begin(derived_ids_), std::end(derived_ids_), -1);
        }
        for (const LocalTri* t = tb; t != te; ++t) {
          Tri out;
          for (int k = 0; k < 3; ++k) {
            const int e = (*t)[k];
            if (e < 12) {
              out[k] = ebase[e][i];
            } else {
              std::int32_t& id = derived_ids_[e - 12];
              if (id < 0) id = derived_vertex(derived_[static_cast<std::size_t>(e - 12)], v, i, j, s);
              out[k] = id;
            }
          }
          if (world_.flip) std::swap(out[1], out[2]);
          out_.tris.push_back(out);
        }
      }
    }
  }

  // an interior vertex: mean of the crossings on the edges in `edges`, normal from the
  // trilinear gradient there
  std::int32_t derived_vertex(std::uint32_t edges, const float v[8], std::int64_t i,
                              std::int64_t j, std::int64_t s) {
    Vec3d sum = Vec3d::Zero();
    int n = 0;
    for (int e = 0; e < 12; ++e) {
      if (!((edges >> e) & 1)) continue;
      const int a = detail::mc33::edge_corners[e][0], b = detail::mc33::edge_corners[e][1];
      const double t = (double(iso_) - v[a]) / (double(v[b]) - v[a]);
      Vec3d pa(detail::mc33::corner_x[a], detail::mc33::corner_y[a], detail::mc33::corner_z[a]);
      Vec3d pb(detail::mc33::corner_x[b], detail::mc33::corner_y[b], detail::mc33::corner_z[b]);
      sum += pa + t * (pb - pa);
      ++n;
    }
    const Vec3d u = sum / std::max(n, 1);
    Vec3d g = Vec3d::Zero();
    for (int c = 0; c < 8; ++c) {
      const double wx = detail::mc33::corner_x[c] ? u[0] : 1 - u[0];
      const double wy = detail::mc33::corner_y[c] ? u[1] : 1 - u[1];
      const double wz = detail::mc33::corner_z[c] ? u[2] : 1 - u[2];
      const double sx = detail::mc33::corner_x[c] ? 1 : -1;
      const double sy = detail::mc33::corner_y[c] ? 1 : -1;
      const double sz = detail::mc33::corner_z[c] ? 1 : -1;
      g += double(v[c]) * Vec3d(sx * wy * wz, wx * sy * wz, wx * wy * sz);
    }
    return add_vertex(Vec3d(static_cast<double>(i), static_cast<double>(j), static_cast<double>(s)) + u, g);
  }

  SliceSource& src_;
  float iso_;
  const WorldMap& world_;
  bool normals_, owns_top_;
  std::int64_t nx_, ny_, nz_;
  std::vector<std::int32_t> xid_[2], yid_[2], zid_;
  std::vector<RowInfo> rows_[2];
  std::vector<LocalTri> scratch_;
  detail::mc33::Derived derived_{};
  std::int32_t derived_ids_[detail::mc33::kMaxDerived] = {};
  SlabMesh out_;
  std::int32_t foreign_ = 0;
  bool nan_ = false;
};

} // namespace

TriMesh marching_cubes(ImageView<const float> image, float iso, const MarchingCubesOptions& opt) {
  detail::check_iso_input(image.geometry, iso, opt.cap, "marching_cubes");
  if (opt.slab_layers < 1)
    throw ParameterError("marching_cubes: slab_layers must be >= 1 (got " +
                         std::to_string(opt.slab_layers) + ")");
  const int pad = opt.cap ? 1 : 0;
  const WorldMap world(image.geometry, pad);
  const std::int64_t layers = image.geometry.size[2] + 2 * pad - 1;
  Progress& progress = opt.progress ? *opt.progress : Progress::none();
  std::atomic<std::int64_t> done{0};
  std::atomic<bool> nan{false};
  auto slabs = parallel_map_chunks<SlabMesh>(
      0, layers, opt.slab_layers, [&](std::int64_t k0, std::int64_t k1) {
        progress.check();
        SliceSource src(image, iso, opt.cap);
        SlabExtractor ex(src, iso, world, opt.compute_normals, k1 == layers);
        SlabMesh m = ex.run(k0, k1);
        if (ex.saw_nan()) nan = true;
        progress.report(double(done += k1 - k0) / double(layers), "marching cubes");
        return m;
      });
  if (nan) throw InputError("marching_cubes: the image contains NaN samples");
  TriMesh mesh;
  detail::merge_slabs(slabs, opt.compute_normals, mesh);
  return mesh;
}

TriMesh marching_cubes(ImageView<const double> image, double iso,
                       const MarchingCubesOptions& options) {
  std::vector<float> copy(static_cast<std::size_t>(image.count()));
  for (std::size_t n = 0; n < copy.size(); ++n) copy[n] = static_cast<float>(image.data[n]);
  return marching_cubes(ImageView<const float>{copy.data(), image.geometry},
                        static_cast<float>(iso), options);
}

namespace detail {
std::vector<std::array<int, 3>> mc33_cell_triangles(const std::array<float, 8>& v, float iso) {
  double b[8];
  int cc = 0;
  for (int k = 0; k < 8; ++k) {
    b[k] = double(v[static_cast<std::size_t>(k)]) - double(iso);
    if (b[k] == 0) b[k] = -kTiny;
    if (b[k] > 0) cc |= 1 << k;
  }
  std::vector<mc33::LocalTri> tris;
  mc33::Derived derived{};
  mc33::cell_triangles(b, cc, tris, derived);
  std::vector<std::array<int, 3>> out;
  for (const auto& t : tris) out.push_back({t[0], t[1], t[2]});
  return out;
}
} // namespace detail

} // namespace anatomesh
