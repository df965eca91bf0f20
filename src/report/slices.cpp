#include "anatomesh/report/slices.hpp"

#include "anatomesh/core/error.hpp"
#include "anatomesh/core/parallel.hpp"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace anatomesh::report {

namespace {

constexpr int kMaxPanelPixels = 8192;

struct Axes {
  Vec3d right, down;
};

Axes axes_of(SliceOrientation o) {
  switch (o) {
  case SliceOrientation::axial: return {{1, 0, 0}, {0, 1, 0}};    // left → right, posterior down
  case SliceOrientation::coronal: return {{1, 0, 0}, {0, 0, -1}}; // left → right, inferior down
  case SliceOrientation::sagittal: return {{0, 1, 0}, {0, 0, -1}}; // posterior → right, inferior down
  }
  return {{1, 0, 0}, {0, 1, 0}};
}

/// The 8 world corners of the voxel grid (outer faces of the boundary voxels).
std::array<Vec3d, 8> grid_corners(const ImageGeometry& g) {
  std::array<Vec3d, 8> c;
  for (int n = 0; n < 8; ++n) {
    Vec3d ijk;
    for (int a = 0; a < 3; ++a)
      ijk[a] = (n >> a & 1) ? double(g.size[std::size_t(a)]) - 0.5 : -0.5;
    c[std::size_t(n)] = g.index_to_world(ijk);
  }
  return c;
}

/// Extent (mm) of the grid projected on `axis`, relative to `p`.
std::pair<double, double> projected_range(const std::array<Vec3d, 8>& corners, const Vec3d& p,
                                          const Vec3d& axis) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto& c : corners) {
    const double t = (c - p).dot(axis);
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  return {lo, hi};
}

/// Continuous index of world point p: A·(p − origin), A = (D·diag(s))⁻¹.
struct WorldToIndex {
  Mat3d a;
  Vec3d origin;
  explicit WorldToIndex(const ImageGeometry& g)
      : a(g.index_to_world_matrix().inverse()), origin(g.origin) {}
  Vec3d operator()(const Vec3d& p) const { return a * (p - origin); }
};

} // namespace

std::string_view slice_orientation_name(SliceOrientation o) {
  switch (o) {
  case SliceOrientation::axial: return "axial";
  case SliceOrientation::coronal: return "coronal";
  case SliceOrientation::sagittal: return "sagittal";
  }
  return "?";
}

Vec3d image_centre(const ImageGeometry& g) {
  Vec3d c;
  for (int a = 0; a < 3; ++a) c[a] = (double(g.size[std::size_t(a)]) - 1.0) / 2.0;
  return g.index_to_world(c);
}

SlicePlane make_slice_plane(const ImageGeometry& g, SliceOrientation o, const Vec3d& world_point,
                            double pixel_mm) {
  if (!(pixel_mm > 0) || !std::isfinite(pixel_mm))
    throw ParameterError("slice pixel size must be > 0 mm, got " + error_number(pixel_mm));
  if (!world_point.allFinite()) throw ParameterError("slice world point must be finite");
  const Axes ax = axes_of(o);
  const auto corners = grid_corners(g);
  // The panel's extent is measured from the image centre, not from the point: a point far from
  // the image (1e29 mm) would cancel the image's extent away in (corner − point)·axis. Only
  // the point's coordinate along the plane's normal places the plane.
  const Vec3d centre = image_centre(g);
  const Vec3d normal = ax.right.cross(ax.down);
  const auto [u0, u1] = projected_range(corners, centre, ax.right);
  const auto [v0, v1] = projected_range(corners, centre, ax.down);
  const double w = std::ceil((u1 - u0) / pixel_mm - 1e-9);
  const double h = std::ceil((v1 - v0) / pixel_mm - 1e-9);
  if (w > kMaxPanelPixels || h > kMaxPanelPixels)
    throw ParameterError("slice pixel size " + error_number(pixel_mm) + " mm gives a panel of " +
                         error_number(w) + " x " + error_number(h) + " pixels (at most " +
                         std::to_string(kMaxPanelPixels) + " per side): use larger pixels");
  SlicePlane p;
  p.orientation = o;
  p.right = ax.right;
  p.down = ax.down;
  p.pixel_mm = pixel_mm;
  p.width = std::max(1, int(w));
  p.height = std::max(1, int(h));
  // Centre the pixel grid on the projected box.
  const double uc = 0.5 * (u0 + u1) - 0.5 * (p.width - 1) * pixel_mm;
  const double vc = 0.5 * (v0 + v1) - 0.5 * (p.height - 1) * pixel_mm;
  p.top_left = centre + uc * ax.right + vc * ax.down + (world_point - centre).dot(normal) * normal;
  return p;
}

std::vector<float> sample_slice(const Image<float>& image, const SlicePlane& plane) {
  const ImageGeometry& g = image.geometry();
  const WorldToIndex to_index(g);
  const std::int64_t nx = g.size[0], ny = g.size[1], nz = g.size[2];
  std::vector<float> out(std::size_t(plane.width) * std::size_t(plane.height),
                         std::numeric_limits<float>::quiet_NaN());
  const float* data = image.data();
  auto axis = [](double x, std::int64_t n, std::int64_t& i0, std::int64_t& i1, double& f) {
    if (!(x >= -0.5 && x <= double(n) - 0.5)) return false;
    x = std::clamp(x, 0.0, double(n - 1));
    i0 = std::min<std::int64_t>(std::int64_t(std::floor(x)), n - 1);
    i1 = std::min<std::int64_t>(i0 + 1, n - 1);
    f = x - double(i0);
    return true;
  };
  parallel_for(0, plane.height, 16, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r)
      for (int c = 0; c < plane.width; ++c) {
        const Vec3d idx = to_index(plane.pixel_to_world(c, double(r)));
        std::int64_t x0, x1, y0, y1, z0, z1;
        double fx, fy, fz;
        if (!axis(idx[0], nx, x0, x1, fx) || !axis(idx[1], ny, y0, y1, fy) ||
            !axis(idx[2], nz, z0, z1, fz))
          continue;
        auto v = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
          return double(data[(k * ny + j) * nx + i]);
        };
        const double c00 = v(x0, y0, z0) * (1 - fx) + v(x1, y0, z0) * fx;
        const double c10 = v(x0, y1, z0) * (1 - fx) + v(x1, y1, z0) * fx;
        const double c01 = v(x0, y0, z1) * (1 - fx) + v(x1, y0, z1) * fx;
        const double c11 = v(x0, y1, z1) * (1 - fx) + v(x1, y1, z1) * fx;
        const double c0 = c00 * (1 - fy) + c10 * fy, c1 = c01 * (1 - fy) + c11 * fy;
        out[std::size_t(r) * std::size_t(plane.width) + std::size_t(c)] =
            float(c0 * (1 - fz) + c1 * fz);
      }
  });
  return out;
}

std::vector<std::int32_t> sample_labels(const Image<std::int32_t>& labels,
                                        const SlicePlane& plane) {
  const ImageGeometry& g = labels.geometry();
  const WorldToIndex to_index(g);
  std::vector<std::int32_t> out(std::size_t(plane.width) * std::size_t(plane.height), -1);
  parallel_for(0, plane.height, 16, [&](std::int64_t r0, std::int64_t r1) {
    for (std::int64_t r = r0; r < r1; ++r)
      for (int c = 0; c < plane.width; ++c) {
        const Vec3d idx = to_index(plane.pixel_to_world(c, double(r)));
        const std::int64_t i = std::llround(idx[0]), j = std::llround(idx[1]),
                           k = std::llround(idx[2]);
        if (g.contains(i, j, k))
          out[std::size_t(r) * std::size_t(plane.width) + std::size_t(c)] = labels(i, j, k);
      }
  });
  return out;
}

std::array<std::uint8_t, 3> label_colour(std::int32_t l) {
  static constexpr std::array<std::array<std::uint8_t, 3>, 12> table{{{230, 25, 75},
                                                                      {60, 180, 75},
                                                                      {0, 130, 200},
                                                                      {255, 225, 25},
                                                                      {245, 130, 48},
                                                                      {145, 30, 180},
                                                                      {70, 240, 240},
                                                                      {240, 50, 230},
                                                                      {210, 245, 60},
                                                                      {250, 190, 212},
                                                                      {0, 128, 128},
                                                                      {170, 110, 40}}};
  if (l <= 0) return {0, 0, 0};
  return table[std::size_t((l - 1) % 12)];
}

namespace {

std::array<double, 2> default_window(const Image<float>& image) {
  const std::int64_t n = image.geometry().frame_voxels();
  const std::int64_t stride = std::max<std::int64_t>(1, n / 2000000);
  std::vector<float> v;
  v.reserve(std::size_t(n / stride + 1));
  for (std::int64_t i = 0; i < n; i += stride)
    if (std::isfinite(image[i])) v.push_back(image[i]);
  if (v.empty()) throw InputError("image has no finite sample to choose a grey window from");
  auto pct = [&](double q) {
    const auto k = std::size_t(std::clamp(q * double(v.size() - 1), 0.0, double(v.size() - 1)));
    std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(k), v.end());
    return double(v[k]);
  };
  double lo = pct(0.01), hi = pct(0.995);
  if (!(hi > lo)) {
    const auto [mn, mx] = std::minmax_element(v.begin(), v.end());
    lo = *mn;
    hi = *mx;
  }
  if (!(hi > lo)) {
    lo -= 0.5;
    hi += 0.5;
  }
  return {lo, hi};
}

} // namespace

SliceView render_orthogonal_slices(const Image<float>& image, const Image<std::int32_t>* labels,
                                   const SliceViewOptions& o) {
  if (image.empty()) throw InputError("cannot draw slices of an empty image");
  if (!(o.pixel_mm >= 0) || !std::isfinite(o.pixel_mm))
    throw ParameterError("pixel size must be >= 0 mm (0 = automatic)");
  if (o.min_panel_pixels < 16 || o.min_panel_pixels > 4096)
    throw ParameterError("min_panel_pixels must be in 16..4096");
  if (!(o.overlay_opacity >= 0 && o.overlay_opacity <= 1))
    throw ParameterError("overlay opacity must be in 0..1");
  if (o.gap_pixels < 0 || o.gap_pixels > 64) throw ParameterError("gap must be in 0..64 pixels");
  if (o.window && !((*o.window)[1] > (*o.window)[0] && std::isfinite((*o.window)[0]) &&
                    std::isfinite((*o.window)[1])))
    throw ParameterError("--window LO,HI needs finite LO < HI");

  const Image<float> frame0 = image.geometry().size[3] > 1 ? image.frame(0) : Image<float>();
  const Image<float>& img = image.geometry().size[3] > 1 ? frame0 : image;
  const ImageGeometry& g = img.geometry();

  SliceView view;
  view.world_point = o.world_point ? *o.world_point : image_centre(g);
  view.window = o.window ? *o.window : default_window(img);

  double px = o.pixel_mm;
  if (px == 0) {
    px = g.spacing.minCoeff();
    double longest = 0;
    for (auto orient : {SliceOrientation::axial, SliceOrientation::coronal,
                        SliceOrientation::sagittal}) {
      const Axes ax = axes_of(orient);
      const auto corners = grid_corners(g);
      for (const Vec3d& a : {ax.right, ax.down}) {
        const auto [lo, hi] = projected_range(corners, image_centre(g), a);
        longest = std::max(longest, hi - lo);
      }
    }
    if (longest / px < o.min_panel_pixels) px = longest / o.min_panel_pixels;
    if (longest / px > 2048) px = longest / 2048;
  }

  const std::array<SliceOrientation, 3> orients{SliceOrientation::axial, SliceOrientation::coronal,
                                                SliceOrientation::sagittal};
  int total_w = 2 * o.gap_pixels, total_h = 0;
  for (std::size_t n = 0; n < 3; ++n) {
    view.panels[n].plane = make_slice_plane(g, orients[n], view.world_point, px);
    total_w += view.panels[n].plane.width;
    total_h = std::max(total_h, view.panels[n].plane.height);
  }
  view.image = RgbImage(total_w, total_h);
  int x = 0;
  const double lo = view.window[0], scale = 255.0 / (view.window[1] - view.window[0]);
  for (auto& panel : view.panels) {
    const SlicePlane& pl = panel.plane;
    panel.x0 = x;
    panel.y0 = (total_h - pl.height) / 2;
    const auto grey = sample_slice(img, pl);
    std::vector<std::int32_t> lab;
    if (labels != nullptr) lab = sample_labels(*labels, pl);
    for (int r = 0; r < pl.height; ++r)
      for (int c = 0; c < pl.width; ++c) {
        const std::size_t k = std::size_t(r) * std::size_t(pl.width) + std::size_t(c);
        const float v = grey[k];
        double gv = std::isfinite(v) ? std::clamp((double(v) - lo) * scale, 0.0, 255.0) : 0.0;
        std::array<double, 3> rgb{gv, gv, gv};
        if (!lab.empty() && lab[k] > 0) {
          const auto col = label_colour(lab[k]);
          // Label boundaries (a 4-neighbour with another label) are drawn opaque.
          bool edge = false;
          auto other = [&](int cc, int rr) {
            if (cc < 0 || rr < 0 || cc >= pl.width || rr >= pl.height) return true;
            return lab[std::size_t(rr) * std::size_t(pl.width) + std::size_t(cc)] != lab[k];
          };
          edge = other(c - 1, r) || other(c + 1, r) || other(c, r - 1) || other(c, r + 1);
          const double a = edge ? 1.0 : o.overlay_opacity;
          for (int ch = 0; ch < 3; ++ch) rgb[std::size_t(ch)] = (1 - a) * gv + a * col[std::size_t(ch)];
        }
        std::uint8_t* p = view.image.at(panel.x0 + c, panel.y0 + r);
        for (int ch = 0; ch < 3; ++ch) p[ch] = std::uint8_t(std::lround(rgb[std::size_t(ch)]));
      }
    x += pl.width + o.gap_pixels;
  }
  return view;
}

std::vector<ContourSegment> mesh_contour(const TriMesh& mesh, const SlicePlane& plane) {
  const Vec3d nrm = plane.right.cross(plane.down);
  std::vector<double> dist(mesh.points.size());
  for (std::size_t i = 0; i < mesh.points.size(); ++i)
    dist[i] = (mesh.points[i] - plane.top_left).dot(nrm);
  std::vector<ContourSegment> out;
  for (const Tri& t : mesh.triangles) {
    std::array<Vec2d, 2> ends;
    int n = 0;
    for (int e = 0; e < 3; ++e) {
      const auto i = std::size_t(t[std::size_t(e)]), j = std::size_t(t[std::size_t((e + 1) % 3)]);
      const double di = dist[i], dj = dist[j];
      if ((di >= 0) == (dj >= 0)) continue; // on-plane vertices count as positive
      const double u = di / (di - dj);
      const Vec3d p = mesh.points[i] + u * (mesh.points[j] - mesh.points[i]);
      if (n < 2) ends[std::size_t(n)] = plane.world_to_pixel(p);
      ++n;
    }
    if (n == 2) out.push_back({ends[0], ends[1]});
  }
  return out;
}

void draw_mesh_contour(SliceView& view, const TriMesh& mesh, std::array<std::uint8_t, 3> colour) {
  for (const SlicePanel& panel : view.panels) {
    const SlicePlane& pl = panel.plane;
    auto put = [&](double c, double r) {
      const long ci = std::lround(c), ri = std::lround(r);
      if (ci < 0 || ri < 0 || ci >= pl.width || ri >= pl.height) return;
      std::uint8_t* p = view.image.at(panel.x0 + int(ci), panel.y0 + int(ri));
      for (int ch = 0; ch < 3; ++ch) p[ch] = colour[std::size_t(ch)];
    };
    for (const ContourSegment& s : mesh_contour(mesh, pl)) {
      const Vec2d d = s.b - s.a;
      const int steps = std::max(1, int(std::ceil(d.cwiseAbs().maxCoeff() * 2)));
      if (steps > 4 * (pl.width + pl.height)) continue; // a segment far outside the panel
      for (int k = 0; k <= steps; ++k) {
        const Vec2d q = s.a + (double(k) / steps) * d;
        put(q[0], q[1]);
      }
    }
  }
}

} // namespace anatomesh::report
